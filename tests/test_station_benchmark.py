"""benchmarks/station.py: its JSON says how fast the station builds and simulates, and how much it integrates."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _station_benchmark():
    spec = importlib.util.spec_from_file_location("bench_station", ROOT / "benchmarks" / "station.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def test_station_benchmark_writes_its_figures(tmp_path, capsys):
    out = tmp_path / "speed" / "station.json"
    result = _station_benchmark().main(["--repeats", "1", "--sim-seconds", "0.2", "--json", str(out)])
    assert json.loads(out.read_text()) == result == json.loads(capsys.readouterr().out)
    assert result["build_median_s"] > 0 and result["cpu_real_time_factor_median"] > 0
    assert result["continuous_states"] == 0 and result["derivative_evaluations_per_sim_s"] == 0
    assert result["simulator_steps_per_sim_s"] >= 1 / result["time_step_s"]  # a step per plant step at least
    assert len(result["load_average_1min"]) == 2


def test_station_benchmark_refuses_bad_arguments():
    with pytest.raises(SystemExit):
        _station_benchmark().main(["--repeats", "0"])

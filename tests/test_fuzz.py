"""Fuzzing (hypothesis): mutated scenario files and command lines end in a clear error or a valid
result, never a traceback, a SystemExit from Drake or a hang. The properties live in
``benchmarks/fuzz.py``, which runs them over many more inputs."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest
from hypothesis import given, settings

_SPEC = importlib.util.spec_from_file_location("fuzz_benchmark", Path(__file__).parents[1] / "benchmarks" / "fuzz.py")
fuzz = importlib.util.module_from_spec(_SPEC)
sys.modules[_SPEC.name] = fuzz  # dataclasses look their module up while the class is built
_SPEC.loader.exec_module(fuzz)


@pytest.fixture(scope="session")
def folder(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fuzz")


@settings(max_examples=300, **fuzz.FUZZ_SETTINGS)
@given(text=fuzz.scenario_texts())
def test_mutated_scenario_files_load_or_give_a_scenario_error(folder, text):
    assert fuzz.check_scenario_text(text, folder) in ("valid", "clear error")


@settings(max_examples=4, **fuzz.FUZZ_SETTINGS)
@given(text=fuzz.scenario_texts(fuzz.PLAUSIBLE_EDIT))
def test_plausibly_edited_scenarios_that_load_build_a_station(folder, text):
    assert fuzz.check_scenario_text(text, folder, build_station=True) in ("valid", "clear error")


@pytest.fixture(scope="session")
def paths(folder) -> dict[str, str]:
    return fuzz.make_paths(folder)


@pytest.fixture(scope="module")
def no_simulation():
    with fuzz.fake_trials():
        yield


def test_the_unmutated_scenarios_are_valid(folder):
    import yaml

    for tree in fuzz.BASE_TREES.values():
        assert fuzz.check_scenario_text(yaml.dump(tree, Dumper=fuzz._TaggedDumper, sort_keys=False), folder) == "valid"


def test_command_lines_end_in_a_clear_error_or_a_valid_result(paths, no_simulation):
    outcomes = []

    @settings(max_examples=300, **fuzz.FUZZ_SETTINGS)
    @given(argv=fuzz.command_lines(paths))
    def property_(argv):
        outcomes.append(fuzz.check_command_line(argv))

    property_()
    assert "valid" in outcomes and "clear error" in outcomes  # both kinds were tried

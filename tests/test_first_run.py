"""make demo's first run: its cells, its estimate, and a run end to end with a stand-in for the trials."""

from __future__ import annotations

import io
import json

import pytest

from bimanual.course import first_run
from bimanual.evaluation.results import TrialResult
from bimanual.evaluation.runner import TrialJob


def test_demo_cells_are_one_per_design_and_attempted():
    cells = first_run.demo_cells()
    assert [c.design for c in cells] == ["geofenced", "signaling", "single"]
    assert all(c.attempted for c in cells)


def test_the_estimate_fits_a_coffee_break():
    # three trials at once on two cores, at the demo's time limit
    assert first_run.expected_wall_s(3, 3, first_run.DEMO_TIME_LIMIT_S) <= 180.0
    assert first_run.expected_wall_s(3, 1, 10.0) == pytest.approx(3 * first_run.expected_wall_s(1, 1, 10.0))
    assert first_run.expected_wall_s(0, 3, 10.0) == 0.0


def test_the_estimate_grows_with_the_machines_other_load():
    idle = first_run.expected_wall_s(3, 3, first_run.DEMO_TIME_LIMIT_S)
    assert first_run.expected_wall_s(3, 3, first_run.DEMO_TIME_LIMIT_S, other_load=9.0) == pytest.approx(idle * 12 / 3)
    assert first_run.expected_wall_s(1, 1, 10.0, other_load=0.5) == first_run.expected_wall_s(1, 1, 10.0)  # a core free
    load, cores = first_run.machine_load()
    assert load >= 0.0 and cores >= 1


def fake_trial(job: TrialJob) -> dict:
    """A finished trial without simulating one: the record the runner would return, and the replay."""
    from pathlib import Path

    Path(job.record).parent.mkdir(parents=True, exist_ok=True)
    Path(job.record).write_text("<html></html>")
    success = job.design == "single"
    return TrialResult(seed=job.seed, design=job.design, task=job.task, success=success, objects_total=4,
                       objects_delivered=4 if success else 1, objects_dropped=0, sim_time_s=job.time_limit_s,
                       wall_time_s=1.0, makespan_s=20.0 if success else None,
                       idle_time_s={"left": 0.5, "right": 0.5}, min_ee_distance_m=0.3, min_arm_distance_m=0.1,
                       arm_contacts=0, grasp_compute_s=[0.5], plan_compute_s=[0.001],
                       failure=None if success else "timeout").to_json()


def test_run_first_writes_the_report_and_says_what_to_open(tmp_path):
    stream = io.StringIO()
    results = first_run.run_first(tmp_path / "demo", workers=1, stream=stream, run=fake_trial)
    log = stream.getvalue()
    assert "demo: 3 of 3 trials to run" in log and "3/3 trials" in log
    assert "geofenced on shared_bin: cut at the demo's time limit, 1/4 delivered" in log
    assert "single on crossing: success, 4/4 delivered" in log
    assert (tmp_path / "demo" / "report.html").is_file()
    saved = json.loads((tmp_path / "demo" / "results.json").read_text())
    assert [c["design"] for c in saved["cells"]] == ["geofenced", "signaling", "single"]
    text = first_run.what_to_open(tmp_path / "demo", results)
    assert "report.html" in text and text.count("replay:") == 3 and "make compare" in text
    again = io.StringIO()  # a second run reuses the finished trials
    first_run.run_first(tmp_path / "demo", workers=1, stream=again, run=fake_trial)
    assert "0 of 3 trials to run (3 already in" in again.getvalue()


def test_main_rejects_bad_arguments(capsys):
    with pytest.raises(SystemExit):
        first_run.main(["--workers", "0"])
    assert "expected --workers >= 1" in capsys.readouterr().err

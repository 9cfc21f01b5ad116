"""tools/regression.py: two recordings compare equal except for wall-clock and compute timings."""

import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _regression():
    spec = importlib.util.spec_from_file_location("regression", ROOT / "tools" / "regression.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


regression = _regression()

TRIAL = {"seed": 0, "success": True, "wall_time_s": 30.0, "grasp_compute_s": [0.4, 0.5],
         "details": {"handover_grasp_s": [0.6], "joint_plans": [{"kind": "carry", "compute_s": 0.01,
                                                                 "check_compute_s": 0.3, "t_start": 6.5}]}}


def _write(folder: Path, trial: dict) -> Path:
    folder.mkdir()
    (folder / "single__crossing__0.json").write_text(json.dumps(trial))
    return folder


def _changed(**details) -> dict:
    trial = json.loads(json.dumps(TRIAL))
    trial["details"]["joint_plans"][0].update(details)
    return trial


def test_timings_alone_do_not_make_two_recordings_differ(tmp_path):
    other = _changed(compute_s=0.02, check_compute_s=0.9)
    other["wall_time_s"], other["grasp_compute_s"], other["details"]["handover_grasp_s"] = 99.0, [1.0, 2.0], [3.0]
    report = regression.diff(_write(tmp_path / "a", TRIAL), _write(tmp_path / "b", other))
    assert report == {"trials": 1, "identical": 1, "missing": [], "differing": {}}


def test_what_the_robots_did_and_how_often_they_computed_count(tmp_path):
    other = _changed(t_start=6.55)
    other["grasp_compute_s"] = [0.4]
    report = regression.diff(_write(tmp_path / "a", TRIAL), _write(tmp_path / "b", other))
    assert report["identical"] == 0
    assert report["differing"] == {"single__crossing__0.json": ["details.joint_plans[0].t_start", "grasp_compute_s"]}


def test_a_trial_recorded_on_one_side_only_is_missing(tmp_path):
    before = _write(tmp_path / "a", TRIAL)
    after = tmp_path / "b"
    after.mkdir()
    assert regression.diff(before, after)["missing"] == ["single__crossing__0.json"]
    assert regression.main(["diff", str(before), str(after)]) == 1


def test_record_budgets_trials_as_the_runner_does_and_refuses_a_negative_budget(tmp_path, capsys):
    import inspect

    import pytest

    from bimanual.evaluation.runner import WALL_TIME_FACTOR

    assert inspect.signature(regression.record).parameters["wall_time_factor"].default == WALL_TIME_FACTOR
    with pytest.raises(SystemExit):
        regression.main(["record", str(tmp_path / "r"), "--wall-time-factor", "-1"])
    assert "--wall-time-factor -1.0: expected a number >= 0" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()

"""The clutter benchmark's scene (``benchmarks/clutter_picking.clutter_scene``): six objects in the
left half of the source bin, each touching another, at most two deep, none starting inside another."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from bimanual.evaluation.tasks import object_box
from bimanual.station.models import OBJECTS

SCRIPT = Path(__file__).resolve().parent.parent / "benchmarks" / "clutter_picking.py"


@pytest.fixture(scope="session")
def clutter():
    """The benchmark script as a module (its station is built once for all the scenes)."""
    spec = importlib.util.spec_from_file_location("benchmark_clutter_picking", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _boxes(spawn) -> dict[str, np.ndarray]:
    """Returns {object: its world bounding box at the start}."""
    model = lambda name: next(m for m in OBJECTS if name.endswith(m))  # noqa: E731
    return {name: object_box(model(name), X_WO) for name, X_WO in spawn.object_poses.items()}


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_the_pile_lies_in_the_left_half_touching_and_at_most_two_deep(clutter, seed):
    boxes = _boxes(clutter.clutter_scene(seed))
    assert len(boxes) == 6
    floor = min(b[0, 2] for b in boxes.values())
    on_floor = {n for n, b in boxes.items() if b[0, 2] < floor + 0.01}
    for name, box in boxes.items():
        assert clutter.HALF_Y[0] - 1e-6 <= box[0, 1] and box[1, 1] <= clutter.HALF_Y[1] + 1e-6, f"{name} leaves the half"
        others = {n: b for n, b in boxes.items() if n != name}
        gaps = {n: clutter._gap(box, b) for n, b in others.items()}
        assert min(gaps.values()) <= clutter.TOUCH_GAP, f"{name} touches nothing"
        for n, b in others.items():  # footprints overlap only where one lies above the other
            if gaps[n] < 0.0:
                assert b[0, 2] >= box[1, 2] - 1e-6 or box[0, 2] >= b[1, 2] - 1e-6, f"{name} starts inside {n}"
        if name not in on_floor:
            below = [n for n, g in gaps.items() if g < 0.0 and boxes[n][1, 2] <= box[0, 2] + 1e-6]
            assert below and set(below) <= on_floor, f"{name} lies on a stacked object or on nothing"


def test_the_scene_is_seeded(clutter):
    a, b = clutter.clutter_scene(5), clutter.clutter_scene(5)
    assert all(np.allclose(a.object_poses[n].GetAsMatrix4(), b.object_poses[n].GetAsMatrix4()) for n in a.object_poses)


def test_a_stopped_run_is_totalled_from_its_trial_lines(clutter, tmp_path):
    lines = tmp_path / "stderr.txt"
    trial = {"picks_attempted": 3, "delivered": 2, "carried": 3, "objects_left": ["a"],
             "drops": [{"object_name": "a", "phase": "carry"}]}
    lines.write_text("a warning\n" + "\n".join(json.dumps({"seed": s, **trial}) for s in (4, 2)) + "\n")
    totals = clutter.summarize(clutter.read_trials(str(lines)))
    assert totals["seeds"] == [2, 4] and totals["picks_attempted"] == 6 and totals["objects_delivered"] == 4
    assert totals["pick_success_rate"] == round(4 / 6, 3) and totals["drops"] == 2
    assert totals["objects_left_behind"] == 2 and totals["trials_cleared"] == 0
    (tmp_path / "empty.txt").write_text("nothing\n")
    with pytest.raises(SystemExit, match="no trial record"):
        clutter.read_trials(str(tmp_path / "empty.txt"))

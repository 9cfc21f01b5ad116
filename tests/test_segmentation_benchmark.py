"""The crease cut (bimanual.skills.segmentation) and benchmarks/segmentation.py's scoring, on synthetic clouds."""

import importlib.util
from pathlib import Path

import numpy as np

from bimanual.skills.segmentation import CreaseCut, crease_members

SCRIPT = Path(__file__).resolve().parent.parent / "benchmarks" / "segmentation.py"
spec = importlib.util.spec_from_file_location("segmentation_benchmark", SCRIPT)
segmentation = importlib.util.module_from_spec(spec)
spec.loader.exec_module(segmentation)


def step_scene(spacing: float = 0.005):
    """A low box's top (z = 0, normal up, x > 0) against a tall box's side (x = 0, normal +x, 0 < z < 0.1):
    the valley between two touching objects, and each object's own convex edge beside it."""
    y = np.arange(0.0, 0.1, spacing)
    top = np.array([[x, yy, 0.0] for x in np.arange(spacing, 0.1, spacing) for yy in y])
    side = np.array([[0.0, yy, z] for z in np.arange(spacing, 0.1, spacing) for yy in y])
    tall_top = np.array([[x, yy, 0.1] for x in np.arange(-0.1, 0.0, spacing) for yy in y])  # convex edge with `side`
    p = np.vstack([top, side, tall_top])
    n = np.vstack([np.tile([0, 0, 1.0], (len(top), 1)), np.tile([1.0, 0, 0], (len(side), 1)),
                   np.tile([0, 0, 1.0], (len(tall_top), 1))])
    labels = np.r_[np.zeros(len(top), int), np.ones(len(side) + len(tall_top), int)]
    return p, n, labels


def test_the_crease_between_two_objects_is_cut_and_an_objects_own_edge_is_not():
    p, n, labels = step_scene()
    segments = crease_members(p, n, CreaseCut(min_segment_points=20), spacing=0.008)
    assert segmentation.score(segments, labels, 2) == {"segments": 2, "merged_segments": 0, "split_objects": 0}
    one = [np.arange(len(p))]  # what hops alone give: one segment
    assert segmentation.score(one, labels, 2) == {"segments": 1, "merged_segments": 1, "split_objects": 0}

"""benchmarks/center_of_mass.py's estimates and summary, on synthetic points."""

import importlib.util
from pathlib import Path

import numpy as np

SCRIPT = Path(__file__).resolve().parent.parent / "benchmarks" / "center_of_mass.py"
spec = importlib.util.spec_from_file_location("center_of_mass_benchmark", SCRIPT)
center_of_mass = importlib.util.module_from_spec(spec)
spec.loader.exec_module(center_of_mass)


def test_the_estimates_of_a_yawed_box_seen_on_its_top_and_one_side():
    # A 16 x 6 cm box at 0.6 rad yaw centred at (0.5, 0.1): its top face evenly, and one long
    # side face densely (what a camera beside it sees): the centroid leans to that side, the
    # axis-aligned box's centre is exact only for a symmetric view, the extent's middle is exact.
    yaw = 0.6
    R = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    u, v = np.meshgrid(np.linspace(-0.08, 0.08, 33), np.linspace(-0.03, 0.03, 13))
    top = np.c_[np.c_[u.ravel(), v.ravel()] @ R.T + [0.5, 0.1], np.full(u.size, 0.1)]
    s, z = np.meshgrid(np.linspace(-0.08, 0.08, 33), np.linspace(0.0, 0.1, 21))
    side = np.c_[np.c_[s.ravel(), np.full(s.size, 0.03)] @ R.T + [0.5, 0.1], z.ravel()]
    estimates = center_of_mass.estimates(np.vstack([top, side]))
    assert np.linalg.norm(estimates["extent"] - [0.5, 0.1]) < 1e-3
    assert np.linalg.norm(estimates["centroid"] - [0.5, 0.1]) > 0.01


def test_summary_counts_which_estimate_is_nearest():
    rows = [{"centroid_m": 0.02, "box_m": 0.001, "extent_m": 0.002},
            {"centroid_m": 0.03, "box_m": 0.004, "extent_m": 0.003},
            {"centroid_m": 0.01, "box_m": 0.02, "extent_m": 0.001}]
    out = center_of_mass.summary(rows)
    assert [out[e]["nearest"] for e in center_of_mass.ESTIMATES] == [0, 1, 2]
    assert out["extent"]["median_m"] == 0.002 and out["centroid"]["max_m"] == 0.03

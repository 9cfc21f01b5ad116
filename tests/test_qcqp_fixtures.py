"""The exact QCQP step and Algorithm 2 return what they returned when the fixture was recorded
(``qcqp_fixtures.py``): every step's cost within 1e-9, the same feasibility and reasons, its points
within 1e-9 or, where the optimum is degenerate (a swap's mirrored optima of equal cost, which a
last-bit difference of the inputs on another CPU can flip), other points of the same cost that meet
the step's constraints; and every plan's key frames."""

import numpy as np
import pytest

from qcqp_fixtures import FIXTURE, differences, fence_row, plan_outputs, plans, step_outputs, steps

RECORDED = dict(np.load(FIXTURE))


@pytest.fixture(scope="session")
def instances():
    return steps()


def test_the_fixture_steps_are_regenerated_as_recorded(instances):
    """The inputs to the last bits of the CPU's arithmetic (a normalised fence normal may differ by one)."""
    np.testing.assert_allclose(np.array([i[:4] for i in instances]), RECORDED["step_points_in"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.array([i[4] for i in instances]), RECORDED["step_d"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.array([fence_row(i[5]) for i in instances]), RECORDED["step_fence"],
                               rtol=0, atol=1e-12)


def _meets_constraints(instance: tuple, p1: np.ndarray, p2: np.ndarray, tolerance: float = 1e-9) -> bool:
    """Whether a step's points keep its distance d and stay on their sides of its fence."""
    d, fence = instance[4], instance[5]
    if np.linalg.norm(p1 - p2) < d - tolerance:
        return False
    if fence is None:
        return True
    n, c, margin = np.asarray(fence.normal), fence.offset, fence.margin
    return bool(n @ p1 >= c + margin - tolerance and n @ p2 <= c - margin + tolerance)


def test_steps_match_the_recording(instances):
    now = step_outputs(instances)
    assert not differences({k: RECORDED[k] for k in ("costs", "feasible", "reasons")}, now)
    moved = np.nanmax(np.abs(now["points"] - RECORDED["points"]).reshape(len(instances), -1), axis=1,
                      initial=0.0) > 1e-9
    for k in np.flatnonzero(moved):  # a degenerate optimum: the same cost (checked above), still feasible
        assert now["feasible"][k] and _meets_constraints(instances[k], *now["points"][k]), f"step {k}"
    assert moved.sum() <= 0.1 * len(instances)  # a changed solver, not a few tie-breaks


def test_the_fixture_holds_hard_steps_and_infeasible_ones():
    points, s_e = RECORDED["points"], RECORDED["step_points_in"]
    midpoints = 0.5 * (s_e[:, [0, 2]] + s_e[:, [1, 3]])
    moved = np.linalg.norm(points - midpoints, axis=2).max(axis=1) > 1e-9
    assert moved[RECORDED["feasible"]].sum() > 500  # the distance or the fence pushed them
    assert 0 < (~RECORDED["feasible"]).sum() < 200


def test_plans_match_the_recording():
    now = plan_outputs(plans())
    assert not differences({k: RECORDED[k] for k in now}, now)


def test_a_changed_step_is_reported(instances):
    now = step_outputs(instances[:50])
    changed = dict(now, points=now["points"] + 1e-8, reasons=np.array(["another"] * 50))
    problems = differences(now, changed)
    assert any(p.startswith("points") for p in problems) and any(p.startswith("reasons") for p in problems)


def test_a_batch_of_steps_gives_each_steps_points_to_the_bit():
    """``solve_steps_exact`` answers the steps whose midpoints clearly pass at once and the others
    one by one: the points and reasons are ``solve_step_exact``'s, including steps built to sit on
    the edge of the midpoint test (midpoints exactly d apart, or on the fence's margin)."""
    from bimanual.planning.qcqp import Geofence, solve_step_exact, solve_steps_exact

    rng = np.random.default_rng(7)
    for trial in range(40):
        d = rng.uniform(0.05, 0.4)
        fence = Geofence(rng.normal(size=3), rng.uniform(-0.1, 0.1), rng.choice([0.0, 0.02])) if trial % 2 else None
        s1, e1, s2, e2 = rng.uniform(-0.5, 0.5, (4, 30, 3))
        m2 = 0.5 * (s2 + e2)
        direction = rng.normal(size=(30, 3))
        edge = 0.5 * (s2 + e2) + d * direction / np.linalg.norm(direction, axis=1, keepdims=True)
        e1[:10] = 2.0 * edge[:10] - s1[:10]  # arm 1's midpoint d from arm 2's, up to rounding
        if fence is not None:
            n, c = np.asarray(fence.normal), fence.offset + fence.margin
            e1[10:15] = 2.0 * (m2[10:15] - (m2[10:15] @ n - c)[:, None] * n) - s1[10:15]  # on the margin
        batch = solve_steps_exact(s1, e1, s2, e2, d, fence)
        for k in range(30):
            one = solve_step_exact(s1[k], e1[k], s2[k], e2[k], d, fence)
            assert batch.reasons[k] == one.reason
            np.testing.assert_array_equal(batch.p1[k], one.p1)
            np.testing.assert_array_equal(batch.p2[k], one.p2)
        assert batch.feasible.sum() == sum(r is None for r in batch.reasons)


def test_a_batch_rejects_bad_input():
    from bimanual.planning.qcqp import solve_steps_exact

    with pytest.raises(ValueError, match="as many points"):
        solve_steps_exact(np.zeros((2, 3)), np.zeros((3, 3)), np.zeros((2, 3)), np.zeros((2, 3)), 0.1)
    with pytest.raises(ValueError, match="finite"):
        solve_steps_exact(np.full((1, 3), np.nan), np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)), 0.1)

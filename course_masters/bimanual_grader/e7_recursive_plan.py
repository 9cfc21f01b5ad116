"""E7: Algorithm 2, the recursive key frames with their times (``plan_keyframes``), the exact
distance along the interpolated paths (``segment_min_distances``), positions at any time
(``positions_at``) and the first depth whose paths keep the distance (``first_safe_depth``).

The references implement Algorithm 2 as the handout states it (the library's ``plan_recursive`` and
``JointPlan`` do the same, and a notebook function that calls them scores zero); the QCQP step itself
may be the library's ``solve_step_exact`` (E4 is where it is graded).
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np

from bimanual.course.grading import Case, Forbidden, Plot, Submission
from bimanual_grader.checks import array, expect, given
from bimanual_grader.drawings import draw_keyframes_in_time

LIBRARY = Forbidden(("bimanual.planning.recursive_planner", "pydrake.trajectories"),
                    frozenset({"plan_recursive", "JointPlan", "segment_min_distances", "distance_bound",
                               "min_distance", "plan_clearance_point", "PiecewisePose", "PiecewisePolynomial"}))
MAX_DEPTH = 6


@dc.dataclass(frozen=True)
class Plan:
    """Key-frame times and both arms' positions."""

    times: np.ndarray
    P1: np.ndarray
    P2: np.ndarray

    def positions(self) -> tuple[np.ndarray, np.ndarray]:
        return self.P1, self.P2

    def segment_min_distances(self) -> np.ndarray:
        """The exact minimum of |p1 - p2| on each segment: the origin's distance to [r_a, r_b]."""
        r = self.P1 - self.P2
        ra, dr = r[:-1], np.diff(r, axis=0)
        length2 = np.einsum("ij,ij->i", dr, dr)
        tau = np.clip(-np.einsum("ij,ij->i", ra, dr) / np.where(length2 > 0, length2, 1.0), 0.0, 1.0)
        return np.linalg.norm(ra + tau[:, None] * dr, axis=1)

    def min_distance(self) -> float:
        return float(self.segment_min_distances().min())


class Infeasible(Exception):
    """A step of the recursion has no solution."""


def reference_plan(s1, s2, e1, e2, depth: int, t0: float, t1: float, d: float) -> Plan:
    """Algorithm 2 as the handout states it, with the library's exact QCQP step."""
    from bimanual.planning.qcqp import solve_step_exact

    times, P1, P2 = np.array([t0, t1], float), np.array([s1, e1], float), np.array([s2, e2], float)
    for _ in range(depth):
        n = len(times)
        new_t, new1, new2 = np.empty(2 * n - 1), np.empty((2 * n - 1, 3)), np.empty((2 * n - 1, 3))
        new_t[::2], new1[::2], new2[::2] = times, P1, P2
        for i in range(n - 1):
            step = solve_step_exact(P1[i], P1[i + 1], P2[i], P2[i + 1], d)
            if not step.feasible:
                raise Infeasible(step.reason)
            new_t[2 * i + 1], new1[2 * i + 1], new2[2 * i + 1] = 0.5 * (times[i] + times[i + 1]), step.p1, step.p2
        times, P1, P2 = new_t, new1, new2
    return Plan(times, P1, P2)


def reference_safe_depth(s1, s2, e1, e2, t0, t1, d, fraction) -> tuple[int, float]:
    """The first depth (up to ``MAX_DEPTH``, else -1) whose paths keep ``fraction * d``, and how close
    any depth's minimum came to that threshold (relative)."""
    closest, found = np.inf, -1
    for depth in range(MAX_DEPTH + 1):
        ratio = reference_plan(s1, s2, e1, e2, depth, t0, t1, d).min_distance() / d
        closest = min(closest, abs(ratio - fraction))
        if ratio >= fraction and found < 0:
            found = depth
    return found, closest


def crossing(rng: np.random.Generator) -> tuple:
    """Two grippers that swap sides (their straight paths meet), times and a distance."""
    while True:
        s1, s2 = rng.uniform([0.3, 0.2, 0.1], [0.7, 0.5, 0.4]), rng.uniform([0.3, -0.5, 0.1], [0.7, -0.2, 0.4])
        e1, e2 = s2 + rng.normal(0, 0.05, 3), s1 + rng.normal(0, 0.05, 3)
        t0 = float(rng.uniform(0, 5))
        t1, d = t0 + float(rng.uniform(1, 4)), float(rng.uniform(0.12, 0.25))
        try:
            reference_plan(s1, s2, e1, e2, 2, t0, t1, d)
        except Infeasible:
            continue
        return s1, s2, e1, e2, t0, t1, d


def in_time(plan: Plan, value, title: str) -> Plot:
    """The counterexample: Algorithm 2's key frames over time and the student's (as far as they are arrays)."""
    def numbers(v, shape_1: int | None) -> np.ndarray:
        try:
            out = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            return np.zeros((0, 3) if shape_1 else 0)
        return out if np.all(np.isfinite(out)) else np.zeros((0, 3) if shape_1 else 0)

    return Plot(draw_keyframes_in_time, dict(times=plan.times, P1=plan.P1, P2=plan.P2, got_times=numbers(value[0], None),
                                             got_P1=numbers(value[1], 3), got_P2=numbers(value[2], 3), title=title))


def keyframes(sub: Submission) -> str:
    sub.forbid("plan_keyframes", LIBRARY, "Algorithm 2's recursion")
    rng = sub.rng(1)
    for depth in (0, 1, 2, 3, 4):
        s1, s2, e1, e2, t0, t1, d = crossing(rng)
        plan = reference_plan(s1, s2, e1, e2, depth, t0, t1, d)
        P1, P2 = plan.positions()
        value = given(sub.call("plan_keyframes", s1, s2, e1, e2, depth, t0, t1, d), "plan_keyframes")
        expect(isinstance(value, (tuple, list)) and len(value) == 3, "plan_keyframes must return (times, P1, P2)")
        view = lambda: in_time(plan, value, f"depth {depth}: key frames, Algorithm 2's and yours")  # noqa: E731
        n = len(plan.times)
        times = array(value[0], "times", None).reshape(-1)
        expect(len(times) == n, f"depth {depth}: {len(times)} key frames, Algorithm 2 makes 2^{depth} + 1 = {n}", view)
        wrong = np.flatnonzero(np.abs(times - plan.times) > 1e-9)
        expect(not len(wrong), f"depth {depth}, from t = {t0:.3f} to {t1:.3f} s: key frame {wrong[:1].tolist()} at "
               f"t = {times[wrong[0]] if len(wrong) else 0:.4f} s, expected {plan.times[wrong[0]] if len(wrong) else 0:.4f}",
               view)
        for arm, got, want in (("1", value[1], P1), ("2", value[2], P2)):
            got = array(got, f"P{arm}", want.shape)
            err = np.linalg.norm(got - want, axis=1)
            k = int(np.argmax(err))
            expect(err.max() <= 1e-7, f"depth {depth}: arm {arm}'s key frame {k} (t = {plan.times[k]:.3f} s) is at "
                   f"{np.round(got[k], 4).tolist()}, Algorithm 2 puts it at {np.round(want[k], 4).tolist()} (the "
                   "QCQP mid-point of its neighbours of the previous depth?)", view)
    return "depths 0 to 4: times and both arms' key frames"


def distances(sub: Submission) -> str:
    sub.forbid("segment_min_distances", LIBRARY, "the distance along the paths")
    rng = sub.rng(2)
    for depth in (1, 3):
        s1, s2, e1, e2, t0, t1, d = crossing(rng)
        plan = reference_plan(s1, s2, e1, e2, depth, t0, t1, d)
        P1, P2 = plan.positions()
        P2 = P2 + rng.normal(0, 0.02, P2.shape)  # segments whose closest point is inside, at an end, or both
        want = Plan(plan.times, P1, P2).segment_min_distances()
        got = array(sub.call("segment_min_distances", P1, P2), "segment_min_distances", want.shape)
        k = int(np.argmax(np.abs(got - want)))
        expect(abs(got[k] - want[k]) < 1e-9, f"segment {k} from r_a = {np.round(P1[k] - P2[k], 4).tolist()} to "
               f"r_b = {np.round(P1[k + 1] - P2[k + 1], 4).tolist()}: closest {got[k]:.6f} m, exactly {want[k]:.6f} m")
    return "exact minimum on every segment"


def timed(sub: Submission) -> str:
    sub.forbid("positions_at", LIBRARY, "the interpolation in time")
    rng = sub.rng(3)
    s1, s2, e1, e2, t0, t1, d = crossing(rng)
    plan = reference_plan(s1, s2, e1, e2, 3, t0, t1, d)
    P1, P2 = plan.positions()
    t = np.concatenate([rng.uniform(t0 - 1, t1 + 1, 50), plan.times])
    value = given(sub.call("positions_at", plan.times, P1, P2, t), "positions_at")
    expect(isinstance(value, (tuple, list)) and len(value) == 2, "positions_at must return (p1, p2)")
    for arm, got, P in (("1", value[0], P1), ("2", value[1], P2)):
        want = np.stack([np.interp(t, plan.times, P[:, i]) for i in range(3)], axis=1)
        got = array(got, f"p{arm}", want.shape)
        k = int(np.argmax(np.linalg.norm(got - want, axis=1)))
        expect(np.linalg.norm(got[k] - want[k]) < 1e-9, f"arm {arm} at t = {t[k]:.3f} s (key frames from {t0:.3f} to "
               f"{t1:.3f} s): {np.round(got[k], 4).tolist()}, expected {np.round(want[k], 4).tolist()}")
    return "positions between, at and beyond the key frames"


def safe_depth(sub: Submission) -> str:
    sub.forbid("first_safe_depth", LIBRARY, "the depth search")
    rng, answers = sub.rng(4), []
    while len(answers) < 4:
        s1, s2, e1, e2, t0, t1, d = crossing(rng)
        fraction = float(rng.choice([0.9, 0.95, 0.98, 0.99]))
        want, closest = reference_safe_depth(s1, s2, e1, e2, t0, t1, d, fraction)
        if closest < 1e-6:
            continue
        got = given(sub.call("first_safe_depth", s1, s2, e1, e2, t0, t1, d, fraction), "first_safe_depth")
        expect(isinstance(got, int) and not isinstance(got, bool), f"expected a whole number, got {got!r}")
        expect(got == want, f"arms from {np.round(s1, 3).tolist()} and {np.round(s2, 3).tolist()} swapping sides, "
               f"d = {d:.3f} m, fraction {fraction}: you say depth {got}, the first depth whose paths keep "
               f"{fraction} d is {want}")
        answers.append(want)
    return f"depths {answers}"


def cases() -> list[Case]:
    return [
        Case("E7.1 Algorithm 2's key frames and times", 4, keyframes, 60.0),
        Case("E7.2 the exact distance along each segment", 2, distances),
        Case("E7.3 positions at any time", 2, timed),
        Case("E7.4 the first safe depth", 2, safe_depth, 60.0),
    ]

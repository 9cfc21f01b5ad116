"""E4: one QCQP step of Eq. 2 (``solve_step``): feasible and globally optimal on seeded instances.

The library solves this step (``bimanual.planning.qcqp``, taught in notebook 07): a ``solve_step`` that
calls one of its solvers scores zero, whatever it returns.
"""

from __future__ import annotations

import numpy as np

from bimanual.course.grading import Case, Failed, Forbidden, Plot, Submission, wire
from bimanual_grader.checks import array, expect, given
from bimanual_grader.drawings import draw_qcqp_step

NAME = "solve_step"
LIBRARY = Forbidden(("bimanual.planning.qcqp", "bimanual.planning.recursive_planner"),
                    frozenset({"solve_step_exact", "solve_step_program", "build_step_program", "compare_solvers",
                               "plan_recursive", "RecursivePlanner"}))


def instances(rng: np.random.Generator, kind: str, count: int) -> list[tuple]:
    """Instances (s1, e1, s2, e2, d, fence) on which ``solve_step_program`` (SNOPT from the library's
    initial guess) reaches the exact global optimum, so that a careful MathematicalProgram can too."""
    from bimanual.planning.qcqp import Geofence, solve_step_exact, solve_step_program

    out = []
    while len(out) < count:
        s1, e1 = rng.uniform(-0.4, 0.4, (2, 3)) + [0, 0.25, 0]
        s2, e2 = rng.uniform(-0.4, 0.4, (2, 3)) - [0, 0.25, 0]
        fence = Geofence([0.0, 1.0, 0.0], 0.0, 0.02) if kind == "fence" else None
        if fence is not None:
            s1[1], e1[1], s2[1], e2[1] = abs(s1[1]) + 0.05, abs(e1[1]) + 0.05, -abs(s2[1]) - 0.05, -abs(e2[1]) - 0.05
        gap = np.linalg.norm(0.5 * (s1 + e1 - s2 - e2))
        d = float(gap * (0.5 if kind == "inactive" else rng.uniform(1.3, 2.5)))
        exact, program = solve_step_exact(s1, e1, s2, e2, d, fence), solve_step_program(s1, e1, s2, e2, d, fence)
        if exact.feasible and program.feasible and abs(program.cost - exact.cost) <= 1e-8 * max(1.0, exact.cost):
            out.append((s1, e1, s2, e2, d, fence))
    return out


def check_answer(value, s1, e1, s2, e2, d, fence, tol: float = 1e-6, name: str = NAME) -> str:
    """Fails unless (p1, p2) is feasible within ``tol`` and within ``tol`` (relative) of the optimum;
    the failure draws the step (``step_view``)."""
    from bimanual.planning.qcqp import constraint_violations, solve_step_exact, step_cost

    given(value, name)
    expect(isinstance(value, (tuple, list)) and len(value) == 2, f"expected (p1, p2), got {str(value)[:80]}")
    p1, p2 = (array(p, "p", None).reshape(-1) for p in value)
    expect(p1.shape == p2.shape == (3,), f"p1 and p2 must be 3-vectors, got shapes {p1.shape}, {p2.shape}")
    violations = constraint_violations(p1, p2, s1, e1, s2, e2, d, fence)
    cost, best = step_cost(p1, p2, s1, e1, s2, e2), solve_step_exact(s1, e1, s2, e2, d, fence)
    view = lambda: step_view(s1, e1, s2, e2, d, fence, p1, p2, best, violations, cost)  # noqa: E731
    worst = max(violations, key=violations.get)
    expect(violations[worst] <= tol, f"violates the constraint '{worst}' of Eq. 2 by {violations[worst]:.2e}", view)
    expect(abs(cost - best.cost) <= tol * max(abs(best.cost), 1e-3),
           f"feasible but cost {cost:.8f}; the optimum is {best.cost:.8f} at p1 = {np.round(best.p1, 4).tolist()}, "
           f"p2 = {np.round(best.p2, 4).tolist()} (a local optimum? try another initial guess)", view)
    return f"feasible, cost {cost:.6f} = optimum"


def step_view(s1, e1, s2, e2, d, fence, p1, p2, best, violations: dict[str, float], cost: float) -> Plot:
    """The counterexample: the step from above with the student's points and the optimum, and each
    constraint's violation."""
    return Plot(draw_qcqp_step, dict(
        s1=np.asarray(s1, float), e1=np.asarray(e1, float), s2=np.asarray(s2, float), e2=np.asarray(e2, float),
        d=float(d), p1=p1, p2=p2, q1=np.asarray(best.p1, float), q2=np.asarray(best.p2, float),
        violations={k: float(v) for k, v in violations.items()}, cost=float(cost), best_cost=float(best.cost),
        fence=None if fence is None else {"normal": np.asarray(fence.normal, float), "offset": float(fence.offset),
                                          "margin": float(fence.margin)}))


def solves(sub: Submission, kind: str, count: int, stream: int) -> str:
    sub.forbid(NAME, LIBRARY, "the QCQP step")
    for k, (s1, e1, s2, e2, d, fence) in enumerate(instances(sub.rng(stream), kind, count)):
        value = sub.call(NAME, s1, e1, s2, e2, d, wire.geofence(fence))
        try:
            check_answer(value, s1, e1, s2, e2, d, fence)
        except Failed as error:
            raise Failed(f"instance {k} (s1 = {np.round(s1, 3).tolist()}, e1 = {np.round(e1, 3).tolist()}, "
                                 f"s2 = {np.round(s2, 3).tolist()}, e2 = {np.round(e2, 3).tolist()}, d = {d:.3f}, "
                                 f"fence {fence is not None}): {error}", figure=error.figure) from None
    return f"{count} instances feasible and optimal"


def cases() -> list[Case]:
    return [
        Case("E4.1 distance inactive: the midpoints", 1, lambda sub: solves(sub, "inactive", 2, 1)),
        Case("E4.2 distance active", 3, lambda sub: solves(sub, "active", 4, 2), 40.0),
        Case("E4.3 with a geofence", 3, lambda sub: solves(sub, "fence", 4, 3), 40.0),
    ]

"""E9: Eq. 2's global optimum by hand (``solve_step_by_hand``): no solver, only linear algebra and a
one-dimensional root, checked against ``solve_step_exact`` on generic, parallel and waiting arms."""

from __future__ import annotations

import numpy as np

from bimanual.course.grading import Case, Failed, Forbidden, Submission
from bimanual_grader.e4_qcqp_step import LIBRARY as E4_LIBRARY
from bimanual_grader.e4_qcqp_step import check_answer

NAME = "solve_step_by_hand"
LIBRARY = Forbidden(E4_LIBRARY.modules + ("pydrake.solvers", "scipy.optimize", "cvxpy"),
                    E4_LIBRARY.names | {"MathematicalProgram", "Solve", "SnoptSolver", "IpoptSolver", "NloptSolver",
                                        "ClpSolver", "OsqpSolver", "ScsSolver", "minimize", "least_squares", "root",
                                        "NonlinearConstraint", "LinearConstraint", "shgo", "basinhopping",
                                        "differential_evolution", "dual_annealing", "fsolve"})
KINDS = {"inactive": "the midpoints are far enough apart", "generic": "the distance constraint active",
         "parallel": "both arms move in parallel", "waiting": "one arm waits (start = end)",
         "both waiting": "both arms wait"}


def instances(rng: np.random.Generator, kind: str, count: int) -> list[tuple]:
    from bimanual.planning.qcqp import solve_step_exact

    out = []
    while len(out) < count:
        s1, e1, s2, e2 = rng.uniform(-0.4, 0.4, (4, 3))
        if kind == "parallel":
            e2 = s2 + (e1 - s1) * rng.uniform(0.5, 1.5)
        if kind in ("waiting", "both waiting"):
            e2 = s2.copy()
        if kind == "both waiting":
            e1 = s1.copy()
        gap = np.linalg.norm(0.5 * (s1 + e1 - s2 - e2))
        d = float(gap * (0.6 if kind == "inactive" else rng.uniform(1.1, 3.0)) + (0 if kind == "inactive" else 0.01))
        if solve_step_exact(s1, e1, s2, e2, d).feasible:
            out.append((s1, e1, s2, e2, d))
    return out


def solves(sub: Submission, kind: str, count: int, stream: int) -> str:
    sub.forbid(NAME, LIBRARY, "the step without a solver")
    for k, (s1, e1, s2, e2, d) in enumerate(instances(sub.rng(stream), kind, count)):
        value = sub.call(NAME, s1, e1, s2, e2, d)
        try:
            check_answer(value, s1, e1, s2, e2, d, None, name=NAME)
        except Failed as error:
            raise Failed(f"{KINDS[kind]}, instance {k} (s1 = {np.round(s1, 3).tolist()}, e1 = "
                         f"{np.round(e1, 3).tolist()}, s2 = {np.round(s2, 3).tolist()}, e2 = "
                         f"{np.round(e2, 3).tolist()}, d = {d:.3f}): {error}", figure=error.figure) from None
    return f"{count} instances: {KINDS[kind]}"


def cases() -> list[Case]:
    return [
        Case("E9.1 the distance inactive", 1, lambda sub: solves(sub, "inactive", 5, 1)),
        Case("E9.2 the distance active", 4, lambda sub: solves(sub, "generic", 30, 2), 30.0),
        Case("E9.3 parallel moves (repeated singular values)", 2, lambda sub: solves(sub, "parallel", 20, 3), 30.0),
        Case("E9.4 a waiting arm", 2, lambda sub: solves(sub, "waiting", 20, 4), 30.0),
        Case("E9.5 both arms waiting", 1, lambda sub: solves(sub, "both waiting", 10, 5), 30.0),
    ]

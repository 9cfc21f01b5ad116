"""E3: the hand-over cost of Eq. 1 (``handover_cost``), vectorised, by values, rankings and terms."""

from __future__ import annotations

import time

import numpy as np

from bimanual.course.grading import Case, Forbidden, Submission
from bimanual_grader.checks import array, expect

NAME = "handover_cost"
TERMS = ("approach term a.G_y", "normal term (N_p.G_x)^2", "giver term (G_x.G_x^GIVER)^2")
LIBRARY = Forbidden(("bimanual.skills.handover_grasp",),
                    frozenset({"cost_terms", "handover_cost", "select_handover_grasp", "rank"}))


def terms(R_WG, n_W, R_WG_giver, approach_W=(1.0, 0.0, 0.0)) -> np.ndarray:
    """Eq. 1's unweighted terms, shape (K, 3)."""
    a = np.asarray(approach_W, float) / np.linalg.norm(approach_W)
    Gx, Gy = R_WG[:, :, 0], R_WG[:, :, 1]
    return np.stack([Gy @ a, np.einsum("ki,ki->k", n_W, Gx) ** 2, (Gx @ np.asarray(R_WG_giver)[:, 0]) ** 2], axis=1)


def reference(R_WG, n_W, R_WG_giver, w1, w2, w3, approach_W=(1.0, 0.0, 0.0)) -> np.ndarray:
    """C = -W1 a.G_y - W2 (N_p.G_x)^2 + W3 (G_x.G_x^GIVER)^2 for K candidates."""
    return terms(R_WG, n_W, R_WG_giver, approach_W) @ np.array([-w1, -w2, w3], float)


def candidates(rng: np.random.Generator, count: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random candidate rotations, unit normals and a giver rotation."""
    from scipy.spatial.transform import Rotation

    R = Rotation.random(count, random_state=rng).as_matrix()
    n = rng.normal(size=(count, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return R, n, Rotation.random(random_state=rng).as_matrix()


def cost(sub: Submission, R, n, Rg, *w, **kwargs) -> np.ndarray:
    """The student's costs for K candidates, checked to be K finite numbers."""
    sub.forbid(NAME, LIBRARY, "Eq. 1")
    return array(sub.call(NAME, R, n, Rg, *map(float, w), **kwargs), NAME, (len(R),))


def which_term(c: np.ndarray, T: np.ndarray, w: np.ndarray) -> str:
    """Names the terms whose fitted weight differs from Eq. 1's (least squares on the three terms)."""
    fit, *_ = np.linalg.lstsq(np.column_stack([T, np.ones(len(T))]), c, rcond=None)
    wrong = [f"the {name} has weight {f:+.2f}, Eq. 1 gives it {want:+.2f}"
             for name, f, want in zip(TERMS, fit[:3], w) if abs(f - want) > 1e-3 * max(1.0, abs(want))]
    return "; ".join(wrong) if wrong else "not a weighted sum of Eq. 1's three terms"


def shape(sub: Submission) -> str:
    rng = sub.rng(1)
    for count in (1, 7):
        cost(sub, *candidates(rng, count), 1.0, 1.0, 2.0)
    R, n, Rg = candidates(rng, 100_000)
    start = time.monotonic()
    cost(sub, R, n, Rg, 1.0, 1.0, 2.0)
    seconds = time.monotonic() - start
    expect(seconds < 3.0, f"100000 candidates took {seconds:.1f} s: vectorise (no Python loop)")
    return f"shape (K,), 100000 candidates in {seconds:.2f} s (with the transfer)"


def values(sub: Submission) -> str:
    R, n, Rg = candidates(sub.rng(2), 200)
    c, want = cost(sub, R, n, Rg, 1.0, 1.0, 2.0), reference(R, n, Rg, 1.0, 1.0, 2.0)
    err = float(np.max(np.abs(c - want)))
    expect(err < 1e-8, f"costs differ from Eq. 1 by up to {err:.3g}: {which_term(c, terms(R, n, Rg), [-1, -1, 2])}")
    return f"max error {err:.1e}"


def kendall(a: np.ndarray, b: np.ndarray) -> float:
    from scipy.stats import kendalltau

    return float(kendalltau(a, b).statistic)


def ranking(sub: Submission) -> str:
    rng = sub.rng(3)
    taus = []
    for _ in range(5):
        R, n, Rg = candidates(rng, 300)
        w = rng.uniform(0.1, 3.0, 3)
        c, want = cost(sub, R, n, Rg, *w), reference(R, n, Rg, *w)
        taus.append(kendall(c, want))
        expect(int(np.argmin(c)) == int(np.argmin(want)),
               f"with weights {np.round(w, 2).tolist()} a different candidate is cheapest: "
               f"{which_term(c, terms(R, n, Rg), w * [-1, -1, 1])}")
    expect(min(taus) > 0.999, f"ranks differ from the reference (Kendall tau {min(taus):.3f})")
    return f"same ranking on 5 random batches (Kendall tau >= {min(taus):.4f})"


def each_term(sub: Submission) -> str:
    R, n, Rg = candidates(sub.rng(4), 300)
    for w, what in zip(((1, 0, 0), (0, 1, 0), (0, 0, 1)), TERMS):
        tau = kendall(cost(sub, R, n, Rg, *w), reference(R, n, Rg, *w))
        expect(tau > 0.999, f"the {what} alone (weights {w}) ranks differently (Kendall tau {tau:.3f}): check its sign")
    a = np.array([0.0, 2.0, 0.0])
    tau = kendall(cost(sub, R, n, Rg, 1, 0, 0, approach_W=a), reference(R, n, Rg, 1, 0, 0, a))
    expect(tau > 0.999, f"with approach_W = {a.tolist()} the ranking differs (Kendall tau {tau:.3f})")
    return "each term's sign, and approach_W"


def cases() -> list[Case]:
    return [
        Case("E3.1 vectorised, shape (K,)", 1, shape, 30.0),
        Case("E3.2 values of Eq. 1", 2, values),
        Case("E3.3 ranks random candidates like the reference", 3, ranking),
        Case("E3.4 each term and approach_W", 2, each_term),
    ]

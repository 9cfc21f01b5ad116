"""The counterexamples' pictures: each draws on a matplotlib ``Figure`` from plain values only.

The cases raise ``Failed(message, figure=Plot(draw_..., values))``; the scoring process passes the
values through the wire and calls the function (``bimanual.course.grading.figures.render``).
"""

from __future__ import annotations

import itertools

import numpy as np

OWN, OTHER, WRONG, REFERENCE = "#2b8a3e", "#c92a2a", "#e8590c", "#1c7ed6"
"""Colours: inside the own half (or on the giver), outside, the student's wrong answer, the reference."""


def box_edges(corners: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """The 12 edges of a box given by its 8 corners in ``itertools.product([-1, 1], repeat=3)`` order."""
    signs = np.array(list(itertools.product([-1, 1], repeat=3)))
    return [(corners[a], corners[b]) for a, b in itertools.combinations(range(8), 2)
            if np.sum(signs[a] != signs[b]) == 1]


def draw_fence_top_view(fig, corners, origin, own, other, normal, offset, band, answer, expected) -> None:
    """E1: the gripper's boxes seen from above, the fence, its band, the bases; corners outside in red."""
    ax = fig.add_subplot()
    corners, origin, own, other, normal = (np.asarray(v, float) for v in (corners, origin, own, other, normal))
    along = np.array([-normal[1], normal[0]]) / max(np.linalg.norm(normal[:2]), 1e-9)
    foot = normal[:2] * offset / max(normal[:2] @ normal[:2], 1e-9)
    extent = np.abs(np.vstack([corners[:, :2], own[:2], other[:2]]) - foot).max() + 0.1
    half = 0.5 * band  # the band is centred on the fence
    for shift, style in ((0.0, "-"), (half, ":"), (-half, ":")):
        line = foot + shift * normal[:2] + np.outer([-extent, extent], along)
        ax.plot(line[:, 0], line[:, 1], style, color="k", lw=1.5 if shift == 0 else 1,
                label="fence" if shift == 0 else ("band" if shift > 0 else None))
    for k in range(0, len(corners), 8):
        for a, b in box_edges(corners[k:k + 8]):
            ax.plot([a[0], b[0]], [a[1], b[1]], color="0.5", lw=0.8)
    inside = corners @ normal - offset > half
    ax.scatter(*corners[inside, :2].T, s=12, color=OWN, label="corner in its own half")
    ax.scatter(*corners[~inside, :2].T, s=18, color=OTHER, label="corner not in its own half")
    ax.scatter(*origin[:2], marker="+", s=120, color="k", label="gripper frame G")
    ax.scatter(*own[:2], marker="s", s=60, color=OWN, label="own base")
    ax.scatter(*other[:2], marker="s", s=60, color=OTHER, label="other base")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"top view: you say {answer}, the answer is {expected}", fontsize=10)
    ax.legend(fontsize=7, loc="best")


def draw_qcqp_step(fig, s1, e1, s2, e2, d, p1, p2, q1, q2, violations, cost, best_cost, fence=None) -> None:
    """E4/E9: the step seen from above (paths, mid-points, your point and the optimum, the fence) and
    each constraint of Eq. 2's violation."""
    top, bars = fig.subplots(1, 2, width_ratios=[3, 2])
    points = {k: np.asarray(v, float) for k, v in dict(s1=s1, e1=e1, s2=s2, e2=e2, p1=p1, p2=p2, q1=q1, q2=q2).items()}
    for arm, colour in (("1", OWN), ("2", REFERENCE)):
        s, e = points[f"s{arm}"], points[f"e{arm}"]
        top.annotate("", xy=e[:2], xytext=s[:2], arrowprops={"arrowstyle": "->", "color": colour})
        top.scatter(*(0.5 * (s + e))[:2], marker="d", color=colour, s=25, label=f"arm {arm}: s -> e, mid-point")
    for (a, b), style, label in ((("p1", "p2"), "x--", "yours"), (("q1", "q2"), "o-", "the optimum")):
        a, b = points[a], points[b]
        top.plot([a[0], b[0]], [a[1], b[1]], style, color=WRONG if label == "yours" else "k", ms=7,
                 label=f"{label}: |p1 - p2| = {np.linalg.norm(a - b):.3f} m (d = {d:.3f})")
    if fence is not None:
        n, c, margin = np.asarray(fence["normal"], float), float(fence["offset"]), float(fence["margin"])
        if np.linalg.norm(n[:2]) > 0.5:
            along = np.array([-n[1], n[0]]) / np.linalg.norm(n[:2])
            foot = n[:2] * c / (n[:2] @ n[:2])
            for shift in (-margin, 0.0, margin):
                line = foot + shift * n[:2] + np.outer([-0.6, 0.6], along)
                top.plot(line[:, 0], line[:, 1], "-" if shift == 0 else ":", color="k", lw=1)
    top.set_aspect("equal", adjustable="datalim")
    top.set_xlabel("x (m)")
    top.set_ylabel("y (m)")
    top.set_title("top view", fontsize=10)
    top.legend(fontsize=6, loc="best")
    names = list(violations)
    bars.barh(names, [violations[n] for n in names], color=[WRONG if violations[n] > 1e-6 else "0.7" for n in names])
    bars.set_xlabel("violation (m or m^2)")
    bars.set_title(f"Eq. 2: cost {cost:.5f}\noptimum {best_cost:.5f}", fontsize=9)


def draw_points_in_giver_frame(fig, p_G, expected, got, boxes, title) -> None:
    """E6: the points in the giver's frame G, two views; the boxes; points you classify wrongly in orange."""
    p_G, expected, got = np.asarray(p_G, float), np.asarray(expected, bool), np.asarray(got, bool)
    wrong = expected != got
    for ax, (i, j) in zip(fig.subplots(1, 2), ((0, 1), (1, 2))):
        for lower, upper in boxes:
            lower, upper = np.asarray(lower, float), np.asarray(upper, float)
            ax.add_patch(_rectangle(lower[[i, j]], upper[[i, j]]))
        ax.scatter(*p_G[~wrong & expected][:, [i, j]].T, s=4, color=OWN, label="on (agreed)")
        ax.scatter(*p_G[~wrong & ~expected][:, [i, j]].T, s=4, color="0.75", label="off (agreed)")
        ax.scatter(*p_G[wrong][:, [i, j]].T, s=16, color=WRONG, label="you disagree")
        if wrong.any():
            first = p_G[np.flatnonzero(wrong)[0]]
            ax.scatter(first[i], first[j], s=120, facecolors="none", edgecolors="k", label="the first one")
        ax.set_xlabel(f"G_{'xyz'[i]} (m)")
        ax.set_ylabel(f"G_{'xyz'[j]} (m)")
        ax.set_aspect("equal", adjustable="datalim")
    fig.axes[0].legend(fontsize=6, loc="best")
    fig.suptitle(title, fontsize=9)


def _rectangle(lower, upper):
    from matplotlib.patches import Rectangle

    return Rectangle(lower, *(upper - lower), fill=False, edgecolor="k", lw=0.8)


def draw_keyframes_in_time(fig, times, P1, P2, got_times, got_P1, got_P2, title) -> None:
    """E7: each coordinate of both arms' key frames over time, Algorithm 2's (lines) and yours (crosses)."""
    axes = fig.subplots(3, 1, sharex=True)
    times, got_times = np.asarray(times, float), np.asarray(got_times, float)
    for k, ax in enumerate(axes):
        for arm, P, got, colour in (("1", P1, got_P1, OWN), ("2", P2, got_P2, REFERENCE)):
            P = np.asarray(P, float)
            ax.plot(times, P[:, k], "o-", color=colour, ms=4, lw=1, label=f"arm {arm}, Algorithm 2")
            got = np.asarray(got, float)
            if got.ndim == 2 and got.shape[1] == 3 and len(got) == len(got_times):
                ax.plot(got_times, got[:, k], "x", color=WRONG, ms=8, label=f"arm {arm}, yours" if arm == "1" else "")
        ax.set_ylabel(f"{'xyz'[k]} (m)")
    axes[-1].set_xlabel("t (s)")
    axes[0].legend(fontsize=6, loc="best", ncol=3)
    fig.suptitle(title, fontsize=9)

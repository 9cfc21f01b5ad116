"""E1: the geofence test of a grasp (``grasp_in_own_half``), against the reference on random poses."""

from __future__ import annotations

import itertools

import numpy as np

from bimanual.course.grading import Case, Failed, Plot, Submission, wire
from bimanual_grader.checks import expect, given
from bimanual_grader.drawings import draw_fence_top_view

NAME = "grasp_in_own_half"


def gripper_corners(X_WG) -> np.ndarray:
    """All corners of the (fully open) WSG model's boxes posed at X_WG, shape (8 B, 3)."""
    from bimanual.skills.grasping import gripper_boxes

    signs = np.array(list(itertools.product([-0.5, 0.5], repeat=3)))
    return np.vstack([box.X_WB.multiply((signs * box.size).T).T for box in gripper_boxes(X_WG)])


def reference(X_WG, p_WB_own, p_WB_other, band: float) -> bool:
    """The frame's origin and every gripper-box corner lie in the own half beyond the band."""
    from bimanual.planning.geofence import geofence_between, in_own_half

    plane = geofence_between(p_WB_own, p_WB_other)
    points = np.vstack([X_WG.translation(), gripper_corners(X_WG)])
    return bool(np.all(in_own_half(plane, points, band)))


def random_grasps(rng: np.random.Generator, count: int, spread: float) -> list[tuple]:
    """Random (X_WG, p_WB_own, p_WB_other, band): bases 0.5-0.9 m apart, frames within ``spread`` of
    the fence's midpoint, random orientations."""
    from pydrake.math import RigidTransform, RotationMatrix
    from scipy.spatial.transform import Rotation

    out = []
    for _ in range(count):
        angle = rng.uniform(0, 2 * np.pi)
        axis = np.array([np.cos(angle), np.sin(angle), 0.0])
        center = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), 0.0])
        half = rng.uniform(0.25, 0.45)
        own, other = center + half * axis, center - half * axis
        own[2], other[2] = rng.uniform(0, 0.1, 2)
        across = np.array([-axis[1], axis[0], 0.0])
        p = center + rng.uniform(-spread, spread) * axis + rng.uniform(-0.3, 0.3) * across + [0, 0, rng.uniform(0.1, 0.5)]
        R = RotationMatrix(Rotation.random(random_state=rng).as_matrix())
        out.append((RigidTransform(R, p), own, other, float(rng.uniform(0.0, 0.12))))
    return out


def answer(sub: Submission, X, own, other, band) -> bool:
    """The student's verdict on one pose, checked to be a bool."""
    value = given(sub.call(NAME, wire.rigid_transform(X), np.asarray(own, float), np.asarray(other, float),
                           float(band)), NAME)
    expect(isinstance(value, bool), f"{NAME} must return a bool, got {type(value).__name__} {str(value)[:40]}")
    return value


def top_view(X_WG, own, other, band: float, answer: bool) -> Plot:
    """The counterexample from above: the gripper's boxes, the fence and its band, the bases."""
    from bimanual.planning.geofence import geofence_between

    plane = geofence_between(own, other)
    return Plot(draw_fence_top_view, dict(
        corners=gripper_corners(X_WG), origin=X_WG.translation(), own=np.asarray(own, float),
        other=np.asarray(other, float), normal=plane.normal, offset=plane.offset, band=float(band),
        answer=bool(answer), expected=reference(X_WG, own, other, band)))


def agree(sub: Submission, samples: list[tuple]) -> str:
    """Agreement on every sample; the message names the first counterexample and draws it."""
    wrong = []
    for X, own, other, band in samples:
        if answer(sub, X, own, other, band) != reference(X, own, other, band):
            wrong.append((X, own, other, band))
    if wrong:
        X, own, other, band = wrong[0]
        raise Failed(
            f"disagrees on {len(wrong)} of {len(samples)} poses, e.g. the gripper at "
            f"{np.round(X.translation(), 3).tolist()} with bases {np.round(own, 2).tolist()} (own) and "
            f"{np.round(other, 2).tolist()}, band {band:.3f}: the answer is {reference(X, own, other, band)}",
            figure=top_view(X, own, other, band, not reference(X, own, other, band)))
    positives = sum(reference(*s) for s in samples)
    return f"agrees on {len(samples)} poses ({positives} inside)"


def obvious(sub: Submission) -> str:
    from pydrake.math import RigidTransform

    own, other = np.array([0.0, 0.4, 0.0]), np.array([0.0, -0.4, 0.0])
    X_in, X_out = RigidTransform([0.5, 0.3, 0.3]), RigidTransform([0.5, -0.3, 0.3])
    expect(answer(sub, X_in, own, other, 0.05), "a gripper 0.3 m into its own half counts as outside")
    expect(not answer(sub, X_out, own, other, 0.05), "a gripper in the other arm's half counts as inside")
    expect(not answer(sub, X_in, other, own, 0.05), "swapping the bases must swap the halves")
    return "own half yes, other half no, bases swapped"


def fingers(sub: Submission) -> str:
    from pydrake.math import RigidTransform, RotationMatrix

    own, other = np.array([0.0, 0.4, 0.0]), np.array([0.0, -0.4, 0.0])
    # approach G_y toward the fence (-y): the frame is 6 cm inside, the fingertips beyond it
    X = RigidTransform(RotationMatrix(np.array([[1.0, 0, 0], [0, -1, 0], [0, 0, -1]])), [0.5, 0.06, 0.3])
    expect(not answer(sub, X, own, other, 0.02),
           "the frame is inside but the fingers reach past the fence: check every box corner",
           lambda: top_view(X, own, other, 0.02, True))
    X = RigidTransform([0.5, 0.03, 0.3])
    expect(not answer(sub, X, own, other, 0.1), "a frame inside the tolerance band counts as outside",
           lambda: top_view(X, own, other, 0.1, True))
    return "fingertips across the fence, frame inside the band"


def cases() -> list[Case]:
    return [
        Case("E1.1 own half, other half, swapped bases", 1, obvious),
        Case("E1.2 the boxes' corners and the band count", 2, fingers),
        Case("E1.3 agrees with the reference on random poses", 3,
             lambda sub: agree(sub, random_grasps(sub.rng(1), 150, 0.6)), 60.0),
        Case("E1.4 agrees near the fence", 2, lambda sub: agree(sub, random_grasps(sub.rng(2), 150, 0.15)), 60.0),
    ]

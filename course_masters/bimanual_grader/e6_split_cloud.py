"""E6: Algorithm 1's pieces: the split of the hand-over cloud, the candidate frames, and the
between-the-fingers test (``giver_points``, ``candidate_frames``, ``between_fingers``).

The references implement the handout's definitions here (the library's ``bimanual.skills.handover_grasp``
does the same with settings of its own); a notebook function that calls the library's routines, or its
point-in-box and closing-box tests, scores zero for that part. Test points
closer than ``AMBIGUOUS_M`` to a box face are left out, so rounding never decides a case.
"""

from __future__ import annotations

import numpy as np

from bimanual.course.grading import Case, Failed, Forbidden, Plot, Submission, wire
from bimanual_grader.checks import array, expect, given
from bimanual_grader.drawings import draw_points_in_giver_frame

AMBIGUOUS_M = 2e-5
LIBRARY = Forbidden(
    ("bimanual.skills.handover_grasp", "bimanual.skills.perception", "bimanual.skills.grasping"),
    frozenset({"giver_mask", "giver_boxes", "split_cloud", "candidate_frames", "candidate_poses",
               "check_handover_candidates", "select_handover_grasp", "points_in_boxes", "cloud_feasible",
               "check_candidates", "points_in_gripper_frames", "object_between_fingers", "CloudChecks",
               "sample_candidates", "first_feasible_rolls"}))


ARM_HALF_WIDTH_M, ARM_DEPTH_M = 0.4, 0.6
"""The arm box behind the giver's palm, as the handout defines it."""


def giver_boxes_G(opening: float, margin: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """The handout's giver boxes in G, (lower, upper): palm, fingers, arm, each grown by ``margin``."""
    from bimanual.skills.grasping import wsg_gripper_model

    boxes = wsg_gripper_model(0.5 * opening).boxes_G
    front = boxes[0, 1, 1]
    arm = np.array([[-ARM_HALF_WIDTH_M, front - ARM_DEPTH_M, -ARM_HALF_WIDTH_M],
                    [ARM_HALF_WIDTH_M, front, ARM_HALF_WIDTH_M]])
    return [(lower - margin, upper + margin) for lower, upper in [*boxes, arm]]


def reference_giver(p_WP: np.ndarray, X_WG, opening: float, margin: float) -> np.ndarray:
    """The handout's split: in the palm, finger or arm box (in G), each half size grown by ``margin``."""
    p_GP = (np.asarray(p_WP, float) - X_WG.translation()) @ X_WG.rotation().matrix()
    inside = np.zeros(len(p_GP), dtype=bool)
    for lower, upper in giver_boxes_G(opening, margin):
        inside |= np.all((p_GP >= lower) & (p_GP <= upper), axis=1)
    return inside


def random_pose(rng: np.random.Generator):
    from pydrake.math import RigidTransform, RotationMatrix
    from scipy.spatial.transform import Rotation

    return RigidTransform(RotationMatrix(Rotation.random(random_state=rng).as_matrix()), rng.uniform(-0.3, 0.3, 3))


def giver_scene(rng: np.random.Generator) -> tuple:
    """A giver pose, opening, margin and points around its fingers, palm and arm (ambiguous ones left out)."""
    from bimanual.skills.grasping import wsg_gripper_model

    X, opening, margin = random_pose(rng), float(rng.uniform(0.02, 0.11)), float(rng.choice([0.0, 0.005, 0.01]))
    boxes = wsg_gripper_model(0.5 * opening).boxes_G
    near = [rng.uniform(b[0] - 0.02, b[1] + 0.02, (60, 3)) for b in boxes]
    around = rng.uniform([-0.5, -0.8, -0.5], [0.5, 0.2, 0.5], (200, 3))
    p_GP = np.vstack([*near, around])
    p_WP = p_GP @ X.rotation().matrix().T + X.translation()
    ref = reference_giver(p_WP, X, opening, margin)
    clear = (ref == reference_giver(p_WP, X, opening, margin + AMBIGUOUS_M)) & (
        ref == reference_giver(p_WP, X, opening, margin - AMBIGUOUS_M))
    return X, opening, margin, p_WP[clear], ref[clear], p_GP[clear]


def split(sub: Submission, scenes: int, stream: int) -> str:
    sub.forbid("giver_points", LIBRARY, "the split of the cloud")
    rng, total = sub.rng(stream), 0
    for k in range(scenes):
        X, opening, margin, p_WP, ref, p_GP = giver_scene(rng)
        got = given(sub.call("giver_points", p_WP, wire.rigid_transform(X), opening, margin=margin), "giver_points")
        expect(isinstance(got, (np.ndarray, list)), f"giver_points must return a bool array, got {type(got).__name__}")
        got = np.asarray(got)
        expect(got.shape == ref.shape and got.dtype == bool, f"expected a bool array of shape {ref.shape}, "
               f"got {got.dtype} {got.shape}")
        wrong = np.flatnonzero(got != ref)
        if len(wrong):
            i = wrong[0]
            raise Failed(
                f"scene {k} (opening {opening:.3f} m, margin {margin:.3f} m): {len(wrong)} of {len(ref)} points "
                f"wrong, e.g. the point at {np.round(p_GP[i], 4).tolist()} in the giver's frame G is "
                f"{'on' if ref[i] else 'off'} the giver, you say {'on' if got[i] else 'off'}",
                figure=Plot(draw_points_in_giver_frame, dict(
                    p_G=p_GP, expected=ref, got=got, boxes=giver_boxes_G(opening, margin),
                    title=f"the giver's boxes in its frame G (opening {opening:.3f} m, margin {margin:.3f} m)")))
        total += len(ref)
    return f"{total} points in {scenes} scenes split as the reference does"


def reference_frames(n_W, approach_W=(1.0, 0.0, 0.0), fallback_W=(0.0, 1.0, 0.0), tol: float = 0.05) -> np.ndarray:
    """Algorithm 1's rotations as the handout defines them: G_x = N_p, G_y = a projected off G_x (the
    fallback where that projection is shorter than ``tol``), G_z = G_x x G_y."""
    Gx = np.asarray(n_W, float) / np.linalg.norm(n_W, axis=1, keepdims=True)
    a = np.asarray(approach_W, float) / np.linalg.norm(approach_W)
    b = np.asarray(fallback_W, float) / np.linalg.norm(fallback_W)
    Gy = a - (Gx @ a)[:, None] * Gx
    degenerate = np.linalg.norm(Gy, axis=1) < tol
    Gy[degenerate] = b - (Gx[degenerate] @ b)[:, None] * Gx[degenerate]
    Gy /= np.linalg.norm(Gy, axis=1, keepdims=True)
    return np.stack([Gx, Gy, np.cross(Gx, Gy)], axis=-1)


def frames(sub: Submission) -> str:
    sub.forbid("candidate_frames", LIBRARY, "Algorithm 1's frames")
    rng = sub.rng(3)
    for approach in ((1.0, 0.0, 0.0), (0.0, 0.0, 2.0), tuple(rng.normal(size=3))):
        a = np.asarray(approach) / np.linalg.norm(approach)
        n = rng.normal(size=(200, 3))
        n[:20] = a + 0.01 * rng.normal(size=(20, 3))  # nearly parallel to the approach: the fallback
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        proj = np.linalg.norm(a - (n @ a)[:, None] * n, axis=1)
        n = n[np.abs(proj - 0.05) > 1e-4]
        want = reference_frames(n, approach)
        got = array(sub.call("candidate_frames", n, approach_W=approach), "candidate_frames", want.shape)
        err = np.abs(got - want).max(axis=(1, 2))
        if err.max() > 1e-9:
            i = int(np.argmax(err))
            column = int(np.argmax(np.abs(got[i] - want[i]).max(axis=0)))
            raise AssertionError(f"with approach_W {np.round(approach, 3).tolist()}, for N_p = "
                                 f"{np.round(n[i], 4).tolist()} column G_{'xyz'[column]} is "
                                 f"{np.round(got[i][:, column], 4).tolist()}, Algorithm 1 gives "
                                 f"{np.round(want[i][:, column], 4).tolist()}")
    return "G_x = N_p, G_y from the approach (or the fallback), G_z = G_x x G_y"


def closing_box() -> np.ndarray:
    from bimanual.skills.grasping import wsg_gripper_model

    return wsg_gripper_model().closing_G


def finger_scene(rng: np.random.Generator, poses: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Receiver poses around a few giver points, half of them with a point between the pads."""
    from scipy.spatial.transform import Rotation

    lower, upper = closing_box()
    centre, half = 0.5 * (lower + upper), 0.5 * (upper - lower)
    points = rng.uniform(-0.2, 0.2, (40, 3))
    R = Rotation.random(poses, random_state=rng).as_matrix()
    target = points[rng.integers(len(points), size=poses)]
    offset = rng.uniform(-1.4, 1.4, (poses, 3)) * (half + 0.005)
    p = target - np.einsum("mij,mj->mi", R, centre + offset)
    p_G = np.einsum("mji,mpj->mpi", R, points[None] - p[:, None])  # every point in every pose's frame
    inside = np.all((p_G >= lower) & (p_G <= upper), axis=-1)
    gap = np.minimum(np.abs(p_G - lower), np.abs(p_G - upper)).min(axis=-1)
    near = np.all(p_G >= lower - AMBIGUOUS_M, axis=-1) & np.all(p_G <= upper + AMBIGUOUS_M, axis=-1)
    clear = ~np.any(near & (gap < AMBIGUOUS_M), axis=1)
    return R[clear], p[clear], points, inside[clear].any(axis=1)


def fingers(sub: Submission) -> str:
    sub.forbid("between_fingers", LIBRARY, "the between-the-fingers test")
    R, p, points, want = finger_scene(sub.rng(4), 400)
    got = given(sub.call("between_fingers", R, p, points), "between_fingers")
    got = np.asarray(got)
    expect(got.shape == want.shape and got.dtype == bool, f"expected a bool array of shape {want.shape}, "
           f"got {got.dtype} {got.shape}")
    wrong = np.flatnonzero(got != want)
    if len(wrong):
        i = wrong[0]
        p_G = (points - p[i]) @ R[i]
        inside = np.all((p_G >= closing_box()[0]) & (p_G <= closing_box()[1]), axis=1)
        where = np.round(p_G[inside][0], 4).tolist() if inside.any() else None
        raise Failed(f"{len(wrong)} of {len(want)} poses wrong, e.g. pose {i}: "
                     + (f"the giver point at {where} in its frame G lies between the pads" if where else
                        "no giver point lies between the pads")
                     + f" (the closing box is {np.round(closing_box(), 4).tolist()} in G)",
                     figure=Plot(draw_points_in_giver_frame, dict(
                         p_G=p_G, expected=inside, got=inside & bool(got[i]),
                         boxes=[tuple(closing_box())],
                         title=f"receiver pose {i}: the giver's points in its frame G and the closing box "
                               f"(you say {'a point between the pads' if got[i] else 'none between the pads'})")))
    return f"{len(want)} poses ({int(want.sum())} with a giver point between the pads)"


def cases() -> list[Case]:
    return [
        Case("E6.1 the split: the giver's gripper boxes", 3, lambda sub: split(sub, 3, 1), 60.0),
        Case("E6.2 the split on more scenes and margins", 3, lambda sub: split(sub, 8, 2), 60.0),
        Case("E6.3 Algorithm 1's candidate frames", 3, frames),
        Case("E6.4 IsBetweenFingers on receiver poses", 4, fingers, 60.0),
    ]

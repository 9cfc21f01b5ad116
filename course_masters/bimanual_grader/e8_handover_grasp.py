"""E8: Algorithm 1 assembled: candidate poses, the collision test and the choice of the hand-over grasp
(``candidate_pose``, ``collides``, ``choose_handover_grasp``), on seeded hand-over scenes.

The references are written here from the handout's definitions (the library's selection adds checks
the exercise leaves out); the library's selection and checks score zero where a function calls them.
Candidates with a cloud point within ``AMBIGUOUS_M`` of a box face are not used.
"""

from __future__ import annotations

import numpy as np

from bimanual.course.grading import Case, Forbidden, Submission
from bimanual_grader.checks import array, expect, given
from bimanual_grader.e3_handover_cost import reference as eq1
from bimanual_grader.e6_split_cloud import LIBRARY as E6_LIBRARY
from bimanual_grader.e6_split_cloud import reference_frames

AMBIGUOUS_M = 1e-6
FINGER_CLEARANCE_M = 0.008
LIBRARY = Forbidden(E6_LIBRARY.modules, E6_LIBRARY.names | {"cost_terms", "handover_cost", "rank", "scene_free",
                                                              "boxes_overlap", "sample_candidates"})


def model():
    from bimanual.skills.grasping import wsg_gripper_model

    return wsg_gripper_model()


def reference_poses(p_WS: np.ndarray, n_WS: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    m = model()
    R = reference_frames(n_WS)
    p_GS = np.array([m.closing_G[1, 0] - FINGER_CLEARANCE_M, m.pad_center_G[1], m.pad_center_G[2]])
    return R, p_WS - R @ p_GS


def in_boxes(R: np.ndarray, p: np.ndarray, points: np.ndarray, boxes: np.ndarray, grow: float = 0.0) -> np.ndarray:
    """(M, B): whether any point lies in box b (grown by ``grow``) of pose m."""
    p_G = np.einsum("mji,mlj->mli", R, points[None] - p[:, None])
    lower, upper = boxes[:, 0] - grow, boxes[:, 1] + grow
    return np.all((p_G[:, :, None] >= lower) & (p_G[:, :, None] <= upper), axis=-1).any(axis=1)


def reference_collides(R, p, cloud) -> np.ndarray:
    return in_boxes(R, p, cloud, model().boxes_G).any(axis=1)


def ambiguous(R, p, cloud) -> np.ndarray:
    """Poses for which growing or shrinking a box by ``AMBIGUOUS_M`` changes a test."""
    boxes = np.concatenate([model().boxes_G, model().closing_G[None]])
    return np.any(in_boxes(R, p, cloud, boxes, AMBIGUOUS_M) != in_boxes(R, p, cloud, boxes, -AMBIGUOUS_M), axis=1)


def reference_choice(scene: dict) -> tuple[int, np.ndarray]:
    """The chosen index (-1: none) and every candidate's cost (inf where infeasible)."""
    idx = scene["indices"]
    R, p = reference_poses(scene["p_object"][idx], scene["n_object"][idx])
    cloud = np.concatenate([scene["p_object"], scene["p_giver"]])
    between = in_boxes(R, p, scene["p_giver"], model().closing_G[None])[:, 0]
    feasible = ~reference_collides(R, p, cloud) & ~between
    costs = np.where(feasible, eq1(R, scene["n_object"][idx], scene["R_giver"], *scene["w"]), np.inf)
    return (int(idx[int(np.argmin(costs))]) if feasible.any() else -1), costs


def hand_over_scene(rng: np.random.Generator, candidates: int = 40) -> dict:
    """A giver pointing down with a box between its fingers: object points with normals, giver points."""
    from scipy.spatial.transform import Rotation

    from bimanual.skills.grasping import wsg_gripper_model

    yaw = Rotation.from_euler("z", rng.uniform(0, 2 * np.pi)).as_matrix()
    R_giver = yaw @ np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])  # G_y down
    p_giver = np.array([0.5, 0.0, 0.45]) + rng.uniform(-0.05, 0.05, 3)
    opening = float(rng.uniform(0.05, 0.09))
    g = wsg_gripper_model(0.5 * opening)
    size = np.array([opening - 0.004, rng.uniform(0.04, 0.1), rng.uniform(0.03, 0.08)])
    centre_G = g.pad_center_G + [0, rng.uniform(0, 0.02), 0]
    faces = []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            q = rng.uniform(-0.5, 0.5, (50, 3)) * size
            q[:, axis] = 0.5 * sign * size[axis]
            n = np.zeros((50, 3))
            n[:, axis] = sign
            faces.append((q + centre_G, n))
    q_G, n_G = np.concatenate([f[0] for f in faces]), np.concatenate([f[1] for f in faces])
    outside = ~np.any([np.all((q_G >= b[0] - 1e-3) & (q_G <= b[1] + 1e-3), axis=1) for b in g.boxes_G], axis=0)
    q_G, n_G = q_G[outside], n_G[outside]
    giver_G = np.concatenate([rng.uniform(b[0], b[1], (80, 3)) for b in g.boxes_G])
    scene = {"p_object": q_G @ R_giver.T + p_giver, "n_object": n_G @ R_giver.T,
             "p_giver": giver_G @ R_giver.T + p_giver, "R_giver": R_giver, "w": tuple(rng.uniform(0.5, 2.0, 3))}
    idx = rng.choice(len(q_G), size=min(candidates * 2, len(q_G)), replace=False)
    R, p = reference_poses(scene["p_object"][idx], scene["n_object"][idx])
    clear = ~ambiguous(R, p, np.concatenate([scene["p_object"], scene["p_giver"]]))
    scene["indices"] = idx[clear][:candidates]
    return scene


def poses(sub: Submission) -> str:
    sub.forbid("candidate_pose", LIBRARY, "the candidates' poses")
    scene = hand_over_scene(sub.rng(1))
    p, n = scene["p_object"][:60], scene["n_object"][:60]
    value = given(sub.call("candidate_pose", p, n), "candidate_pose")
    expect(isinstance(value, (tuple, list)) and len(value) == 2, "candidate_pose must return (R_WG, p_WG)")
    R_want, p_want = reference_poses(p, n)
    R_got, p_got = array(value[0], "R_WG", R_want.shape), array(value[1], "p_WG", p_want.shape)
    k = int(np.argmax(np.abs(R_got - R_want).max(axis=(1, 2)) + np.abs(p_got - p_want).max(axis=1)))
    expect(np.allclose(R_got[k], R_want[k], atol=1e-9), f"the frame at the point {np.round(p[k], 4).tolist()} "
           f"(normal {np.round(n[k], 3).tolist()}): {np.round(R_got[k], 3).tolist()}, Algorithm 1 gives "
           f"{np.round(R_want[k], 3).tolist()}")
    expect(np.allclose(p_got[k], p_want[k], atol=1e-9), f"the point {np.round(p[k], 4).tolist()} puts the gripper at "
           f"{np.round(p_want[k], 4).tolist()} (8 mm inside the right pad), you have {np.round(p_got[k], 4).tolist()}")
    return "Algorithm 1's frames with the point at the right pad"


def collisions(sub: Submission) -> str:
    sub.forbid("collides", LIBRARY, "the collision test")
    rng = sub.rng(2)
    scene = hand_over_scene(rng)
    cloud = np.concatenate([scene["p_object"], scene["p_giver"]])
    R, p = reference_poses(scene["p_object"][scene["indices"]], scene["n_object"][scene["indices"]])
    want = reference_collides(R, p, cloud)
    got = np.asarray(given(sub.call("collides", R, p, cloud), "collides"))
    expect(got.shape == want.shape and got.dtype == bool, f"expected a bool array of shape {want.shape}, got "
           f"{got.dtype} {got.shape}")
    wrong = np.flatnonzero(got != want)
    expect(not len(wrong), f"{len(wrong)} of {len(want)} poses wrong, e.g. pose {wrong[:1].tolist()}: "
           f"{'a cloud point lies in a gripper box' if len(wrong) and want[wrong[0]] else 'no point is in a box'}")
    return f"{len(want)} poses ({int(want.sum())} colliding)"


def choice(sub: Submission, stream: int, scenes: int) -> str:
    sub.forbid("choose_handover_grasp", LIBRARY, "Algorithm 1")
    rng, chosen = sub.rng(stream), []
    for k in range(scenes):
        scene = hand_over_scene(rng)
        want, costs = reference_choice(scene)
        value = given(sub.call("choose_handover_grasp", scene["p_object"], scene["n_object"], scene["p_giver"],
                               scene["R_giver"], *scene["w"], scene["indices"]), "choose_handover_grasp")
        expect(isinstance(value, (tuple, list)) and len(value) == 3, "expected (index, R_WG, p_WG)")
        index = value[0]
        expect(isinstance(index, int) and not isinstance(index, bool), f"the index must be an int, got {index!r}")
        feasible = np.isfinite(costs)
        if index != want:
            where = list(scene["indices"]).index(index) if index in scene["indices"] else None
            why = ("it is not among the sampled indices" if where is None else
                   "it is infeasible (collision or a giver point between the fingers)" if not feasible[where] else
                   f"its cost {costs[where]:.4f} is above the cheapest feasible {costs.min():.4f}")
            raise AssertionError(f"scene {k} ({int(feasible.sum())} of {len(costs)} candidates feasible): you choose "
                                 f"point {index}, Algorithm 1 chooses {want}: {why}")
        chosen.append(want)
    return f"{scenes} scenes, the same grasps ({chosen})"


def nothing_feasible(sub: Submission) -> str:
    scene = hand_over_scene(sub.rng(5))
    scene["p_giver"] = np.concatenate([scene["p_giver"], scene["p_object"] + 0.03 * scene["n_object"]])
    want, _ = reference_choice(scene)
    value = given(sub.call("choose_handover_grasp", scene["p_object"], scene["n_object"], scene["p_giver"],
                           scene["R_giver"], *scene["w"], scene["indices"]), "choose_handover_grasp")
    expect(isinstance(value, (tuple, list)) and len(value) == 3, "expected (index, R_WG, p_WG)")
    expect(value[0] == want, f"with giver points 3 cm outside every face the choice is {want}, you say {value[0]!r}")
    return "a scene where every candidate is rejected" if want == -1 else f"a crowded scene: {want}"


def cases() -> list[Case]:
    return [
        Case("E8.1 candidate poses", 2, poses),
        Case("E8.2 the collision test", 2, collisions),
        Case("E8.3 the chosen hand-over grasp", 4, lambda sub: choice(sub, 3, 4), 60.0),
        Case("E8.4 more scenes", 2, lambda sub: choice(sub, 4, 6), 60.0),
        Case("E8.5 nothing feasible", 1, nothing_feasible),
    ]

"""Design 1, geofenced: an object against the fence that no grasp fits beside is dragged off it into
the arm's half (``skills.off_wall`` with the fence as a wall, ``designs.geofenced.off_fence``), on
scripted clouds; and (slow) a sugar box lying along the fence in Drake's contact, dragged off it by
the left arm and then picked."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix

from bimanual.designs.geofenced.controller import own_side
from bimanual.designs.geofenced.modes import TABLE, GeofencedMemory, Mode, Percepts
from bimanual.designs.geofenced.off_fence import off_fence_params
from bimanual.designs.geofenced.params import GeofenceParams
from bimanual.designs.geofenced.workspace import fence_admits, fence_lean
from bimanual.evaluation.runner import build_trial
from bimanual.skills.bin_picking import PickChoice, PickState
from bimanual.skills.controller import Stopwatch
from bimanual.skills.grasping import NO_ROOM, wsg_gripper_model
from bimanual.skills.off_wall import DRAG_POSES, OffWallParams, off_wall_move
from bimanual.skills.state_machine import fire, step
from tests.test_geofence_walls import FLOOR_Z, SUGAR_FLAT, box_cloud

ALONG_FENCE = (SUGAR_FLAT[1], SUGAR_FLAT[0], SUGAR_FLAT[2])  # a sugar box lying flat, its long side along the fence


@pytest.fixture(scope="module")
def left():
    """The left arm's controller of a geofenced trial (its picker, fence model, plant)."""
    return build_trial("geofenced", "shared_bin", seed=0).controllers.controllers["left"]


def arm_cloud(controller, center, size):
    """A box's cloud as the arm's search gets it: behind its virtual wall, the dead band not its own."""
    return own_side(box_cloud(np.asarray(center, dtype=float), size), controller.workspace.fence,
                    0.5 * controller.params.fence.band, controller.dead_band_half_width)


def searches_until_drag(controller, cloud, own, q):
    """Runs the arm's searches in turn (``search_model``) until one chooses or gives up; returns the last choice."""
    state = PickState()
    for k in range(controller.params.picking.max_grasp_searches):
        controller.picker.gripper = controller.search_model(state.searches)
        choice = controller.picker.choose(cloud, own, q, RigidTransform(), float(k), state)
        state = choice.state
        if choice.X_WG is not None or choice.off_wall is not None or choice.gave_up:
            return choice
    return choice


def test_the_dead_band_hidden_from_the_cloud_widens_the_gap_of_an_object_against_the_fence(left):
    base = GeofenceParams().picking.off_wall
    hidden = left.dead_band_half_width - 0.5 * left.params.fence.band
    assert hidden > 0.0 and left.off_wall == off_fence_params(base, hidden)
    assert left.off_wall.wall_gap == pytest.approx(base.wall_gap + hidden)


def test_a_box_lying_along_the_fence_is_dragged_into_the_arm_s_half_with_link_6_behind_the_fence(left):
    q = left.plant.GetPositions(left.plant.CreateDefaultContext())
    center = [0.515, 0.01 + 0.5 * ALONG_FENCE[1], FLOOR_Z + 0.5 * ALONG_FENCE[2]]  # its near face 1 cm from the fence
    cloud, own = arm_cloud(left, center, ALONG_FENCE)
    choice = searches_until_drag(left, cloud, own, q)
    assert choice.X_WG is None and choice.why == NO_ROOM and choice.off_wall is not None
    move, n = choice.off_wall, left.workspace.fence.normal
    assert move.away_W @ n == pytest.approx(1.0)  # straight away from the fence, into the arm's half
    assert move.p_WPress[1] < center[1] + 0.5 * ALONG_FENCE[1]  # on the top, behind its seen middle
    X = np.array([X_WG.GetAsMatrix4() for X_WG in move.poses])
    assert fence_admits(X, left.fence_model, virtual_wall_of(left), left.params.picking.grasp).all()
    tip = float(wsg_gripper_model(0.0).boxes_G[1:, 1, 1].max())
    touch = move.poses[DRAG_POSES.index("touch")]
    np.testing.assert_allclose(touch.multiply([0.0, tip, 0.0]), move.p_WPress, atol=1e-9)  # fingertips on the top
    lean = np.arccos(min(1.0, -float(touch.rotation().matrix()[2, 1])))
    assert 0.0 < lean <= fence_lean(left.fence_model) + 1e-9
    assert touch.rotation().matrix()[:, 1] @ n < 0.0  # leaning toward the fence: the wrist away from it
    assert left.picker.trace_records()[-1]["outcome"] == "off the wall"


def virtual_wall_of(controller):
    """The arm's virtual wall (the last of its picker's obstacles)."""
    return controller.picker.obstacles[-1]


def test_a_drag_toward_the_fence_is_refused(left):
    q = left.plant.GetPositions(left.plant.CreateDefaultContext())
    walls = left.workspace.source.obstacles  # the bin's; the left half's side wall faces the fence
    side = max(walls, key=lambda b: float(b.X_WB.translation()[1]))
    y_wall = float(side.X_WB.translation()[1] - 0.5 * (np.abs(side.X_WB.rotation().matrix()) @ side.size)[1])
    size = (0.175, 0.089, 0.044)
    cloud = box_cloud(np.array([0.515, y_wall - 0.004 - 0.5 * size[1], FLOOR_Z + 0.5 * size[2]]), size)
    move, why = off_wall_move(cloud, [*walls, virtual_wall_of(left)], left.off_wall)
    assert why == "" and move.away_W @ left.workspace.fence.normal < -0.9
    poses, refused = left.picker.admit_off_wall(move.poses, q)
    assert poses is None and refused == "it would drag the object toward the fence"


def test_press_behind_moves_the_press_point_back_toward_the_wall_and_defaults_to_the_middle():
    from tests.test_off_wall import FLOOR, WALL, against_wall
    target = against_wall([0.12, 0.176, 0.039])  # its far face 3 mm from the wall at x = 0.1
    middle, _ = off_wall_move(target, [WALL, FLOOR])
    behind, _ = off_wall_move(target, [WALL, FLOOR], OffWallParams(press_behind=0.02))
    assert behind.p_WPress - middle.p_WPress == pytest.approx([0.02, 0.0, 0.0])  # toward the wall, the drag's back


def drag_percepts(mode: Mode, t: float = 1.0, **found) -> Percepts:
    """Hand-made percepts of an arm above the bin whose picking chose ``found``."""
    arm = SimpleNamespace(params=GeofenceParams(), off_wall=GeofenceParams().picking.off_wall,
                          plan_watch=Stopwatch(), failure=None, done_time=None)
    return Percepts(arm, None, GeofencedMemory(mode=mode, plan=found.pop("plan", None)), t, np.zeros(7),
                    RigidTransform([0.5, 0.1, 0.5]), np.array([0.05, 0.0]), **found)


def test_choose_runs_the_skill_s_drag_and_looks_again_after_it():
    from tests.test_off_wall import FLOOR
    target = box_cloud(np.array([0.515, 0.055, FLOOR_Z + 0.022]), ALONG_FENCE)
    move, _ = off_wall_move(target, [FLOOR, _fence_wall()], OffWallParams())
    choice = PickChoice(None, None, None, NO_ROOM, False, 0, False, PickState(), move)
    p = drag_percepts(Mode.CHOOSE, choice=choice)
    row = step(TABLE, (), Mode.CHOOSE, p)
    assert row.target is Mode.DRAG and p.plan is not None
    assert p.why.startswith(f"no finger room ({NO_ROOM}): drags the object at")
    assert [label in p.plan.labels for label in ("press", "drag", "rise", "open")] == [True] * 4
    assert p.plan.poses[p.plan.labels.index("drag")].translation() == pytest.approx(move.poses[3].translation())
    done = drag_percepts(Mode.DRAG, t=p.plan.end_time + 0.1, plan=p.plan)
    assert fire(TABLE, Mode.DRAG, done).target is Mode.CHOOSE
    assert fire(TABLE, Mode.DRAG, drag_percepts(Mode.DRAG, t=p.plan.end_time - 1.0, plan=p.plan)) is None


def _fence_wall():
    """The left arm's virtual wall of ``shared_bin`` (the fence is the plane y = 0)."""
    from bimanual.planning.geofence import Plane, virtual_wall
    return virtual_wall(Plane(np.array([0.0, 1.0, 0.0]), 0.0), GeofenceParams().fence.band)


@pytest.mark.slow
def test_a_sugar_box_lying_along_the_fence_is_dragged_off_it_then_picked(left):
    from bimanual.designs.geofenced.motions import pick_plan
    from bimanual.evaluation.lift_trial import bin_grasp_inputs
    from bimanual.skills.off_wall import drag_plan
    from bimanual.station.spawning import object_scene
    from tests.off_wall_scene import arm_state, run_plan

    yaw = RotationMatrix.MakeZRotation(0.5 * np.pi)  # its long side along the fence
    X_WO = RigidTransform(yaw, [0.515, 0.01 + 0.5 * SUGAR_FLAT[0], FLOOR_Z + 0.5 * SUGAR_FLAT[2] + 0.002])
    scene = object_scene("004_sugar_box", np.random.default_rng(0), "shared_bin", "bin_source", X_WO=X_WO)

    def look(at):
        cloud, _ = bin_grasp_inputs(at)
        return own_side(cloud, left.workspace.fence, 0.5 * left.params.fence.band, left.dead_band_half_width)

    q, X_now = arm_state(scene, "left")
    first = searches_until_drag(left, *look(scene), q)
    assert first.why == NO_ROOM and first.off_wall is not None
    after = run_plan(scene, "left", drag_plan(first.off_wall, X_now, 0.0, left.params.path.safe_height, left.off_wall))
    moved = after.X_WO().translation() - scene.X_WO().translation()
    assert moved[1] > 0.03 and abs(moved[2]) < 0.01  # slid away from the fence, in the arm's half
    q, X_now = arm_state(after, "left")
    second = searches_until_drag(left, *look(after), q)
    assert second.X_WG is not None, second.why
    lifted = run_plan(after, "left", pick_plan(X_now, second.X_WG, 0.0, left.params.carry))
    assert lifted.X_WO().translation()[2] - after.X_WO().translation()[2] > 0.08

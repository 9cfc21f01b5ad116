"""Design 2, signaling: two GIVER/RECEIVER controllers talk over two binary signals each way; a
seeded hand-over succeeds end to end; a controller whose peer never answers times out cleanly."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.perception import PointCloud

from bimanual.designs.signaling import design as signaling
from bimanual.designs.base import input_sources
import bimanual.designs.signaling.arm_controller as gr
from bimanual.skills.controller import ArmMemory
from bimanual.designs.signaling.arm_controller import HandoverParams, estimate_giver_opening, waiting_pose
from bimanual.skills.grasping import wsg_gripper_model
from bimanual.skills.handover_grasp import giver_handover_pose, handover_pads_point
from bimanual.evaluation.results import FAILURES
from bimanual.evaluation.runner import build_trial, run_trial

SUCCESS_SEED = 0  # 003_cracker_box (seeds cycle through the objects); succeeds at the measured commit


@pytest.fixture(scope="module")
def trial():
    return build_trial("signaling", "handover", seed=0)


def test_the_channel_carries_only_the_two_signals(trial):
    scenario = trial.spawn.scenario
    controllers = trial.controllers.controllers
    between = set()
    for (sink, i), (source, o) in trial.diagram.connection_map().items():
        if sink in controllers.values() and source in controllers.values():
            assert sink is not source
            between.add((source.get_name(), source.get_output_port(o).get_name(),
                         sink.get_name(), sink.get_input_port(i).get_name()))
    expected = {(f"{a}.signaling_controller", out, f"{b}.signaling_controller", f"peer_{out}")
                for a, b in (("left", "right"), ("right", "left")) for out in ("in_position", "grasped")}
    assert between == expected
    for arm_name, controller in controllers.items():
        arm = scenario.arms[arm_name]
        sources = input_sources(trial.diagram, controller)
        assert set(sources) == {controller.get_input_port(i).get_name()
                                for i in range(controller.num_input_ports())}, "an input is unconnected"
        for port, (system, output) in sources.items():
            if port.startswith("peer_"):
                continue
            assert system == trial.station.get_name(), f"{arm_name}.{port} is fed by {system}"
            assert output.split(".")[0] in (arm.iiwa, arm.wsg, *arm.cameras), f"{arm_name}.{port} <- {output}"


def test_the_agreed_pose_points_down_and_closes_across_the_receivers_approach():
    p_WZ = np.array([0.5, 0.0, 0.42])
    p_pads = handover_pads_point(p_WZ, np.array([0.0, 0.5, 0.0]), (0.05, 0.08, -0.02))
    np.testing.assert_allclose(p_pads, [0.55, 0.08, 0.40])  # toward the giver's side
    np.testing.assert_allclose(handover_pads_point(p_WZ, np.array([0.0, -0.5, 0.0]), (0.05, 0.08, -0.02)),
                               [0.55, -0.08, 0.40])
    X = giver_handover_pose(p_pads, np.array([1.0, 0.0, 0.0]))
    R = X.rotation().matrix()
    np.testing.assert_allclose(R[:, 1], [0, 0, -1], atol=1e-12)  # G_y down: the object hangs
    np.testing.assert_allclose(R[:, 2], [1, 0, 0], atol=1e-12)  # G_z along the receiver's approach
    np.testing.assert_allclose(abs(R[:, 0] @ [0, 1, 0]), 1.0, atol=1e-12)  # closes across it
    np.testing.assert_allclose(X.multiply(wsg_gripper_model(0.0).pad_center_G), p_pads, atol=1e-12)


def test_the_receiver_waits_behind_and_below_the_givers_pads():
    p_pads = np.array([0.55, 0.08, 0.40])
    params = HandoverParams()
    X = waiting_pose(np.array([0.0, -0.5, 0.0]), p_pads, np.array([1.0, 0.0, 0.0]), params)
    R = X.rotation().matrix()
    np.testing.assert_allclose(R[:, 1], [1, 0, 0], atol=1e-12)  # horizontal, along +x
    # rolled half way between closing across (G_x horizontal) and up and down (G_x vertical)
    np.testing.assert_allclose(abs(R[2, 0]), np.sin(params.wait_roll), atol=1e-12)
    p_wait = X.multiply(wsg_gripper_model(0.0).pad_center_G)
    np.testing.assert_allclose(p_wait, p_pads + [-params.wait_offset, -params.wait_side, -params.wait_drop], atol=1e-12)


def test_the_giver_opening_is_read_off_its_fingers_outer_faces():
    from bimanual.skills.grasping import wsg_gripper_model

    X_WG = RigidTransform(RotationMatrix.MakeZRotation(0.3), [0.5, 0.1, 0.4])
    opening = 0.05
    model = wsg_gripper_model(0.5 * opening)
    rng = np.random.default_rng(0)
    points = []
    for box in model.boxes_G[1:]:  # the fingers' boxes, sampled inside
        points.append(rng.uniform(box[0], box[1], size=(400, 3)))
    p_WP = X_WG.multiply(np.vstack(points).T).T
    assert estimate_giver_opening(p_WP, X_WG) == pytest.approx(opening, abs=0.006)
    assert estimate_giver_opening(p_WP[:3], X_WG) is None
    # the giver really stands 1 cm off the agreed pose along G_x: both faces shift alike
    X_off = X_WG.multiply(RigidTransform([0.01, 0.0, 0.0]))
    p_WP_off = X_off.multiply(np.vstack(points).T).T
    assert estimate_giver_opening(p_WP_off, X_WG) == pytest.approx(opening, abs=0.006)
    # one finger hidden from the cameras: twice the seen side
    right = X_WG.multiply(points[1].T).T
    assert estimate_giver_opening(right, X_WG) == pytest.approx(opening, abs=0.006)


def _cloud_at(p_W: np.ndarray, count: int = 100) -> PointCloud:
    cloud = PointCloud(count)
    cloud.mutable_xyzs()[:] = (np.asarray(p_W, float)[:, None] + 0.01 * np.random.default_rng(0).standard_normal((3, count)))
    return cloud


def test_the_giver_picks_only_once_its_bin_is_still(trial):
    giver = trial.controllers.controllers["left"]
    memory = ArmMemory()
    p = np.array([0.1, 0.95, 0.05])
    assert not giver._still(memory, _cloud_at(p), 1.0)  # the first look only records
    assert not giver._still(memory, _cloud_at(p + [0.0, 0.01, 0.0]), 1.3)  # rolling 1 cm in 0.3 s
    assert giver._still(memory, _cloud_at(p + [0.0, 0.011, 0.0]), 1.6)  # 1 mm: still
    memory = ArmMemory()  # a can that never stops: picked after max_still_wait_s anyway
    looks = [giver._still(memory, _cloud_at(p + [0.0, 0.01 * k, 0.0]), 1.0 + 0.3 * k) for k in range(40)]
    first = looks.index(True)
    assert 0.3 * first > giver.params.max_still_wait_s and not any(looks[:first])


def test_the_receiver_carries_by_a_swing_of_joint_1_then_top_down_over_its_bin(trial):
    from bimanual.skills.picking import least_travel_grasp
    from bimanual.skills.motion import gripper_frame
    from bimanual.skills.trajectories import backed_off

    receiver = trial.controllers.controllers["right"]
    ws, plant = receiver.workspace, receiver._plant
    X_grasp = ws.X_WG_wait.multiply(RigidTransform([0.0, 0.1, 0.0]))  # a grasp ahead of the waiting pose
    _, q_now = least_travel_grasp(plant, X_grasp, np.array([1.3, 0.9, 0.0, -1.5, -1.7, 1.5, 0.8]), approach_distance=0.0)
    X_back = backed_off(X_grasp, receiver.params.approach_distance)
    p_GC = wsg_gripper_model(0.0).pad_center_G
    swing = gr.swing_waypoints(X_back, ws.p_WB, ws.own_bin.center_W(), p_GC)
    p_over = ws.own_bin.center_W() + [0.0, 0.0, receiver.params.release_height + p_GC[1]]
    waypoints, X_end = receiver._carry_joints(X_back, swing[-1], gr.down_pose_near(p_over, swing[-1]), q_now)
    assert len(waypoints) == 3  # at the hand-over, swung, over the bin
    np.testing.assert_allclose(waypoints[1][1:], waypoints[0][1:])  # the swing turns joint 1 alone
    assert abs(waypoints[1][0] - waypoints[0][0]) > np.deg2rad(90)
    np.testing.assert_allclose(X_end.rotation().matrix()[:, 1], [0, 0, -1], atol=1e-9)  # top-down
    np.testing.assert_allclose(X_end.multiply(p_GC)[:2], ws.own_bin.center_W()[:2], atol=1e-9)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, waypoints[-1])
    X_reached = gripper_frame(plant).CalcPoseInWorld(context)
    assert np.linalg.norm(X_reached.translation() - X_end.translation()) < 0.005


@pytest.mark.parametrize("giver", ["left", "right"])
def test_the_giver_backs_away_only_as_far_as_it_reaches_with_its_elbow_bent(trial, giver):
    """The full ``retreat_distance`` straight up from the agreed pose is out of the giver's reach
    (straining for it, its elbow sank onto the receiver's forearm), so it backs away less, and
    every pose on the way is reachable."""
    from bimanual.skills.motion import check_reachable
    from bimanual.skills.trajectories import backed_off

    controller = trial.controllers.controllers[giver]
    X_handover, params = controller.workspace.X_WG_handover, controller.params
    q = np.array([-0.5, 0.9, -0.4, -0.5, 0.3, 1.8, 2.4]) * (1 if giver == "left" else [-1, 1, -1, 1, -1, 1, -1])
    q = check_reachable(controller._plant, X_handover, q).q
    full = check_reachable(controller._plant, backed_off(X_handover, params.retreat_distance), q)
    assert not full or abs(full.q[3]) < params.min_elbow_bend  # the full retreat strains the arm
    distance = controller._retreat_distance(X_handover, q)
    assert params.min_retreat_distance <= distance < params.retreat_distance
    for h in np.linspace(0.0, distance, 4):
        reach = check_reachable(controller._plant, backed_off(X_handover, h), q)
        assert reach, f"{giver} cannot back {h:.2f} m away from its hand-over pose"
        q = reach.q


def test_the_giver_starts_its_carry_over_its_bins_centre_when_straight_up_is_out_of_reach(trial):
    """Over a far corner of its bin the giver's arm is nearly straight: straight up to the carry
    height is out of reach (seed 44 at b4f8209: the swing that followed ran the wrist into a
    joint limit), so it rises to above the bin's centre; elsewhere it rises straight up."""
    from bimanual.skills.motion import check_reachable

    giver = trial.controllers.controllers["left"]
    ws, plant = giver.workspace, giver._plant
    p_GC = wsg_gripper_model(0.0).pad_center_G
    z_carry = ws.own_bin.center_W()[2] + giver.params.carry_height
    q_far = np.array([1.55, 1.04, -0.21, -0.8, 0.19, 1.31, 2.91])  # seed 44, lifted from the far corner
    X_far = gr.gripper_pose(plant, plant.CreateDefaultContext(), q_far)
    assert np.linalg.norm(X_far.multiply(p_GC)[:2] - ws.own_bin.center_W()[:2]) > 0.1
    assert not check_reachable(plant, gr.raised(X_far, z_carry), q_far)
    X_up = giver._carry_start(X_far, p_GC, q_far)
    np.testing.assert_allclose(X_up.multiply(p_GC)[:2], ws.own_bin.center_W()[:2], atol=1e-9)
    assert X_up.translation()[2] == pytest.approx(z_carry)
    assert check_reachable(plant, X_up, q_far)
    X_near = RigidTransform(X_far.rotation(), X_far.translation() + np.r_[ws.own_bin.center_W()[:2] - X_far.multiply(p_GC)[:2], 0.0])
    X_straight = giver._carry_start(X_near, p_GC, q_far)  # over the centre already: straight up
    np.testing.assert_allclose(X_straight.translation()[:2], X_near.translation()[:2], atol=1e-9)


def test_the_receiver_judges_its_grip_only_once_its_fingers_have_stopped(trial):
    """Fingers still closing after the closing plan push the object round in the giver's grip
    with one pad (seed 137 before this check: "holding" at 5 mm, then the object fell): the receiver
    waits for them to stop, and fingers that never stop are a failed grasp."""
    from bimanual.skills.trajectories import plan_moves

    receiver = trial.controllers.controllers["right"]
    params = receiver.params
    context = receiver.CreateDefaultContext()
    receiver.GetInputPort("iiwa_state").FixValue(context, np.zeros(14))
    for port in ("peer_in_position", "peer_grasped"):
        receiver.GetInputPort(port).FixValue(context, [1.0])

    def judged(opening: float, rate: float, t: float, widest: float = np.inf) -> str:
        receiver.GetInputPort("wsg_state").FixValue(context, [opening, rate])
        memory = ArmMemory()
        memory.enter("closing", 0.0, plan_moves(RigidTransform(), 0.0, 0.0, [gr.Move("close", RigidTransform(), 0.0, hold=1.0)]))
        memory.data["receive_opening"] = 0.02
        memory.data["receive_widest"] = widest
        receiver._after_receive(context, memory, t)
        return memory.mode

    assert judged(0.02, -0.03, 1.2) == "closing"  # still closing: wait
    assert judged(0.02, -0.03, 1.0 + params.grip_settle_s + 0.1) == "regrasp"  # never stopped
    assert judged(0.02, 0.0, 1.2) == "holding"  # stopped on the width seen in the cloud
    assert judged(0.005, 0.0, 1.2) == "regrasp"  # stopped well short of it
    widest = 0.02 + params.max_wider
    assert judged(widest - 0.001, 0.0, 1.2, widest) == "holding"
    assert judged(widest + 0.01, 0.0, 1.2, widest) == "regrasp"  # far wider: the object has moved
    assert judged(0.09, 0.0, 1.2) == "holding"  # the width was not seen: no upper limit


def test_a_handover_cut_short_is_scored_as_a_timeout():
    result = run_trial("signaling", "handover", seed=SUCCESS_SEED, time_limit_s=1.0)
    assert not result.success and result.failure == "timeout"  # not the step it had not reached yet


def _lonely_build(stuck: str):
    params = signaling.SignalingParams(
        arm=HandoverParams(wait_in_position_s=3.0, wait_grasped_s=3.0, wait_retreat_s=3.0), stuck=(stuck,))
    return functools.partial(signaling.build, params=params)


@pytest.mark.slow
@pytest.mark.parametrize("stuck", ["left", "right"])
def test_a_controller_whose_peer_never_answers_times_out_cleanly(monkeypatch, stuck):
    monkeypatch.setattr(signaling, "build", _lonely_build(stuck))
    lonely = build_trial("signaling", "handover", seed=SUCCESS_SEED)
    lonely.simulate(40.0)
    context = lonely.simulator.get_context()
    assert lonely.controllers.finished(context), "the lone controller did not finish"
    assert context.get_time() < 40.0
    stats = lonely.controllers.stats()
    assert stats.failure == "timeout"
    result = lonely.result(0.0)
    assert not result.success and result.failure in FAILURES


@pytest.mark.slow
def test_the_grip_force_follows_the_role(trial):
    """The GIVER squeezes at ``giver_force_limit``, the RECEIVER at ``receiver_force_limit``: each
    controller drives its own gripper's force limit."""
    params, context = HandoverParams(), trial.simulator.get_context()
    assert params.receiver_force_limit < params.giver_force_limit
    station_inputs = {(sink.get_name(), sink.get_input_port(i).get_name()): (source.get_name(), source.get_output_port(o).get_name())
                      for (sink, i), (source, o) in trial.diagram.connection_map().items() if sink is trial.station}
    for arm_name, expected in (("left", params.giver_force_limit), ("right", params.receiver_force_limit)):
        controller = trial.controllers.controllers[arm_name]
        wsg = trial.spawn.scenario.arms[arm_name].wsg
        assert station_inputs[(trial.station.get_name(), f"{wsg}.force_limit")] == (controller.get_name(), "wsg_force_limit")
        force = controller.GetOutputPort("wsg_force_limit").Eval(controller.GetMyContextFromRoot(context))[0]
        assert force == expected, arm_name


def test_a_seeded_handover_succeeds():
    result = run_trial("signaling", "handover", seed=SUCCESS_SEED)
    assert result.success, (result.failure, result.details)
    assert result.details["transfers"] == {"left": 1, "right": 1}
    assert result.details["handover_grasp_s"]
    assert result.idle_time_s["right"] > 0.0

"""Design 2, signaling: two GIVER/RECEIVER controllers talk over two binary signals each way; their
tables cover every mode and every wait on the channel times out; a seeded hand-over succeeds end
to end; a controller whose peer never answers times out cleanly."""

from __future__ import annotations

import dataclasses as dc

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.perception import PointCloud

from bimanual.designs import registry
from bimanual.designs.base import input_sources
from bimanual.designs.signaling import design as signaling
from bimanual.designs.signaling import giver, receiver
from bimanual.designs.signaling.arm_controller import HandoverArmController
from bimanual.designs.signaling.channel import RAISED_IN, connect_channel
from bimanual.designs.signaling.giver import GIVER_TABLE
from bimanual.designs.signaling.memory import HandoverChoice, HandoverMemory
from bimanual.designs.signaling.modes import GIVER, RECEIVER, GiverMode, ReceiverMode, first_mode
from bimanual.designs.signaling.params import ChannelParams, HandoverParams, changed
from bimanual.designs.signaling.percepts import Percepts
from bimanual.designs.signaling.receiver import RECEIVER_TABLE
from bimanual.designs.signaling.receiver_grasp import estimate_giver_opening
from bimanual.designs.signaling.workspace import down_pose_near, swing_waypoints, waiting_pose
from bimanual.evaluation.results import FAILURES
from bimanual.evaluation.runner import build_trial, run_trial
from bimanual.skills.controller import gripper_pose
from bimanual.skills.grasping import wsg_gripper_model
from bimanual.skills.handover_grasp import giver_handover_pose, handover_pads_point
from bimanual.skills.state_machine import fire, reachable
from bimanual.skills.trajectories import Move, plan_moves, raised

SUCCESS_SEED = 0  # 003_cracker_box (seeds cycle through the objects)


@pytest.fixture(scope="session")
def trial():
    return build_trial("signaling", "handover", seed=0)


# -- the tables ----------------------------------------------------------------------------------


def test_every_mode_of_both_roles_is_reachable_and_the_roles_swap():
    rows = GIVER_TABLE + RECEIVER_TABLE
    for row in rows:
        assert isinstance(row.source, (GiverMode, ReceiverMode)) and isinstance(row.target, (GiverMode, ReceiverMode))
        assert row.label, f"{row.source} -> {row.target} has no label"
    # each table reaches all of its role's modes from its first mode, and the other role's entry
    assert set(reachable(GIVER_TABLE, first_mode(GIVER))) == set(GiverMode) | {ReceiverMode.TO_WAIT}
    assert set(reachable(RECEIVER_TABLE, first_mode(RECEIVER))) == set(ReceiverMode) | {GiverMode.SETTLE}
    swaps = {(r.source, r.target) for r in rows if type(r.source) is not type(r.target)}
    assert swaps == {(GiverMode.RELEASE, ReceiverMode.TO_WAIT), (ReceiverMode.DROP, GiverMode.SETTLE)}


def test_every_wait_on_the_channel_times_out():
    for table, mode, target in ((RECEIVER_TABLE, ReceiverMode.WAIT_GIVER, ReceiverMode.DONE),
                                (GIVER_TABLE, GiverMode.OFFER, GiverMode.RETURN_OBJECT),
                                (RECEIVER_TABLE, ReceiverMode.HOLDING, ReceiverMode.DONE)):
        assert any(r.source is mode and r.label == "timeout" and r.target is target for r in table), mode


def test_the_channel_raises_in_position_while_offering_and_grasped_while_holding(trial):
    giver_controller = trial.controllers.controllers["left"]
    context = giver_controller.CreateDefaultContext()
    for mode in [*GiverMode, *ReceiverMode]:
        context.get_mutable_abstract_state(0).set_value({"left": HandoverMemory(mode=mode)})
        bits = [giver_controller.GetOutputPort(name).Eval(context)[0] for name in ("in_position", "grasped")]
        assert bits == [float(mode in RAISED_IN["in_position"]), float(mode in RAISED_IN["grasped"])], mode
    assert RAISED_IN == {"in_position": (GiverMode.OFFER, GiverMode.RELEASE), "grasped": (ReceiverMode.HOLDING,)}


def _percepts(controller, mode, t: float, wsg=(0.0, 0.0), **signals) -> Percepts:
    memory = HandoverMemory(mode=mode)
    memory.enter(mode, 0.0, plan_moves(RigidTransform(), 0.0, 0.0, [Move("close", RigidTransform(), 0.0, hold=1.0)]))
    return Percepts(t=t, memory=memory, arm=controller.arm, q=np.zeros(7), X_WG=RigidTransform(),
                    wsg=np.asarray(wsg, float), **signals)


def _target(table, p: Percepts) -> str:
    row = fire(table, p.memory.mode, p)
    return p.memory.mode.value if row is None else row.target.value


def test_the_giver_lets_go_only_on_grasped_and_gives_up_after_its_wait(trial):
    controller = trial.controllers.controllers["left"]
    wait = controller.params.channel.wait_grasped_s
    assert _target(GIVER_TABLE, _percepts(controller, GiverMode.OFFER, 5.0)) == "offer"
    assert _target(GIVER_TABLE, _percepts(controller, GiverMode.OFFER, 5.0, peer_grasped=True)) == "release"
    assert _target(GIVER_TABLE, _percepts(controller, GiverMode.OFFER, wait + 0.1)) == "return_object"
    assert _target(GIVER_TABLE, _percepts(controller, GiverMode.CARRY, 1.1, wsg=(0.0, 0.0))) == "done"  # slipped
    assert _target(GIVER_TABLE, _percepts(controller, GiverMode.PICK, 1.1, wsg=(0.0, 0.0))) == "recover"
    assert _target(GIVER_TABLE, _percepts(controller, GiverMode.PICK, 1.1, wsg=(0.05, 0.0))) == "carry"


def test_the_receiver_judges_its_grip_only_once_its_fingers_have_stopped(trial):
    """Fingers still closing after the closing plan push the object round in the giver's grip
    with one pad: the receiver waits for them to stop, and fingers that never stop are a failed grasp."""
    controller = trial.controllers.controllers["right"]
    grip = controller.params.receiver.grip

    def judged(opening: float, rate: float, t: float, widest: float = np.inf) -> str:
        p = _percepts(controller, ReceiverMode.CLOSING, t, wsg=(opening, rate))
        p.memory.receive = HandoverChoice(RigidTransform(), touching=0.02, widest=widest, q_pre=np.zeros(7))
        return _target(RECEIVER_TABLE, p)

    assert judged(0.02, -0.03, 1.2) == "closing"  # still closing: wait
    assert judged(0.02, -0.03, 1.0 + grip.settle_s + 0.1) == "regrasp"  # never stopped
    assert judged(0.02, 0.0, 1.2) == "holding"  # stopped on the width seen in the cloud
    assert judged(0.005, 0.0, 1.2) == "regrasp"  # stopped well short of it
    widest = 0.02 + grip.max_wider
    assert judged(widest - 0.001, 0.0, 1.2, widest) == "holding"
    assert judged(widest + 0.01, 0.0, 1.2, widest) == "regrasp"  # far wider: the object has moved
    assert judged(0.09, 0.0, 1.2) == "holding"  # the width was not seen: no upper limit


def test_a_receiver_without_in_position_times_out_through_its_step(trial):
    controller = trial.controllers.controllers["right"]
    context = controller.CreateDefaultContext()
    for port, value in (("iiwa_state", np.zeros(14)), ("wsg_state", [0.1, 0.0]),
                        ("peer_in_position", [0.0]), ("peer_grasped", [0.0])):
        controller.GetInputPort(port).FixValue(context, value)
    wait = controller.params.channel.wait_in_position_s
    memory = HandoverMemory(mode=ReceiverMode.WAIT_GIVER, mode_since=1.0)
    for t, expected in ((wait, ReceiverMode.WAIT_GIVER), (wait + 1.5, ReceiverMode.DONE)):
        context.SetTime(t)
        memories = {"right": memory.copy()}
        controller.step(context, memories)
        assert memories["right"].mode is expected
    assert controller.events[-1][2:] == ("done", f"[RECEIVER] no in_position signal in {wait:.0f} s")


def test_one_nested_setting_changes_by_its_path():
    params = changed(HandoverParams(), "receiver.approach.grasp_weights", (1.0, 1.0, 2.0))
    assert params.receiver.approach.grasp_weights == (1.0, 1.0, 2.0)
    assert params.receiver.grip == HandoverParams().receiver.grip and params.offer == HandoverParams().offer
    with pytest.raises(ValueError, match="no field 'nope'"):
        changed(HandoverParams(), "receiver.nope.x", 1)


# -- geometry ------------------------------------------------------------------------------------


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
    wait = HandoverParams().receiver.wait
    X = waiting_pose(np.array([0.0, -0.5, 0.0]), p_pads, np.array([1.0, 0.0, 0.0]), wait)
    R = X.rotation().matrix()
    np.testing.assert_allclose(R[:, 1], [1, 0, 0], atol=1e-12)  # horizontal, along +x
    # rolled half way between closing across (G_x horizontal) and up and down (G_x vertical)
    np.testing.assert_allclose(abs(R[2, 0]), np.sin(wait.roll), atol=1e-12)
    p_wait = X.multiply(wsg_gripper_model(0.0).pad_center_G)
    np.testing.assert_allclose(p_wait, p_pads + [-wait.offset, -wait.side, -wait.drop], atol=1e-12)


def test_the_giver_opening_is_read_off_its_fingers_outer_faces():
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


def test_the_giver_picks_only_once_its_bin_is_still():
    params = HandoverParams()
    memory = HandoverMemory()
    p = np.array([0.1, 0.95, 0.05])
    assert not giver.bin_is_still(memory, _cloud_at(p), 1.0, params)  # the first look only records
    assert not giver.bin_is_still(memory, _cloud_at(p + [0.0, 0.01, 0.0]), 1.3, params)  # rolling 1 cm in 0.3 s
    assert giver.bin_is_still(memory, _cloud_at(p + [0.0, 0.011, 0.0]), 1.6, params)  # 1 mm: still
    memory = HandoverMemory()  # a can that never stops: picked after max_still_wait_s anyway
    looks = [giver.bin_is_still(memory, _cloud_at(p + [0.0, 0.01 * k, 0.0]), 1.0 + 0.3 * k, params)
             for k in range(40)]
    first = looks.index(True)
    assert 0.3 * first > params.pick.max_still_wait_s and not any(looks[:first])


def test_the_receiver_carries_by_a_swing_of_joint_1_then_top_down_over_its_bin(trial):
    from bimanual.skills.motion import gripper_frame
    from bimanual.skills.picking import least_travel_grasp
    from bimanual.skills.trajectories import backed_off

    arm = trial.controllers.controllers["right"].arm
    ws, plant = arm.workspace, arm.plant
    X_grasp = ws.X_WG_wait.multiply(RigidTransform([0.0, 0.1, 0.0]))  # a grasp ahead of the waiting pose
    _, q_now = least_travel_grasp(plant, X_grasp, np.array([1.3, 0.9, 0.0, -1.5, -1.7, 1.5, 0.8]), approach_distance=0.0)
    X_back = backed_off(X_grasp, arm.params.motion.approach_distance)
    p_GC = wsg_gripper_model(0.0).pad_center_G
    swing = swing_waypoints(X_back, ws.p_WB, ws.own_bin.center_W(), p_GC)
    p_over = ws.own_bin.center_W() + [0.0, 0.0, arm.params.motion.release_height + p_GC[1]]
    waypoints, X_end = receiver.carry_joints(arm, X_back, swing[-1], down_pose_near(p_over, swing[-1]), q_now)
    assert len(waypoints) == 3  # at the hand-over, swung, over the bin
    np.testing.assert_allclose(waypoints[1][1:], waypoints[0][1:])  # the swing turns joint 1 alone
    assert abs(waypoints[1][0] - waypoints[0][0]) > np.deg2rad(90)
    np.testing.assert_allclose(X_end.rotation().matrix()[:, 1], [0, 0, -1], atol=1e-9)  # top-down
    np.testing.assert_allclose(X_end.multiply(p_GC)[:2], ws.own_bin.center_W()[:2], atol=1e-9)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, waypoints[-1])
    X_reached = gripper_frame(plant).CalcPoseInWorld(context)
    assert np.linalg.norm(X_reached.translation() - X_end.translation()) < 0.005


@pytest.mark.parametrize("giver_arm", ["left", "right"])
def test_the_giver_backs_away_only_as_far_as_it_reaches_with_its_elbow_bent(trial, giver_arm):
    """The full ``retreat_distance`` straight up from the agreed pose is out of the giver's reach
    (straining for it, its elbow sinks onto the receiver's forearm), so it backs away less, and
    every pose on the way is reachable."""
    from bimanual.skills.motion import check_reachable
    from bimanual.skills.trajectories import backed_off

    arm = trial.controllers.controllers[giver_arm].arm
    X_handover, offer = arm.workspace.X_WG_handover, arm.params.offer
    q = np.array([-0.5, 0.9, -0.4, -0.5, 0.3, 1.8, 2.4]) * (1 if giver_arm == "left" else [-1, 1, -1, 1, -1, 1, -1])
    q = check_reachable(arm.plant, X_handover, q).q
    full = check_reachable(arm.plant, backed_off(X_handover, offer.retreat_distance), q)
    assert not full or abs(full.q[3]) < offer.min_elbow_bend  # the full retreat strains the arm
    distance = giver.retreat_distance(arm, X_handover, q)
    assert offer.min_retreat_distance <= distance < offer.retreat_distance
    for h in np.linspace(0.0, distance, 4):
        reach = check_reachable(arm.plant, backed_off(X_handover, h), q)
        assert reach, f"{giver_arm} cannot back {h:.2f} m away from its hand-over pose"
        q = reach.q


def test_the_giver_starts_its_carry_over_its_bins_centre_when_straight_up_is_out_of_reach(trial):
    """Over a far corner of its bin the giver's arm is nearly straight: straight up to the carry
    height is out of reach, so it rises to above the bin's centre; elsewhere it rises straight up."""
    from bimanual.skills.motion import check_reachable

    arm = trial.controllers.controllers["left"].arm
    ws, plant = arm.workspace, arm.plant
    p_GC = wsg_gripper_model(0.0).pad_center_G
    z_carry = ws.own_bin.center_W()[2] + arm.params.offer.carry_height
    q_far = np.array([1.55, 1.04, -0.21, -0.8, 0.19, 1.31, 2.91])  # lifted from the bin's far corner
    X_far = gripper_pose(plant, plant.CreateDefaultContext(), q_far)
    assert np.linalg.norm(X_far.multiply(p_GC)[:2] - ws.own_bin.center_W()[:2]) > 0.1
    assert not check_reachable(plant, raised(X_far, z_carry), q_far)
    X_up = giver.carry_start(arm, X_far, p_GC, q_far)
    np.testing.assert_allclose(X_up.multiply(p_GC)[:2], ws.own_bin.center_W()[:2], atol=1e-9)
    assert X_up.translation()[2] == pytest.approx(z_carry)
    assert check_reachable(plant, X_up, q_far)
    X_near = RigidTransform(X_far.rotation(), X_far.translation() + np.r_[ws.own_bin.center_W()[:2] - X_far.multiply(p_GC)[:2], 0.0])
    X_straight = giver.carry_start(arm, X_near, p_GC, q_far)  # over the centre already: straight up
    np.testing.assert_allclose(X_straight.translation()[:2], X_near.translation()[:2], atol=1e-9)


# -- trials --------------------------------------------------------------------------------------


@pytest.mark.slow
def test_a_handover_cut_short_is_scored_as_a_timeout():
    result = run_trial("signaling", "handover", seed=SUCCESS_SEED, time_limit_s=1.0)
    assert not result.success and result.failure == "timeout"  # not the step it had not reached yet


class NeverAnswers(HandoverArmController):
    """A stand-in peer that never answers: it never moves, and its signals stay 0."""

    def step(self, context, memories) -> None:
        pass


def _lonely_build(stuck: str):
    """A signaling build whose ``stuck`` arm is a ``NeverAnswers``, with short channel timeouts."""
    params = HandoverParams(channel=ChannelParams(wait_in_position_s=3.0, wait_grasped_s=3.0, wait_retreat_s=3.0))

    def build(builder, station, scenario, spawn, rng):
        workspaces = signaling.arm_workspaces(station, scenario, params)
        controllers = {name: signaling.add_arm_controller(builder, station, scenario, workspace, rng, params,
                                                          NeverAnswers if name == stuck else HandoverArmController)
                       for name, workspace in workspaces.items()}
        connect_channel(builder, controllers["left"], controllers["right"])
        return signaling.SignalingControllers({n: c for n, c in controllers.items() if n != stuck})

    return build


@pytest.mark.slow
@pytest.mark.parametrize("stuck", ["left", "right"])
def test_a_controller_whose_peer_never_answers_times_out_cleanly(monkeypatch, stuck):
    design = registry.get_design("signaling")
    monkeypatch.setitem(registry.DESIGNS, "signaling", dc.replace(design, build=_lonely_build(stuck)))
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
    """The GIVER squeezes at the pick's ``force_limit``, the RECEIVER at its own: each controller
    drives its own gripper's force limit."""
    params, context = HandoverParams(), trial.simulator.get_context()
    assert params.receiver.force_limit < params.pick.force_limit
    station_inputs = {(sink.get_name(), sink.get_input_port(i).get_name()): (source.get_name(), source.get_output_port(o).get_name())
                      for (sink, i), (source, o) in trial.diagram.connection_map().items() if sink is trial.station}
    for arm_name, expected in (("left", params.pick.force_limit), ("right", params.receiver.force_limit)):
        controller = trial.controllers.controllers[arm_name]
        wsg = trial.spawn.scenario.arms[arm_name].wsg
        assert station_inputs[(trial.station.get_name(), f"{wsg}.force_limit")] == (controller.get_name(), "wsg_force_limit")
        force = controller.GetOutputPort("wsg_force_limit").Eval(controller.GetMyContextFromRoot(context))[0]
        assert force == expected, arm_name


@pytest.mark.slow
def test_a_seeded_handover_succeeds():
    result = run_trial("signaling", "handover", seed=SUCCESS_SEED)
    assert result.success, (result.failure, result.details)
    assert result.details["transfers"] == {"left": 1, "right": 1}
    assert result.details["roles"] == {"left": ["GIVER"], "right": ["RECEIVER"]}
    assert result.details["handover_grasp_s"]
    assert result.idle_time_s["right"] > 0.0

"""Design 3, single: one LeafSystem reads both arms, grippers and bins and drives both arms; its
transitions are tables; the geofence comes from the scenario; the joint plans keep the grippers
>= d apart; an arm picks only its own objects; a seeded crossing trial succeeds without an
arm-arm contact."""

from __future__ import annotations

import dataclasses as dc

import numpy as np
import pytest

from bimanual.designs.base import input_sources
from bimanual.designs.registry import check_design_can_do, get_design
from bimanual.planning.recursive_planner import abruptness
from bimanual.evaluation.runner import build_trial
from bimanual.station.scenario import load_scenario
from bimanual.designs.single.arm_table import ARM_ACTIVITIES, ARM_TABLE
from bimanual.designs.single.controller import SingleController
from bimanual.designs.single.joint_plans import arm_plans, plan_joint
from bimanual.designs.single.layout import crossing_fence, layout_for, straddles
from bimanual.designs.single.modes import Mode, SingleArmMemory
from bimanual.designs.single.ownership import (
    chromaticity,
    delivered_points,
    foreign_points,
    given_up_points,
    mostly_marked_objects,
    near,
)
from bimanual.designs.single.params import SingleParams
from bimanual.skills.bin_picking import closed_on_object, rolled, same_grasp
from bimanual.designs.single.safety import SAFETY
from bimanual.designs.single.scheduler import (
    PARK,
    TOGETHER_FIRST,
    TURNS,
    joint_targets,
    joint_transitions,
    next_joint_move,
    together_moves,
)
from bimanual.designs.single.stats import joint_plan_summary
from bimanual.skills.state_machine import check_table, fire
from bimanual.planning.geofence import geofence_between
from bimanual.planning.clearance import ArmClearance
from bimanual.skills.trajectories import WSG_OPEN
from bimanual.station.builder import make_station

SEED = 0  # a seed whose crossing trial succeeds (see the README for the 20-trial rate)


@pytest.fixture(scope="session")
def trial():
    return build_trial("single", "crossing", seed=0)


@pytest.fixture(scope="session")
def station():
    scenario = load_scenario("crossing")
    return make_station(scenario), scenario




def test_one_system_reads_both_arms_grippers_and_bins(trial):
    controllers = [s for s in trial.diagram.GetSystems() if isinstance(s, SingleController)]
    assert len(controllers) == 1
    controller = controllers[0]
    scenario = trial.spawn.scenario
    sources = input_sources(trial.diagram, controller)
    assert len(sources) == controller.num_input_ports(), "an input is unconnected"
    outputs = {output for _, output in sources.values()}
    for arm in scenario.arms.values():
        assert f"{arm.iiwa}.state_estimated" in outputs and f"{arm.wsg}.state_measured" in outputs
    cameras = {c for name in ("bin_left", "bin_right") for c in scenario.regions[name].cameras}
    assert {f"{c}.point_cloud" for c in cameras} <= outputs
    produced = {controller.get_output_port(i).get_name() for i in range(controller.num_output_ports())}
    assert produced == {f"{a}.{p}" for a in ("left", "right") for p in ("X_WG_desired", "wsg_position")}


def test_the_state_machine_starts_both_arms_and_the_design_is_registered(trial):
    design = get_design("single")
    assert design.tasks == ("crossing", "shared_bin", "crossing_side_by_side") and set(design.cannot) == {"handover"}
    trial.simulate(0.6)
    modes = {arm: m.mode for arm, m in trial.controllers.controller.memories(
        trial.controllers.controller.GetMyContextFromRoot(trial.simulator.get_context())).items()}
    assert set(modes) == {"left", "right"}
    assert all(mode in (Mode.CHOOSE, Mode.PICK, Mode.DONE) for mode in modes.values()), modes


def test_the_fence_is_the_plane_through_the_bin_centres_and_each_arm_keeps_to_its_side(station):
    """crossing: the arms face each other across the bins, so the plane through the bin centres is
    also the bisector of the bases (the paper's "symmetric axis"); every pose of an arm lies on
    its own side and the joint plans are fenced."""
    station, scenario = station
    layout = layout_for(station, scenario, SingleParams())
    fence = layout.fence
    np.testing.assert_allclose(fence.normal, [1, 0, 0], atol=1e-12)  # toward arm 1 (right, base at x = 1.1)
    assert fence.offset == pytest.approx(0.55) and layout.order == ("right", "left")
    bisector = geofence_between(layout.p_WB["right"], layout.p_WB["left"])
    np.testing.assert_allclose(bisector.normal, fence.normal, atol=1e-12)
    assert bisector.offset == pytest.approx(fence.offset)
    assert layout.fenced and layout.facing and straddles(fence, layout.p_WB["right"], layout.p_WB["left"])
    for arm in layout.order:
        poses = (layout.survey[arm], layout.drop[arm], layout.wait[arm], layout.park[arm], *layout.drop_spots(arm))
        for X in poses:
            assert layout.side(arm) * fence.signed_distance(X.translation()) > 0.05, (arm, X.translation())
        assert _above_footprint(layout.destination[arm], layout.drop[arm].translation())
    # derived, not hard-coded: a layout moved and turned gives the moved and turned plane
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # 90 deg about z
    shift = np.array([2.0, -1.0, 0.0])
    bins = [R @ np.array(v) + shift for v in ([0.55, 0.28, 0.1], [0.55, -0.28, 0.1])]
    facing = [R @ np.array(v) + shift for v in ([1.1, 0, 0], [0, 0, 0])]
    moved = crossing_fence(*facing, *bins)
    np.testing.assert_allclose(moved.normal, R @ [1, 0, 0], atol=1e-12)
    assert moved.signed_distance(0.5 * (bins[0] + bins[1])) == pytest.approx(0.0)
    assert moved.signed_distance(facing[0]) > 0 > moved.signed_distance(facing[1])  # arm 1's side is its base's
    # both bases on one side of the bins (side by side): the normal points away from them
    side_by_side = [R @ np.array(v) + shift for v in ([0, 0.3, 0], [0, -0.3, 0])]
    beside = crossing_fence(*side_by_side, *bins)
    np.testing.assert_allclose(beside.normal, R @ [1, 0, 0], atol=1e-12)
    assert beside.signed_distance(side_by_side[0]) < 0 and beside.signed_distance(side_by_side[1]) < 0
    assert not straddles(beside, *side_by_side)
    with pytest.raises(ValueError, match="coincide"):
        crossing_fence(*facing, bins[0], bins[0])
    with pytest.raises(ValueError, match="lie on the plane"):
        crossing_fence(R @ [0.55, 0.6, 0] + shift, R @ [0.55, -0.6, 0] + shift, *bins)


@pytest.mark.parametrize("schedule", ["one_at_a_time", "together"])
@pytest.mark.parametrize("planner", ["qcqp", "clearance"])
def test_joint_plans_share_times_and_qcqp_keeps_the_grippers_apart(station, schedule, planner):
    station, scenario = station
    params = SingleParams(planner=planner, schedule=schedule)
    layout = layout_for(station, scenario, params)
    legs = [(layout.survey, layout.drop), (layout.drop, layout.survey)]
    if schedule == "one_at_a_time":
        far, near = layout.order
        wait = layout.wait  # the other arm waits above its source bin
        legs = [({far: layout.survey[far], near: layout.survey[near]}, {far: layout.drop[far], near: wait[near]}),
                ({far: layout.drop[far], near: wait[near]}, wait),
                (wait, {far: wait[far], near: layout.drop[near]})]
    for starts, ends in legs:
        plan = plan_joint(starts, ends, 3.0, layout, params)
        assert plan.times[0] == 3.0 and np.all(np.diff(plan.times) > 0)
        traj1, traj2 = plan.trajectories()
        t = np.linspace(plan.times[0], plan.times[-1], 400)
        p1 = traj1.get_position_trajectory().vector_values(t)
        p2 = traj2.get_position_trajectory().vector_values(t)
        distance = np.linalg.norm(p1 - p2, axis=0)
        if planner == "qcqp":
            assert len(plan.times) == 2**params.planning.depth + 1
            assert np.all(plan.key_frame_distances() >= params.planning.d - 1e-8)
            assert distance.min() >= params.planning.d - 0.01  # linear interpolation dips by < 1 cm here
        else:
            assert len(plan.times) == 3
        if layout.fenced and planner == "qcqp":
            q1, q2 = plan.positions()
            assert np.all(layout.fence.signed_distance(q1[1:-1]) >= layout.fence.margin - 1e-8)
            assert np.all(layout.fence.signed_distance(q2[1:-1]) <= -layout.fence.margin + 1e-8)
        peaks = abruptness(plan)
        assert all(np.isfinite(peaks.acceleration)) and all(np.isfinite(peaks.jerk))


@pytest.mark.parametrize("planner", ["qcqp", "clearance"])
def test_a_waiting_arm_stays_at_its_pose_in_a_joint_plan(station, planner):
    station, scenario = station
    params = SingleParams(planner=planner)
    layout = layout_for(station, scenario, params)
    far, near = layout.order
    for waiting, moving in ((far, near), (near, far)):  # one at a time: the other waits above its source bin
        starts = {waiting: layout.wait[waiting], moving: layout.wait[moving]}
        ends = {waiting: layout.wait[waiting], moving: layout.drop[moving]}
        plan = plan_joint(starts, ends, 3.0, layout, params)
        trajectories = dict(zip(layout.order, plan.trajectories()))
        t = np.linspace(plan.times[0], plan.times[-1], 200)
        p_waiting = trajectories[waiting].get_position_trajectory().vector_values(t)
        np.testing.assert_allclose(p_waiting.T, np.tile(layout.wait[waiting].translation(), (len(t), 1)), atol=1e-9)
        p_moving = trajectories[moving].get_position_trajectory().vector_values(t)
        assert np.linalg.norm(p_moving[:, -1] - p_moving[:, 0]) > 0.1  # the other arm does move
        if planner == "clearance":  # ... through its clearance point, at the mid time
            np.testing.assert_allclose(trajectories[moving].GetPose(plan.times[1]).translation(),
                                       layout.clearance[moving], atol=1e-9)


def _above_footprint(view, p_W: np.ndarray, clearance: float = 0.1) -> bool:
    """True if p_W lies over a bin region's footprint and ``clearance`` above its top (the walls)."""
    p_R = view.X_WR.inverse().multiply(p_W)
    center, half = np.asarray(view.region.center), 0.5 * np.asarray(view.region.size)
    return bool(np.all(np.abs(p_R[:2] - center[:2]) <= half[:2]) and p_W[2] >= view.X_WR.multiply(center + half)[2] + clearance)


def test_an_arm_that_finishes_first_waits_above_the_bin_it_uses_next(station):
    """Fig. 5: after a grasp or a drop, the arm that finishes first waits above the bin it is about
    to use (its source bin: it grasped there and grasps there next), not at the park pose."""
    station, scenario = station
    layout = layout_for(station, scenario, SingleParams())
    far, near = layout.order
    routes = layout.routes()
    cases = [  # (modes, the arm that waits, its waiting mode)
        ({far: Mode.WAIT_CARRY, near: Mode.WAIT_CARRY}, near, Mode.ASIDE),   # both grasped: far carries, near waits
        ({far: Mode.WAIT_RETURN, near: Mode.ASIDE}, far, Mode.CLEAR),       # far dropped first: it clears out
        ({far: Mode.CLEAR, near: Mode.WAIT_RETURN}, near, Mode.CLEAR),      # near dropped: it clears out too
    ]
    for modes, waiter, mode in cases:
        kind, moves = next_joint_move(modes, layout.order, "one_at_a_time", routes)
        assert moves.get(waiter, modes[waiter]) == mode, (modes, kind, moves)
        X_wait = joint_targets(layout, mode, "one_at_a_time")[waiter]
        assert _above_footprint(layout.source[waiter], X_wait.translation()), X_wait.translation()
        assert not _above_footprint(layout.source[waiter], layout.park[waiter].translation())  # not the park pose
    # the next moves: the holding arm carries while the other stays put; then both return to their bins
    assert next_joint_move({far: Mode.CLEAR, near: Mode.ASIDE}, layout.order, "one_at_a_time", routes) == ("carry", {near: Mode.CARRY})
    assert next_joint_move({far: Mode.CLEAR, near: Mode.CLEAR}, layout.order, "one_at_a_time", routes) == (
        "return", {far: Mode.RETURN, near: Mode.RETURN})
    assert next_joint_move({far: Mode.DONE, near: Mode.DONE}, layout.order, "one_at_a_time", routes) is None
    # the waiting pose keeps the grippers >= d from every drop-off spot of the other arm into that bin
    for waiter, mover in ((near, far), (far, near)):
        for X_drop in layout.drop_spots(mover):
            assert np.linalg.norm(X_drop.translation() - layout.wait[waiter].translation()) >= SingleParams().planning.d


def test_the_checked_schedule_tries_moving_together_first():
    """``checked`` (the default) first tries the moves on which more arms move at once: the paper's
    swap when both hold their objects, both returning at once when both dropped off, and a
    clear-out together with the other arm's carry; the
    fallback is the one-at-a-time move. In a shared source bin nothing more is tried."""
    assert SingleParams().schedule == "checked"
    order = ("right", "left")
    routes = {"left": ("bin_left", "bin_right"), "right": ("bin_right", "bin_left")}
    assert together_moves({"right": Mode.WAIT_CARRY, "left": Mode.WAIT_CARRY}, order, routes) == [
        ("carry", {"right": Mode.CARRY, "left": Mode.CARRY})]
    assert next_joint_move({"right": Mode.WAIT_CARRY, "left": Mode.WAIT_CARRY}, order, "checked", routes) == (
        "carry", {"right": Mode.CARRY, "left": Mode.ASIDE})  # what it falls back to
    assert together_moves({"right": Mode.WAIT_RETURN, "left": Mode.WAIT_RETURN}, order, routes) == [
        ("return", {"right": Mode.RETURN, "left": Mode.RETURN})]  # both dropped off: both return at once
    assert together_moves({"right": Mode.WAIT_RETURN, "left": Mode.ASIDE}, order, routes) == [
        ("carry", {"right": Mode.CLEAR, "left": Mode.CARRY})]
    assert next_joint_move({"right": Mode.WAIT_RETURN, "left": Mode.ASIDE}, order, "checked", routes) == (
        "clear", {"right": Mode.CLEAR})
    for modes in ({"right": Mode.CLEAR, "left": Mode.CLEAR}, {"right": Mode.CLEAR, "left": Mode.WAIT_RETURN},
                  {"right": Mode.DONE, "left": Mode.WAIT_CARRY}):
        assert together_moves(modes, order, routes) == []  # the turns already move every arm that can
    shared = {"left": ("bin_source", "bin_destination"), "right": ("bin_source", "bin_destination")}
    assert together_moves({"right": Mode.WAIT_CARRY, "left": Mode.WAIT_CARRY}, order, shared) == []


def _joint_move(layout, params, starts, ends):
    plan = plan_joint(starts, ends, 0.0, layout, params)
    poses = arm_plans(plan, layout.order, {arm: 0.0 for arm in layout.order}, "check")
    return plan, {arm: poses[arm].pose_at for arm in layout.order}


def _side_by_side_crossing():
    """The crossing scenario with both bases on one side of the bins (at y = +-0.3, facing +x, as
    in shared_bin and handover): each arm must reach over to the far half of the other's bin."""
    from bimanual.station.scenario import with_arm_bases

    return with_arm_bases(load_scenario("crossing"), {"left": ([0, 0.3, 0], 0.0), "right": ([0, -0.3, 0], 0.0)})


def _swap_check(station, scenario, params):
    """Plans the swap (both arms from their survey poses to their drop-offs at once) and predicts
    the whole-arm distance along it; returns (the plan, the check)."""
    from bimanual.skills.motion import arm_controller_plant, check_reachable
    from bimanual.station.builder import station_plant

    layout = layout_for(station, scenario, params)
    plants = {arm: arm_controller_plant(station, scenario, arm) for arm in layout.order}
    plant = station_plant(station)
    q_default = {arm: plant.GetDefaultPositions(plant.GetModelInstanceByName(scenario.arms[arm].iiwa)) for arm in plants}
    q_survey = {arm: check_reachable(plants[arm], layout.survey[arm], q_default[arm]).q for arm in plants}
    plan, pose_at = _joint_move(layout, params, layout.survey, layout.drop)
    clearance = ArmClearance(station, scenario, plants)
    return plan, clearance.check(q_survey, pose_at, 0.0, float(plan.times[-1])), clearance, q_default


def test_the_whole_arm_check_sees_the_links_that_end_effector_planning_does_not(station):
    """The paper's swap keeps the grippers d apart at every key frame in both layouts. With the
    arms facing each other across the bins (crossing), the predicted links keep the clearance too;
    with both bases on one side, each arm reaches over the other and the links interpenetrate,
    which only the whole-arm check sees. The predicted joints follow the plan (differential IK,
    as the pose controllers)."""
    station, scenario = station
    params = SingleParams()
    plan, facing, clearance, q_default = _swap_check(station, scenario, params)
    assert plan.key_frame_distances().min() >= params.planning.d - 1e-8
    assert facing.min_distance_m >= params.check.clearance, facing
    assert facing.max_lag_m < 0.02  # the prediction follows the plan

    side_scenario = _side_by_side_crossing()
    side_station = make_station(side_scenario)
    assert not layout_for(side_station, side_scenario, params).fenced  # bases side by side: unfenced
    plan, beside, _, _ = _swap_check(side_station, side_scenario, params)
    assert plan.key_frame_distances().min() >= params.planning.d - 1e-8
    assert beside.min_distance_m < 0.0, beside  # the links would interpenetrate
    # the static distance is SceneGraph's: the arms at their default posture are far apart; a held
    # object (a ball at the pads' centre) only brings the other arm nearer
    assert 0.1 < clearance.distance(q_default) <= clearance.max_distance
    assert clearance.distance(q_default, frozenset({"left"})) <= clearance.distance(q_default)


def test_shared_bin_is_attempted_with_one_layout_and_turns_in_the_shared_bin():
    """shared_bin: both arms clear bin_source into bin_destination; the layout is the same code as
    crossing's (the fence is design 1's plane between the bases, but nothing is fenced); one arm
    at a time works in each bin, and the other enters the source bin as the first carries out."""
    check_design_can_do(get_design("single"), "shared_bin")
    scenario = load_scenario("shared_bin")
    layout = layout_for(make_station(scenario), scenario, SingleParams())
    far, near = layout.order
    routes = layout.routes()
    assert routes == {far: ("bin_source", "bin_destination"), near: ("bin_source", "bin_destination")}
    assert layout.shares(far) and layout.shares(near) and layout.owner("bin_source") is None
    assert not layout.facing and not layout.fenced  # the plane between the bases: an arm may pick anywhere
    np.testing.assert_allclose(layout.fence.normal, [0, -1, 0], atol=1e-12)  # toward the far (right) arm
    for arm in layout.order:  # each arm surveys, drops and waits on its own side; parks outside both bins
        for X in (layout.survey[arm], layout.drop[arm], layout.wait[arm], layout.park[arm]):
            assert layout.side(arm) * layout.fence.signed_distance(X.translation()) > 0
        assert _above_footprint(layout.source[arm], layout.wait[arm].translation())
        assert _above_footprint(layout.destination[arm], layout.drop[arm].translation())
        assert not any(_above_footprint(v, layout.park[arm].translation()) for v in (layout.source[arm], layout.destination[arm]))
    # far picks first; as it carries out, near returns into the source bin (pipelined), never both in one bin
    move = lambda modes: next_joint_move(modes, layout.order, "one_at_a_time", routes)  # noqa: E731
    assert move({far: Mode.WAIT_CARRY, near: Mode.CLEAR}) == ("carry", {far: Mode.CARRY, near: Mode.RETURN})
    assert move({far: Mode.WAIT_RETURN, near: Mode.WAIT_CARRY}) == ("clear", {far: Mode.CLEAR})
    assert move({far: Mode.CLEAR, near: Mode.WAIT_CARRY}) == ("carry", {near: Mode.CARRY, far: Mode.RETURN})
    assert move({far: Mode.CLEAR, near: Mode.CLEAR}) == ("return", {far: Mode.RETURN})  # one arm at a time in the bin
    assert move({far: Mode.DONE, near: Mode.CLEAR}) == ("return", {near: Mode.RETURN})


def test_a_done_arm_parks_alone_while_the_other_holds_still():
    """An arm that is done may have stopped deep in its bin (it gave up on an object); it goes to
    its park pose in a joint plan of its own, the other arm holding still, before the other arm's
    carry (in one plan, the park could cross that carry)."""
    from bimanual.skills.controller import down_pose
    from bimanual.skills.trajectories import Move, plan_moves

    trial = build_trial("single", "crossing", seed=0)
    controller = trial.controllers.controller
    context = controller.GetMyContextFromRoot(trial.simulator.get_context())
    layout = controller.layout
    X_low = down_pose(np.array([0.58, -0.34, 0.11]), [1.0, 0.0, 0.0])  # deep in its bin, by the fence
    hold = lambda X: plan_moves(X, WSG_OPEN, 0.0, [Move("hold", X, WSG_OPEN, hold=0.1)])  # noqa: E731
    memories = {"right": SingleArmMemory(mode=Mode.DONE, plan=hold(X_low)),
                "left": SingleArmMemory(mode=Mode.WAIT_CARRY, plan=hold(layout.survey["left"]))}
    controller.scheduler.step(context, memories, 1.0)
    record = controller.plans[-1]
    assert record["kind"] == "park" and record["moving"] == ["right"], record
    assert memories["right"].mode is Mode.DONE and memories["left"].mode is Mode.WAIT_CARRY
    np.testing.assert_allclose(memories["right"].plan.poses[-1].translation(), layout.park["right"].translation(), atol=1e-9)
    np.testing.assert_allclose(memories["left"].plan.poses[-1].translation(), layout.survey["left"].translation(), atol=1e-9)
    # parked: the next joint move is the other arm's carry
    memories["right"] = SingleArmMemory(mode=Mode.DONE, plan=hold(layout.park["right"]))
    controller.scheduler.step(context, memories, 5.0)
    assert controller.plans[-1]["kind"] == "carry" and controller.plans[-1]["moving"] == ["left"]


def test_bad_params_are_rejected():
    with pytest.raises(ValueError, match="planner"):
        SingleParams(planner="rrt")
    with pytest.raises(ValueError, match="schedule"):
        dc.replace(SingleParams(), schedule="sometimes")



def test_the_tables_use_the_modes_and_reach_every_one():
    joint = joint_transitions((PARK, *TURNS, *TOGETHER_FIRST))
    check_table(SAFETY + ARM_TABLE + joint, Mode, Mode.START)
    assert {a.mode for a in ARM_ACTIVITIES} == {Mode.CHOOSE}
    assert all(row.target in (Mode.RECOVER, Mode.DONE) for row in SAFETY)
    assert {row.source for row in SAFETY} == set(Mode)  # the safety stop applies in every mode


def _percepts(**values):
    """Hand-made percepts: a finished plan, nothing held, on target, not lagging, unless told."""
    from types import SimpleNamespace

    defaults = dict(arm="left", first="left", settled=True, plan_done=True, holds=False, arrived=True,
                    lagging=False, search=None, slipping="", opening_m=0.0)
    return SimpleNamespace(**{**defaults, **values})


def test_each_arm_s_transitions_follow_the_table():
    from types import SimpleNamespace

    target = lambda mode, **values: fire(ARM_TABLE, mode, _percepts(**values)).target  # noqa: E731
    assert target(Mode.START) is Mode.CHOOSE and target(Mode.START, first="right") is Mode.CLEAR
    assert fire(ARM_TABLE, Mode.START, _percepts(settled=False)) is None
    search = lambda **v: SimpleNamespace(**{"nothing_left": False, "X_WG": None, "gave_up": 0, "waiting": False,  # noqa: E731
                                            "off_wall": None, **v})
    assert target(Mode.CHOOSE, search=search(nothing_left=True)) is Mode.DONE
    assert target(Mode.CHOOSE, search=search(gave_up=2)) is Mode.RECOVER  # gives those up, pauses, goes on
    assert fire(ARM_TABLE, Mode.CHOOSE, _percepts(search=search(off_wall="a drag"))).label.startswith("no finger room")
    assert target(Mode.CHOOSE, search=search()) is Mode.RECOVER
    assert fire(ARM_TABLE, Mode.CHOOSE, _percepts(search=search(waiting=True))) is None  # the pause is not over
    assert target(Mode.CHOOSE, search=search(X_WG="a grasp")) is Mode.PICK
    assert target(Mode.PICK, holds=True) is Mode.LIFT and target(Mode.PICK) is Mode.RECOVER
    assert fire(ARM_TABLE, Mode.PICK, _percepts(plan_done=False, holds=True)) is None
    assert target(Mode.LIFT, holds=True) is Mode.WAIT_CARRY and target(Mode.LIFT) is Mode.RECOVER
    assert target(Mode.LIFT, holds=True, arrived=False) is Mode.DONE  # off target: the safety stop
    # the grip watch: a slipping object is put down, in the lift and at the hold pose
    assert target(Mode.LIFT, holds=True, plan_done=False, slipping="closed 5 mm") is Mode.RECOVER
    assert fire(ARM_TABLE, Mode.LIFT, _percepts(holds=True, plan_done=False)) is None
    assert target(Mode.WAIT_CARRY, holds=True, slipping="closed 5 mm") is Mode.RECOVER
    assert target(Mode.CARRY, holds=True) is Mode.RELEASE and target(Mode.CARRY, arrived=False) is Mode.DONE
    assert target(Mode.RELEASE) is Mode.WAIT_RETURN and target(Mode.RETURN) is Mode.CHOOSE
    assert fire(ARM_TABLE, Mode.WAIT_CARRY, _percepts()) is None  # joint moves only
    assert fire(SAFETY, Mode.PICK, _percepts(lagging=True)).target is Mode.RECOVER
    assert fire(SAFETY, Mode.CARRY, _percepts(lagging=True)).target is Mode.DONE
    assert fire(SAFETY, Mode.CARRY, _percepts()) is None

def test_a_released_object_is_told_from_what_was_in_the_bin():
    rng = np.random.default_rng(0)
    block = lambda lo, hi, n: rng.uniform(lo, hi, (n, 3))  # a dense block of points
    own = block([0.40, 0.20, 0.05], [0.45, 0.25, 0.10], 400)
    delivered = block([0.60, 0.30, 0.05], [0.65, 0.35, 0.10], 400)  # landed near the drop-off
    after = np.vstack([own, delivered])
    new = delivered_points(own, after, np.array([0.62, 0.36, 0.4]), 0.03, 0.2)
    assert new[400:].all() and not new[:400].any()
    # what the falling object hid before (a smaller new piece of another object) is not taken for it
    revealed = block([0.52, 0.30, 0.05], [0.54, 0.32, 0.06], 60)
    with_revealed = delivered_points(own, np.vstack([after, revealed]), np.array([0.62, 0.36, 0.4]), 0.03, 0.2)
    assert with_revealed[400:800].all() and not with_revealed[:400].any() and not with_revealed[800:].any()
    # a delivery beyond reach of its drop-off is not taken for it
    assert not delivered_points(own, after, np.array([0.0, 0.0, 0.4]), 0.03, 0.2).any()
    # later looks: what moved a little is still the same points; an empty memory marks nothing
    moved = after + [0.01, 0.0, 0.0]
    assert np.array_equal(near(moved, delivered, 0.03), new)
    assert not near(moved, None, 0.03).any() and not near(moved, np.zeros((0, 3)), 0.03).any()


def test_an_object_given_up_on_is_left_out_whole():
    """A cracker box lying flat is too wide to grasp from above: after the failures near one spot
    its far end, beyond the radius, must go too (else the arm tries it spot by spot)."""
    from pydrake.perception import PointCloud

    def grid(lo, hi):  # points 1 cm apart filling a box
        axes = [np.arange(a, b + 1e-9, 0.01) for a, b in zip(lo, hi)]
        return np.stack([g.ravel() for g in np.meshgrid(*axes, indexing="ij")], axis=1)

    box = grid([0.40, 0.20, 0.0], [0.61, 0.36, 0.06])  # 21 x 16 x 6 cm, flat
    other = grid([0.70, 0.20, 0.0], [0.75, 0.25, 0.10])  # another object, apart
    n = len(box)
    p_WP = np.vstack([box, other])
    cloud = PointCloud(len(p_WP))
    cloud.mutable_xyzs()[:] = p_WP.T
    spot = np.array([[0.45, 0.28, 0.03]])  # where the pads closed, at one end
    marked = given_up_points(cloud, spot, 0.06)
    assert marked[:n].all() and not marked[n:].any()
    assert not near(box, spot, 0.06).all()  # the radius alone leaves the far end
    assert not given_up_points(cloud, np.array([[0.0, 0.0, 1.0]]), 0.06).any()


def test_a_delivery_that_takes_an_own_objects_place_is_told_by_its_colour():
    """A delivered (blue) object knocks the own (grey) one aside and lands where it lay: the
    largest new piece is the own object, pushed away; with the carried object's colour the
    delivered one is found, all of it, also its points near where the own one lay."""
    rng = np.random.default_rng(1)
    block = lambda lo, hi, n: rng.uniform(lo, hi, (n, 3))  # noqa: E731
    own_before = block([0.40, 0.20, 0.05], [0.45, 0.25, 0.10], 400)
    delivered = block([0.40, 0.20, 0.05], [0.50, 0.27, 0.10], 800)  # mostly where the own one lay
    own_after = block([0.55, 0.30, 0.05], [0.60, 0.35, 0.10], 400)  # pushed aside: all new
    after = np.vstack([delivered, own_after])
    new = ~near(after, own_before, 0.03)
    assert new[800:].all() and 0 < new[:800].sum() < 400  # fewer of the delivered points are new
    grey, blue = np.array([200, 200, 210]), np.array([40, 80, 210])
    rgbs = np.vstack([np.tile(blue, (800, 1)), np.tile(grey, (400, 1))]).T * rng.uniform(0.7, 1.0, 1200)
    colours = chromaticity(rgbs)
    drop = np.array([0.45, 0.25, 0.4])
    by_size = delivered_points(own_before, after, drop, 0.03, 0.2)
    assert by_size[800:].all() and not by_size[:800].any()  # without colour: the wrong one
    carried = np.median(chromaticity(np.tile(blue, (10, 1)).T * 0.9), axis=0)
    by_colour = delivered_points(own_before, after, drop, 0.03, 0.2, colours, carried)
    assert by_colour[:800].all() and not by_colour[800:].any()
    # an object of two colours (a blue body, a red cap) is found with both, from its samples
    red_cap = rng.uniform([0.40, 0.27, 0.08], [0.43, 0.30, 0.12], (120, 3))
    after2 = np.vstack([after, red_cap])
    rgbs2 = np.hstack([rgbs, np.tile([220, 30, 20], (120, 1)).T])
    samples = chromaticity(np.hstack([np.tile(blue, (170, 1)).T, np.tile([220, 30, 20], (30, 1)).T]))
    both = delivered_points(own_before, after2, drop, 0.03, 0.2, chromaticity(rgbs2), samples)
    assert both[:800].all() and both[1200:].all() and not both[800:1200].any()
    # a delivery of the same colour as an own object it lands against (two soup cans): with the look
    # before's colours, the unmoved own one is left out
    twin = block([0.451, 0.20, 0.05], [0.50, 0.25, 0.10], 400)  # touching own_before, all new
    after3 = np.vstack([own_before, twin])
    grey3 = chromaticity(np.tile(grey, (800, 1)).T * rng.uniform(0.8, 1.0, 800))
    grey_carried = chromaticity(np.tile(grey, (5, 1)).T)
    merged = delivered_points(own_before, after3, drop, 0.03, 0.2, grey3, grey_carried)
    assert merged.all()  # one piece of that colour: both taken
    apart = delivered_points(own_before, after3, drop, 0.03, 0.2, grey3, grey_carried, colours_before=grey3[:400])
    assert apart[400:].mean() > 0.75 and apart[:400].mean() < 0.15  # the unmoved own one stays (up to the strip where they touch)
    # a colour no new piece has: back to the largest
    red = np.median(chromaticity(np.array([[220, 20, 20]]).T), axis=0)
    assert np.array_equal(delivered_points(own_before, after, drop, 0.03, 0.2, colours, red), by_size)
    # the delivered object rolled beyond reach before the look: its colour finds it anywhere
    rolled = block([0.05, -0.30, 0.05], [0.10, -0.25, 0.10], 300)  # 0.6 m from the drop-off
    after4 = np.vstack([own_before, rolled])
    colours4 = chromaticity(np.vstack([np.tile(grey, (400, 1)), np.tile(blue, (300, 1))]).T * rng.uniform(0.7, 1.0, 700))
    far = delivered_points(own_before, after4, drop, 0.03, 0.2, colours4, carried)
    assert far[400:].all() and not far[:400].any()
    assert not delivered_points(own_before, after4, drop, 0.03, 0.2).any()  # without its colour: nothing new near the drop


def test_an_object_that_slipped_out_on_the_carry_is_still_found_in_the_destination():
    """A carry that arrives empty-handed leaves a delivery not held: its object may lie in the bin
    (it slipped out just above it), found by its colour anywhere; without a piece of that colour
    nothing is foreign, not the largest new piece (an own object knocked about)."""
    from types import SimpleNamespace

    from pydrake.math import RigidTransform

    rng = np.random.default_rng(3)
    block = lambda lo, hi, n: rng.uniform(lo, hi, (n, 3))  # noqa: E731
    own = block([0.60, 0.20, 0.05], [0.65, 0.25, 0.10], 400)
    slipped = block([0.36, 0.30, 0.05], [0.41, 0.36, 0.12], 300)  # fell 0.3 m from the drop-off
    nudged = block([0.50, 0.20, 0.05], [0.53, 0.23, 0.08], 100)  # an own object it knocked: new too
    grey, yellow = np.array([200, 200, 210]), np.array([230, 200, 30])
    after = np.vstack([own, slipped, nudged])
    rgbs = np.vstack([np.tile(grey, (400, 1)), np.tile(yellow, (300, 1)), np.tile(grey, (100, 1))]).T
    colours = chromaticity(rgbs * rng.uniform(0.7, 1.0, len(after)))
    carried = chromaticity(np.tile(yellow, (5, 1)).T)
    drop = np.array([0.65, 0.32, 0.3])
    found = delivered_points(own, after, drop, 0.03, 0.2, colours, carried, held=False)
    assert found[400:700].all() and not found[:400].any() and not found[700:].any()
    # it fell elsewhere: nothing of its colour is new, and a not-held delivery marks nothing
    no_yellow = np.vstack([own, nudged])
    grey_only = chromaticity(np.tile(grey, (500, 1)).T)
    assert not delivered_points(own, no_yellow, drop, 0.03, 0.2, grey_only, carried, held=False).any()
    assert delivered_points(own, no_yellow, drop, 0.03, 0.2, grey_only, carried).any()  # held: the largest new
    # the arm's table leaves such a delivery for the bin's owner to look at
    X_drop = RigidTransform([0.65, 0.32, 0.3])
    memory = SingleArmMemory(mode=Mode.CARRY, plan=SimpleNamespace(poses=[X_drop]), carried_colour=carried)
    percepts = _percepts(holds=False, memories={"left": memory}, t=10.0,
                         controller=SimpleNamespace(placer=SimpleNamespace(release=lambda X, t: "open"),
                                                    picker=SimpleNamespace(record_carry=lambda *args, **kwargs: None)))
    percepts.memory = memory
    row = fire(ARM_TABLE, Mode.CARRY, percepts)
    row.action(percepts)
    assert row.target is Mode.RELEASE and memory.delivery is not None and not memory.delivery.held
    np.testing.assert_allclose(memory.delivery.p_WDrop, X_drop.translation())


def _grid_cloud(*parts):
    """A cloud of boxes of points 1 cm apart, each part (lo, hi, rgb); returns it and each part's slice."""
    from pydrake.perception import BaseField, Fields, PointCloud

    points, colours, slices = [], [], []
    for lo, hi, rgb in parts:
        axes = [np.arange(a, b + 1e-9, 0.01) for a, b in zip(lo, hi)]
        grid = np.stack([g.ravel() for g in np.meshgrid(*axes, indexing="ij")], axis=1)
        start = sum(len(p) for p in points)
        slices.append(slice(start, start + len(grid)))
        points.append(grid)
        colours.append(np.tile(rgb, (len(grid), 1)))
    p_WP = np.vstack(points)
    cloud = PointCloud(len(p_WP), Fields(BaseField.kXYZs | BaseField.kRGBs))
    cloud.mutable_xyzs()[:] = p_WP.T
    cloud.mutable_rgbs()[:] = np.vstack(colours).T.astype(np.uint8)
    return cloud, slices


def test_a_delivered_object_pushed_by_the_next_delivery_stays_foreign():
    """The second delivery into a bin lands against the first and pushes it 12 cm: tracking point by
    point keeps only part of the first (the rest moved beyond ``own_radius`` and ``foreign_growth``
    of its points), so its far end would be own and the owner would carry it back. Its moved points
    go with the part still tracked; the owner's own object, which lay still, stays own."""
    from types import SimpleNamespace

    from bimanual.designs.single.modes import Delivery
    from bimanual.designs.single.ownership import Ownership
    from bimanual.designs.single.params import OwnershipParams

    grey, yellow, red = [200, 200, 210], [230, 200, 30], [220, 40, 30]
    own = ([0.70, 0.20, 0.02], [0.75, 0.25, 0.08], grey)
    before, (own_b, first_b) = _grid_cloud(own, ([0.40, 0.25, 0.02], [0.50, 0.33, 0.06], red))
    after, (own_a, first_a, second_a) = _grid_cloud(own, ([0.52, 0.25, 0.02], [0.62, 0.33, 0.06], red),  # pushed 12 cm
                                                    ([0.38, 0.25, 0.02], [0.45, 0.32, 0.10], yellow))
    params = OwnershipParams()
    p_WB = before.xyzs().T
    owner = SingleArmMemory(seen=p_WB, foreign=p_WB[first_b], seen_colours=chromaticity(before.rgbs()))
    carried = chromaticity(np.tile(yellow, (5, 1)).T)
    other = SingleArmMemory(mode=Mode.CHOOSE, delivery=Delivery(np.array([0.42, 0.28, 0.3]), carried))
    layout = SimpleNamespace(destination={"right": SimpleNamespace(name="bin_left")},
                             owner=lambda name: "left" if name == "bin_left" else None)
    p_WA = after.xyzs().T
    tracked = foreign_points(p_WA, p_WB, p_WB[first_b], params.own_radius, params.foreign_growth)
    assert 0.2 < tracked[first_a].mean() < 0.5  # point by point, most of the pushed one is lost
    ownership = Ownership(layout, params, lambda context, memory, arm: after)
    ownership.delivery_look(None, {"left": owner, "right": other}, "right")
    foreign = near(p_WA, owner.foreign, 1e-6)
    assert foreign[first_a].all() and foreign[second_a].all() and not foreign[own_a].any()
    assert other.delivery is None
    own_now = ownership.track_own(owner, after)
    assert own_now[own_a].all() and not own_now[first_a].any() and not own_now[second_a].any()


def test_a_delivered_object_rolled_beyond_the_tracking_is_found_by_the_colours_that_vanished():
    """The second delivery rolls the first 20 cm: none of its points is near where it lay, so no
    point is tracked. With ``vanished_share`` its moved points, in the colours of the delivered
    points that vanished, stay foreign; an own object pushed as well, in the own colours that
    vanished, stays own. Without it the rolled one reads as own."""
    import dataclasses as dc
    from types import SimpleNamespace

    from bimanual.designs.single.modes import Delivery
    from bimanual.designs.single.ownership import Ownership
    from bimanual.designs.single.params import OwnershipParams

    grey, yellow, red = [200, 200, 210], [230, 200, 30], [220, 40, 30]
    before, (own_b, first_b) = _grid_cloud(([0.70, 0.20, 0.02], [0.75, 0.25, 0.08], grey),
                                           ([0.40, 0.25, 0.02], [0.50, 0.33, 0.06], red))
    after, (own_a, first_a, second_a) = _grid_cloud(([0.70, 0.10, 0.02], [0.75, 0.15, 0.08], grey),  # pushed 10 cm
                                                    ([0.42, 0.45, 0.02], [0.52, 0.53, 0.06], red),  # rolled 20 cm
                                                    ([0.40, 0.25, 0.02], [0.47, 0.32, 0.10], yellow))
    layout = SimpleNamespace(destination={"right": SimpleNamespace(name="bin_left")},
                             owner=lambda name: "left" if name == "bin_left" else None)
    p_WB, p_WA = before.xyzs().T, after.xyzs().T
    carried = chromaticity(np.tile(yellow, (5, 1)).T)
    for share, rolled_foreign in ((None, False), (0.5, True)):
        params = dc.replace(OwnershipParams(), vanished_share=share)
        owner = SingleArmMemory(seen=p_WB, foreign=p_WB[first_b], seen_colours=chromaticity(before.rgbs()))
        other = SingleArmMemory(mode=Mode.CHOOSE, delivery=Delivery(np.array([0.42, 0.28, 0.3]), carried))
        ownership = Ownership(layout, params, lambda context, memory, arm: after)
        ownership.delivery_look(None, {"left": owner, "right": other}, "right")
        own_now = ownership.track_own(owner, after)
        assert own_now[own_a].all() and not own_now[second_a].any()
        assert (not own_now[first_a].any()) if rolled_foreign else own_now[first_a].all()


def test_an_own_object_that_a_delivery_touches_stays_own():
    """A delivered object lying against an own one makes one segment, mostly foreign: the own
    object's points that have not moved stay own; a small piece of them goes with the segment."""
    from pydrake.perception import PointCloud

    rng = np.random.default_rng(2)
    own = rng.uniform([0.40, 0.20, 0.05], [0.45, 0.25, 0.10], (300, 3))
    delivered = rng.uniform([0.452, 0.20, 0.05], [0.55, 0.30, 0.10], (900, 3))  # touching it
    p = np.vstack([own, delivered])
    cloud = PointCloud(len(p))
    cloud.mutable_xyzs()[:] = p.T
    marked = np.r_[np.zeros(300, dtype=bool), np.ones(900, dtype=bool)]
    assert mostly_marked_objects(cloud, marked).all()  # without what is kept: all foreign
    kept = ~marked
    grown = mostly_marked_objects(cloud, marked, kept=kept, min_points=40)
    assert np.array_equal(grown, marked)
    sliver = kept & (p[:, 0] > 0.445)  # fewer than min_points: goes with the segment
    assert 0 < sliver.sum() < 40 and mostly_marked_objects(cloud, marked, kept=sliver, min_points=40).all()
    few = kept & (p[:, 0] > 0.435)  # at least min_points, but a small share of the segment: goes with it too
    assert few.sum() >= 40 and few.sum() < 0.1 * len(p)
    assert mostly_marked_objects(cloud, marked, kept=few, min_points=40).all()


def test_a_grasp_rolled_about_its_closing_axis_keeps_its_pads_and_failed_grasps_are_recognised():
    from pydrake.math import RigidTransform, RotationMatrix

    X = RigidTransform(RotationMatrix.MakeZRotation(0.3), [0.4, -0.2, 0.2])
    p_GC = np.array([0.0, 0.11, 0.0])
    Y = rolled(X, 0.3, p_GC)
    np.testing.assert_allclose(Y.multiply(p_GC), X.multiply(p_GC), atol=1e-12)  # the pads' centre stays
    np.testing.assert_allclose(Y.rotation().matrix()[:, 0], X.rotation().matrix()[:, 0], atol=1e-12)  # G_x too
    assert np.isclose(Y.rotation().matrix()[:, 1] @ X.rotation().matrix()[:, 1], np.cos(0.3))  # G_y tilts
    assert same_grasp(X, X) and same_grasp(X, X @ RigidTransform(RotationMatrix.MakeYRotation(np.pi), np.zeros(3)))
    assert not same_grasp(X, X @ RigidTransform(RotationMatrix.MakeYRotation(np.pi / 2), np.zeros(3)))
    assert not same_grasp(X, RigidTransform(X.rotation(), X.translation() + [0.05, 0, 0]))


def test_foreign_points_follow_a_delivered_object_and_take_in_its_hidden_rest():
    seen = np.array([[0.0, 0.0, 0.1], [0.3, 0.0, 0.1]])  # a delivered point and an own one
    foreign = seen[:1]
    now = np.array([[0.01, 0.0, 0.1],    # the delivered object, moved 1 cm
                    [0.04, 0.0, 0.1],    # first seen now, next to it: its hidden rest
                    [0.3, 0.0, 0.1],     # own
                    [0.3, 0.04, 0.12],   # first seen now, next to an own point only
                    [0.2, 0.2, 0.1]])    # first seen now, far from both
    np.testing.assert_array_equal(foreign_points(now, seen, foreign, 0.03, 0.05), [1, 1, 0, 0, 0])
    np.testing.assert_array_equal(foreign_points(now, None, foreign, 0.03, 0.05), [1, 0, 0, 0, 0])
    assert not foreign_points(now, seen, None, 0.03, 0.05).any()


def test_closed_on_object_rejects_empty_and_jammed_fingers():
    assert closed_on_object(np.array([0.05, 0.0]))
    assert not closed_on_object(np.array([0.001, 0.0]))  # closed on nothing
    assert not closed_on_object(np.array([WSG_OPEN + 0.003, 0.0]))  # never closed (a finger on a wall)


def test_joint_plan_summary_reads_a_benchmark_report():
    plan = lambda acc, jerk, dist: {"peak_acceleration": acc, "peak_jerk": jerk, "min_ee_distance_m": dist,
                                    "duration_s": 2.0}
    trial = lambda ok, contacts, plans: {"success": ok, "arm_contacts": contacts, "min_ee_distance_m": 0.3 + contacts,
                                         "details": {"joint_plans": plans, "max_tracking_error_m": {"left": 0.01}}}
    report = {"trials": [trial(True, 0, [plan([1.0, 3.0], [10.0, 5.0], 0.26)]),
                         trial(False, 1, [plan([2.0, 0.5], [40.0, 1.0], 0.25), plan([1.5, 1.0], [2.0, 2.0], 0.3)])]}
    summary = joint_plan_summary(report)
    assert summary["trials"] == 2 and summary["successes"] == 1 and summary["trials_with_arm_contact"] == 1
    assert summary["min_ee_distance_m"] == 0.3 and summary["planned_min_ee_distance_m"] == 0.25
    assert summary["peak_acceleration"] == {"median": 2.0, "max": 3.0}
    assert summary["peak_jerk"] == {"median": 10.0, "max": 40.0} and summary["joint_plans"] == 3
    with pytest.raises(ValueError, match="joint plans"):
        joint_plan_summary({"trials": []})


@pytest.mark.slow
def test_a_seeded_crossing_trial_succeeds_without_arm_contact():
    """All four objects cross into the other arm's bin, nothing is dropped, the arms never touch,
    and the executed grippers stay d apart up to how far the arms lag their commands."""
    from bimanual.evaluation.runner import run_trial

    result = run_trial("single", "crossing", SEED)
    notes = result.details
    assert result.success, (result.failure, notes.get("delivered"), notes.get("gave_up"))
    assert result.objects_delivered == result.objects_total == 4 and result.objects_dropped == 0
    assert result.arm_contacts == 0 and result.min_arm_distance_m > 0
    d = SingleParams().planning.d
    assert notes["planned_min_key_frame_distance_m"] >= d - 1e-6
    tracking = notes["max_tracking_error_m"]
    assert set(tracking) == {"left", "right"}
    assert result.min_ee_distance_m >= d - sum(tracking.values()), (result.min_ee_distance_m, tracking)
    assert result.plan_compute_s and result.grasp_compute_s
    assert set(result.idle_time_s) == {"left", "right"}
    # checked schedule: every joint move passed the whole-arm check, so both arms moved at once on
    # every one (the paper's swap, then the return), and none was refused
    params, plans = SingleParams(), notes["joint_plans"]
    assert notes["schedule"] == "checked" and notes["turn_moves"] == 0 and notes["checked_turns"] == 0
    assert [plan["kind"] for plan in plans] == ["carry", "return"] * 2
    for plan in plans:
        assert plan["together"] and set(plan["moving"]) == {"left", "right"} and not plan["rejected"]
        assert set(plan["modes"].values()) == {plan["kind"]}
        assert plan["predicted_min_arm_distance_m"] >= params.check.clearance
    # the prediction is what the monitor measured (within the arms' lag behind their commands)
    assert abs(notes["predicted_min_arm_distance_m"] - result.min_arm_distance_m) <= sum(tracking.values())


SHARED_SEED = 4  # a shared_bin seed whose first two deliveries (one per arm) come within SHARED_TIME_S


SHARED_TIME_S = 28.0


@pytest.mark.slow
def test_a_seeded_shared_bin_trial_delivers_with_both_arms_and_no_arm_contact():
    """shared_bin with no dead band: the right arm delivers first, the left arm picks meanwhile
    (it entered the source bin as the right carried out) and delivers next; nothing is dropped and
    the arms never touch. Cut at SHARED_TIME_S to keep the test short (the full trial takes ~2 min)."""
    from bimanual.evaluation.runner import run_trial

    result = run_trial("single", "shared_bin", SHARED_SEED, time_limit_s=SHARED_TIME_S)
    assert len(result.details["delivered"]) == 2, (result.details["delivered"], result.failure)
    assert result.objects_dropped == 0 and result.arm_contacts == 0 and result.min_arm_distance_m > 0.1
    plans = result.details["joint_plans"]
    kinds = [plan["kind"] for plan in plans]
    assert kinds[:3] == ["carry", "clear", "carry"], kinds  # right carries (left enters), right clears, left carries
    assert plans[0]["modes"]["right"] == "carry" and plans[2]["modes"]["left"] == "carry"
    assert result.details["planned_min_key_frame_distance_m"] >= SingleParams().planning.d - 1e-6

"""Design 3, single: one LeafSystem reads both arms, grippers and bins and drives both arms; the
geofence comes from the scenario; the joint plans keep the grippers >= d apart; an arm picks only
its own objects; a seeded crossing trial succeeds without an arm-arm contact."""

from __future__ import annotations

import dataclasses as dc

import numpy as np
import pytest

from bimanual.designs import check_design_can_do, get_design, input_sources
from bimanual.recursive_planner import abruptness
from bimanual.runner import build_trial
from bimanual.scenario import load_scenario
from bimanual.single_controller import (
    SingleController,
    SingleParams,
    closed_on_object,
    crossing_fence,
    layout_for,
    delivered_points,
    foreign_points,
    joint_plan_summary,
    joint_targets,
    near,
    next_joint_move,
    plan_joint,
)
from bimanual.trajectories import WSG_OPEN
from bimanual.station import make_station

SEED = 0  # a seed whose crossing trial succeeds (see the README for the 20-trial rate)


@pytest.fixture(scope="module")
def trial():
    return build_trial("single", "crossing", seed=0)


@pytest.fixture(scope="module")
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
    assert design.tasks == ("crossing", "shared_bin") and set(design.cannot) == {"handover"}
    trial.simulate(0.6)
    modes = {arm: m.mode for arm, m in trial.controllers.controller.memories(
        trial.controllers.controller.GetMyContextFromRoot(trial.simulator.get_context())).items()}
    assert set(modes) == {"left", "right"}
    assert all(mode in ("choose", "pick", "done") for mode in modes.values()), modes


def test_the_fence_is_the_plane_through_the_bin_centres_parallel_to_the_bases(station):
    station, scenario = station
    fence = layout_for(station, scenario, SingleParams()).fence
    np.testing.assert_allclose(fence.normal, [1, 0, 0], atol=1e-12)  # crossing: bins at x = 0.55
    assert fence.offset == pytest.approx(0.55)
    # derived, not hard-coded: a layout moved and turned gives the moved and turned plane
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # 90 deg about z
    shift = np.array([2.0, -1.0, 0.0])
    p = [R @ np.array(v) + shift for v in ([0, 0.3, 0], [0, -0.3, 0], [0.55, 0.28, 0.1], [0.55, -0.28, 0.1])]
    moved = crossing_fence(*p)
    np.testing.assert_allclose(moved.normal, R @ [1, 0, 0], atol=1e-12)
    assert moved.signed_distance(0.5 * (p[2] + p[3])) == pytest.approx(0.0)
    assert moved.signed_distance(p[0]) < 0 and moved.signed_distance(p[1]) < 0  # bases on the near side
    with pytest.raises(ValueError, match="coincide"):
        crossing_fence(p[0], p[0], p[2], p[3])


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
            assert len(plan.times) == 2**params.depth + 1
            assert np.all(plan.key_frame_distances() >= params.d - 1e-8)
            assert distance.min() >= params.d - 0.01  # linear interpolation dips by < 1 cm here
        else:
            assert len(plan.times) == 3
        if params.fenced and planner == "qcqp":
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
        ({far: "wait_carry", near: "wait_carry"}, near, "aside"),   # both grasped: far carries, near waits
        ({far: "wait_return", near: "aside"}, far, "clear"),       # far dropped first: it clears out
        ({far: "clear", near: "wait_return"}, near, "clear"),      # near dropped: it clears out too
    ]
    for modes, waiter, mode in cases:
        kind, moves = next_joint_move(modes, layout.order, "one_at_a_time", routes)
        assert moves.get(waiter, modes[waiter]) == mode, (modes, kind, moves)
        X_wait = joint_targets(layout, mode, "one_at_a_time")[waiter]
        assert _above_footprint(layout.source[waiter], X_wait.translation()), X_wait.translation()
        assert not _above_footprint(layout.source[waiter], layout.park[waiter].translation())  # not the park pose
    # the next moves: the holding arm carries while the other stays put; then both return to their bins
    assert next_joint_move({far: "clear", near: "aside"}, layout.order, "one_at_a_time", routes) == ("carry", {near: "carry"})
    assert next_joint_move({far: "clear", near: "clear"}, layout.order, "one_at_a_time", routes) == (
        "return", {far: "return", near: "return"})
    assert next_joint_move({far: "done", near: "done"}, layout.order, "one_at_a_time", routes) is None
    # the waiting pose keeps the grippers >= d from every drop-off spot of the other arm into that bin
    for waiter, mover in ((near, far), (far, near)):
        for X_drop in layout.drop_spots(mover):
            assert np.linalg.norm(X_drop.translation() - layout.wait[waiter].translation()) >= SingleParams().d


def test_shared_bin_is_attempted_with_one_layout_and_turns_in_the_shared_bin():
    """shared_bin: both arms clear bin_source into bin_destination; the layout is the same code as
    crossing's (the fence is design 1's plane between the bases, but nothing is fenced); one arm
    at a time works in each bin, and the other enters the source bin as the first carries out."""
    check_design_can_do(get_design("single"), "shared_bin")  # no longer refused
    scenario = load_scenario("shared_bin")
    layout = layout_for(make_station(scenario), scenario, SingleParams())
    far, near = layout.order
    routes = layout.routes()
    assert routes == {far: ("bin_source", "bin_destination"), near: ("bin_source", "bin_destination")}
    assert layout.shares(far) and layout.shares(near) and layout.owner("bin_source") is None
    np.testing.assert_allclose(layout.fence.normal, [0, -1, 0], atol=1e-12)  # toward the far (right) arm
    for arm in layout.order:  # each arm surveys, drops and waits on its own side; parks outside both bins
        for X in (layout.survey[arm], layout.drop[arm], layout.wait[arm], layout.park[arm]):
            assert layout.side(arm) * layout.fence.signed_distance(X.translation()) > 0
        assert _above_footprint(layout.source[arm], layout.wait[arm].translation())
        assert _above_footprint(layout.destination[arm], layout.drop[arm].translation())
        assert not any(_above_footprint(v, layout.park[arm].translation()) for v in (layout.source[arm], layout.destination[arm]))
    # far picks first; as it carries out, near returns into the source bin (pipelined), never both in one bin
    move = lambda modes: next_joint_move(modes, layout.order, "one_at_a_time", routes)  # noqa: E731
    assert move({far: "wait_carry", near: "clear"}) == ("carry", {far: "carry", near: "return"})
    assert move({far: "wait_return", near: "wait_carry"}) == ("clear", {far: "clear"})
    assert move({far: "clear", near: "wait_carry"}) == ("carry", {near: "carry", far: "return"})
    assert move({far: "clear", near: "clear"}) == ("return", {far: "return"})  # one arm at a time in the bin
    assert move({far: "done", near: "clear"}) == ("return", {near: "return"})


def test_bad_params_are_rejected():
    with pytest.raises(ValueError, match="planner"):
        SingleParams(planner="rrt")
    with pytest.raises(ValueError, match="schedule"):
        dc.replace(SingleParams(), schedule="sometimes")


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
    from bimanual.runner import run_trial

    result = run_trial("single", "crossing", SEED)
    notes = result.details
    assert result.success, (result.failure, notes.get("delivered"), notes.get("gave_up"))
    assert result.objects_delivered == result.objects_total == 4 and result.objects_dropped == 0
    assert result.arm_contacts == 0 and result.min_arm_distance_m > 0
    d = SingleParams().d
    assert notes["planned_min_key_frame_distance_m"] >= d - 1e-6
    tracking = notes["max_tracking_error_m"]
    assert set(tracking) == {"left", "right"}
    assert result.min_ee_distance_m >= d - sum(tracking.values()), (result.min_ee_distance_m, tracking)
    assert result.plan_compute_s and result.grasp_compute_s
    assert set(result.idle_time_s) == {"left", "right"}


SHARED_SEED = 4  # a shared_bin seed whose first two deliveries (one per arm) come within SHARED_TIME_S


SHARED_TIME_S = 28.0


@pytest.mark.slow
def test_a_seeded_shared_bin_trial_delivers_with_both_arms_and_no_arm_contact():
    """shared_bin with no dead band: the right arm delivers first, the left arm picks meanwhile
    (it entered the source bin as the right carried out) and delivers next; nothing is dropped and
    the arms never touch. Cut at SHARED_TIME_S to keep the test short (the full trial takes ~2 min)."""
    from bimanual.runner import run_trial

    result = run_trial("single", "shared_bin", SHARED_SEED, time_limit_s=SHARED_TIME_S)
    assert set(result.details["delivered"]) == {"object2_061_foam_brick", "object4_061_foam_brick"}, (
        result.details["delivered"], result.failure)
    assert result.objects_dropped == 0 and result.arm_contacts == 0 and result.min_arm_distance_m > 0.1
    kinds = [plan["kind"] for plan in result.details["joint_plans"]]
    assert kinds[:3] == ["carry", "clear", "carry"], kinds  # right carries (left enters), right clears, left carries
    assert result.details["planned_min_key_frame_distance_m"] >= SingleParams().d - 1e-6

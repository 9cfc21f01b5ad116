"""The shared bin-picking skill on scripted scenes: picking order in a pile, retries with a different
grasp, giving up with a reason, a pause between fruitless searches, and the decision trace."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform

from bimanual.skills.bin_picking import (BinPicker, PickingParams, PickState, closed_on_object, covered,
                                         free_first, same_grasp, seen_whole)
from bimanual.skills.controller import RegionView
from bimanual.skills.grasping import _overlaps_in_G, fingers_straddle, open_gripper
from bimanual.skills.perception import segment_objects, subset
from bimanual.station.geometry import Box
from bimanual.station.scenario import Region
from bimanual.skills.segmentation import CreaseCut
from bimanual.skills.trajectories import WSG_OPEN
from tests.test_grasping import _concatenate, box_surface_cloud

ANYWHERE = lambda X, q, X_now: X  # noqa: E731  (a reach check every candidate passes)
NOWHERE = lambda X, q, X_now: None  # noqa: E731


def pile() -> list:
    """Three boxes: A on the floor, B lying on A, C on the floor beside them (lower than B)."""
    a = box_surface_cloud([0.10, 0.06, 0.05], RigidTransform([0.0, 0.0, 0.025]))
    b = box_surface_cloud([0.08, 0.05, 0.04], RigidTransform([0.0, 0.0, 0.075]))
    c = box_surface_cloud([0.06, 0.05, 0.06], RigidTransform([0.0, 0.2, 0.03]))
    return [a, b, c]


def picker(reach=ANYWHERE, **params) -> BinPicker:
    return BinPicker("left", PickingParams(**params), np.random.default_rng(0), reach)


def test_the_top_of_a_pile_goes_first_and_a_covered_object_last():
    a, b, c = pile()
    assert covered([a, b, c], 0.01) == [True, False, False]
    order = free_first([a, c, b], 0.01)
    assert [o.size() for o in order] == [b.size(), c.size(), a.size()]  # B (on top), C, then A under B
    nearer = free_first([a, c, b], 0.01, prefer=lambda o: 0.0 if o.size() == c.size() else 1.0)
    assert nearer[0].size() == c.size()  # the design's preference comes before height


def test_a_reachable_grasp_is_chosen_on_the_free_object_and_traced():
    cloud = _concatenate(pile())
    p = picker(creases=CreaseCut())
    choice = p.choose(cloud, None, np.zeros(7), RigidTransform(), 1.0, PickState())
    assert choice.X_WG is not None and choice.why == "" and choice.state.searches == 0
    assert choice.target.xyzs()[2].max() == pytest.approx(0.095, abs=1e-6)  # B's top
    (decision,) = p.trace_records()
    # B lies on A: the crease where they meet tells them apart; C stands apart
    assert decision["outcome"] == "grasp" and decision["objects"] == 3 and decision["grasp_at"] is not None
    by_gaps = picker()
    by_gaps.choose(cloud, None, np.zeros(7), RigidTransform(), 1.0, PickState())
    assert by_gaps.trace_records()[0]["objects"] == 2  # by gaps alone, A and B are one object


def test_after_a_failed_grip_the_next_grasp_differs():
    cloud = box_surface_cloud([0.06, 0.05, 0.06], RigidTransform([0.0, 0.0, 0.03]))
    p = picker()
    first = p.choose(cloud, None, np.zeros(7), RigidTransform(), 1.0, PickState())
    state, attempts, gave_up = p.failed_grasp(first.state, first.X_WG, first.X_WG.translation(), t=3.0)
    assert (attempts, gave_up) == (1, False)
    assert p.trace_records()[-1]["t"] == 3.0  # the grip's own time, not the search's (1.0)
    second = p.choose(cloud, None, np.zeros(7), RigidTransform(), 2.0, state)
    assert second.X_WG is not None and not same_grasp(second.X_WG, first.X_WG)


def test_a_grasp_the_design_executed_rolled_is_not_chosen_again_after_its_grip_failed():
    """A design's reach check may execute a candidate rolled about its closing axis (the pads on the
    same points, the gripper body elsewhere): after that grip fails, the candidate itself counts as
    the failed grasp and the next search chooses another."""
    from bimanual.skills.bin_picking import rolled

    cloud = box_surface_cloud([0.06, 0.05, 0.06], RigidTransform([0.0, 0.0, 0.03]))
    p_GC = open_gripper().pad_center_G
    p = picker(reach=lambda X, q, X_now: rolled(X, 0.4, p_GC))
    first = p.choose(cloud, None, np.zeros(7), RigidTransform(), 1.0, PickState())
    state, _, _ = p.failed_grasp(first.state, first.X_WG, first.X_WG.multiply(p_GC), t=3.0)
    second = p.choose(cloud, None, np.zeros(7), RigidTransform(), 2.0, state)
    assert not same_grasp(second.X_WG, first.X_WG, p_GC=p_GC)
    assert same_grasp(first.X_WG, rolled(first.X_WG, -0.4, p_GC), p_GC=p_GC)
    assert not same_grasp(first.X_WG, rolled(first.X_WG, -0.4, p_GC))  # the bodies lie 4 cm apart


def test_a_spot_is_given_up_after_max_attempts_and_then_nothing_is_left():
    cloud = box_surface_cloud([0.06, 0.05, 0.06], RigidTransform([0.0, 0.0, 0.03]))
    p = picker(max_attempts=2)
    state, spot = PickState(), np.array([0.0, 0.0, 0.03])
    for attempt in (1, 2):
        state, attempts, gave_up = p.failed_grasp(state, RigidTransform(spot), spot, t=float(attempt))
        assert attempts == attempt and gave_up == (attempt == 2)
    assert [(d["t"], d["outcome"], d["tried"][0][1]) for d in p.trace_records()] == \
        [(1.0, "grip failed", "attempt 1 near this spot"), (2.0, "spot given up", "attempt 2 near this spot")]
    assert len(state.given_up) == 1 and not p.takeable(cloud, state).any()
    choice = p.choose(cloud, None, np.zeros(7), RigidTransform(), 1.0, state)
    assert choice.nothing_left and "but the 1 it gave up on" in choice.why


def test_fruitless_searches_pause_and_give_up_with_a_reason():
    cloud = box_surface_cloud([0.06, 0.05, 0.06], RigidTransform([0.0, 0.0, 0.03]))
    p = picker(reach=NOWHERE, max_grasp_searches=3, search_pause_s=0.5)
    state, t, searches_run, outcomes = PickState(), 0.0, 0, []
    while t < 10.0:  # called every control step, as a controller's activity does
        choice = p.choose(cloud, None, np.zeros(7), RigidTransform(), t, state)
        state = choice.state
        searches_run += not choice.waiting
        outcomes.append(choice)
        if choice.gave_up:
            break
        t = round(t + 0.05, 3)
    assert choice.gave_up == 1 and choice.why == "none of the 5 cheapest grasps is reachable"
    assert searches_run == 3 and t == pytest.approx(1.0)  # three searches, 0.5 s apart: never every step
    assert [d["outcome"] for d in p.trace_records()] == ["no grasp", "no grasp", "gave up"]
    assert sum(o.waiting for o in outcomes) == len(outcomes) - 3
    # the object it gave up on is no longer its to take: the next search finds nothing left
    later = p.choose(cloud, None, np.zeros(7), RigidTransform(), t + 1.0, choice.state)
    assert later.nothing_left and "but the" in later.why


def test_searches_per_simulated_second_are_bounded():
    """However long nothing is found, a search runs at most every ``search_pause_s``."""
    cloud = box_surface_cloud([0.06, 0.05, 0.06], RigidTransform([0.0, 0.0, 0.03]))
    p = picker(reach=NOWHERE, max_grasp_searches=1000, search_pause_s=0.5, num_candidates=10)
    state = PickState()
    for k in range(200):  # 10 s of 0.05 s steps
        state = p.choose(cloud, None, np.zeros(7), RigidTransform(), 0.05 * k, state).state
    assert len(p.trace) <= 10.0 / 0.5 + 1


def test_only_the_arms_own_points_are_taken():
    a, b, c = pile()
    cloud = _concatenate([a, c])
    own = cloud.xyzs()[1] > 0.1  # only C's side
    choice = picker().choose(cloud, own, np.zeros(7), RigidTransform(), 0.0, PickState())
    assert choice.target.xyzs()[1].min() > 0.1
    assert len(segment_objects(cloud)) == 2


def test_closed_on_object_rejects_empty_and_jammed_fingers():
    assert closed_on_object(np.array([0.05, 0.0]))
    assert not closed_on_object(np.array([0.001, 0.0]))  # closed on nothing
    assert not closed_on_object(np.array([WSG_OPEN + 0.003, 0.0]))  # never closed (a finger on a wall)


def test_a_box_rising_above_the_bin_walls_is_grasped_below_its_top_only_when_seen_whole():
    # A box 25 cm tall stands in a bin whose region ends at its walls' height, 20.5 cm. Cut there,
    # its top is unseen and the grasp goes 2 cm below the cut: the palm lands inside the box.
    # Seen whole (``seen_whole``), the grasp holds the box below its real top, the palm above it.
    size = np.array([0.06, 0.16, 0.25])
    box = Box(RigidTransform([0.0, 0.0, 0.5 * size[2]]), size)
    cloud = box_surface_cloud(size, box.X_WB, spacing=0.004)
    view = RegionView("bin", Region(center=[0.0, 0.0, 0.11], size=[0.39, 0.53, 0.19]), RigidTransform())
    tall = seen_whole(view, PickingParams().headroom)
    assert tall.region.size[2] == pytest.approx(0.29) and tall.region.center[2] - 0.5 * tall.region.size[2] == pytest.approx(0.015)
    grasps = {}
    for name, v in (("cut", view), ("whole", tall)):
        top = v.region.center[2] + 0.5 * v.region.size[2]
        seen = subset(cloud, cloud.xyzs()[2] <= top)
        choice = picker().choose(seen, None, np.zeros(7), RigidTransform(), 1.0, PickState())
        grasps[name] = choice.X_WG
    gripper = open_gripper()
    assert _overlaps_in_G(grasps["cut"], gripper.boxes_G, box).any()  # the palm or a finger inside the box
    assert not _overlaps_in_G(grasps["whole"], gripper.boxes_G, box).any()
    assert fingers_straddle(grasps["whole"], Box(box.X_WB, size - 0.006), open_gripper())


def test_a_slipping_grip_is_told_and_a_put_down_counts_as_a_failed_grasp():
    from bimanual.skills.grip_watch import Grip, GripWatchParams, slipping

    grip, params = Grip(0.084), GripWatchParams(closing_tolerance=0.004)
    assert slipping(grip, np.array([0.0835, 0.0]), params) == "" and slipping(None, np.array([0.0, 0.0])) == ""
    assert "closed 6 mm beyond the grip" in slipping(grip, np.array([0.078, -0.01]), params)
    assert "closed on nothing" in slipping(grip, np.array([0.001, -0.1]), params)
    p, spot = picker(), np.array([0.0, 0.0, 0.03])
    state, attempts, gave_up = p.failed_grasp(PickState(), RigidTransform(spot), spot, 4.0, put_down="it slips")
    assert (attempts, gave_up) == (1, False) and len(state.failed_grasps) == 1
    (decision,) = p.trace_records()
    assert decision["outcome"] == "put down" and decision["tried"][0][1] == "attempt 1 near this spot; put down: it slips"


def test_the_trace_records_a_carry_s_end_with_how_far_the_fingers_closed_since_the_grip():
    p, spot = picker(), np.array([0.5, 0.1, 0.06])
    p.carried(PickState(), RigidTransform(spot), spot, 20.0, 0.0600, 0.0588, held=True)
    p.carried(PickState(), RigidTransform(spot), spot, 30.0, 0.0600, 0.001, held=False)
    held, empty = p.trace_records()
    assert held["outcome"] == "carried" and held["tried"][0] == ((0.5, 0.1, 0.06), "the fingers closed 1.2 mm beyond the grip (0.0600 to 0.0588 m)")
    assert empty["outcome"] == "arrived empty" and "closed 59.0 mm" in empty["tried"][0][1]
    assert held["t"] == 20.0 and held["grasp_at"] == (0.5, 0.1, 0.06)


def test_a_costly_grasp_waits_for_the_other_objects_and_is_taken_only_on_the_last_search(monkeypatch):
    """Grasps above ``max_cost`` (off the centre of mass, few points between the pads) drop objects
    in the carry: the search goes on to another object with a cheaper grasp, and takes a costly
    one only on its last search, when no object tried has a cheaper one. The scene's boxes are
    clean, so their grasps cost nearly nothing; the top box's are made to cost 2 more here."""
    import dataclasses as dc

    import bimanual.skills.bin_picking as bin_picking

    select = bin_picking.select_grasp

    def costlier_on_top(cloud, *args, target=None, **kwargs):
        grasp = select(cloud, *args, target=target, **kwargs)
        extra = 2.0 if target.xyzs()[2].max() > 0.09 else 0.0
        return dc.replace(grasp, cost=grasp.cost + extra, candidate_costs=grasp.candidate_costs + extra)

    monkeypatch.setattr(bin_picking, "select_grasp", costlier_on_top)
    cloud = _concatenate(pile())
    p = picker(creases=CreaseCut(), max_cost=1.0)
    choice = p.choose(cloud, None, np.zeros(7), RigidTransform(), 1.0, PickState())
    assert choice.X_WG is not None and choice.target.xyzs()[2].max() < 0.09  # not the top box
    (decision,) = p.trace_records()
    assert decision["tried"][0][1] == "its cheapest reachable grasp costs 2.00, above 1.0" and decision["cost"] < 1.0
    p, state = picker(creases=CreaseCut(), max_cost=-1.0, max_grasp_searches=3), PickState()
    for search in (1, 2):  # every grasp costs too much: fruitless searches, more candidates each
        choice = p.choose(cloud, None, np.zeros(7), RigidTransform(), float(search), state)
        state = choice.state
        assert choice.X_WG is None and choice.gave_up == 0 and state.searches == search and "above -1.0" in choice.why
    last = p.choose(cloud, None, np.zeros(7), RigidTransform(), 3.0, state)
    assert last.X_WG is not None and last.state.searches == 0 and last.target.xyzs()[2].max() < 0.09
    assert any("taken: the last search" in why for _, why in p.trace_records()[-1]["tried"])


def test_grips_failing_at_one_spot_after_another_give_the_object_up():
    """Failed grips on one long object, each at a spot of its own (no spot reaches ``max_attempts``),
    add up to ``max_object_attempts`` on the object chosen last: then the whole object is given up."""
    cloud = box_surface_cloud([0.30, 0.05, 0.06], RigidTransform([0.0, 0.0, 0.03]))
    p = picker(max_attempts=3, max_object_attempts=4)
    state = p.choose(cloud, None, np.zeros(7), RigidTransform(), 0.0, PickState()).state
    for k, x in enumerate((-0.12, -0.04, 0.04, 0.12)):
        spot = np.array([x, 0.0, 0.03])
        state, attempts, gave_up = p.failed_grasp(state, RigidTransform(spot), spot, t=1.0 + k)
        assert attempts == 1 and gave_up == (k == 3)
        assert p.takeable(cloud, state).any() == (k < 3)
    assert [d["outcome"] for d in p.trace_records()[1:]] == ["grip failed"] * 3 + ["object given up"]
    assert p.trace_records()[-1]["tried"][0][1] == "attempt 1 near this spot, 4 on its object"
    # grips that failed elsewhere (not near the object chosen) do not count toward it
    other = p.choose(cloud, None, np.zeros(7), RigidTransform(), 0.0, PickState()).state
    for k in range(5):
        far = np.array([0.0, 0.3 + 0.1 * k, 0.03])
        other, _, gave_up = p.failed_grasp(other, RigidTransform(far), far, t=10.0 + k)
        assert not gave_up
    assert p.takeable(cloud, other).all()


def test_an_objects_failed_grips_still_count_after_one_of_its_spots_is_given_up():
    """The next choice's target lacks the points near a given-up spot; the grips that failed
    there still count toward the object."""
    cloud = box_surface_cloud([0.30, 0.05, 0.06], RigidTransform([0.0, 0.0, 0.03]))
    p = picker(max_attempts=2, max_object_attempts=4)
    state = p.choose(cloud, None, np.zeros(7), RigidTransform(), 0.0, PickState()).state
    end = np.array([-0.12, 0.0, 0.03])
    for k in range(2):
        state, _, gave_up = p.failed_grasp(state, RigidTransform(end), end, t=1.0 + k)
    assert gave_up and p.trace_records()[-1]["outcome"] == "spot given up"
    choice = p.choose(cloud, None, np.zeros(7), RigidTransform(), 3.0, state)
    assert choice.target.xyzs()[0].min() > end[0] + 0.04  # the given-up end is no longer in it
    state = choice.state
    for k, x in enumerate((0.0, 0.12)):
        spot = np.array([x, 0.0, 0.03])
        state, _, gave_up = p.failed_grasp(state, RigidTransform(spot), spot, t=4.0 + k)
        assert gave_up == (k == 1)
    assert p.trace_records()[-1]["outcome"] == "object given up" and not p.takeable(cloud, state).any()


def test_the_last_search_takes_an_earlier_searchs_costly_grasp_if_it_still_holds(monkeypatch):
    """A grasp above ``max_cost`` found by a fruitless search is remembered: the last search, whose
    own sampling finds nothing, takes it if it is still collision-free in the new cloud."""
    from bimanual.skills import bin_picking
    from bimanual.skills.grasping import NO_ROOM, GraspResult

    cloud = box_surface_cloud([0.06, 0.05, 0.06], RigidTransform([0.0, 0.0, 0.03]))
    p = picker(max_cost=0.0, max_grasp_searches=2)
    first = p.choose(cloud, None, np.zeros(7), RigidTransform(), 0.0, PickState())
    assert first.X_WG is None and first.state.costly is not None and first.state.searches == 1
    monkeypatch.setattr(bin_picking, "select_grasp", lambda *args, **kwargs: GraspResult.none(NO_ROOM))
    last = p.choose(cloud, None, np.zeros(7), RigidTransform(), 1.0, first.state)
    assert last.X_WG is not None and last.state.costly is None and last.state.searches == 0
    assert same_grasp(last.X_WG, first.state.costly.X_WG)
    assert "an earlier search's grasp" in p.trace_records()[-1]["tried"][-1][1]
    # a box now standing where the remembered gripper would go: the grasp no longer holds
    X_WG = first.state.costly.X_WG
    blocker = box_surface_cloud([0.03, 0.03, 0.03], RigidTransform(X_WG.translation() + [0.0, 0.0, 0.02]))
    blocked = p.choose(_concatenate([cloud, blocker]), None, np.zeros(7), RigidTransform(), 2.0, first.state)
    assert blocked.X_WG is None and blocked.gave_up

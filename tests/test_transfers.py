"""Carries and drops by object and phase (``evaluation.transfers``) on scripted monitor logs."""

import numpy as np
import pytest

from bimanual.evaluation.monitors import TrialLog
from bimanual.evaluation.transfers import transfers
from bimanual.evaluation.tasks import get_task

DT = 0.05


@pytest.fixture(scope="session")
def spawn():
    return get_task("shared_bin").spawn(0)


def _centre(spawn, region: str, dz: float = 0.0) -> np.ndarray:
    return spawn.X_WR[region].multiply(np.asarray(spawn.scenario.regions[region].center, float)) + [0, 0, dz]


def scripted_log(spawn, paths: dict[str, list[tuple[np.ndarray, bool]]]) -> TrialLog:
    """A log in which each named object follows its path of (position, held by the left arm) samples;
    the others stay where they started."""
    names = list(spawn.object_poses)
    steps = max(len(p) for p in paths.values())
    log = TrialLog(arms=("left", "right"), objects=tuple(names))
    for k in range(steps):
        p, held = [], []
        for name in names:
            path = paths.get(name, [(spawn.object_poses[name].translation(), False)])
            p_WO, holding = path[min(k, len(path) - 1)]
            p.append(p_WO)
            held.append([holding, False])
        log.times.append(k * DT)
        log.p_WO.append(np.array(p))
        log.gripper_contact.append(np.array(held))
        log.floor_contact.append(np.zeros(len(names), dtype=bool))
        log.opening.append(np.zeros(2))
        log.p_WG.append(np.zeros((2, 3)))
    return log


def test_a_delivery_a_carry_drop_a_bounce_and_a_push(spawn):
    a, b, c, d = list(spawn.object_poses)[:4]
    start = {n: spawn.object_poses[n].translation() for n in (a, b, c, d)}
    up = _centre(spawn, "bin_source", 0.3)
    over_destination = _centre(spawn, "bin_destination", 0.3)
    floor = np.array([0.0, 0.9, 0.05])  # between the bins, outside both
    log = scripted_log(spawn, {
        a: [(start[a], True), (up, True), (over_destination, True), (_centre(spawn, "bin_destination"), False)],
        b: [(start[b], True), (up, True), ((up + over_destination) / 2 + [0, 0.5, 0], False), (floor, False)],
        c: [(start[c], True), (up, True), (over_destination, True), (over_destination, False), (floor, False)],
        d: [(start[d], False), (floor, False)],
    })
    moved = transfers(spawn, log)
    assert moved.carried == 3
    assert [(drop.object_name, drop.phase, drop.arm) for drop in moved.drops] == [
        (b, "carry", "left"), (c, "release", "left"), (d, "pushed", "")]
    assert moved.by_phase() == {"carry": 1, "release": 1, "pushed": 1}


def test_a_slip_back_into_the_source_bin_is_no_drop(spawn):
    a = next(iter(spawn.object_poses))
    start = spawn.object_poses[a].translation()
    log = scripted_log(spawn, {a: [(start, True), (_centre(spawn, "bin_source", 0.3), True),
                                   (_centre(spawn, "bin_source", 0.25), False), (start, False)]})
    moved = transfers(spawn, log)
    assert moved.carried == 1 and moved.drops == ()


def test_a_put_down_then_a_carry_drop_counts_one_drop(spawn):
    """An object put back in its bin and dropped in a later carry is one drop, in the carry."""
    a = next(iter(spawn.object_poses))
    start = spawn.object_poses[a].translation()
    up = _centre(spawn, "bin_source", 0.3)
    floor = np.array([0.0, 0.9, 0.05])
    put_down = [(start, False)] * 20  # the arm opens, backs off and looks again: a second or more
    log = scripted_log(spawn, {a: [(start, True), (up, True), *put_down,
                                   (start, True), (up, True), (floor + [0, 0, 0.4], False), (floor, False)]})
    moved = transfers(spawn, log)
    assert moved.carried == 2
    assert [(drop.phase, drop.arm) for drop in moved.drops] == [("carry", "left")]


def test_a_grip_that_chatters_at_the_bin_top_is_one_carry_and_no_drop(spawn):
    """Contact lost for one sample above the source bin and back is the same hold."""
    a = next(iter(spawn.object_poses))
    start = spawn.object_poses[a].translation()
    up = _centre(spawn, "bin_source", 0.3)
    over_destination = _centre(spawn, "bin_destination", 0.3)
    chatter = [(up, True), (up, False)] * 3
    log = scripted_log(spawn, {a: [(start, True), *chatter, (up, True), (over_destination, True),
                                   (_centre(spawn, "bin_destination"), False)]})
    moved = transfers(spawn, log)
    assert moved.carried == 1 and moved.drops == ()


def test_an_object_pushed_out_of_a_bin_after_its_carry_is_a_pushed_drop(spawn):
    """Delivered, then knocked out of the destination by a later grip: one drop, ``pushed``."""
    a = next(iter(spawn.object_poses))
    start = spawn.object_poses[a].translation()
    up = _centre(spawn, "bin_source", 0.3)
    over_destination = _centre(spawn, "bin_destination", 0.3)
    landed = _centre(spawn, "bin_destination")
    floor = np.array([0.0, 0.9, 0.05])
    log = scripted_log(spawn, {a: [(start, True), (up, True), (over_destination, True), *[(landed, False)] * 10,
                                   (landed, True), (landed, False), (floor, False)]})
    moved = transfers(spawn, log)
    assert moved.carried == 1
    assert [(drop.object_name, drop.phase) for drop in moved.drops] == [(a, "pushed")]

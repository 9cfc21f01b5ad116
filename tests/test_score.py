"""``tasks.score`` on scripted logs: what counts as dropped."""

import numpy as np
import pytest

from bimanual.evaluation.monitors import TrialLog
from bimanual.evaluation.tasks import get_task, score


@pytest.fixture(scope="module")
def spawn():
    return get_task("shared_bin").spawn(0)


def lifted_log(spawn, held_at_end: bool) -> TrialLog:
    """One object lifted out of its bin to 1 m above the table, where the log ends.

    Args:
        spawn: The trial's scene.
        held_at_end: Whether the left gripper still touches the object at the last sample.

    Returns:
        The log (20 samples).
    """
    name = next(iter(spawn.destinations))
    p_start = spawn.object_poses[name].translation()
    log = TrialLog(arms=("left", "right"), objects=(name,))
    for k in range(20):
        lifted = k >= 10
        log.times.append(0.05 * k)
        log.p_WO.append(np.array([p_start + [0.0, 0.0, 1.0] if lifted else p_start]))
        log.gripper_contact.append(np.array([[lifted and (held_at_end or k < 19), False]]))
        log.floor_contact.append(np.array([False]))
        log.opening.append(np.array([0.03, 0.1]))
        log.p_WG.append(np.zeros((2, 3)))
    return log


def test_an_object_that_ends_in_no_bin_and_no_gripper_is_dropped(spawn):
    outcome = score(spawn, lifted_log(spawn, held_at_end=False), timed_out=True)
    assert outcome.failure == "dropped" and len(outcome.dropped) == 1


def test_an_object_still_held_at_the_time_limit_is_a_timeout_not_a_drop(spawn):
    outcome = score(spawn, lifted_log(spawn, held_at_end=True), timed_out=True)
    assert outcome.failure == "timeout" and outcome.dropped == []

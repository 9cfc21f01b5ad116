"""The hand-over task's strict success check (``tasks.handover_outcome``) on scripted logs."""

import numpy as np
import pytest

from bimanual.evaluation.monitors import TrialLog
from bimanual.evaluation.tasks import get_task, handover_outcome
from bimanual.skills.trajectories import WSG_OPEN

DT = 0.05


@pytest.fixture(scope="session")
def spawn():
    return get_task("handover").spawn(0)


def _centre(spawn, region: str) -> np.ndarray:
    return spawn.X_WR[region].multiply(np.asarray(spawn.scenario.regions[region].center, float))


def scripted_log(spawn, grip: float, released: float) -> TrialLog:
    """A hand-over as the monitor would record it: the giver (left) lifts the object to the zone
    holding it at ``grip``, both hold it, the giver's fingers go to ``released`` while the
    receiver (right) holds it alone in the air, and the receiver puts it in its bin.

    Returns:
        The log (one object, 10 samples per phase).
    """
    name = next(iter(spawn.destinations))
    p_start = spawn.object_poses[name].translation()
    p_zone, p_bin = _centre(spawn, "handover_zone"), _centre(spawn, spawn.destinations[name])
    #          object at   giver  receiver  giver's opening
    phases = [(p_start,    False, False, WSG_OPEN),
              (p_zone,     True,  False, grip),
              (p_zone,     True,  True,  grip),
              (p_zone,     False, True,  released),
              (p_bin,      False, False, released)]
    log = TrialLog(arms=("left", "right"), objects=(name,))
    for k, (p_WO, giver, receiver, opening) in enumerate(phases):
        for j in range(10):
            log.times.append((10 * k + j) * DT)
            log.p_WO.append(np.array([p_WO]))
            log.gripper_contact.append(np.array([[giver, receiver]]))
            log.floor_contact.append(np.array([False]))
            log.opening.append(np.array([opening, 0.04]))
            log.p_WG.append(np.zeros((2, 3)))
    return log


@pytest.mark.parametrize("grip", [0.03, 0.098])  # 0.098: a soup can held lengthwise, nearly as wide as the gripper
def test_a_handover_counts_once_the_giver_is_open_and_clear(spawn, grip):
    assert handover_outcome(spawn, scripted_log(spawn, grip, released=WSG_OPEN - 0.001)) is None


@pytest.mark.parametrize("grip", [0.03, 0.098])
def test_fingers_that_never_opened_are_not_a_handover(spawn, grip):
    assert handover_outcome(spawn, scripted_log(spawn, grip, released=grip)) is not None

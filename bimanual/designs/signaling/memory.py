"""What one arm remembers between control steps: ``HandoverMemory``, kept in the controller's Context."""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.math import RigidTransform

from bimanual.designs.signaling.modes import GiverMode, ReceiverMode
from bimanual.skills.bin_picking import PickState
from bimanual.skills.controller import ArmMemory


@dc.dataclass(frozen=True)
class HandoverChoice:
    """The RECEIVER's chosen grasp.

    Attributes:
        X_WG: The grasp pose (as chosen or finger-swapped, whichever needs less joint travel).
        touching: The finger opening at which its pads touch the width seen between them (m).
        widest: The widest opening at which the closed fingers may stop (m; inf: the width was not seen).
        q_pre: The joints at its pre-grasp (inverse kinematics).
    """

    X_WG: RigidTransform
    touching: float
    widest: float
    q_pre: np.ndarray


@dc.dataclass
class HandoverMemory(ArmMemory):
    """One arm's state machine state, in both roles (kept in the controller's Context).

    Attributes:
        mode: Its mode (a ``GiverMode`` or a ``ReceiverMode``: the mode says the role).
        transfers: Hand-overs it has finished, in either role.
        searches: The RECEIVER's grasp searches in a row that found nothing.
        picking: What the GIVER's bin picking remembers (its searches, failed grasps).
        grasp_X_WG: The GIVER's current bin grasp.
        pick_attempts: The GIVER's grasps that closed on nothing.
        receive_attempts: The RECEIVER's grasp attempts at this hand-over.
        next_look: The GIVER looks at its bin again at this time (s).
        last_centroid: The bin points' centroid at its last look (None: no look yet).
        still_since: When it began waiting for its bin to be still (s; None: not waiting).
        next_search: The RECEIVER searches for a grasp again at this time (s).
        receive: The RECEIVER's grasp at this attempt.
    """

    mode: GiverMode | ReceiverMode = GiverMode.SETTLE
    transfers: int = 0
    searches: int = 0
    picking: PickState = PickState()
    grasp_X_WG: RigidTransform | None = None
    pick_attempts: int = 0
    receive_attempts: int = 0
    next_look: float = 0.0
    last_centroid: np.ndarray | None = None
    still_since: float | None = None
    next_search: float = 0.0
    receive: HandoverChoice | None = None

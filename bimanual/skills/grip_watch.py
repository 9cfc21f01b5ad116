"""Watching a grip while the object is lifted and held: is it slipping out?

Fingers that hold an object stop at its width. When the object turns or slides between the pads
the fingers close further, and when it is gone they close completely. ``slipping`` compares the
measured opening with the opening at the end of the close (``Grip``) and gives the reason when it
has closed by more than ``closing_tolerance`` or no longer holds anything: the design then puts the
object down where it took it instead of carrying on with a grip that is failing.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np

from bimanual.skills.controller import holds_object


@dc.dataclass(frozen=True)
class GripWatchParams:
    """When a grip counts as slipping.

    Attributes:
        closing_tolerance: The fingers may close this far (m) beyond their opening at the grip
            (the pads settling into the object, the lift's jolt) before it counts as a slip.
    """

    closing_tolerance: float = 0.004


@dc.dataclass(frozen=True)
class Grip:
    """The grip being watched: the finger opening (m) when the close ended."""

    opening: float


def slipping(grip: Grip | None, wsg_state: np.ndarray, params: GripWatchParams = GripWatchParams()) -> str:
    """Returns why the grip is slipping ("" if it holds as it did).

    Args:
        grip: The grip watched (None: nothing to watch).
        wsg_state: [opening, rate] of the gripper now.
        params: The watch's settings.
    """
    if grip is None:
        return ""
    opening = float(wsg_state[0])
    if not holds_object(wsg_state):
        return f"the fingers closed on nothing (opening {opening:.3f} m, {grip.opening:.3f} m at the grip)"
    if opening < grip.opening - params.closing_tolerance:
        return f"the fingers closed {1000 * (grip.opening - opening):.0f} mm beyond the grip ({grip.opening:.3f} to {opening:.3f} m)"
    return ""

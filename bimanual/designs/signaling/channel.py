"""The channel between the two signaling controllers: two binary signals each way, nothing else.

``in_position`` is up while the GIVER stands at the hand-over pose offering the object, and
until it has opened and backed away; ``grasped`` is up while the RECEIVER's fingers hold the
object, until it starts carrying it away. Each controller's outputs feed the other's
``peer_`` inputs of the same name.
"""

from __future__ import annotations

from collections.abc import Callable
from enum import Enum

from pydrake.systems.framework import BasicVector, Context, DiagramBuilder, LeafSystem

from bimanual.designs.signaling.modes import GiverMode, ReceiverMode

CHANNEL = (("in_position", "peer_in_position"), ("grasped", "peer_grasped"))
"""(output, input) pairs: each controller's output feeds the other's input of that name."""

RAISED_IN = {
    "in_position": (GiverMode.OFFER, GiverMode.RELEASE),
    "grasped": (ReceiverMode.HOLDING,),
}
"""The modes in which each signal is up (1); in every other mode it is 0."""


def signal(mode: Enum, output: str) -> float:
    """Returns the value of a channel output (0 or 1) in a mode."""
    return float(mode in RAISED_IN[output])


def declare_channel(system: LeafSystem, mode_of: Callable[[Context], Enum]) -> None:
    """Declares a controller's two peer inputs and its two outputs.

    The outputs depend on the controller's state alone (no direct feedthrough), so the two
    controllers' channel forms no algebraic loop.

    Args:
        system: The controller.
        mode_of: Returns its mode in a context.
    """
    for _, peer_input in CHANNEL:
        system.DeclareVectorInputPort(peer_input, 1)
    state_only = {system.all_state_ticket()}
    for output, _ in CHANNEL:
        def calc(context: Context, out: BasicVector, output: str = output) -> None:
            out.SetAtIndex(0, signal(mode_of(context), output))
        system.DeclareVectorOutputPort(output, 1, calc, prerequisites_of_calc=state_only)


def peer_signal(system: LeafSystem, context: Context, peer_input: str) -> bool:
    """Reads one of the other controller's signals."""
    return bool(system.GetInputPort(peer_input).Eval(context)[0] > 0.5)


def connect_channel(builder: DiagramBuilder, a: LeafSystem, b: LeafSystem) -> None:
    """Connects two controllers' channels, each output to the other's input."""
    for sender, listener in ((a, b), (b, a)):
        for output, peer_input in CHANNEL:
            builder.Connect(sender.GetOutputPort(output), listener.GetInputPort(peer_input))

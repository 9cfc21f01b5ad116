"""Each arm's own transitions: the table the single controller runs for either arm.

An arm picks on its own (``choose -> pick -> lift``), then waits holding its object (``wait_carry``);
after its carry it releases and waits at the drop-off (``wait_return``). The moves out of the
waiting modes are joint (``scheduler``). A grasp that closes on nothing, or whose object slips out
in the lift, is retried from a fresh look (``recover``); a search that finds no grasp is repeated
after a pause, up to ``max_grasp_searches`` in a row; then an object against a wall may be dragged
off it (``recover``) and looked at again. The grip is watched in the lift and at the hold pose
(``grip_watch``): a slipping object is put down where it was grasped (``recover``) and counted as a
failed grasp, not carried on. The decision trace records each carry's end with how far the fingers closed since the grip.
"""

from __future__ import annotations

from bimanual.designs.single.modes import Delivery, Mode, hold_plan
from bimanual.designs.single.percepts import ArmPercepts
from bimanual.designs.single.safety import OFF_TARGET
from bimanual.skills.grip_watch import Grip
from bimanual.skills.state_machine import Activity, Transition


def look_and_search(p: ArmPercepts) -> None:
    """Looks at the deliveries into the arm's bin not seen yet, then searches for a grasp."""
    controller = p.controller
    controller.ownership.look_before_choosing(p.context, p.memories, p.arm)
    p.search = controller.picker.search(p.context, p.memories, p.arm, p.t)


def because(why: str):
    """Returns an action that only gives the reason of the transition."""
    def action(p: ArmPercepts) -> None:
        p.why = why
    return action


def park_first(p: ArmPercepts) -> None:
    p.plan = p.controller.picker.park(p.context, p.memory, p.arm, p.t)
    p.why = f"objects settled; {p.first} picks first from the shared bin"


def finish(p: ArmPercepts) -> None:
    p.plan, p.why = hold_plan(p.memory, p.t), p.search.why


def give_up_objects(p: ArmPercepts) -> None:
    p.controller.log.fail("no grasp found")
    p.plan = p.controller.picker.pause(p.search.X_now, p.t)
    p.why = f"{p.controller.params.picking.bin.max_grasp_searches} searches found no grasp ({p.search.why}): " \
            f"gives up the {p.search.gave_up} objects it tried"


def drag_off_wall(p: ArmPercepts) -> None:
    p.plan = p.controller.picker.drag_off_wall(p.search, p.t)
    p.why = f"{p.controller.params.picking.bin.max_grasp_searches} searches found no grasp ({p.search.why}): " \
            f"drags the object at {p.search.off_wall.p_WPress.round(3)} off the wall"


def pause(p: ArmPercepts) -> None:
    p.plan = p.controller.picker.pause(p.search.X_now, p.t)
    p.why = f"search {p.search.searches} found no grasp ({p.search.why}): looks again"


def start_pick(p: ArmPercepts) -> None:
    p.plan = p.controller.picker.start_grasp(p.memory, p.search, p.t)
    p.why = f"grasp at {p.search.X_WG.translation().round(3)}"


def lift(p: ArmPercepts) -> None:
    p.memory.grip = Grip(p.opening_m)
    p.plan = p.controller.picker.lift(p.context, p.arm, p.memory.plan.poses[-1], p.t)
    p.why = f"holding, opening {p.opening_m:.3f} m"


def missed(p: ArmPercepts) -> None:
    attempts = p.controller.picker.count_failed_grasp(p.arm, p.memory, p.t)
    p.plan = p.controller.picker.back_off(p.memory.plan.poses[-1], p.t)
    p.why = f"fingers closed on nothing (attempt {attempts})"


def slipped(p: ArmPercepts) -> None:
    attempts = p.controller.picker.count_failed_grasp(p.arm, p.memory, p.t)
    p.plan = p.controller.picker.open_after_slip(p.memory.plan.poses[-1], p.t)
    p.why = f"the object slipped out during the lift (attempt {attempts})"


def put_down(p: ArmPercepts) -> None:
    attempts = p.controller.picker.count_failed_grasp(p.arm, p.memory, p.t, put_down=p.slipping)
    p.plan = p.controller.picker.put_down(p.memory, p.t)
    p.memory.grip = None
    p.why = f"{p.slipping}: puts the object down where it was grasped (attempt {attempts})"


def lifted(p: ArmPercepts) -> None:
    controller = p.controller
    controller.ownership.track_own(p.memory, controller.senses.source_cloud(p.context, p.memory, p.arm))
    p.why = "lifted; waiting for the other arm"


def release_object(p: ArmPercepts) -> None:
    controller = p.controller
    controller.picker.record_carry(p.arm, p.memory, p.t, p.opening_m, held=True)
    controller.placer.record_delivery(p.memory)
    p.plan = controller.placer.release_held(p.memory.plan.poses[-1], p.t, p.memory.grasp_at,
                                            controller.senses.q(p.context, p.arm), p.arm)
    p.why = f"released over the destination (arrival error {p.arrival_error_m:.3f} m)"


def release_empty(p: ArmPercepts) -> None:
    """Opens where the carry ended; the object may have slipped into the destination bin on the way,
    so the bin's owner looks for it by its colour (a ``Delivery`` not held)."""
    X_drop = p.memory.plan.poses[-1]
    p.controller.picker.record_carry(p.arm, p.memory, p.t, p.opening_m, held=False)
    p.memory.delivery = Delivery(X_drop.translation(), p.memory.carried_colour, held=False)
    p.plan = p.controller.placer.release(X_drop, p.t)
    p.why = "arrived empty-handed: the object slipped out"


def _done(p: ArmPercepts) -> bool:
    return p.plan_done


ARM_TABLE = (
    Transition(Mode.START, lambda p: p.settled and p.first == p.arm, Mode.CHOOSE, because("objects settled"),
               "settled"),
    Transition(Mode.START, lambda p: p.settled, Mode.CLEAR, park_first, "settled; the other picks first"),
    Transition(Mode.CHOOSE, lambda p: p.search.nothing_left, Mode.DONE, finish, "no own object left"),
    Transition(Mode.CHOOSE, lambda p: p.search.off_wall is not None, Mode.RECOVER, drag_off_wall,
               "no finger room beside a wall: drags the object off it"),
    Transition(Mode.CHOOSE, lambda p: p.search.gave_up > 0, Mode.RECOVER, give_up_objects,
               "searches found no grasp: gives those objects up"),
    Transition(Mode.CHOOSE, lambda p: p.search.X_WG is None and not p.search.waiting, Mode.RECOVER, pause, "no grasp yet"),
    Transition(Mode.CHOOSE, lambda p: p.search.X_WG is not None, Mode.PICK, start_pick, "grasp found"),
    Transition(Mode.PICK, lambda p: p.plan_done and p.holds, Mode.LIFT, lift, "holds"),
    Transition(Mode.PICK, _done, Mode.RECOVER, missed, "closed on nothing"),
    Transition(Mode.RECOVER, _done, Mode.CHOOSE, because("recover done"), "look again"),
    Transition(Mode.RETURN, _done, Mode.CHOOSE, because("return done"), "back over its bin"),
    OFF_TARGET[0],
    Transition(Mode.LIFT, lambda p: p.plan_done and not p.holds, Mode.RECOVER, slipped, "slipped out"),
    Transition(Mode.LIFT, lambda p: bool(p.slipping), Mode.RECOVER, put_down, "slipping: puts it down"),
    Transition(Mode.WAIT_CARRY, lambda p: bool(p.slipping), Mode.RECOVER, put_down, "slipping: puts it down"),
    Transition(Mode.LIFT, _done, Mode.WAIT_CARRY, lifted, "at the hold pose"),
    OFF_TARGET[1],
    Transition(Mode.CARRY, lambda p: p.plan_done and p.holds, Mode.RELEASE, release_object, "arrived"),
    Transition(Mode.CARRY, _done, Mode.RELEASE, release_empty, "arrived empty"),
    Transition(Mode.RELEASE, _done, Mode.WAIT_RETURN, because("opened; waiting for the other arm"), "opened"),
)
"""Each arm's own transitions, in priority order (the safety stop's ``SAFETY`` rows come first)."""

ARM_ACTIVITIES = (Activity(Mode.CHOOSE, look_and_search, "look at deliveries, search for a grasp"),)

"""The table-driven state machine that every controller runs (bimanual.skills.state_machine)."""

from enum import Enum

import matplotlib
import pytest

from bimanual.skills.state_machine import Activity, Transition, check_table, draw, fire, reachable, step, to_dot

matplotlib.use("Agg")


class Door(Enum):
    CLOSED = "closed"
    OPEN = "open"
    LOCKED = "locked"


def table(log):
    return (
        Transition(Door.CLOSED, lambda p: p["locked"], Door.LOCKED, lambda p: log.append("lock"), "key turned"),
        Transition(Door.CLOSED, lambda p: p["pushed"], Door.OPEN, lambda p: log.append("swing"), "pushed"),
        Transition(Door.OPEN, lambda p: not p["pushed"], Door.CLOSED, None, "released"),
        Transition(Door.LOCKED, lambda p: False, Door.CLOSED, None, "never"),
    )


def test_fire_takes_the_first_row_whose_guard_holds_and_stays_otherwise():
    rows = table([])
    assert fire(rows, Door.CLOSED, {"locked": True, "pushed": True}).target is Door.LOCKED
    assert fire(rows, Door.CLOSED, {"locked": False, "pushed": True}).target is Door.OPEN
    assert fire(rows, Door.CLOSED, {"locked": False, "pushed": False}) is None
    assert fire(rows, Door.LOCKED, {"locked": False, "pushed": True}) is None


def test_step_runs_the_activity_before_the_guards_and_the_action_of_the_row_taken():
    log = []
    percepts = {"locked": False, "pushed": False}

    def look(p):
        log.append("look")
        p["pushed"] = True

    row = step(table(log), [Activity(Door.CLOSED, look, "look")], Door.CLOSED, percepts)
    assert row.target is Door.OPEN
    assert log == ["look", "swing"]


def test_check_table_names_foreign_and_unreachable_modes():
    class Other(Enum):
        X = 1

    check_table(table([]), Door, Door.CLOSED)
    with pytest.raises(ValueError, match="Other.X"):
        check_table((Transition(Door.CLOSED, lambda p: True, Other.X),), Door, Door.CLOSED)
    with pytest.raises(ValueError, match="LOCKED"):
        check_table(table([])[1:3], Door, Door.CLOSED)
    assert reachable(table([]), Door.OPEN) == [Door.OPEN, Door.CLOSED, Door.LOCKED]


def test_the_diagram_shows_every_mode_and_row():
    dot = to_dot(table([]), [Activity(Door.CLOSED, lambda p: None, "listen")])
    assert dot.count("->") == 4 and "do: listen" in dot
    ax = draw(table([]), Door.CLOSED, title="door")
    texts = [t.get_text() for t in ax.texts]
    assert {"CLOSED", "OPEN", "LOCKED"} <= set(texts)
    assert {"key turned", "pushed", "released", "never"} <= set(texts)


def test_a_row_may_enter_another_machine_and_the_diagram_places_its_mode():
    class Other(Enum):
        WAIT = "wait"

    rows = (*table([]), Transition(Door.OPEN, lambda p: False, Other.WAIT, None, "handed over"))
    check_table(rows, Door, Door.CLOSED, exits=(Other,))
    with pytest.raises(ValueError, match="Other.WAIT"):
        check_table(rows, Door, Door.CLOSED)
    ax = draw(rows, Door.OPEN)
    assert "WAIT" in [t.get_text() for t in ax.texts]

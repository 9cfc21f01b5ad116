"""E2: the GIVER's and RECEIVER's transitions, graded against the signaling controller's own tables.

The student writes (mode, event, next mode) rows from the paper's description; the references are
``GIVER_TABLE`` and ``RECEIVER_TABLE`` (``bimanual.designs.signaling.giver`` / ``receiver``) and the
channel's ``RAISED_IN``. A notebook that imports or names them scores zero.
"""

from __future__ import annotations

from bimanual.course.grading import Case, Failed, Forbidden, Submission, walk
from bimanual_grader.checks import expect, given

ROLES = ("GIVER", "RECEIVER")
NAMES = {"GIVER": "GIVER_ROWS", "RECEIVER": "RECEIVER_ROWS"}
FIRST_MODES = {"GIVER": "settle", "RECEIVER": "start"}
TABLES = Forbidden(("bimanual.designs.signaling.giver", "bimanual.designs.signaling.receiver",
                    "bimanual.designs.signaling.channel", "bimanual.designs.signaling.arm_controller"),
                   frozenset({"GIVER_TABLE", "RECEIVER_TABLE", "RAISED_IN"}))


def reference_rows(role: str) -> list[tuple[str, str, str]]:
    """The controller's table of a role as (mode, event, next mode): mode value, row label, target value."""
    from bimanual.designs.signaling.giver import GIVER_TABLE
    from bimanual.designs.signaling.receiver import RECEIVER_TABLE

    return [(r.source.value, r.label, r.target.value) for r in (GIVER_TABLE if role == "GIVER" else RECEIVER_TABLE)]


def reference_channel() -> dict[str, set[str]]:
    """The modes in which the controller raises each signal."""
    from bimanual.designs.signaling.channel import RAISED_IN

    return {signal: {mode.value for mode in modes} for signal, modes in RAISED_IN.items()}


def modes() -> set[str]:
    from bimanual.designs.signaling.modes import GiverMode, ReceiverMode

    return {m.value for m in GiverMode} | {m.value for m in ReceiverMode}


def student_rows(sub: Submission, role: str) -> list[tuple[str, str, str]]:
    sub.forbid_anywhere(TABLES, "the controller's tables are what this exercise asks you to design")
    name = NAMES[role]
    rows = given(sub.value(name), f"`{name}`")
    expect(isinstance(rows, list) and rows, f"`{name}` must be a non-empty list of (mode, event, next mode)")
    for row in rows:
        expect(isinstance(row, (tuple, list)) and len(row) == 3 and all(isinstance(x, str) for x in row),
               f"{name}: expected (mode, event, next mode) strings, got {str(row)[:80]}")
    return [tuple(row) for row in rows]


def row_problems(got: list[tuple[str, str, str]], want: list[tuple[str, str, str]]) -> list[str]:
    """What is wrong with the rows as a set, one message per transition."""
    known, problems = modes(), []
    ours = {(s, e): t for s, e, t in got}
    theirs = {(s, e): t for s, e, t in want}
    for mode in sorted({m for s, _, t in got for m in (s, t)} - known):
        problems.append(f"'{mode}' is not one of the controller's modes")
    for (s, e), t in theirs.items():
        if (s, e) not in ours:
            problems.append(f"no row out of '{s}' on '{e}'")
        elif ours[(s, e)] != t:
            problems.append(f"out of '{s}' on '{e}' you go to '{ours[(s, e)]}': that is not what the paper's "
                            "description asks")
    problems += [f"the controller has no row out of '{s}' on '{e}'" for (s, e) in ours if (s, e) not in theirs]
    if len(got) != len(ours):
        problems.append("a (mode, event) appears in more than one row")
    return problems


def same_rows(sub: Submission, role: str) -> str | tuple[float, str]:
    want = reference_rows(role)
    problems = row_problems(student_rows(sub, role), want)
    if problems:
        right = max(0, len(want) - len(problems))
        shown = "; ".join(problems[:4]) + (f"; and {len(problems) - 4} more" if len(problems) > 4 else "")
        return right / len(want), f"{right} of {len(want)} transitions right: {shown}"
    return f"all {len(want)} transitions of the controller's {role}"


def channel(sub: Submission) -> str:
    sub.forbid_anywhere(TABLES, "the controller's tables are what this exercise asks you to design")
    want = reference_channel()
    for signal, name in (("in_position", "IN_POSITION_MODES"), ("grasped", "GRASPED_MODES")):
        got = given(sub.value(name), f"`{name}`")
        expect(isinstance(got, (frozenset, list, tuple)) and all(isinstance(m, str) for m in got),
               f"`{name}` must be a set of mode names")
        expect(set(got) == want[signal], f"{signal} is not up in exactly the modes you name: "
               f"missing {sorted(want[signal] - set(got))}, extra {sorted(set(got) - want[signal])}")
    return "in_position and grasped are up in the right modes"


def scripted(sub: Submission) -> str:
    rows = {role: student_rows(sub, role) for role in ROLES}
    count = 0
    for role, other in (("GIVER", "RECEIVER"), ("RECEIVER", "GIVER")):
        ours, theirs = rows[role] + rows[other], reference_rows(role) + reference_rows(other)
        for what, script in SCRIPTS[role]:
            got, want = walk(ours, FIRST_MODES[role], script), walk(theirs, FIRST_MODES[role], script)
            step = next((k for k, (g, w) in enumerate(zip(got, want)) if g != w), None)
            if step is not None:
                raise Failed(f"{role}, {what}: at step {step}, in '{([FIRST_MODES[role]] + want)[step]}' with "
                             f"{sorted(script[step])} holding, your table goes to '{got[step]}', the controller to "
                             f"'{want[step]}' (which row is checked first?)")
            count += 1
    return f"{count} scripted runs follow the controller's modes"


# The events that hold at each step. Several at once test the rows' priority where the controller's
# guards can hold together (the first row out of a mode wins).
SCRIPTS = {
    "GIVER": [
        ("a hand-over, then the way back as RECEIVER", [
            {"objects settled"}, {"grasp found"}, {"holds"}, {"arrived, holds"}, {"peer_grasped", "timeout"},
            {"backed off: now RECEIVER"}, {"at the waiting pose"}, {"peer_in_position, grasp found"},
            {"at the grasp pose"}, {"firm grasp", "loose grip"}, {"peer_in_position = 0"}, {"above its bin"},
            {"dropped: now GIVER", "dropped, last transfer"}]),
        ("its last transfer", [
            {"objects settled"}, {"grasp found"}, {"holds"}, {"arrived, holds"}, {"peer_grasped"},
            {"backed off: now RECEIVER", "backed off, last transfer"}]),
        ("a grasp on nothing, then one too many", [
            {"objects settled"}, {"grasp found"}, {"closed on nothing"}, {"recovered"}, {"grasp found"},
            {"closed on nothing", "closed on nothing, attempts used up"}]),
        ("no grasped signal", [
            {"objects settled"}, {"grasp found"}, {"holds"}, {"arrived, holds"}, {"timeout"}, {"put back in its bin"}]),
        ("the object slips out", [{"objects settled"}, {"grasp found"}, {"holds"}, {"slipped out", "arrived, holds"}]),
        ("no grasp in its bin", [{"objects settled"}, {"searches used up", "grasp found"}]),
    ],
    "RECEIVER": [
        ("a hand-over, then the way back as GIVER", [
            {"objects settled"}, {"at the waiting pose"}, {"peer_in_position, grasp found"},
            {"at the grasp pose"}, {"firm grasp"}, {"peer_in_position = 0"}, {"above its bin"},
            {"dropped: now GIVER"}, {"objects settled"}, {"grasp found"}, {"holds"}]),
        ("a miss and a loose grip, then one too many", [
            {"objects settled"}, {"at the waiting pose"}, {"peer_in_position, grasp found"},
            {"missed the grasp pose"}, {"backed off, re-perceiving"}, {"peer_in_position, grasp found"},
            {"at the grasp pose"}, {"loose grip"}, {"backed off, re-perceiving"},
            {"peer_in_position, grasp found"}, {"at the grasp pose"}, {"loose grip", "loose, attempts used up"}]),
        ("a last miss", [
            {"objects settled"}, {"at the waiting pose"}, {"peer_in_position, grasp found"},
            {"missed the grasp pose", "missed, attempts used up"}]),
        ("no in_position signal", [{"objects settled"}, {"at the waiting pose"}, {"timeout", "searches used up"}]),
        ("no grasp in the zone", [{"objects settled"}, {"at the waiting pose"}, {"searches used up"}]),
        ("the giver never backs off", [
            {"objects settled"}, {"at the waiting pose"}, {"peer_in_position, grasp found"},
            {"at the grasp pose"}, {"firm grasp"}, {"timeout", "peer_in_position = 0"}]),
        ("the object is lost while the giver backs off", [
            {"objects settled"}, {"at the waiting pose"}, {"peer_in_position, grasp found"},
            {"at the grasp pose"}, {"firm grasp"}, {"lost the object", "peer_in_position = 0"}]),
        ("not above its bin", [
            {"objects settled"}, {"at the waiting pose"}, {"peer_in_position, grasp found"},
            {"at the grasp pose"}, {"firm grasp"}, {"peer_in_position = 0"}, {"not above its bin"}]),
    ],
}


def cases() -> list[Case]:
    return [
        Case("E2.1 the GIVER's transitions", 3, lambda sub: same_rows(sub, "GIVER")),
        Case("E2.2 the RECEIVER's transitions", 3, lambda sub: same_rows(sub, "RECEIVER")),
        Case("E2.3 the channel's two signals", 1, channel),
        Case("E2.4 scripted runs: rows in priority order", 3, scripted),
    ]

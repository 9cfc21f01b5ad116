"""Benchmark: property-based fuzzing of scenario files and command lines (``hypothesis``).

Mutates the three scenario files (values of every type, signs, NaN, inf, missing and extra
keys, duplicated keys, truncated text) and builds command lines from the real options with
bad and good values (numbers, NaN, inf, paths that are folders, files or unwritable). Each
input must end in a clear error (``ScenarioError`` naming the file; one ``error:`` line and
exit status 1 or 2) or a valid result, never a traceback, a ``SystemExit`` from Drake or a hang.
Command lines run no trial: ``fake_trials`` puts a canned trial in place of the simulation
(after the same argument checks) and a stub in place of the report's figures.

Prints JSON: inputs tried per kind, how many ended valid, in a clear error, in a traceback (0).

    .venv/bin/python benchmarks/fuzz.py [--scenarios 1000] [--command-lines 2000] [--stations 20]

``tests/test_fuzz.py`` runs the same properties over a few hundred examples each.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import io
import json
import sys
import tempfile
import time
import traceback
from pathlib import Path

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bimanual.station.scenario import SCENARIO_NAMES, SCENARIOS_DIR, ScenarioError, load_scenario

SLOW_INPUT_S = 30.0
"""An input that takes longer than this counts as a hang."""


class Tagged:
    """A YAML node with a Drake tag (``!Rpy {deg: [...]}``), kept through a load and a dump."""

    def __init__(self, tag: str, value: object):
        self.tag, self.value = tag, value

    def __deepcopy__(self, memo: dict) -> "Tagged":
        return Tagged(self.tag, copy.deepcopy(self.value, memo))


class _TaggedLoader(yaml.SafeLoader):
    """Loads Drake's tags as ``Tagged`` values."""


def _load_tagged(loader: yaml.SafeLoader, suffix: str, node: yaml.Node) -> Tagged:
    if isinstance(node, yaml.MappingNode):
        return Tagged("!" + suffix, loader.construct_mapping(node, deep=True))
    if isinstance(node, yaml.SequenceNode):
        return Tagged("!" + suffix, loader.construct_sequence(node, deep=True))
    return Tagged("!" + suffix, loader.construct_scalar(node))


_TaggedLoader.add_multi_constructor("!", _load_tagged)


class _TaggedDumper(getattr(yaml, "CSafeDumper", yaml.SafeDumper)):
    """Dumps ``Tagged`` values with their tags (libyaml's emitter where PyYAML has it: the
    pure-Python one was most of a fuzzed example's time)."""


def _dump_tagged(dumper: yaml.SafeDumper, data: Tagged) -> yaml.Node:
    if isinstance(data.value, dict):
        return dumper.represent_mapping(data.tag, data.value)
    if isinstance(data.value, list):
        return dumper.represent_sequence(data.tag, data.value)
    return dumper.represent_scalar(data.tag, str(data.value))


_TaggedDumper.add_representer(Tagged, _dump_tagged)
BASE_TREES = {name: yaml.load((SCENARIOS_DIR / f"{name}.yaml").read_text(), Loader=_TaggedLoader)
              for name in SCENARIO_NAMES}

NAMES = ["iiwa_left", "iiwa_right", "wsg_left", "wsg_right", "camera_bin_left_0", "world", "bin_left::bin_base",
         "package://bimanual/models/bin/bin.sdf", "file:///nonexistent.sdf", "left", "right", "point"]
VALUES = st.one_of(
    st.integers(-10**6, 10**6), st.floats(allow_nan=True, allow_infinity=True), st.booleans(), st.none(),
    st.text(max_size=12), st.sampled_from(NAMES), st.sampled_from([".nan", "-.inf", "1e999", "-1", "0", ""]),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4),
    st.dictionaries(st.sampled_from(["x", "deg", "name", "iiwa", "wsg", "size"]), st.integers(-3, 3), max_size=2),
)


def _children(node: object) -> list:
    """Returns the keys or indices of a node's children (a Tagged node's value's)."""
    node = node.value if isinstance(node, Tagged) else node
    return list(node) if isinstance(node, dict) else list(range(len(node))) if isinstance(node, list) else []


def _child(node: object, key):
    return (node.value if isinstance(node, Tagged) else node)[key]


def _container(node: object):
    return node.value if isinstance(node, Tagged) else node


ANY_EDIT = ("replace", "delete", "add", "scale", "perturb", "perturb")
PLAUSIBLE_EDIT = ("perturb",)


@st.composite
def mutated_tree(draw, tree: object, operations: tuple[str, ...] = ANY_EDIT) -> object:
    """Returns a copy of a YAML tree with one mutation at a random place: a value replaced, a key
    removed or added, a number's sign flipped or scaled, or (``perturb``) a float scaled by 0.5-2."""
    tree = copy.deepcopy(tree)
    parent, key = None, None
    node = tree
    while _children(node) and (parent is None or draw(st.integers(0, 3)) > 0):
        parent, key = node, draw(st.sampled_from(_children(node)))
        node = _child(node, key)
    operation = draw(st.sampled_from(operations))
    if parent is None:
        return draw(VALUES) if operation == "replace" else tree
    holder = _container(parent)
    if operation == "delete":
        del holder[key]
    elif operation == "add" and isinstance(_container(node), dict):
        _container(node)[draw(st.sampled_from(["extra", "name", "size", "time_step", "iiwa", "x"]))] = draw(VALUES)
    elif operation == "scale" and isinstance(node, (int, float)) and not isinstance(node, bool):
        holder[key] = node * draw(st.sampled_from([-1, 0, 1e9, float("nan"), float("inf")]))
    elif operation == "perturb":  # a plausible edit: most still load
        if isinstance(node, float):
            holder[key] = node * draw(st.floats(0.5, 2.0))
    else:
        holder[key] = draw(VALUES)
    return tree


@st.composite
def scenario_texts(draw, operations: tuple[str, ...] = ANY_EDIT) -> str:
    """Returns the text of a mutated scenario file (1-3 mutations; with any edit, sometimes a
    duplicated key or cut short)."""
    tree = BASE_TREES[draw(st.sampled_from(SCENARIO_NAMES))]
    for _ in range(draw(st.integers(1, 3))):
        tree = draw(mutated_tree(tree, operations))
    text = yaml.dump(tree, Dumper=_TaggedDumper, sort_keys=False)
    ending = draw(st.sampled_from(["none", "duplicate", "truncate"])) if operations == ANY_EDIT else "none"
    if ending == "duplicate" and isinstance(tree, dict) and tree:
        text += yaml.dump({draw(st.sampled_from(list(tree))): draw(VALUES)}, Dumper=_TaggedDumper)
    elif ending == "truncate":
        text = text[:draw(st.integers(0, len(text)))]
    return text


def check_scenario_text(text: str, folder: Path, build_station: bool = False) -> str:
    """Loads a scenario text (and builds its station): returns "valid" or "clear error".

    Raises:
        AssertionError: a ScenarioError that does not name the file, or an input that hangs.
        Anything else load_scenario or make_station raises: the fuzzer's finding.
    """
    path = folder / "fuzzed.yaml"
    path.write_text(text)
    start = time.perf_counter()
    try:
        scenario = load_scenario(path)
        if build_station:
            from bimanual.station.builder import make_station

            make_station(scenario)
    except ScenarioError as error:
        assert str(path) in str(error) or "scenario '" in str(error), f"the error does not name the file: {error}"
        return "clear error"
    finally:
        assert time.perf_counter() - start < SLOW_INPUT_S, "hangs"
    return "valid"


DESIGN_NAMES = ["geofenced", "signaling", "single", "single_clearance", "nope", ""]
TASK_NAMES = ["shared_bin", "handover", "crossing", "elsewhere"]
NUMBERS = st.one_of(st.integers(-3, 12).map(str), st.sampled_from(["nan", "inf", "-inf", "1e999", "-0", "", "x", "2.5",
                                                                   "0", "1", "100000", "3"]))
COUNTS = st.one_of(st.integers(-3, 4).map(str), st.sampled_from(["nan", "inf", "1e999", "-0", "", "x", "2.5"]))
"""Trial counts: small, since a valid command line runs them all (canned, but each one is saved)."""


def command_lines(paths: dict[str, str]) -> st.SearchStrategy[list[str]]:
    """Returns argv lists for ``python -m bimanual``: real commands and options, good and bad values."""
    path_values = st.sampled_from(sorted(paths.values()))
    options = {
        "--design": st.sampled_from(DESIGN_NAMES), "--task": st.sampled_from(TASK_NAMES), "--seed": NUMBERS,
        "--trials": COUNTS, "--workers": NUMBERS, "--time-limit": NUMBERS, "--wall-time-factor": NUMBERS,
        "--timeout": NUMBERS, "--json": path_values, "--record": path_values, "--out": path_values,
        "--designs": st.sampled_from(DESIGN_NAMES), "--tasks": st.sampled_from(TASK_NAMES), "--bogus": NUMBERS,
    }
    option = st.sampled_from(sorted(options)).flatmap(lambda name: options[name].map(lambda value: [name, value]))
    extras = st.lists(option, max_size=3).map(lambda pairs: [word for pair in pairs for word in pair])
    command = st.sampled_from(["run", "benchmark", "compare", "grade", "nope"])
    positional = st.lists(st.one_of(path_values, st.just("notebooks/exercises/none.ipynb")), max_size=1)
    anything = st.tuples(command, positional, st.lists(option, max_size=6)).map(
        lambda parts: [parts[0], *parts[1]] + [word for pair in parts[2] for word in pair])
    cell = st.sampled_from([("geofenced", "shared_bin"), ("single", "crossing"), ("signaling", "handover")])
    counts = st.sampled_from(["1", "2", "3"])
    near_valid = st.one_of(  # the commands' required options, good values, and a few more of any kind
        st.tuples(cell, extras).map(lambda p: ["run", "--design", p[0][0], "--task", p[0][1], *p[1]]),
        st.tuples(cell, counts, extras).map(
            lambda p: ["benchmark", "--design", p[0][0], "--task", p[0][1], "--trials", p[1], *p[2]]),
        st.tuples(cell, counts, extras).map(lambda p: ["compare", "--trials", p[1], "--out", paths["new folder"],
                                                       "--designs", p[0][0], "--tasks", p[0][1], *p[2]]),
    )
    return st.one_of(anything, near_valid)


def make_paths(folder: Path) -> dict[str, str]:
    """Returns output paths of every kind under ``folder``: new, existing file and folder, under a file, unwritable."""
    (folder / "a_folder").mkdir(exist_ok=True)
    (folder / "a_file.json").write_text("{}")
    return {"new file": str(folder / "new" / "out.json"), "file": str(folder / "a_file.json"),
            "folder": str(folder / "a_folder"), "under a file": str(folder / "a_file.json" / "x.json"),
            "unwritable": "/proc/bimanual-fuzz/out.json", "new folder": str(folder / "trials_out")}


@contextlib.contextmanager
def fake_trials():
    """Runs command lines without simulating: a canned trial after the checks ``run_trial`` makes,
    trials in this process, a stub report and a grader that says it cannot grade."""
    from unittest import mock

    import bimanual.course.grading as grading
    from bimanual.designs.registry import check_design_can_do, get_design
    from bimanual.evaluation import compare, report, runner
    from bimanual.evaluation.results import TrialResult
    from bimanual.evaluation.tasks import get_task

    def canned(design_name, task_name, seed, **kwargs):
        if seed < 0:
            raise ValueError(f"seed must be >= 0, got {seed}")
        check_design_can_do(get_design(design_name), get_task(task_name).name)
        runner.check_positive(kwargs.get("time_limit_s"), "time limit (s)")
        runner.check_positive(kwargs.get("wall_time_factor"), "wall-time factor")
        return TrialResult(seed=seed, design=design_name, task=task_name, success=seed % 2 == 0, objects_total=2,
                           objects_delivered=2, objects_dropped=0, sim_time_s=1.0, wall_time_s=0.1, makespan_s=1.0,
                           idle_time_s={"left": 0.0, "right": 0.0}, min_ee_distance_m=0.3, min_arm_distance_m=0.2,
                           arm_contacts=0, grasp_compute_s=[], plan_compute_s=[], failure=None)

    @contextlib.contextmanager
    def in_process(workers, executor=None):
        yield executor

    def not_graded(*args, **kwargs):
        raise grading.GradingError("the fuzzer grades nothing")

    def stub_report(results, path):
        Path(path).write_text("<html></html>\n")
        return Path(path)

    with contextlib.ExitStack() as stack:
        stack.enter_context(contextlib.chdir(tempfile.mkdtemp(prefix="fuzz-cwd-")))  # default output folders land there
        for module, name, replacement in ((runner, "run_trial", canned), (runner, "worker_pool", in_process),
                                          (compare, "worker_pool", in_process), (report, "write_report", stub_report),
                                          (grading, "grade_notebook", not_graded)):
            stack.enter_context(mock.patch.object(module, name, replacement))
        yield


def check_command_line(argv: list[str]) -> str:
    """Runs ``python -m bimanual ARGV`` in this process (inside ``fake_trials``): "valid" or "clear error".

    Raises:
        AssertionError: an exit status other than 0, 1 or 2, an error without its one ``error:`` line, a hang.
        Anything else the command raises: the fuzzer's finding.
    """
    from bimanual.cli import main

    out, err = io.StringIO(), io.StringIO()
    start = time.perf_counter()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            status = main(argv)
        except SystemExit as exit_info:  # argparse's own usage errors
            status = exit_info.code
    assert time.perf_counter() - start < SLOW_INPUT_S, f"{argv} hangs"
    if status == 0:
        return "valid"
    lines = [line for line in err.getvalue().splitlines() if "error:" in line]
    assert status in (1, 2) and len(lines) == 1, f"{argv}: status {status}, stderr {err.getvalue()!r}"
    return "clear error"


FUZZ_SETTINGS = {"deadline": None, "derandomize": True, "database": None,
                 "suppress_health_check": [HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.function_scoped_fixture]}


def _count(kind: str, examples: int, strategy, check, tally: dict) -> None:
    """Runs ``check`` on ``examples`` inputs, counting outcomes and tracebacks into ``tally[kind]``."""
    counts = tally.setdefault(kind, {"inputs_tried": 0, "valid": 0, "clear error": 0, "tracebacks": 0,
                                     "first_tracebacks": []})
    if examples < 1:
        return

    @settings(max_examples=examples, **FUZZ_SETTINGS)
    @given(strategy)
    def fuzz(value):
        counts["inputs_tried"] += 1
        try:
            counts[check(value)] += 1
        except BaseException:  # noqa: BLE001 - counting every way an input can escape is the point
            counts["tracebacks"] += 1
            if len(counts["first_tracebacks"]) < 3:
                counts["first_tracebacks"].append({"input": repr(value)[:300], "traceback": traceback.format_exc()[-1500:]})

    start = time.perf_counter()
    fuzz()
    counts["wall_time_s"] = round(time.perf_counter() - start, 1)
    print(f"{kind}: {json.dumps({k: v for k, v in counts.items() if k != 'first_tracebacks'})}", file=sys.stderr)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", type=int, default=1000)
    parser.add_argument("--command-lines", type=int, default=2000)
    parser.add_argument("--stations", type=int, default=20, help="mutated scenarios also built into a station")
    args = parser.parse_args()
    tally: dict = {}
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        _count("scenario_files", args.scenarios, scenario_texts(), lambda text: check_scenario_text(text, folder), tally)
        _count("scenario_files_built_into_a_station", args.stations, scenario_texts(PLAUSIBLE_EDIT),
               lambda text: check_scenario_text(text, folder, build_station=True), tally)
        with fake_trials():
            _count("command_lines", args.command_lines, command_lines(make_paths(folder)), check_command_line, tally)
    tally["total"] = {"inputs_tried": sum(c["inputs_tried"] for c in tally.values()),
                      "tracebacks": sum(c["tracebacks"] for c in tally.values()),
                      "seeded": "derandomized: the same inputs on every run",
                      "wall_time_s": round(time.perf_counter() - start, 1)}
    print(json.dumps(tally, indent=2))


if __name__ == "__main__":
    main()

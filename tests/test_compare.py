"""`python -m bimanual compare`: the matrix, results.json, report.html, resume, clear errors."""

from __future__ import annotations

import base64
import html
import io
import json
import re

import pytest

from bimanual.evaluation import compare, runner
from bimanual.evaluation.results import TrialResult
from bimanual.cli import main
from bimanual.evaluation.compare import Cell, comparison_matrix, run_comparison, trial_path
from bimanual.designs.registry import DESIGNS
from bimanual.evaluation.report import COLUMNS, cell_row, format_table
from bimanual.evaluation.tasks import TASKS

# The cheapest real cell, cut short: a few seconds per trial.
CELL = {"designs": ["geofenced"], "tasks": ["shared_bin"]}
TIME_LIMIT_S = 3.0


def test_the_matrix_lists_every_design_on_every_task():
    cells = comparison_matrix()
    assert [(c.design, c.task) for c in cells] == [(d, t) for d in DESIGNS for t in TASKS]
    for cell in cells:
        design = DESIGNS[cell.design]
        assert cell.attempted == (cell.task in design.tasks)
        assert cell.reason == (None if cell.attempted else design.cannot[cell.task])
    assert {c.design for c in cells if c.attempted} == set(DESIGNS)  # every design attempts something


def test_filters_keep_registry_names_and_order():
    cells = comparison_matrix(["single", "geofenced", "single"], ["crossing"])
    assert [(c.design, c.task, c.attempted) for c in cells] == [("single", "crossing", True),
                                                                ("geofenced", "crossing", False)]


@pytest.mark.parametrize("kwargs, message", [
    ({"designs": ["geofenced", "nope"]}, "unknown design 'nope'; valid designs: geofenced"),
    ({"tasks": ["elsewhere"]}, "unknown task 'elsewhere'; valid tasks: shared_bin"),
    ({"designs": []}, "the designs filter is empty; expected one or more of"),
    ({"trials": 0}, "expected seed >= 0 and trials >= 1, got seed=0, trials=0"),
    ({"seed": -2}, "expected seed >= 0 and trials >= 1, got seed=-2"),
    ({"workers": 0}, "workers must be >= 1, got 0"),
    ({"time_limit_s": -1.0}, "time limit (s) must be a finite number > 0, got -1.0"),
    ({"time_limit_s": float("inf")}, "time limit (s) must be a finite number > 0, got inf"),
    ({"wall_time_factor": 0.0}, "wall-time factor must be a finite number > 0, got 0.0"),
])
def test_bad_input_is_a_clear_error(tmp_path, kwargs, message):
    arguments = {"trials": 1, **kwargs}
    with pytest.raises(ValueError, match=re.escape(message)):
        run_comparison(tmp_path / "out", progress=None, **arguments)
    assert not (tmp_path / "out" / "trials").exists()  # nothing ran


def test_an_out_that_is_a_file_is_refused(tmp_path, capsys):
    path = tmp_path / "results.txt"
    path.write_text("not a folder")
    assert main(["compare", "--trials", "1", "--out", str(path)]) == 2
    assert f"--out '{path}' is a file; expected a folder" in capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    (["compare", "--trials", "0"], "expected a whole number >= 1, got 0"),
    (["compare", "--designs", "nope", "--trials", "1"], "unknown design 'nope'; valid designs:"),
])
def test_bad_command_lines_exit_2(tmp_path, argv, message, capsys):
    try:
        status = main(argv + ["--out", str(tmp_path / "out")])
    except SystemExit as exit_info:  # argparse's own errors
        status = exit_info.code
    assert status == 2
    assert message in capsys.readouterr().err


def test_cells_that_cannot_be_attempted_are_reported_with_their_reason(tmp_path):
    results = run_comparison(tmp_path, trials=2, designs=["geofenced"], tasks=["handover", "crossing"], progress=None)
    assert results["trials"] == [] and not (tmp_path / "trials").exists()
    on_disk = json.loads((tmp_path / "results.json").read_text())
    assert on_disk == results
    for cell in on_disk["cells"]:
        assert cell == {"design": "geofenced", "task": cell["task"], "attempted": False,
                        "reason": DESIGNS["geofenced"].cannot[cell["task"]]}
    page = (tmp_path / "report.html").read_text()
    assert html.escape("not attempted: " + DESIGNS["geofenced"].cannot["crossing"]) in page
    assert 'class="replay"' not in page and "data:image/png" not in page
    assert "not attempted: " in format_table(results)


@pytest.fixture(scope="session")
def resumed(tmp_path_factory):
    """One time-limited trial, then the same folder asked for two: the second run adds one trial."""
    out = tmp_path_factory.mktemp("compare")
    first_progress, second_progress = io.StringIO(), io.StringIO()
    first = run_comparison(out, trials=1, seed=4, time_limit_s=TIME_LIMIT_S, progress=first_progress, **CELL)
    first_file = trial_path(out, Cell("geofenced", "shared_bin"), 4)
    first_text, first_mtime = first_file.read_text(), first_file.stat().st_mtime_ns
    second = run_comparison(out, trials=2, seed=4, time_limit_s=TIME_LIMIT_S, progress=second_progress, **CELL)
    return {"out": out, "first": first, "second": second, "first_progress": first_progress.getvalue(),
            "second_progress": second_progress.getvalue(), "first_file": first_file, "first_text": first_text,
            "first_mtime": first_mtime}


@pytest.mark.slow
def test_a_rerun_skips_finished_trials(resumed):
    out = resumed["out"]
    assert "1 trials, 0 already in" in resumed["first_progress"] and "1 to run" in resumed["first_progress"]
    assert "2 trials, 1 already in" in resumed["second_progress"] and "1 to run" in resumed["second_progress"]
    # One line per finished trial; the second run ran only seed 5.
    assert re.findall(r"^\[1/1\] geofenced on shared_bin, seed (\d+):", resumed["second_progress"], re.M) == ["5"]
    assert resumed["first_file"].read_text() == resumed["first_text"]
    assert resumed["first_file"].stat().st_mtime_ns == resumed["first_mtime"]
    assert sorted(p.name for p in (out / "trials").iterdir()) == ["geofenced__shared_bin__4.json",
                                                                  "geofenced__shared_bin__5.json"]
    assert resumed["second"]["trials"][0] == resumed["first"]["trials"][0]


@pytest.mark.slow
def test_results_json_holds_trials_summaries_reasons_and_metadata(resumed):
    results = json.loads((resumed["out"] / "results.json").read_text())
    meta = results["metadata"]
    assert (meta["seed"], meta["trials"], meta["seeds"], meta["time_limit_s"]) == (4, 2, [4, 5], TIME_LIMIT_S)
    assert meta["bimanual_version"] and meta["drake_version"].startswith("1.58")
    assert meta["git_commit"] is None or re.fullmatch(r"[0-9a-f]{40}", meta["git_commit"])
    assert meta["measured"]["first"] <= meta["measured"]["last"] and len(meta["measured"]["git_commits"]) >= 1
    assert [(t["design"], t["task"], t["seed"]) for t in results["trials"]] == [("geofenced", "shared_bin", 4),
                                                                               ("geofenced", "shared_bin", 5)]
    [cell] = results["cells"]
    summary = cell["summary"]
    assert cell["attempted"] and cell["reason"] is None and cell["seeds"] == [4, 5]
    assert summary["trials"] == 2
    assert summary["objects_total"] == sum(t["objects_total"] for t in results["trials"])
    assert summary["objects_delivered"] == sum(t["objects_delivered"] for t in results["trials"])
    assert summary["arm_contacts"] == sum(t["arm_contacts"] for t in results["trials"])
    assert summary["min_arm_distance_m"] == min(t["min_arm_distance_m"] for t in results["trials"])
    plan_calls = [v for t in results["trials"] for v in t["plan_compute_s"]]
    assert (summary["median_plan_compute_s"] is None) == (not plan_calls)
    assert 0 <= summary["success_ci95"][0] <= summary["success_rate"] <= summary["success_ci95"][1] <= 1


@pytest.mark.slow
def test_report_links_one_replay_per_attempted_cell_and_embeds_the_figures(resumed):
    out = resumed["out"]
    page = (out / "report.html").read_text()
    links = re.findall(r'<a class="replay" href="([^"]+)"', page)
    assert links == ["replays/geofenced__shared_bin.html"]
    replay = (out / links[0]).read_text()
    assert "<html" in replay[:2000].lower()
    assert len(replay) > 100_000  # the recorded scene and animation are embedded
    images = re.findall(r'src="data:image/png;base64,([^"]+)"', page)
    assert len(images) == 4
    assert all(base64.b64decode(image).startswith(b"\x89PNG") for image in images)
    header = "".join(f"<th>{c}</th>" for c in COLUMNS)
    row = "".join(f"<td>{html.escape(v)}</td>" for v in cell_row(resumed["second"]["cells"][0]))
    assert header in page and row in page  # the table shows the measured cell


@pytest.mark.slow
def test_the_command_line_resumes_and_prints_the_table(resumed, capsys):
    out = resumed["out"]
    argv = ["compare", "--trials", "2", "--seed", "4", "--time-limit", str(TIME_LIMIT_S), "--out", str(out),
            "--designs", "geofenced", "--tasks", "shared_bin"]
    assert main(argv) == 0  # both trials are there: nothing runs
    captured = capsys.readouterr()
    assert "2 trials, 2 already in" in captured.err and "0 to run" in captured.err
    assert "geofenced  shared_bin" in captured.out and f"report:  {(out / 'report.html').resolve()}" in captured.out
    # Another time limit on the same folder is refused, naming the file.
    assert main(argv[:5] + ["--out", str(out), "--designs", "geofenced", "--tasks", "shared_bin"]) == 2
    assert "was run with time limit 3.0, this run asks for None" in capsys.readouterr().err


@pytest.mark.slow
def test_an_interrupted_run_keeps_the_trials_that_finished(resumed, tmp_path, monkeypatch):
    finished = resumed["second"]["trials"][0]

    def run_trial(design_name, task_name, seed, **kwargs):
        if seed == 1:
            raise KeyboardInterrupt
        return TrialResult.from_json({**finished, "seed": seed})

    monkeypatch.setattr(runner, "run_trial", run_trial)
    monkeypatch.setattr(compare, "replay_path", lambda out_dir, cell: resumed["out"] / "replays" / f"{cell.key}.html")
    with pytest.raises(KeyboardInterrupt):
        run_comparison(tmp_path, trials=3, time_limit_s=TIME_LIMIT_S, progress=None, **CELL)
    assert sorted(p.name for p in (tmp_path / "trials").iterdir()) == ["geofenced__shared_bin__0.json"]

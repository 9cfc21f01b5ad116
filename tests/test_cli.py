"""The command line: install check, clear errors for bad names, seeds and counts."""

import subprocess
import sys
from pathlib import Path

import pytest

from bimanual.cli import main
from bimanual.evaluation.runner import trial_seeds


def test_check_passes_offline():
    completed = subprocess.run([sys.executable, "-m", "bimanual", "check"], capture_output=True, text=True, timeout=300)
    assert completed.returncode == 0, completed.stdout + completed.stderr
    assert completed.stdout.count("[ok]") == 3


@pytest.mark.parametrize("argv, message", [
    (["run", "--design", "nope", "--task", "shared_bin"], "invalid choice: 'nope' (choose from"),
    (["run", "--design", "geofenced", "--task", "elsewhere"], "invalid choice: 'elsewhere' (choose from"),
    (["run", "--design", "geofenced", "--task", "shared_bin", "--seed", "-1"], "expected a whole number >= 0"),
    (["benchmark", "--design", "geofenced", "--task", "shared_bin", "--trials", "0"], "expected a whole number >= 1"),
    (["benchmark", "--design", "geofenced", "--task", "shared_bin", "--trials", "2", "--workers", "x"],
     "expected a whole number"),
])
def test_bad_arguments_name_the_valid_choices(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


def test_a_design_that_cannot_do_a_task_says_why(capsys):
    assert main(["run", "--design", "geofenced", "--task", "crossing"]) == 2
    err = capsys.readouterr().err
    assert "design 'geofenced' cannot attempt task 'crossing'" in err and "it can attempt: shared_bin" in err


def test_trial_seeds_are_consecutive_and_checked():
    assert trial_seeds(5, 3) == [5, 6, 7]
    with pytest.raises(ValueError):
        trial_seeds(-1, 3)


@pytest.mark.parametrize("argv, message", [
    (["compare", "--time-limit", "inf"], "expected a finite number > 0, got 'inf'"),
    (["compare", "--time-limit", "nan"], "expected a finite number > 0, got 'nan'"),
    (["compare", "--time-limit", "-3"], "expected a finite number > 0, got '-3'"),
    (["compare", "--wall-time-factor", "0"], "expected a finite number > 0, got '0'"),
    (["compare", "--workers", "100000"], "expected a whole number from 1 to"),
    (["benchmark", "--design", "geofenced", "--task", "shared_bin", "--trials", "-1"],
     "expected a whole number >= 1, got -1"),
    (["run", "--design", "geofenced", "--task", "shared_bin", "--time-limit", "1e999"], "expected a finite number"),
    (["grade", "nb.ipynb", "--timeout", "inf"], "expected a finite number > 0, got 'inf'"),
    (["grade", "nb.ipynb", "--timeout", "nan"], "expected a finite number > 0, got 'nan'"),
])
def test_bad_numbers_are_refused_by_the_parser(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


@pytest.fixture
def no_trials(monkeypatch):
    """Fails the test if a trial starts: output paths must be refused before any work."""
    # compare is imported first, so the names it imports from runner stay the real ones after the test
    from bimanual.evaluation import compare, runner

    def refuse(*args, **kwargs):
        raise AssertionError("a trial ran before the output path was checked")

    monkeypatch.setattr(runner, "run_trial", refuse)
    monkeypatch.setattr(runner, "run_jobs", refuse)
    monkeypatch.setattr(compare, "run_jobs", refuse)


def _bad_paths(tmp_path):
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    return {"folder": (tmp_path, "is a folder; expected a file name"),
            "under a file": (a_file / "out.json", "is a file, not a folder"),
            "unwritable": (Path("/proc/bimanual-out.json"), "cannot write in the folder '/proc'")}


@pytest.mark.parametrize("kind", ["folder", "under a file", "unwritable"])
@pytest.mark.parametrize("command", [
    ["run", "--design", "geofenced", "--task", "shared_bin", "--json"],
    ["run", "--design", "geofenced", "--task", "shared_bin", "--record"],
    ["benchmark", "--design", "geofenced", "--task", "shared_bin", "--trials", "2", "--json"],
    ["grade", "notebooks/exercises/none.ipynb", "--json"],
])
def test_output_paths_are_checked_before_any_work(tmp_path, kind, command, no_trials, capsys):
    path, message = _bad_paths(tmp_path)[kind]
    assert main(command + [str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and str(path) in err


@pytest.mark.parametrize("command", [
    ["benchmark", "--design", "geofenced", "--task", "shared_bin", "--trials", "2", "--out"],
    ["compare", "--trials", "1", "--out"],
])
def test_trial_folders_are_checked_before_any_work(tmp_path, command, no_trials, capsys):
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    assert main(command + [str(a_file)]) == 2
    assert f"--out '{a_file}' is a file; expected a folder" in capsys.readouterr().err
    assert main(command + [str(a_file / "sub")]) == 2
    assert "cannot create the folder" in capsys.readouterr().err


def test_meshcat_listens_on_localhost_only():
    script = ("from bimanual.station.visualization import start_meshcat\n"
              "m = start_meshcat(); port = int(m.web_url().rsplit(':', 1)[1])\n"
              "rows = [line.split() for line in open('/proc/net/tcp').readlines()[1:]]\n"
              "print(m.web_url(), sorted({r[1].split(':')[0] for r in rows if r[3] == '0A'"
              " and int(r[1].split(':')[1], 16) == port}))\n")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["http://localhost:" + done.stdout.split()[0].rsplit(":", 1)[1], "['0100007F']"]

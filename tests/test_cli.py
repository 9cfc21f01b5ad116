"""The command line: install check, clear errors for bad names, seeds and counts."""

import subprocess
import sys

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

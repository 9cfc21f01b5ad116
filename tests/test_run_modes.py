"""The notebooks' run modes, estimates and progress bars."""

from __future__ import annotations

import pytest

from bimanual.course import run_modes
from bimanual.course.run_modes import RunMode, announce, by_mode, estimate, progress, run_mode


@pytest.mark.parametrize("short, mode, expected", [
    ("1", "", RunMode.SHORT), ("1", "full", RunMode.SHORT), ("0", "", RunMode.CLASSROOM),
    ("", "Classroom", RunMode.CLASSROOM), ("", " full ", RunMode.FULL), ("no", "short", RunMode.SHORT),
])
def test_run_mode_reads_the_environment(monkeypatch, short, mode, expected):
    monkeypatch.setenv("BIMANUAL_SHORT", short)
    monkeypatch.setenv("BIMANUAL_MODE", mode)
    assert run_mode() is expected


def test_run_mode_rejects_other_values(monkeypatch):
    monkeypatch.setenv("BIMANUAL_SHORT", "0")
    monkeypatch.setenv("BIMANUAL_MODE", "quick")
    with pytest.raises(ValueError, match="BIMANUAL_MODE='quick': expected one of short, classroom, full"):
        run_mode()


def test_by_mode_picks_the_modes_value():
    assert [by_mode(1, 2, 3, mode) for mode in RunMode] == [1, 2, 3]


def test_estimate_counts_setup_and_simulated_time():
    guess = estimate(3, 60.0)
    assert guess.wall_s == pytest.approx(3 * (run_modes.SETUP_S_PER_TRIAL + run_modes.WALL_S_PER_SIM_S * 60.0))
    assert guess.text().startswith("3 trials of up to 60 s simulated: about ")
    assert estimate(0, 1.0).text() == "no trials"
    assert "1 trial of up to 5 s simulated: about " in estimate(1, 5.0).text()
    with pytest.raises(ValueError, match="sim_s > 0"):
        estimate(2, 0.0)


def test_announce_prints_before_the_run(capsys):
    announce("two seeds", trials=2, sim_s=30.0, mode=RunMode.CLASSROOM)
    out = capsys.readouterr().out
    assert out.startswith("[classroom mode] two seeds: 2 trials of up to 30 s simulated: about ")
    assert "BIMANUAL_MODE=full" in out


def test_progress_counts_the_items_on_a_tqdm_bar(capsys):
    assert list(progress([5, 6, 7], "seeds")) == [5, 6, 7]
    err = capsys.readouterr().err
    assert "seeds:" in err and "3/3" in err

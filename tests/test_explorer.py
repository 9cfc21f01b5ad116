"""The notebooks' slider explorers: fixed values in short mode, Meshcat sliders otherwise."""

from __future__ import annotations

import pytest

from bimanual.course.explorer import STOP_BUTTON, Slider, run_explorer


def test_short_mode_runs_the_defaults_then_each_fixed_value():
    calls = []
    seen = run_explorer(None, [Slider("W1", 0, 3, 0.1, 1.0), Slider("W3", -1, 3, 0.1, 0.5)], calls.append,
                        fixed=[{"W3": 2.0}, {"W1": 0.0}], short=True)
    assert calls == seen == [{"W1": 1.0, "W3": 0.5}, {"W1": 1.0, "W3": 2.0}, {"W1": 0.0, "W3": 0.5}]


def test_fixed_values_must_name_a_slider():
    with pytest.raises(ValueError, match=r"unknown sliders \['W4'\]"):
        run_explorer(None, [Slider("W1", 0, 3, 0.1, 1.0)], print, fixed=[{"W4": 1.0}], short=True)


def test_a_slider_value_outside_its_range_is_refused():
    with pytest.raises(ValueError, match="slider 'd'"):
        Slider("d", 0.0, 1.0, 0.1, 2.0)


def test_in_a_browser_the_sliders_drive_the_update_and_are_removed(meshcat):
    calls = []
    run_explorer(meshcat, [Slider("depth", 0, 4, 1, 2)], calls.append, timeout_s=0.3, short=False)
    assert calls == [{"depth": 2.0}]  # nobody dragged: one update with the starting value
    assert "depth" not in meshcat.GetSliderNames() and STOP_BUTTON not in meshcat.GetButtonNames()

"""The arms' command period lies on the plant's steps, so the simulator stops only where the plant steps."""

import math

import pytest
from pydrake.systems.framework import Diagram, DiagramBuilder

from bimanual.skills.motion import add_pose_controller
from bimanual.station.builder import make_station, station_plant
from bimanual.station.iiwa_driver import command_period
from bimanual.station.scenario import load_scenario


def _leaves(system, path=""):
    """Yields (path, leaf system) for every leaf under ``system``."""
    path = f"{path}/{system.get_name()}"
    if isinstance(system, Diagram):
        for child in system.GetSystems():
            yield from _leaves(child, path)
    else:
        yield path, system


@pytest.mark.parametrize(("time_step", "expected"), [(0.003, 0.006), (0.001, 0.005), (0.002, 0.004),
                                                     (0.0045, 0.0045), (0.01, 0.01)])
def test_command_period_is_the_whole_number_of_plant_steps_nearest_5_ms(time_step, expected):
    assert command_period(time_step) == pytest.approx(expected, abs=1e-12)
    assert command_period(time_step, nominal=0.05) / time_step == pytest.approx(round(0.05 / time_step))


@pytest.mark.parametrize("bad", [0.0, -0.003, math.nan])
def test_command_period_rejects_a_step_that_is_not_positive(bad):
    with pytest.raises(ValueError, match="time_step"):
        command_period(bad)


def test_every_arm_command_event_of_the_handover_falls_on_the_plants_step():
    scenario = load_scenario("handover")
    builder = DiagramBuilder()
    station = builder.AddSystem(make_station(scenario))
    for arm_name in scenario.arms:
        add_pose_controller(builder, station, scenario, arm_name)
    diagram = builder.Build()
    time_step = station_plant(station).time_step()
    periods = {}
    for path, leaf in _leaves(diagram):
        attribute = leaf.GetUniquePeriodicDiscreteUpdateAttribute()
        if attribute is not None and ("pose_controller" in path or ".driver" in path):
            periods[path] = (attribute.period_sec(), attribute.offset_sec())
    assert len(periods) == 8  # per arm: the IK, the interpolator's derivative, the PID, the torque filter
    off_steps = {path: p for path, p in periods.items()
                 if not all(abs(t / time_step - round(t / time_step)) < 1e-9 for t in p)}
    assert off_steps == {}
    assert {p for p, _ in periods.values()} == {time_step, command_period(time_step)}

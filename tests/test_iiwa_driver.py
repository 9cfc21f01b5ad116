"""The discrete iiwa driver: SimIiwaDriver's ports and outputs, no continuous state, the same motion."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.manipulation import IiwaDriver, SimIiwaDriver
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

import bimanual.station.builder as station_builder
from bimanual.station.builder import connect_constant_commands, default_commands, make_station, station_plant
from bimanual.station.iiwa_driver import DiscreteIiwaDriver, discrete_pid, pid_gains
from bimanual.station.scenario import load_scenario
from bimanual.skills.motion import arm_controller_plant

TIME_STEP = 0.002
FILTER_TAU = 0.01


@pytest.fixture(scope="session")
def scenario():
    return load_scenario("handover")


@pytest.fixture(scope="session")
def controller_plant(scenario):
    return arm_controller_plant(make_station(scenario), scenario, "left")


def _drivers(controller_plant):
    """(SimIiwaDriver, DiscreteIiwaDriver) with the same settings."""
    config = IiwaDriver(control_mode="position_only", ext_joint_filter_tau=FILTER_TAU)
    return SimIiwaDriver(config, controller_plant), DiscreteIiwaDriver(controller_plant, TIME_STEP, FILTER_TAU)


def _ports(system, kind: str) -> list[str]:
    get, count = (system.get_input_port, system.num_input_ports) if kind == "in" else (
        system.get_output_port, system.num_output_ports)
    return [get(i).get_name() for i in range(count())]


def test_ports_are_sim_iiwa_drivers(controller_plant):
    reference, driver = _drivers(controller_plant)
    assert _ports(driver, "in") == _ports(reference, "in")
    assert _ports(driver, "out") == _ports(reference, "out")


def test_has_discrete_state_only(controller_plant):
    reference, driver = _drivers(controller_plant)
    assert reference.CreateDefaultContext().num_continuous_states() == 14  # what this driver replaces
    context = driver.CreateDefaultContext()
    assert context.num_continuous_states() == 0
    assert context.num_discrete_state_groups() > 0


def _simulate_open_loop(driver, x, q_desired, tau_contact, seconds):
    """Runs a driver alone on fixed inputs; returns {output port name: value} at ``seconds``."""
    simulator = Simulator(driver)
    context = simulator.get_mutable_context()
    driver.GetInputPort("state").FixValue(context, x)
    driver.GetInputPort("position").FixValue(context, q_desired)
    driver.GetInputPort("generalized_contact_forces").FixValue(context, tau_contact)
    simulator.AdvanceTo(seconds)
    return {name: driver.GetOutputPort(name).Eval(context).copy() for name in _ports(driver, "out")}


@pytest.mark.parametrize("seconds", [0.0, 0.1, 0.5])
def test_outputs_match_sim_iiwa_driver_on_fixed_inputs(controller_plant, seconds):
    """Same gains, limits, integral and filter: each output at t is SimIiwaDriver's at t + h.

    The discrete states take their first step at t = 0 and hold each step's result until the
    next, so they lead the continuous ones by one period h (on constant inputs the zero-order
    hold and the integral's Euler step are exact). By 0.5 s the integral term is about 4e-3 N m
    of torque, so the tolerance also tells whether the integral is there.
    """
    rng = np.random.default_rng(7)
    q = rng.uniform(-1, 1, 7)
    x = np.concatenate([q, rng.uniform(-0.05, 0.05, 7)])
    q_desired = q + rng.uniform(-0.002, 0.002, 7)  # small errors: the torque limits do not clip
    tau_contact = rng.uniform(-5, 5, 7)
    reference, driver = _drivers(controller_plant)
    expected = _simulate_open_loop(reference, x, q_desired, tau_contact, seconds + TIME_STEP)
    got = _simulate_open_loop(driver, x, q_desired, tau_contact, seconds)
    for name, value in expected.items():
        np.testing.assert_allclose(got[name], value, rtol=1e-5, atol=1e-6, err_msg=name)
    assert np.all(np.abs(expected["actuation"]) < controller_plant.GetEffortUpperLimits())  # none clipped


def test_torque_limits_clip_like_sim_iiwa_driver(controller_plant):
    reference, driver = _drivers(controller_plant)
    x, q_desired, tau = np.zeros(14), np.full(7, 0.5), np.zeros(7)
    expected = _simulate_open_loop(reference, x, q_desired, tau, 0.0)["actuation"]
    got = _simulate_open_loop(driver, x, q_desired, tau, 0.0)["actuation"]
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(np.abs(got), controller_plant.GetEffortUpperLimits())


def test_discrete_pid_integrates_the_position_error():
    kp, ki, kd = pid_gains(None, 7)
    pid = discrete_pid(kp, ki, kd, TIME_STEP)
    simulator = Simulator(pid)
    context = simulator.get_mutable_context()
    error = np.linspace(-0.01, 0.01, 7)
    pid.get_input_port().FixValue(context, np.concatenate([error, np.zeros(7), np.zeros(14)]))
    simulator.AdvanceTo(1.0)
    np.testing.assert_allclose(context.get_discrete_state_vector().value(), error, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(pid.get_output_port().Eval(context), kp * error + ki * error, rtol=1e-9)


def test_bad_gains_name_the_key(controller_plant):
    with pytest.raises(ValueError, match="desired_kp_gains"):
        DiscreteIiwaDriver(controller_plant, TIME_STEP, FILTER_TAU, kp=[100.0] * 6)
    with pytest.raises(ValueError, match="time_period"):
        DiscreteIiwaDriver(controller_plant, 0.0, FILTER_TAU)


def _joint_trajectory(scenario, seconds: float) -> tuple[np.ndarray, int]:
    """Moves the left arm's joints by 0.1-0.3 rad (a step command) in a station; returns (q samples, xc size)."""
    builder = DiagramBuilder()
    station = builder.AddSystem(make_station(scenario))
    commands = default_commands(station, scenario)
    q0 = commands["iiwa_left.position"]
    step = builder.AddSystem(ConstantVectorSource(q0 + np.linspace(0.1, 0.3, 7)))
    builder.Connect(step.get_output_port(), station.GetInputPort("iiwa_left.position"))
    del commands["iiwa_left.position"]
    connect_constant_commands(builder, station, commands)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    plant = station_plant(station)
    iiwa = plant.GetModelInstanceByName("iiwa_left")
    samples = []
    for t in np.arange(0.05, seconds + 1e-9, 0.05):
        simulator.AdvanceTo(t)
        samples.append(plant.GetPositions(plant.GetMyContextFromRoot(simulator.get_context()), iiwa))
    return np.array(samples), simulator.get_context().num_continuous_states()


def test_station_arm_moves_as_with_sim_iiwa_driver(scenario, monkeypatch):
    """A joint step command in the station: the arm moves as with SimIiwaDriver, to rounding.

    Between two plant steps the drivers' inputs are constant, so the continuous integral and
    filter integrate constants, which the discrete steps (and the plant step reading the state
    before them) reproduce.
    """
    q_discrete, continuous = _joint_trajectory(scenario, 0.5)
    assert continuous == 0  # the station has no continuous state: the simulator takes no integrator steps
    monkeypatch.setattr(station_builder, "add_iiwa_driver", station_builder.add_sim_iiwa_driver)
    q_reference, continuous = _joint_trajectory(scenario, 0.5)
    assert continuous == 28
    moved = np.abs(q_reference[-1] - q_reference[0]).max()
    assert moved > 0.05  # the arm moves (the comparison is not of two still arms)
    assert np.abs(q_discrete - q_reference).max() < 1e-9

"""The simulated iiwa's position-control driver, with discrete states only.

``DiscreteIiwaDriver`` is pydrake's ``SimIiwaDriver`` in ``position_only`` mode, system for
system and port for port, except for its two continuous states, which it updates at the plant's
time step instead:

- the PID integral of ``InverseDynamicsController`` (gain ki = 1 s^-2 on the joint position
  error), which this driver computes as a discrete ``LinearSystem``: the PID's output and the
  integral's forward-Euler step;
- the first-order low-pass filter of the external torque (time constant
  ``IiwaDriver.ext_joint_filter_tau``), which ``DiscreteTimeApproximation`` turns into its exact
  zero-order-hold twin.

Why: the plant is discrete, so these 28 numbers (two arms) are the station's only continuous
state, and they make the Simulator run its error-controlled integrator between every two plant
steps, each stage of it invalidating the diagram's caches. Without them the Simulator steps from
event to event and a trial's simulation takes less CPU time (``benchmarks/RESULTS.md``, *Trial
speed*). The motion is the same to rounding: the driver's inputs change only at the diagram's
events (the plant's step, the command's), so the continuous integral and filter integrate
constants, which the discrete steps reproduce; a command that changes between two plant steps
(a 5 ms controller against the 2 ms plant) enters the integral at the next step, a
ki h^2 |dq| difference (``tests/test_iiwa_driver.py`` compares this driver with
``SimIiwaDriver``, alone and in the station).
"""

from __future__ import annotations

import numpy as np
from pydrake.manipulation import kIiwaLcmStatusPeriod
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import DiscreteTimeApproximation
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import (
    Demultiplexer,
    LinearSystem,
    MatrixGain,
    Multiplexer,
    PassThrough,
    Saturation,
    StateInterpolatorWithDiscreteDerivative,
)

IIWA_DEFAULT_KP = (2000.0, 1500.0, 1500.0, 1500.0, 1500.0, 500.0, 500.0)
"""SimIiwaDriver's default position gains (1/s^2, from KUKA's FRI driver); kd = 2 sqrt(kp), ki = 1."""
IIWA_KI = 1.0


def pid_gains(kp: np.ndarray | list[float] | None, num_positions: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Returns SimIiwaDriver's (kp, ki, kd): the given or default kp, critical damping, ki = 1.

    Raises:
        ValueError: ``kp`` has the wrong length or a negative gain.
    """
    kp = np.asarray(IIWA_DEFAULT_KP if kp is None else kp, dtype=float)
    if kp.shape != (num_positions,) or np.any(kp < 0):
        raise ValueError(f"desired_kp_gains: {kp.tolist()}; expected {num_positions} numbers >= 0")
    return kp, np.full(num_positions, IIWA_KI), 2.0 * np.sqrt(kp)


def discrete_pid(kp: np.ndarray, ki: np.ndarray, kd: np.ndarray, time_period: float) -> LinearSystem:
    """Returns a PID on joint states as a discrete LinearSystem.

    Input u = [x_desired; x] (each [q; v]); state z, the integral of q_desired - q, stepped
    z <- z + h (q_desired - q); output kp (q_d - q) + kd (v_d - v) + ki z, the desired
    acceleration (as ``PidController`` inside ``InverseDynamicsController``).
    """
    n = len(kp)
    eye, zero = np.eye(n), np.zeros((n, n))
    B = np.hstack([eye, zero, -eye, zero])
    D = np.hstack([np.diag(kp), np.diag(kd), -np.diag(kp), -np.diag(kd)])
    return LinearSystem(A=eye, B=time_period * B, C=np.diag(ki), D=D, time_period=time_period)


def discrete_low_pass_filter(time_constant: float, size: int, time_period: float) -> LinearSystem:
    """Returns the zero-order-hold discretization of a first-order low-pass filter (y = x)."""
    eye = np.eye(size)
    continuous = LinearSystem(A=-eye / time_constant, B=eye / time_constant, C=eye, D=np.zeros((size, size)))
    return DiscreteTimeApproximation(continuous, time_period)


class DiscreteIiwaDriver(Diagram):
    """SimIiwaDriver (position_only) whose PID integral and torque filter are discrete.

    .. pydrake_system::

        name: DiscreteIiwaDriver
        input_ports:
        - state
        - generalized_contact_forces
        - position
        output_ports:
        - velocity_commanded
        - actuation
        - position_commanded
        - position_measured
        - velocity_estimated
        - state_estimated
        - torque_commanded
        - torque_measured
        - torque_external

    ``state`` and ``generalized_contact_forces`` take the plant's per-instance outputs of those
    names; ``actuation`` feeds the plant's actuation input.
    """

    def __init__(self, controller_plant: MultibodyPlant, time_period: float, ext_joint_filter_tau: float = 0.01,
                 kp: np.ndarray | list[float] | None = None):
        """Args:
            controller_plant: The arm's controller plant (kept by reference: it must outlive this).
            time_period: The discrete states' period (s): the plant's time step.
            ext_joint_filter_tau: The external-torque filter's time constant (s).
            kp: Position gains (default ``IIWA_DEFAULT_KP``).
        """
        super().__init__()
        if not time_period > 0 or not ext_joint_filter_tau > 0:
            raise ValueError(f"time_period {time_period} and ext_joint_filter_tau {ext_joint_filter_tau}: "
                             "expected numbers > 0")
        n = controller_plant.num_positions()
        kp, ki, kd = pid_gains(kp, n)
        builder = DiagramBuilder()
        state = builder.AddNamedSystem("demultiplexer", Demultiplexer(2 * n, n))
        builder.ExportInput(state.get_input_port(), "state")
        contact = builder.AddNamedSystem("low_pass_filter", discrete_low_pass_filter(ext_joint_filter_tau, n,
                                                                                     time_period))
        builder.ExportInput(contact.get_input_port(), "generalized_contact_forces")
        desired = builder.AddNamedSystem("velocity_interpolator", StateInterpolatorWithDiscreteDerivative(
            n, kIiwaLcmStatusPeriod, suppress_initial_transient=True))
        builder.ExportInput(desired.get_input_port(), "position")
        force = self._add_inverse_dynamics(builder, controller_plant, desired, discrete_pid(kp, ki, kd, time_period))
        commanded = builder.AddNamedSystem("commanded_demultiplexer", Demultiplexer(2 * n, n))
        builder.Connect(desired.GetOutputPort("state"), commanded.get_input_port())
        builder.ExportOutput(commanded.get_output_port(1), "velocity_commanded")
        limiter = builder.AddNamedSystem("torque_limiter", Saturation(controller_plant.GetEffortLowerLimits(),
                                                                      controller_plant.GetEffortUpperLimits()))
        builder.Connect(force, limiter.get_input_port())
        to_actuation = builder.AddNamedSystem(
            "B⁻¹", MatrixGain(np.linalg.pinv(controller_plant.MakeActuationMatrix())))
        builder.Connect(limiter.get_output_port(), to_actuation.get_input_port())
        builder.ExportOutput(to_actuation.get_output_port(), "actuation")
        position = builder.AddNamedSystem("position_pass_through", PassThrough(n))
        builder.ConnectInput("position", position.get_input_port())
        builder.ExportOutput(position.get_output_port(), "position_commanded")
        builder.ExportOutput(state.get_output_port(0), "position_measured")
        builder.ExportOutput(state.get_output_port(1), "velocity_estimated")
        state_pass = builder.AddNamedSystem("state_pass_through", PassThrough(2 * n))
        builder.ConnectInput("state", state_pass.get_input_port())
        builder.ExportOutput(state_pass.get_output_port(), "state_estimated")
        builder.ExportOutput(limiter.get_output_port(), "torque_commanded")
        builder.ExportOutput(limiter.get_output_port(), "torque_measured")
        builder.ExportOutput(contact.get_output_port(), "torque_external")
        builder.BuildInto(self)

    @staticmethod
    def _add_inverse_dynamics(builder: DiagramBuilder, controller_plant: MultibodyPlant, desired, pid: LinearSystem):
        """Adds the PID and inverse dynamics (``InverseDynamicsController``'s parts); returns the force port."""
        n = controller_plant.num_positions()
        pid_inputs = builder.AddNamedSystem("pid_inputs", Multiplexer([2 * n, 2 * n]))
        builder.Connect(desired.GetOutputPort("state"), pid_inputs.get_input_port(0))
        builder.ConnectInput("state", pid_inputs.get_input_port(1))
        builder.AddNamedSystem("pid", pid)
        builder.Connect(pid_inputs.get_output_port(), pid.get_input_port())
        inverse_dynamics = builder.AddNamedSystem("inverse_dynamics", InverseDynamics(controller_plant))
        builder.Connect(pid.get_output_port(), inverse_dynamics.GetInputPort("desired_acceleration"))
        builder.ConnectInput("state", inverse_dynamics.GetInputPort("estimated_state"))
        return inverse_dynamics.GetOutputPort("generalized_force")

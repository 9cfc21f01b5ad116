"""End-effector position control: command each arm's gripper pose X_WG in the world frame.

As in the paper, each arm is driven by Drake's ``DifferentialInverseKinematicsIntegrator``
(position control): every ``time_step`` it solves a small QP for joint velocities that move
the gripper frame G toward the desired pose within the joint position and velocity limits,
integrates them, and sends the joint positions to the arm's driver.

One arm's wiring, made by ``add_pose_controller`` (the same code for ``left`` and ``right``)::

    X_WG_desired ──► ┌──────────────────────┐ joint_positions ──► station <iiwa>.position
                     │ <arm>.pose_controller│ tracking_error  (|p error| m, angle rad)
    station          │  diff_ik             │ tracking_ok     (bool)
    <iiwa>.state_ ──►│  tracking_monitor    │ X_WG_measured   (RigidTransform)
      estimated      └──────────────────────┘

Feed ``X_WG_desired`` from a ``PoseTrajectorySource`` (a ``PiecewisePose``, see
``bimanual.skills.trajectories``) or from your own LeafSystem with an abstract RigidTransform output.

Reachability is checked twice: ahead of time by ``check_reachable`` (inverse kinematics from a
few seeds), and at run time by the controller's ``tracking_error`` / ``tracking_ok`` outputs,
which compare the *measured* gripper pose with the desired one. Differential IK itself only logs
a warning ("stuck") for an unreachable target: it moves as far as the limits let it and stays.
"""

from __future__ import annotations

import dataclasses as dc
from pathlib import Path

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import (
    DifferentialInverseKinematicsIntegrator,
    DifferentialInverseKinematicsParameters,
    InverseKinematics,
)
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex, Frame
from pydrake.solvers import Solve
from pydrake.systems.framework import Context, Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial, PiecewisePose

from bimanual.station.scenario import ArmConfig, Scenario
from bimanual.station.builder import IIWA_LINK_BASE, WSG_BODY, make_controller_plant, station_plant
from bimanual.skills.trajectories import pose_distance

POSITION_TOLERANCE = 1e-3  # m: check_reachable's position tolerance
ANGLE_TOLERANCE = 0.01  # rad: check_reachable's orientation tolerance
TRACKING_POSITION_TOLERANCE = 0.03  # m: tracking_ok is False beyond this position error
TRACKING_ANGLE_TOLERANCE = 0.15  # rad: ... or beyond this orientation error
_SLACK = 1.01  # IK solutions sit on the tolerance boundary (the cost pulls toward the seed)


# ---------------------------------------------------------------------------------------------
# Frames and the controller plant


def gripper_frame(controller_plant: MultibodyPlant) -> Frame:
    """Returns the gripper frame G of an arm's controller plant (the lumped gripper body).

    Args:
        controller_plant: A plant from ``bimanual.station.builder.make_controller_plant``.

    Returns:
        The body frame of the one body named ``<wsg>_lumped``.
    """
    bodies = [
        controller_plant.get_body(BodyIndex(index))
        for index in range(controller_plant.num_bodies())
        if controller_plant.get_body(BodyIndex(index)).name().endswith("_lumped")
    ]
    if len(bodies) != 1:
        raise ValueError(f"expected one '<wsg>_lumped' body in the controller plant, found {len(bodies)}")
    return bodies[0].body_frame()


def arm_controller_plant(
    station: Diagram,
    scenario: Scenario,
    arm_name: str,
    canonical: bool | None = None,
    drake_models: str | Path | None = None,
) -> MultibodyPlant:
    """Returns a new controller plant of one arm, as the station's driver uses.

    Args:
        station: A station from ``make_station(scenario, canonical=..., drake_models=...)``.
        scenario: The station's scenario.
        arm_name: ``left`` or ``right`` (a key of ``scenario.arms``).
        canonical: As given to ``make_station`` (default: ``BIMANUAL_CANONICAL_MODELS``).
        drake_models: As given to ``make_station``.

    Returns:
        The arm's 7-dof controller plant (world-welded base, lumped gripper ``<wsg>_lumped``).
    """
    arm = _arm(scenario, arm_name)
    return make_controller_plant(station_plant(station), arm, scenario, canonical, drake_models)


def gripper_pose(plant: MultibodyPlant, plant_context: Context, arm: ArmConfig) -> RigidTransform:
    """Returns X_WG, the measured pose of an arm's gripper frame (``<wsg>::body``) in world.

    Args:
        plant: The station's plant.
        plant_context: The plant's context (e.g. ``plant.GetMyContextFromRoot(root_context)``).
        arm: The arm.

    Returns:
        X_WG.
    """
    wsg = plant.GetModelInstanceByName(arm.wsg)
    return plant.GetFrameByName(WSG_BODY, wsg).CalcPoseInWorld(plant_context)


def pose_error(X_WD: RigidTransform, X_WG: RigidTransform) -> tuple[float, float]:
    """Returns how far a pose X_WG is from a desired pose X_WD.

    Returns:
        (position error in m, orientation error angle in rad, in [0, pi]).
    """
    return pose_distance(X_WD, X_WG)


def _arm(scenario: Scenario, arm_name: str) -> ArmConfig:
    if arm_name not in scenario.arms:
        raise KeyError(f"scenario '{scenario.name}' has no arm '{arm_name}'; arms: {', '.join(scenario.arms)}")
    return scenario.arms[arm_name]


# ---------------------------------------------------------------------------------------------
# Reachability ahead of time


@dc.dataclass
class ReachResult:
    """Whether inverse kinematics puts the gripper at a pose.

    Attributes:
        reachable: True if a solution is within the tolerances.
        q: The joint positions found (the best attempt when unreachable).
        position_error: |p_WG(q) - p_WG_target| (m).
        angle_error: Orientation error of G at q (rad).
        X_WG: The target pose.
    """

    reachable: bool
    q: np.ndarray
    position_error: float
    angle_error: float
    X_WG: RigidTransform

    def __bool__(self) -> bool:
        return self.reachable

    def describe(self) -> str:
        """Returns a one-line description for messages."""
        p = np.round(self.X_WG.translation(), 3).tolist()
        state = "reachable" if self.reachable else "UNREACHABLE"
        return (f"target p_WG = {p}: {state} (best IK: position error {1e3 * self.position_error:.1f} mm, "
                f"orientation error {self.angle_error:.3f} rad)")


class UnreachableError(RuntimeError):
    """A gripper pose the arm cannot reach; ``.result`` holds the ``ReachResult``."""

    def __init__(self, result: ReachResult):
        super().__init__(result.describe())
        self.result = result


def check_reachable(
    controller_plant: MultibodyPlant,
    X_WG: RigidTransform,
    q_seed: np.ndarray,
    position_tolerance: float = POSITION_TOLERANCE,
    angle_tolerance: float = ANGLE_TOLERANCE,
    raise_if_unreachable: bool = False,
) -> ReachResult:
    """Checks with inverse kinematics whether the arm can put its gripper at X_WG.

    Solves IK (joint limits; position within ``position_tolerance``, orientation within
    ``angle_tolerance``; cost: distance to the seed) from two seeds: ``q_seed``, and ``q_seed``
    with joint 1 turned toward the target.

    Args:
        controller_plant: The arm's controller plant (``arm_controller_plant``).
        X_WG: The target gripper pose in world.
        q_seed: The arm's current joint positions (7).
        position_tolerance: Allowed position error (m).
        angle_tolerance: Allowed orientation error (rad).
        raise_if_unreachable: Raise instead of returning an unreachable result.

    Returns:
        The ``ReachResult`` (truthy when reachable).

    Raises:
        UnreachableError: if unreachable and ``raise_if_unreachable``.
    """
    G = gripper_frame(controller_plant)
    W = controller_plant.world_frame()
    q_seed = np.asarray(q_seed, dtype=float)
    p_WG = X_WG.translation()
    half = position_tolerance / np.sqrt(3.0)  # the box's corners lie within the tolerance
    ik = InverseKinematics(controller_plant)
    ik.AddPositionConstraint(G, np.zeros(3), W, p_WG - half, p_WG + half)
    ik.AddOrientationConstraint(G, RotationMatrix(), W, X_WG.rotation(), angle_tolerance)
    ik.prog().AddQuadraticErrorCost(np.eye(len(q_seed)), q_seed, ik.q())
    context = controller_plant.CreateDefaultContext()
    best = None
    for seed in _seeds(controller_plant, p_WG, q_seed):
        ik.prog().SetInitialGuess(ik.q(), seed)
        result = Solve(ik.prog())
        q = result.GetSolution(ik.q())
        controller_plant.SetPositions(context, q)
        position, angle = pose_error(X_WG, G.CalcPoseInWorld(context))
        within = position <= _SLACK * position_tolerance and angle <= _SLACK * angle_tolerance
        attempt = ReachResult(bool(result.is_success() and within), q, position, angle, X_WG)
        if attempt.reachable:
            return attempt
        if best is None or attempt.position_error < best.position_error:
            best = attempt
    if raise_if_unreachable:
        raise UnreachableError(best)
    return best


def joint_path_poses(controller_plant: MultibodyPlant, q_from: np.ndarray, q_to: np.ndarray,
                     max_step: float = 0.15) -> list[RigidTransform]:
    """Returns gripper poses along the straight joint-space line from ``q_from`` to ``q_to``.

    Differential IK follows a straight line in *task* space, which can run a joint into its
    limit although both ends are reachable (the IK solution of the end lies elsewhere). Both
    ends lie inside the joint limits, a box, so the joint-space line does too; commanding its
    poses as key frames lets differential IK follow a path the arm can take.

    Args:
        controller_plant: The arm's controller plant.
        q_from: Joint positions at the start (7).
        q_to: Joint positions at the end (7), e.g. ``check_reachable(...).q``.
        max_step: Largest joint change between consecutive poses (rad).

    Returns:
        X_WG at each intermediate sample and at the end (the start is left out).
    """
    q_from, q_to = np.asarray(q_from, dtype=float), np.asarray(q_to, dtype=float)
    steps = max(1, int(np.ceil(np.max(np.abs(q_to - q_from)) / max_step)))
    G = gripper_frame(controller_plant)
    context = controller_plant.CreateDefaultContext()
    poses = []
    for s in np.linspace(0.0, 1.0, steps + 1)[1:]:
        controller_plant.SetPositions(context, (1 - s) * q_from + s * q_to)
        poses.append(G.CalcPoseInWorld(context))
    return poses


def _seeds(controller_plant: MultibodyPlant, p_WT: np.ndarray, q_seed: np.ndarray) -> list[np.ndarray]:
    """Returns IK seeds: q_seed, and q_seed with joint 1 turned toward the target point."""
    context = controller_plant.CreateDefaultContext()
    X_WB = controller_plant.GetFrameByName(IIWA_LINK_BASE).CalcPoseInWorld(context)
    p_BT = X_WB.inverse().multiply(p_WT)
    toward = q_seed.copy()
    lower, upper = controller_plant.GetPositionLowerLimits(), controller_plant.GetPositionUpperLimits()
    toward[0] = np.clip(np.arctan2(p_BT[1], p_BT[0]), lower[0], upper[0])
    return [q_seed, toward]


# ---------------------------------------------------------------------------------------------
# Reachability at run time


class TrackingMonitor(LeafSystem):
    """Compares an arm's measured gripper pose with the desired one.

    Input ports:
        X_WG_desired: abstract RigidTransform.
        robot_state: the arm's measured state [q, v] (14).

    Output ports:
        X_WG_measured: abstract RigidTransform, forward kinematics of the measured q.
        tracking_error: [position error (m), orientation error angle (rad)].
        tracking_ok: abstract bool, both errors within the tolerances.
    """

    def __init__(
        self,
        controller_plant: MultibodyPlant,
        position_tolerance: float = TRACKING_POSITION_TOLERANCE,
        angle_tolerance: float = TRACKING_ANGLE_TOLERANCE,
    ):
        """Args: the arm's controller plant, and the tolerances of ``tracking_ok``."""
        super().__init__()
        self._plant = controller_plant
        self._G = gripper_frame(controller_plant)
        self._plant_context = controller_plant.CreateDefaultContext()  # scratch for kinematics
        self._tolerances = (position_tolerance, angle_tolerance)
        self._desired = self.DeclareAbstractInputPort("X_WG_desired", AbstractValue.Make(RigidTransform()))
        self._state = self.DeclareVectorInputPort("robot_state", controller_plant.num_multibody_states())
        self.DeclareAbstractOutputPort(
            "X_WG_measured", lambda: AbstractValue.Make(RigidTransform()), self._calc_measured
        )
        self.DeclareVectorOutputPort("tracking_error", 2, self._calc_error)
        self.DeclareAbstractOutputPort("tracking_ok", lambda: AbstractValue.Make(True), self._calc_ok)

    def _measured(self, context: Context) -> RigidTransform:
        q = self._state.Eval(context)[: self._plant.num_positions()]
        self._plant.SetPositions(self._plant_context, q)
        return self._G.CalcPoseInWorld(self._plant_context)

    def _errors(self, context: Context) -> tuple[float, float]:
        return pose_error(self._desired.Eval(context), self._measured(context))

    def _calc_measured(self, context: Context, output: AbstractValue) -> None:
        output.set_value(self._measured(context))

    def _calc_error(self, context: Context, output) -> None:
        output.SetFromVector(np.array(self._errors(context)))

    def _calc_ok(self, context: Context, output: AbstractValue) -> None:
        position, angle = self._errors(context)
        output.set_value(bool(position <= self._tolerances[0] and angle <= self._tolerances[1]))


# ---------------------------------------------------------------------------------------------
# The pose controller


def make_diff_ik_parameters(
    controller_plant: MultibodyPlant,
    time_step: float,
    q_nominal: np.ndarray | None = None,
    joint_velocity_scale: float = 1.0,
    joint_centering_gain: float = 1.0,
) -> DifferentialInverseKinematicsParameters:
    """Returns differential IK parameters with the arm model's joint limits.

    Joint position limits and velocity limits (scaled by ``joint_velocity_scale``) come from
    the model. Acceleration limits are left out on purpose: the integrator linearizes about a
    context whose velocities are always zero, so an acceleration limit a would cap every joint
    speed at a * time_step (e.g. 10 rad/s^2 * 5 ms = 0.05 rad/s).

    Args:
        controller_plant: The arm's controller plant.
        time_step: The integrator's period (s).
        q_nominal: The posture the redundant joint is pulled toward (default: zeros).
        joint_velocity_scale: Fraction of the model's joint velocity limits to allow, in (0, 1].
        joint_centering_gain: Gain (1/s) of the pull toward ``q_nominal`` (in J's null space).

    Returns:
        The parameters.
    """
    if not 0 < joint_velocity_scale <= 1:
        raise ValueError(f"joint_velocity_scale must be in (0, 1], got {joint_velocity_scale}")
    n = controller_plant.num_positions()
    params = DifferentialInverseKinematicsParameters(n, controller_plant.num_velocities())
    params.set_time_step(time_step)
    params.set_joint_position_limits(
        (controller_plant.GetPositionLowerLimits(), controller_plant.GetPositionUpperLimits())
    )
    params.set_joint_velocity_limits(
        (joint_velocity_scale * controller_plant.GetVelocityLowerLimits(),
         joint_velocity_scale * controller_plant.GetVelocityUpperLimits())
    )
    if q_nominal is not None:
        params.set_nominal_joint_position(np.asarray(q_nominal, dtype=float))
    params.set_joint_centering_gain(joint_centering_gain * np.eye(n))
    return params


class PoseController(Diagram):
    """One arm's gripper pose controller: differential IK integrator + tracking monitor.

    Input ports:
        X_WG_desired: abstract RigidTransform, the desired gripper pose in world (required).
        robot_state: the arm's measured state [q, v] (14); seeds the integrator at
            initialization and feeds the tracking monitor (required).
        use_robot_state: optional abstract bool; when True, differential IK linearizes about
            the measured joints instead of its own integrated command (re-seeding).

    Output ports:
        joint_positions: the joint position command (7), for ``<iiwa>.position``.
        tracking_error: [position error (m), angle (rad)], measured vs desired gripper pose.
        tracking_ok: abstract bool, ``tracking_error`` within the tolerances.
        X_WG_measured: abstract RigidTransform, the measured gripper pose.
    """

    def __init__(
        self,
        controller_plant: MultibodyPlant,
        time_step: float = 0.005,
        q_nominal: np.ndarray | None = None,
        joint_velocity_scale: float = 1.0,
        joint_centering_gain: float = 1.0,
        position_tolerance: float = TRACKING_POSITION_TOLERANCE,
        angle_tolerance: float = TRACKING_ANGLE_TOLERANCE,
    ):
        """Args: see ``make_diff_ik_parameters`` and ``TrackingMonitor``."""
        super().__init__()
        self._controller_plant = controller_plant
        params = make_diff_ik_parameters(
            controller_plant, time_step, q_nominal, joint_velocity_scale, joint_centering_gain
        )
        builder = DiagramBuilder()
        integrator = builder.AddNamedSystem(
            "diff_ik",
            DifferentialInverseKinematicsIntegrator(
                controller_plant, gripper_frame(controller_plant), time_step, params
            ),
        )
        monitor = builder.AddNamedSystem(
            "tracking_monitor", TrackingMonitor(controller_plant, position_tolerance, angle_tolerance)
        )
        builder.ExportInput(integrator.GetInputPort("X_AE_desired"), "X_WG_desired")
        builder.ConnectInput("X_WG_desired", monitor.GetInputPort("X_WG_desired"))
        builder.ExportInput(integrator.GetInputPort("robot_state"), "robot_state")
        builder.ConnectInput("robot_state", monitor.GetInputPort("robot_state"))
        builder.ExportInput(integrator.GetInputPort("use_robot_state"), "use_robot_state")
        builder.ExportOutput(integrator.GetOutputPort("joint_positions"), "joint_positions")
        for name in ("tracking_error", "tracking_ok", "X_WG_measured"):
            builder.ExportOutput(monitor.GetOutputPort(name), name)
        builder.BuildInto(self)
        self._integrator = integrator

    def controller_plant(self) -> MultibodyPlant:
        """Returns the arm's controller plant."""
        return self._controller_plant

    def integrator(self) -> DifferentialInverseKinematicsIntegrator:
        """Returns the ``DifferentialInverseKinematicsIntegrator`` inside."""
        return self._integrator

    def SetPositions(self, root_context: Context, q: np.ndarray) -> None:
        """Sets the integrator's joint position state (``Simulator.Initialize`` also does it,
        from ``robot_state``).

        Args:
            root_context: The root diagram's context (or this diagram's own).
            q: Joint positions (7).
        """
        context = self._integrator.GetMyMutableContextFromRoot(root_context)
        self._integrator.SetPositions(context, np.asarray(q, dtype=float))


def add_pose_controller(
    builder: DiagramBuilder,
    station: Diagram,
    scenario: Scenario,
    arm_name: str,
    time_step: float = 0.005,
    joint_velocity_scale: float = 1.0,
    joint_centering_gain: float = 1.0,
    position_tolerance: float = TRACKING_POSITION_TOLERANCE,
    angle_tolerance: float = TRACKING_ANGLE_TOLERANCE,
    canonical: bool | None = None,
    drake_models: str | Path | None = None,
) -> PoseController:
    """Adds one arm's ``PoseController`` named ``<arm_name>.pose_controller`` and wires it.

    Connects ``<iiwa>.state_estimated`` -> ``robot_state`` and ``joint_positions`` ->
    ``<iiwa>.position``; you connect ``X_WG_desired`` (e.g. ``add_pose_trajectory_source``).
    The integrator starts at the arm's measured joints when the Simulator initializes.

    Args:
        builder: The builder the station was added to.
        station: The station (``make_station(scenario)``).
        scenario: Its scenario.
        arm_name: ``left`` or ``right``.
        time_step: Differential IK period (s).
        joint_velocity_scale: Fraction of the model's joint velocity limits to use.
        joint_centering_gain: Null-space pull (1/s) toward the arm's default posture.
        position_tolerance: ``tracking_ok`` position tolerance (m).
        angle_tolerance: ``tracking_ok`` orientation tolerance (rad).
        canonical: The station's model mode (as given to ``make_station``).
        drake_models: The station's drake_models path (as given to ``make_station``).

    Returns:
        The controller system (already in ``builder``).
    """
    arm = _arm(scenario, arm_name)
    plant = station_plant(station)
    q_default = plant.GetDefaultPositions(plant.GetModelInstanceByName(arm.iiwa))
    controller = builder.AddSystem(
        PoseController(
            arm_controller_plant(station, scenario, arm_name, canonical, drake_models),
            time_step=time_step,
            q_nominal=q_default,
            joint_velocity_scale=joint_velocity_scale,
            joint_centering_gain=joint_centering_gain,
            position_tolerance=position_tolerance,
            angle_tolerance=angle_tolerance,
        )
    )
    controller.set_name(f"{arm_name}.pose_controller")
    builder.Connect(station.GetOutputPort(f"{arm.iiwa}.state_estimated"), controller.GetInputPort("robot_state"))
    builder.Connect(controller.GetOutputPort("joint_positions"), station.GetInputPort(f"{arm.iiwa}.position"))
    return controller


# ---------------------------------------------------------------------------------------------
# Trajectory sources


class PoseTrajectorySource(LeafSystem):
    """Outputs a ``PiecewisePose`` evaluated at the context time.

    Before the trajectory's start it outputs the first pose, after its end the last one.

    Output ports:
        X_WG: abstract RigidTransform.
    """

    def __init__(self, trajectory: PiecewisePose):
        """Args: the pose trajectory (e.g. ``bimanual.skills.trajectories.pose_trajectory``)."""
        super().__init__()
        self._trajectory = trajectory
        self.DeclareAbstractOutputPort("X_WG", lambda: AbstractValue.Make(RigidTransform()), self._calc)

    def trajectory(self) -> PiecewisePose:
        """Returns the pose trajectory."""
        return self._trajectory

    def _calc(self, context: Context, output: AbstractValue) -> None:
        t = np.clip(context.get_time(), self._trajectory.start_time(), self._trajectory.end_time())
        output.set_value(self._trajectory.GetPose(t))


def add_pose_trajectory_source(
    builder: DiagramBuilder, controller: PoseController, trajectory: PiecewisePose
) -> PoseTrajectorySource:
    """Adds a ``PoseTrajectorySource`` that drives a controller's ``X_WG_desired``.

    Args:
        builder: The builder holding the controller.
        controller: A ``PoseController`` (``add_pose_controller``).
        trajectory: The gripper pose trajectory X_WG(t).

    Returns:
        The source, named ``<controller name>.trajectory``.
    """
    source = builder.AddSystem(PoseTrajectorySource(trajectory))
    source.set_name(f"{controller.get_name()}.trajectory")
    builder.Connect(source.get_output_port(), controller.GetInputPort("X_WG_desired"))
    return source


def add_gripper_trajectory_source(
    builder: DiagramBuilder,
    station: Diagram,
    scenario: Scenario,
    arm_name: str,
    trajectory: PiecewisePolynomial,
) -> TrajectorySource:
    """Adds a ``TrajectorySource`` that drives an arm's ``<wsg>.position`` (finger opening).

    Args:
        builder: The builder the station was added to.
        station: The station.
        scenario: Its scenario.
        arm_name: ``left`` or ``right``.
        trajectory: The opening (m) over time, 1 row (``bimanual.skills.trajectories.gripper_trajectory``);
            the end value is held afterwards.

    Returns:
        The source, named ``<wsg>.opening_trajectory``.
    """
    arm = _arm(scenario, arm_name)
    source = builder.AddSystem(TrajectorySource(trajectory))
    source.set_name(f"{arm.wsg}.opening_trajectory")
    builder.Connect(source.get_output_port(), station.GetInputPort(f"{arm.wsg}.position"))
    return source

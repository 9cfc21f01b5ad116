"""Both arms planned together in joint space, with their whole arms kept apart.

The QCQP (``bimanual.planning.qcqp``) keeps the two *end effectors* apart; the paper notes that
"adding the collision constraints on the whole arm would be more generalizable". This module plans
both arms' joints at once, 14 iiwa joints in one plant (the grippers' fingers held where they are):

1. ``BimanualModel``: a ``RobotDiagram`` of the scenario without its loose objects (arms, grippers,
   floor, bins) and two ``SceneGraphCollisionChecker``: ``checker`` over every body pair (to
   validate) and ``planning_checker`` without the pairs a base link forms with the scene nor an
   arm's own pairs (to plan: fewer pairs, faster distance queries). ``hold`` puts each held object
   on its gripper as a collision box (``HeldObject``: the extent its grasp saw, in the gripper
   frame), added to both checkers' contexts, so the distances count it as part of the arm.
2. ``goal_configuration``: joints that put each gripper in a goal region (a box for the gripper body
   and a cone for its approach axis) with every pair of bodies ``margin_m`` apart; inverse kinematics
   from the seed, then from random restarts. A goal *region*, not a pose: two arms reaching across
   each other often have no collision-free joints for two fixed poses.
3. ``plan_joint_space``: Drake's ``KinematicTrajectoryOptimization`` (a B-spline in joint space):
   shortest duration and path within the iiwa's position and velocity limits and an acceleration
   bound, first without collisions, then with ``MinimumDistanceLowerBoundConstraint`` at
   ``collision_samples`` points and where the first path breaks the margin (none when it keeps
   it already); then a
   refinement: the path is validated densely and the constraint added where the validated distance
   dips below the margin, until it holds or ``refine_rounds`` runs out.
4. ``validate``: the path sampled so that no joint moves more than ``validate_step_rad`` between
   samples, each checked with the full collision checker.
"""

from __future__ import annotations

import dataclasses as dc
import time

import numpy as np
from pydrake.geometry import Box, Sphere
from pydrake.math import BsplineBasis, RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import (
    AngleBetweenVectorsConstraint,
    InverseKinematics,
    MinimumDistanceLowerBoundConstraint,
    PositionConstraint,
)
from pydrake.multibody.parsing import ModelDirectives, ProcessModelDirectives
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.planning import KinematicTrajectoryOptimization, RobotDiagramBuilder, SceneGraphCollisionChecker
from pydrake.solvers import SnoptSolver, Solve, SolverOptions
from pydrake.trajectories import BsplineTrajectory

from bimanual.station.builder import WSG_BODY
from bimanual.station.models import BUNDLED_MODELS, OBJECTS, make_parser
from bimanual.station.scenario import Scenario

BASE_LINKS = ("iiwa_link_0", "iiwa_link_1", "iiwa_link_2")
"""The iiwa links that stay near the base whatever the joints: not checked against the scene in planning."""


PATH_COSTS = ("length", "energy", "none")
"""The costs ``JointSpaceParams.path_cost`` may add to the duration's."""


@dc.dataclass(frozen=True)
class JointSpaceParams:
    """Settings of the joint-space planner.

    Attributes:
        margin_m: The least signed distance between any two bodies that may touch (m).
        influence_m: Distances beyond ``margin_m`` plus this do not enter the constraint (m).
        control_points: The B-spline's control points.
        collision_samples: Where along the path (evenly in the path parameter) the distance is bound
            first: enough that validation seldom finds a dip between them, since every re-solve
            costs more than the samples (``benchmarks/joint_planning.py --collision-samples``).
        sample_spacing: How the ``collision_samples`` spread along the path parameter: "even", or
            "ends" (s = (1 - cos(pi u)) / 2 for even u: denser near the ends, where the arms start and
            end closest).
        free_dips: Whether the first solve also bounds the distance where the shortest path without
            it breaks the margin (``_dips`` of its validation): that is where the arms come close,
            and fewer paths need a re-solve (``benchmarks/joint_planning.py --free-dips``).
        refine_rounds: The most re-solves with the constraint added where validation finds it broken.
        tolerance_m: A path is accepted when its validated distance is at least ``margin_m`` minus this (m).
        max_acceleration: Joint acceleration bound (rad/s^2): the iiwa models carry no acceleration limit.
        velocity_scale: The fraction of the iiwa's joint velocity limits a path may use, in (0, 1].
        max_duration_s: The longest path allowed (s).
        validate_step_rad: The largest joint change between two validated samples (rad).
        goal_tries: Inverse-kinematics attempts for a goal (the seed, then random restarts).
        goal_cone_rad: How far the approach axis may tilt from the goal's (rad).
        optimality_tolerance: SNOPT's major optimality tolerance (None: its default, 1e-6); a path's
            margin is checked by validation, not by optimality, so a looser one stops sooner
            (``benchmarks/joint_planning.py`` compares the two).
        major_iterations_limit: SNOPT's major iterations limit per solve (None: its default, 1000):
            a bound on a solve that wanders; one stopped there still gives a path, taken when
            validation passes (``plan_joint_space``). The swaps of ``benchmarks/joint_planning.py``
            converge well within it.
        feasibility_tolerance: SNOPT's major feasibility tolerance (None: its default, 1e-6): the
            distance bound's violation in m and the ends' in rad a solve stops at; validation, not
            this, decides the margin (``tolerance_m``), and ``within_limits`` the ends (1e-3).
        fallback_control_points, fallback_collision_samples: The finer spline and denser bound
            tried once more, from the straight line, when the first plan fails.
        goal_lower, goal_upper: The goal box around a gripper's nominal position, in world axes,
            searched when the nominal goal has the arms too close (m).
        retry_goal_room_m: When no path reaches the goal (or no goal is found), another goal is
            searched in the same box with twice the tries, keeping ``margin_m`` plus this between
            the bodies: more room at the end leaves the path more room (m).
        retry_goal_apart_rad: The retry's goal differs from the goal that failed by more than this
            in some joint (rad): a goal that already had the room would otherwise come back.
        turns: When no path moves both arms at once, whether the arms may take turns within the
            swap (one arm moves to its goal while the other holds still, then the other).
        path_cost: What the program minimizes beside the duration: "length" (the path's length in
            joint space, a sum of norms of the control points' differences), "energy" (their
            squared differences: a convex quadratic, smooth where the length's norms are not) or
            "none" (the duration alone); ``benchmarks/joint_planning.py --path-cost``.
    """

    margin_m: float = 0.02
    influence_m: float = 0.05
    control_points: int = 6
    collision_samples: int = 24
    sample_spacing: str = "even"
    free_dips: bool = True
    refine_rounds: int = 4
    tolerance_m: float = 0.005
    max_acceleration: float = 4.0
    velocity_scale: float = 1.0
    max_duration_s: float = 10.0
    validate_step_rad: float = 0.01
    goal_tries: int = 10
    goal_cone_rad: float = 0.3
    optimality_tolerance: float | None = 1e-3
    major_iterations_limit: int | None = 150
    feasibility_tolerance: float | None = None
    fallback_control_points: int = 10
    fallback_collision_samples: int = 40
    goal_lower: tuple[float, float, float] = (-0.12, -0.15, 0.0)
    goal_upper: tuple[float, float, float] = (0.12, 0.15, 0.15)
    retry_goal_room_m: float = 0.03
    retry_goal_apart_rad: float = 0.05
    turns: bool = True
    path_cost: str = "length"

    def __post_init__(self):
        if self.path_cost not in PATH_COSTS:
            raise ValueError(f"JointSpaceParams: path_cost must be one of {PATH_COSTS}, got {self.path_cost!r}")
        if self.sample_spacing not in ("even", "ends"):
            raise ValueError(f"JointSpaceParams: sample_spacing must be 'even' or 'ends', got {self.sample_spacing!r}")
        if not 0.0 < self.velocity_scale <= 1.0:
            raise ValueError(f"JointSpaceParams: velocity_scale must be in (0, 1], got {self.velocity_scale}")


@dc.dataclass(frozen=True)
class GoalRegion:
    """Where an arm's gripper body may end: its origin in a box, its approach axis (G_y) in a cone.

    Attributes:
        X_WG: The nominal gripper body pose (the box's centre and the cone's axis).
        lower, upper: The box around the nominal position, in world axes (m).
    """

    X_WG: RigidTransform
    lower: tuple[float, float, float] = (0.0, 0.0, 0.0)
    upper: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self):
        if np.any(np.asarray(self.lower, dtype=float) > np.asarray(self.upper, dtype=float)):
            raise ValueError(f"GoalRegion: lower {self.lower} exceeds upper {self.upper} on some axis")


@dc.dataclass(frozen=True)
class JointSpacePath:
    """A planned path of both arms.

    Attributes:
        trajectory: Every plant position over time (starts at 0 s).
        solved: Whether validation found the margin kept along a path within the limits (see
            ``plan_joint_space``).
        min_distance_m: The smallest distance along the path, from ``validate`` (m).
        compute_s: The wall time of the plan, validation included (s).
        rounds: The solves with the distance constraint (1 plus the refinements; 0 when the
            shortest path without it keeps the margin).
        solver_success: Whether SNOPT reported the last solve solved.
        from_prior: Whether the first solve started from an earlier path (``plan_joint_space``'s ``prior``).
    """

    trajectory: BsplineTrajectory
    solved: bool
    min_distance_m: float
    compute_s: float
    rounds: int = 1
    solver_success: bool = True
    from_prior: bool = False

    @property
    def duration_s(self) -> float:
        """The path's duration (s)."""
        return float(self.trajectory.end_time())


@dc.dataclass(frozen=True)
class HeldObject:
    """An object in a gripper's fingers, as a collision body fixed to the gripper body G.

    Attributes:
        center_G: The box's centre in the gripper body frame (m).
        size: The box's full extents along G's axes (m).
        ball: A ball of diameter ``size[0]`` instead of a box: the stand-in when the extent is unknown.
    """

    center_G: tuple[float, float, float]
    size: tuple[float, float, float]
    ball: bool = False

    def __post_init__(self):
        if np.shape(self.center_G) != (3,) or np.shape(self.size) != (3,) or np.any(np.asarray(self.size) <= 0.0):
            raise ValueError(f"HeldObject: center_G and size need 3 values each, size positive; got "
                             f"center_G={self.center_G}, size={self.size}")

    @classmethod
    def from_points(cls, p_GO: np.ndarray, padding_m: float = 0.01, p_GC: np.ndarray | None = None,
                    max_half_m: float = 0.15) -> "HeldObject":
        """Returns the box around an object's points in the gripper frame, grown by ``padding_m``.

        Args:
            p_GO: The object's points in G, shape (N, 3) (the cloud its grasp was chosen on).
            padding_m: Added on every side: the object may shift in the fingers and the cloud
                misses its hidden faces (m).
            p_GC: The pads' centre in G; with it, the box is cut to ``max_half_m`` around it on each
                axis (a cloud that took in a neighbour does not make the box the neighbour's size).
            max_half_m: See ``p_GC`` (m).

        Raises:
            ValueError: no points.
        """
        p_GO = np.asarray(p_GO, dtype=float).reshape(-1, 3)
        if p_GO.shape[0] == 0:
            raise ValueError("HeldObject.from_points: the object has no points")
        lower, upper = p_GO.min(axis=0) - padding_m, p_GO.max(axis=0) + padding_m
        if p_GC is not None:
            lower = np.maximum(lower, np.asarray(p_GC) - max_half_m)
            upper = np.minimum(upper, np.asarray(p_GC) + max_half_m)
        upper = np.maximum(upper, lower + 1e-3)
        return cls(tuple(0.5 * (lower + upper)), tuple(upper - lower))

    @classmethod
    def sphere(cls, p_GC, radius_m: float) -> "HeldObject":
        """Returns a ball of ``radius_m`` at the pads' centre ``p_GC``."""
        return cls(tuple(float(v) for v in p_GC), (2.0 * radius_m,) * 3, ball=True)

    def shape(self):
        """Returns the Drake shape (in its own frame, centred on ``center_G``)."""
        return Sphere(0.5 * self.size[0]) if self.ball else Box(*self.size)


class BimanualModel:
    """The planning model: both arms, their grippers and the fixed scene, with two collision checkers.

    Args:
        scenario: The scenario (its loose objects are left out: the bundled objects, and any model
            with a free-body pose).
        held_radius_m: When positive, each gripper starts out holding a ball this big at ``p_GC``
            (``hold`` sets what they hold afterwards) (m).
        p_GC: The pads' centre in the gripper body frame, where that ball sits (m).
        edge_step_rad: The collision checkers' edge step (rad).

    Attributes:
        held: {arm: the object its gripper holds now (``hold``)}.
    """

    HELD_GROUP = "held"
    """The checkers' geometry group of the held objects."""

    def __init__(self, scenario: Scenario, held_radius_m: float = 0.0,
                 p_GC: tuple[float, float, float] = (0.0, 0.1, 0.0), edge_step_rad: float = 0.01):
        builder = RobotDiagramBuilder(time_step=0.0)
        self.plant = builder.plant()
        objects = {BUNDLED_MODELS[name] for name in OBJECTS}
        fixed = [d for d in scenario.directives
                 if not (d.add_model and (d.add_model.default_free_body_pose or d.add_model.file in objects))]
        ProcessModelDirectives(ModelDirectives(directives=fixed), self.plant, make_parser(self.plant))
        self.arms = tuple(scenario.arms)
        self._iiwa = {arm: self.plant.GetModelInstanceByName(scenario.arms[arm].iiwa) for arm in self.arms}
        self.grippers = {arm: self.plant.GetBodyByName(WSG_BODY, self.plant.GetModelInstanceByName(scenario.arms[arm].wsg))
                         for arm in self.arms}
        self._arm_bodies = {arm: [self.plant.get_body(b) for name in (scenario.arms[arm].iiwa, scenario.arms[arm].wsg)
                                  for b in self.plant.GetBodyIndices(self.plant.GetModelInstanceByName(name))]
                            for arm in self.arms}
        self._arm_of = {body.index(): arm for arm, bodies in self._arm_bodies.items() for body in bodies}
        self.held: dict[str, HeldObject] = {}
        self.plant.Finalize()
        self.diagram = builder.Build()
        robots = [self.plant.GetModelInstanceByName(name) for arm in scenario.arms.values() for name in (arm.iiwa, arm.wsg)]
        self.checker, self.planning_checker = (
            SceneGraphCollisionChecker(model=self.diagram, robot_model_instances=robots,
                                       edge_step_size=edge_step_rad, env_collision_padding=0.0)
            for _ in range(2))
        self._filter_planning_pairs(scenario)
        self._ik_context = self.plant.CreateDefaultContext()
        self._distance_context = self.checker.MakeStandaloneModelContext()  # it carries the held objects too
        self._body_of: dict = {}
        if held_radius_m > 0.0:
            self.hold({arm: HeldObject.sphere(p_GC, held_radius_m) for arm in self.arms})

    def hold(self, held: dict[str, HeldObject]) -> None:
        """Makes ``held`` the objects in the grippers ({arm: its object}; an arm left out holds
        nothing), for both checkers' distances and the constraints made from them."""
        if held == self.held:
            return
        for checker in (self.checker, self.planning_checker):
            checker.RemoveAllAddedCollisionShapes(self.HELD_GROUP)
            for arm, obj in held.items():
                if not checker.AddCollisionShapeToBody(self.HELD_GROUP, self.grippers[arm], obj.shape(),
                                                       RigidTransform(np.asarray(obj.center_G, dtype=float))):
                    raise RuntimeError(f"BimanualModel.hold: the checker refused the held object of '{arm}'")
        self.held = dict(held)

    def _filter_planning_pairs(self, scenario: Scenario) -> None:
        """Leaves out of ``planning_checker`` each arm's base links against the scene and each arm's
        bodies against each other (its joint limits keep them apart; validation still checks them)."""
        plant = self.plant
        arm_bodies = {arm: [plant.get_body(b) for name in (scenario.arms[arm].iiwa, scenario.arms[arm].wsg)
                            for b in plant.GetBodyIndices(plant.GetModelInstanceByName(name))] for arm in self.arms}
        robot = {body.index() for bodies in arm_bodies.values() for body in bodies}
        scene = [plant.get_body(b) for m in range(plant.num_model_instances())
                 for b in plant.GetBodyIndices(ModelInstanceIndex(m)) if b not in robot]
        for arm, bodies in arm_bodies.items():
            for name in BASE_LINKS:
                for other in scene:
                    self.planning_checker.SetCollisionFilteredBetween(plant.GetBodyByName(name, self._iiwa[arm]), other, True)
            for i, a in enumerate(bodies):
                for b in bodies[i + 1:]:
                    self.planning_checker.SetCollisionFilteredBetween(a, b, True)

    def full_q(self, q_arms: dict[str, np.ndarray], q_rest: np.ndarray | None = None) -> np.ndarray:
        """Returns every plant position from each arm's 7 joints (the rest from ``q_rest`` or the defaults)."""
        q = np.array(self.plant.GetDefaultPositions() if q_rest is None else q_rest, dtype=float)
        for arm, q_arm in q_arms.items():
            self.plant.SetPositionsInArray(self._iiwa[arm], np.asarray(q_arm, dtype=float), q)
        return q

    def arm_indices(self, arm: str) -> np.ndarray:
        """Returns where an arm's 7 iiwa joints sit in every plant position (indices)."""
        indices = np.arange(self.plant.num_positions(), dtype=float)
        return self.plant.GetPositionsFromArray(self._iiwa[arm], indices).astype(int)

    def arm_q(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """Returns {arm: its 7 joints} from every plant position."""
        return {arm: self.plant.GetPositionsFromArray(self._iiwa[arm], q) for arm in self.arms}

    def gripper_poses(self, q: np.ndarray) -> dict[str, RigidTransform]:
        """Returns {arm: its gripper body pose X_WG} at every plant position ``q``."""
        self.plant.SetPositions(self._ik_context, q)
        return {arm: body.EvalPoseInWorld(self._ik_context) for arm, body in self.grippers.items()}

    def body_origins(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """Returns {arm: the world positions of its iiwa's and gripper's body origins at ``q``, shape (n, 3)}."""
        self.plant.SetPositions(self._ik_context, q)
        return {arm: np.array([body.EvalPoseInWorld(self._ik_context).translation() for body in bodies])
                for arm, bodies in self._arm_bodies.items()}

    def distance(self, q: np.ndarray, up_to: float = 0.3) -> float:
        """Returns the smallest signed distance between a robot body and any other body at ``q`` (m),
        over every pair the full checker does not filter, capped at ``up_to``.

        The scene graph's own query on the full checker's context (held objects included),
        without the checker's Jacobians: the cheap check for validation.
        """
        self.checker.UpdateContextPositions(self._distance_context, q)
        query = self._distance_context.GetQueryObject()
        nearest = up_to
        for pair in query.ComputeSignedDistancePairwiseClosestPoints(up_to):
            if pair.distance < nearest and self._checked(query, pair.id_A, pair.id_B):
                nearest = pair.distance
        return float(nearest)

    def arm_distance(self, q: np.ndarray, up_to: float = 0.3) -> float:
        """Returns the smallest signed distance between the two arms at ``q`` (m): their iiwa links,
        grippers and held objects, one arm's against the other's (the scene left out), capped at ``up_to``."""
        self.checker.UpdateContextPositions(self._distance_context, q)
        query = self._distance_context.GetQueryObject()
        nearest = up_to
        for pair in query.ComputeSignedDistancePairwiseClosestPoints(up_to):
            a, b = (self._arm_of.get(self._body(query, g)) for g in (pair.id_A, pair.id_B))
            if pair.distance < nearest and a is not None and b is not None and a != b:
                nearest = pair.distance
        return float(nearest)

    def _checked(self, query, id_A, id_B) -> bool:
        """True if the full checker checks the pair of geometries (a robot's, and not filtered)."""
        a, b = self._body(query, id_A), self._body(query, id_B)
        return a != b and not self.checker.IsCollisionFilteredBetween(a, b)

    def _body(self, query, geometry_id):
        """Returns the index of the body a geometry is fixed to (held objects' geometries included)."""
        if geometry_id not in self._body_of:
            frame = query.inspector().GetFrameId(geometry_id)
            self._body_of[geometry_id] = self.plant.GetBodyFromFrameId(frame).index()
        return self._body_of[geometry_id]

    def distance_constraint(self, params: JointSpaceParams) -> MinimumDistanceLowerBoundConstraint:
        """Returns the constraint that keeps every planned pair of bodies ``params.margin_m`` apart."""
        return MinimumDistanceLowerBoundConstraint(self.planning_checker, params.margin_m,
                                                   self.planning_checker.MakeStandaloneModelContext(), None,
                                                   params.influence_m)

    def held_fixed(self) -> np.ndarray:
        """Returns a mask of the positions that are not iiwa joints (the fingers): held in a plan."""
        mask = np.ones(self.plant.num_positions(), dtype=bool)
        indices = np.arange(mask.size, dtype=float)
        for instance in self._iiwa.values():
            mask[self.plant.GetPositionsFromArray(instance, indices).astype(int)] = False
        return mask


def goal_configuration(model: BimanualModel, goals: dict[str, GoalRegion], q_seed: np.ndarray,
                       params: JointSpaceParams, rng: np.random.Generator,
                       guesses: tuple[np.ndarray, ...] = (), avoid: tuple[np.ndarray, ...] = (),
                       avoid_rad: float = 0.0) -> np.ndarray | None:
    """Finds joints that put every arm's gripper in its goal region, all bodies ``margin_m`` apart.

    Args:
        model: The planning model.
        goals: {arm: its goal region}.
        q_seed: Every plant position to stay near (and the first guess).
        params: The planner's settings (``goal_tries``, ``goal_cone_rad``, ``margin_m``).
        rng: Random restarts come from it.
        guesses: Further plant positions to start from before the random restarts (the path's
            start, for one: its arms are apart already).
        avoid: Plant positions not to return: a solution within ``avoid_rad`` of one of them in
            every joint is passed over (a goal that failed already).
        avoid_rad: See ``avoid`` (rad).

    Returns:
        Every plant position (checked with the full checker), or None when no attempt succeeded.
    """
    plant = model.plant
    lower = np.nan_to_num(plant.GetPositionLowerLimits(), neginf=-np.pi)
    upper = np.nan_to_num(plant.GetPositionUpperLimits(), posinf=np.pi)
    fixed = model.held_fixed()
    for attempt in range(params.goal_tries):
        ik = InverseKinematics(plant, with_joint_limits=True)
        for arm, goal in goals.items():
            frame, p_WG = model.grippers[arm].body_frame(), goal.X_WG.translation()
            ik.AddPositionConstraint(frame, np.zeros(3), plant.world_frame(), p_WG + goal.lower, p_WG + goal.upper)
            ik.AddAngleBetweenVectorsConstraint(frame, [0.0, 1.0, 0.0], plant.world_frame(),
                                                goal.X_WG.rotation().matrix()[:, 1], 0.0, params.goal_cone_rad)
        prog = ik.get_mutable_prog()
        prog.AddBoundingBoxConstraint(q_seed[fixed], q_seed[fixed], ik.q()[fixed])
        prog.AddConstraint(model.distance_constraint(params), ik.q())
        prog.AddQuadraticErrorCost(np.eye(q_seed.size), q_seed, ik.q())
        starts = (q_seed, *guesses)
        guess = starts[attempt] if attempt < len(starts) else np.where(fixed, q_seed, rng.uniform(lower, upper))
        prog.SetInitialGuess(ik.q(), guess)
        result = Solve(prog)
        if result.is_success():
            q = result.GetSolution(ik.q())
            known = any(np.abs(q - q_avoid).max() <= avoid_rad for q_avoid in avoid)
            if not known and model.distance(q) >= params.margin_m - params.tolerance_m:
                return q
    return None


def arm_pose_joints(model: BimanualModel, arm: str, X_WGm: RigidTransform, q_seed: np.ndarray,
                    params: JointSpaceParams, guesses: tuple[np.ndarray, ...] = (),
                    tolerance: tuple[float, float] = (1e-3, 0.01)) -> np.ndarray | None:
    """Returns every plant position with ``arm``'s gripper body at ``X_WGm`` (within ``tolerance``:
    m, rad), every other position held at ``q_seed`` and all bodies ``margin_m`` apart; None when
    no start (``q_seed``, then ``guesses``: the arm's 7 joints) finds one.
    """
    plant, frame = model.plant, model.grippers[arm].body_frame()
    held = np.ones(plant.num_positions(), dtype=bool)
    held[model.arm_indices(arm)] = False
    p_WG = X_WGm.translation()
    for guess in (q_seed, *(model.full_q({arm: q}, q_seed) for q in guesses)):
        ik = InverseKinematics(plant, with_joint_limits=True)
        ik.AddPositionConstraint(frame, np.zeros(3), plant.world_frame(), p_WG - tolerance[0], p_WG + tolerance[0])
        ik.AddOrientationConstraint(frame, RotationMatrix(), plant.world_frame(), X_WGm.rotation(), tolerance[1])
        prog = ik.get_mutable_prog()
        prog.AddBoundingBoxConstraint(q_seed[held], q_seed[held], ik.q()[held])
        prog.AddConstraint(model.distance_constraint(params), ik.q())
        prog.AddQuadraticErrorCost(np.eye(q_seed.size), q_seed, ik.q())
        prog.SetInitialGuess(ik.q(), guess)
        result = Solve(prog)
        if result.is_success():
            q = result.GetSolution(ik.q())
            if model.distance(q) >= params.margin_m - params.tolerance_m:
                return q
    return None


@dc.dataclass(frozen=True)
class SwapPlan:
    """Both arms' move to their goals, planned by ``plan_swap``.

    Attributes:
        path: The planned path (None when no goal was found).
        q_goal: Every plant position at the end (None when no goal was found).
        moved_goal: Whether the nominal goal had the arms too close and a goal in the region was searched.
        goal_s: The wall time of the goal searches (s).
        compute_s: The wall time of the whole plan (s).
        attempt: Which of ``plan_swap``'s attempts gave it: "nominal" (the nominal goal, or one
            searched near it), "retry_goal" (a goal with more room) or "turns".
        turn_order: With turns, the arms in the order they move; otherwise empty (both at once).
        leg: The path planned to the goal when ``path`` joins another before it (``plan_from_exit``),
            else None: the path an earlier plan of the kind hands the next as its ``prior``.
    """

    path: JointSpacePath | None
    q_goal: np.ndarray | None
    moved_goal: bool
    goal_s: float
    compute_s: float
    attempt: str = "nominal"
    turn_order: tuple[str, ...] = ()
    leg: JointSpacePath | None = None

    @property
    def solved(self) -> bool:
        """Whether a goal was found and its path keeps the margin."""
        return self.path is not None and self.path.solved


def plan_swap(model: BimanualModel, q_start: np.ndarray, q_nominal: np.ndarray, params: JointSpaceParams,
              rng: np.random.Generator, missed: dict[str, RigidTransform] | None = None,
              guesses: tuple[np.ndarray, ...] = (), prior: BsplineTrajectory | None = None) -> SwapPlan:
    """Plans both arms from ``q_start`` to their nominal goal joints, or, where those put the arms
    closer than the margin, to joints with each gripper in a box around its nominal pose.

    A swap is not lost to one plan: when no path keeps the margin (or no goal does), it searches
    another goal with more room (``retry_goal_room_m``), apart from the one that failed
    (``retry_goal_apart_rad``), and plans to it, and then, with
    ``params.turns``, lets the arms take turns within the swap (``plan_turns``).

    Args:
        model: The planning model.
        q_start: Every plant position now (at rest).
        q_nominal: Every plant position with each arm at its own goal (each arm's inverse kinematics
            alone, blind to the other arm).
        params: The planner's settings.
        rng: The goal search's random restarts come from it.
        missed: {arm: its goal pose} for the arms whose own inverse kinematics missed it (their
            nominal joints its best attempt): the goal is searched, their boxes around these poses.
        guesses: Further plant positions the goal searches start from, after the nominal goal and
            the start, before their random restarts (e.g. the goals of earlier moves of the kind).
        prior: The path of an earlier move of the kind: the first path's solve may start from it
            (``plan_joint_space``).

    Returns:
        The plan (the last attempt's when none solved).
    """
    started = time.perf_counter()
    missed = missed or {}
    q_goal, moved = q_nominal, bool(missed) or model.distance(q_nominal) < params.margin_m
    if moved:
        q_goal = _search_goal(model, q_start, q_nominal, params, rng, missed, guesses=guesses)
    goal_s = time.perf_counter() - started
    path = _plan_both(model, q_start, q_goal, params, prior=prior) if q_goal is not None else None
    plan = SwapPlan(path, q_goal, moved, goal_s, time.perf_counter() - started)
    if plan.solved:
        return plan
    searched = time.perf_counter()
    roomy = dc.replace(params, margin_m=params.margin_m + params.retry_goal_room_m, goal_tries=2 * params.goal_tries)
    failed = () if q_goal is None else (q_goal,)
    q_roomy = _search_goal(model, q_start, q_nominal, roomy, rng, missed, failed, guesses)
    goal_s += time.perf_counter() - searched
    if q_roomy is not None:
        q_goal, path = q_roomy, _plan_both(model, q_start, q_roomy, params)
        plan = SwapPlan(path, q_goal, True, goal_s, time.perf_counter() - started, "retry_goal")
        if plan.solved:
            return plan
    if params.turns and q_goal is not None:
        order, path = plan_turns(model, q_start, q_goal, params)
        plan = SwapPlan(path, q_goal, plan.moved_goal, goal_s, time.perf_counter() - started, "turns", order)
    return plan


def plan_from_exit(model: BimanualModel, q_start: np.ndarray, q_exit: np.ndarray, q_nominal: np.ndarray,
                   params: JointSpaceParams, rng: np.random.Generator,
                   missed: dict[str, RigidTransform] | None = None, guesses: tuple[np.ndarray, ...] = (),
                   prior: BsplineTrajectory | None = None) -> SwapPlan:
    """Plans a swap that first takes the arms to ``q_exit`` (every plant position) and from there on
    as ``plan_swap`` does, the two paths joined into one.

    The planning model holds no loose objects: an arm that has just released one stands with its
    open fingers around it, and a path that leaves sideways drags the fingers through it. Its exit
    (``q_exit``: its gripper straight above, clear of the object) is reached first; the joint-space
    line to it is short, so its shortest path seldom needs a solve with the distance constraint.

    Returns:
        The plan (``plan_swap``'s attempt and goal; its path the joined one, its ``leg`` the path
        from the exit, its times both legs'), the exit leg's alone when that leg fails.
    """
    started = time.perf_counter()
    exit_leg = _plan_both(model, q_start, q_exit, params)
    if not exit_leg.solved:
        return SwapPlan(exit_leg, None, False, 0.0, time.perf_counter() - started, "exit")
    rest = plan_swap(model, q_exit, q_nominal, params, rng, missed, guesses, prior)
    if not rest.solved:
        return dc.replace(rest, compute_s=time.perf_counter() - started)
    joined = JointSpacePath(join_paths(exit_leg.trajectory, rest.path.trajectory), True,
                            min(exit_leg.min_distance_m, rest.path.min_distance_m),
                            exit_leg.compute_s + rest.path.compute_s, exit_leg.rounds + rest.path.rounds,
                            exit_leg.solver_success and rest.path.solver_success, rest.path.from_prior)
    return dc.replace(rest, path=joined, compute_s=time.perf_counter() - started, leg=rest.path)


def _search_goal(model: BimanualModel, q_start: np.ndarray, q_nominal: np.ndarray, params: JointSpaceParams,
                 rng: np.random.Generator, missed: dict[str, RigidTransform],
                 avoid: tuple[np.ndarray, ...] = (), guesses: tuple[np.ndarray, ...] = ()) -> np.ndarray | None:
    """Returns goal joints with each gripper in the box around its nominal pose, or its ``missed`` pose,
    none of them within ``params.retry_goal_apart_rad`` of an ``avoid`` goal (``goal_configuration``)."""
    X_WG = {**model.gripper_poses(q_nominal), **missed}
    goals = {arm: GoalRegion(X_WG[arm], params.goal_lower, params.goal_upper) for arm in model.arms}
    return goal_configuration(model, goals, q_nominal, params, rng, guesses=(q_start, *guesses), avoid=avoid,
                              avoid_rad=params.retry_goal_apart_rad)


def _plan_both(model: BimanualModel, q_start: np.ndarray, q_goal: np.ndarray, params: JointSpaceParams,
               still: tuple[str, ...] = (), prior: BsplineTrajectory | None = None) -> JointSpacePath:
    """Plans a path (``plan_joint_space``, from ``prior`` if given), and once more on the finer spline
    and denser bound when it fails."""
    path = plan_joint_space(model, q_start, q_goal, params, still=still, prior=prior)
    if not path.solved:
        finer = dc.replace(params, control_points=params.fallback_control_points,
                           collision_samples=params.fallback_collision_samples)
        path = plan_joint_space(model, q_start, q_goal, finer, still=still)
    return path


def plan_turns(model: BimanualModel, q_start: np.ndarray, q_goal: np.ndarray, params: JointSpaceParams
               ) -> tuple[tuple[str, ...], JointSpacePath | None]:
    """Plans the arms taking turns: one arm to its goal joints while the other holds still, then the
    other; each order of the arms in turn, the first whose two paths both keep the margin.

    Args:
        model: The planning model.
        q_start, q_goal: Every plant position at the ends (at rest there).
        params: The planner's settings.

    Returns:
        (the arms in the order they move, the two paths joined into one, or the last failed leg),
        or ((), None) when no arm moves or the halfway joints break the margin in every order.
    """
    moving = [arm for arm in model.arms if np.abs(q_start[model.arm_indices(arm)] - q_goal[model.arm_indices(arm)]).max() > 1e-6]
    best: tuple[tuple[str, ...], JointSpacePath | None] = ((), None)
    for order in ([moving, moving[::-1]] if len(moving) == 2 else []):
        first, second = order
        q_half = q_start.copy()
        q_half[model.arm_indices(first)] = q_goal[model.arm_indices(first)]
        if model.distance(q_half) < params.margin_m - params.tolerance_m:
            continue
        legs = []
        for q_a, q_b, still in ((q_start, q_half, (second,)), (q_half, q_goal, (first,))):
            legs.append(_plan_both(model, q_a, q_b, params, still=still))
            if not legs[-1].solved:
                break
        if all(leg.solved for leg in legs) and len(legs) == 2:
            joined = JointSpacePath(join_paths(legs[0].trajectory, legs[1].trajectory), True,
                                    min(leg.min_distance_m for leg in legs), sum(leg.compute_s for leg in legs),
                                    sum(leg.rounds for leg in legs), all(leg.solver_success for leg in legs))
            return tuple(order), joined
        best = (tuple(order), legs[-1])
    return best


def join_paths(first: BsplineTrajectory, second: BsplineTrajectory) -> BsplineTrajectory:
    """Returns ``second`` after ``first`` as one B-spline (both of one order, clamped, and ``second``
    starting where ``first`` ends): the knots meet with full multiplicity, so each keeps its shape."""
    order = first.basis().order()
    if second.basis().order() != order:
        raise ValueError(f"join_paths: orders {order} and {second.basis().order()} differ")
    t1 = first.end_time()
    knots = list(first.basis().knots()) + [t1 + k - second.start_time() for k in second.basis().knots()[order:]]
    return BsplineTrajectory(BsplineBasis(order, knots), list(first.control_points()) + list(second.control_points()))


def _trajectory_program(model: BimanualModel, q_start: np.ndarray, q_goal: np.ndarray,
                        params: JointSpaceParams, goals: dict[str, GoalRegion] | None = None,
                        still: tuple[str, ...] = ()) -> KinematicTrajectoryOptimization:
    """Returns the B-spline program between two rest configurations, without the distance constraint
    (with ``goals``, the path ends anywhere in them instead of at ``q_goal``; the arms in ``still``
    held at their start)."""
    plant, nq = model.plant, q_start.size
    kto = KinematicTrajectoryOptimization(nq, params.control_points, 4)
    kto.AddDurationCost(1.0)
    if params.path_cost == "length":
        kto.AddPathLengthCost(1.0)
    elif params.path_cost == "energy":
        kto.AddPathEnergyCost(1.0)
    fixed = model.held_fixed()
    for arm in still:
        fixed[model.arm_indices(arm)] = True
    kto.AddPositionBounds(np.where(fixed, q_start, plant.GetPositionLowerLimits()),
                          np.where(fixed, q_start, plant.GetPositionUpperLimits()))
    speed = np.where(fixed, 0.0, params.velocity_scale * np.nan_to_num(plant.GetVelocityUpperLimits(), posinf=1.0))
    kto.AddVelocityBounds(-speed, speed)
    kto.AddAccelerationBounds(-params.max_acceleration * np.ones(nq), params.max_acceleration * np.ones(nq))
    kto.AddDurationConstraint(0.1, params.max_duration_s)
    for s, q in ((0.0, q_start), (1.0, q_goal)):
        if s == 0.0 or goals is None:
            kto.AddPathPositionConstraint(q, q, s)
        kto.AddPathVelocityConstraint(np.zeros(nq), np.zeros(nq), s)
    for arm, goal in (goals or {}).items():
        frame, p_WG = model.grippers[arm].body_frame(), goal.X_WG.translation()
        kto.AddPathPositionConstraint(PositionConstraint(plant, plant.world_frame(), p_WG + goal.lower,
                                                         p_WG + goal.upper, frame, np.zeros(3), model._ik_context), 1.0)
        kto.AddPathPositionConstraint(AngleBetweenVectorsConstraint(
            plant, frame, np.array([0.0, 1.0, 0.0]), plant.world_frame(), goal.X_WG.rotation().matrix()[:, 1],
            0.0, params.goal_cone_rad, model._ik_context), 1.0)
    return kto


def plan_joint_space(model: BimanualModel, q_start: np.ndarray, q_goal: np.ndarray, params: JointSpaceParams,
                     guess: BsplineTrajectory | None = None,
                     goals: dict[str, GoalRegion] | None = None, still: tuple[str, ...] = (),
                     prior: BsplineTrajectory | None = None) -> JointSpacePath:
    """Plans both arms from ``q_start`` to ``q_goal`` (every plant position), whole arms apart.

    Args:
        model: The planning model.
        q_start, q_goal: Every plant position at the ends (at rest there).
        params: The planner's settings.
        guess: A path to start from (its duration kept); without it, the shortest path without
            collisions, solved first from the straight line.
        goals: {arm: its goal region}: the path ends anywhere in them (``q_goal`` only the guess of
            its end), which spares a separate inverse kinematics for the goal.
        still: The arms held at their start joints (``plan_turns``).
        prior: A path of an earlier move of the kind (``params.control_points``, fixed ends): moved
            to this move's ends (``moved_to``), it starts the first solve with the distance
            constraint instead of the shortest free path when it breaks the margin by less
            (``shortfall``; both share their ends, where the arms often stand closest).

    Returns:
        The path, validated (``solved`` is False when the margin is still broken after the
        refinements, ``min_distance_m`` says by how much, or when a solve SNOPT did not report
        solved leaves the path off its ends or limits).
    """
    started = time.perf_counter()
    _check_positions(model, q_start=q_start, q_goal=q_goal)
    kto = _trajectory_program(model, q_start, q_goal, params, goals, still)
    prog = kto.get_mutable_prog()
    dips: list[float] = []
    from_prior = False
    if guess is None:
        guess, free_nearest, dips, from_prior = _first_guess(kto, model, q_start, q_goal, params, goals, prior)
        if free_nearest is not None:  # the shortest path keeps the margin: no solve with the distance
            return JointSpacePath(guess, True, free_nearest, time.perf_counter() - started, 0, True)
    kto.SetInitialGuess(guess)
    constraint = model.distance_constraint(params)
    for s in sorted(set(collision_samples(params)) | set(dips)):
        kto.AddPathPositionConstraint(constraint, s)
    rounds, ok, nearest, options = 0, False, -np.inf, _snopt_options(params)
    while rounds <= params.refine_rounds:
        result = Solve(prog, None, options)
        rounds += 1
        trajectory = kto.ReconstructTrajectory(result)
        times, distances = clearance_profile(model, trajectory, params.validate_step_rad)
        nearest = float(distances.min())
        # The distance is what validation measured, densely, on the path itself; SNOPT's own verdict
        # adds nothing to it. A solve it did not report solved (it stops on its iteration limit or
        # an infeasibility it cannot resolve at its sample points) is still taken when the path
        # meets its ends and limits (``within_limits``): only the fixed-end paths, whose ends are known.
        kept = nearest >= params.margin_m - params.tolerance_m
        ok = kept and (result.is_success() or (goals is None and within_limits(model, trajectory, q_start, q_goal, params)))
        if ok or rounds > params.refine_rounds:
            break
        for s in _dips(times / trajectory.end_time(), distances, params.margin_m):
            kto.AddPathPositionConstraint(constraint, s)
        kto.SetInitialGuess(trajectory)
    return JointSpacePath(trajectory, ok, nearest, time.perf_counter() - started, rounds, result.is_success(),
                          from_prior)


def _check_positions(model: BimanualModel, **positions: np.ndarray) -> None:
    """Raises ValueError naming any of ``positions`` that is not one value per plant position."""
    for name, q in positions.items():
        if np.shape(q) != (model.plant.num_positions(),):
            raise ValueError(f"plan_joint_space: {name} has {np.size(q)} positions; the planning model has "
                             f"{model.plant.num_positions()}")


def _first_guess(kto: KinematicTrajectoryOptimization, model: BimanualModel, q_start: np.ndarray,
                 q_goal: np.ndarray, params: JointSpaceParams, goals: dict[str, GoalRegion] | None,
                 prior: BsplineTrajectory | None) -> tuple[BsplineTrajectory, float | None, list[float], bool]:
    """The first solve's start: the shortest free path, or ``prior`` moved to this move's ends.

    Returns:
        (guess, the free path's least distance when it already keeps the margin (else None), the
        path fractions where the guess dips under the margin (``params.free_dips``), from prior).
    """
    guess, solved, (times, distances) = _free_path(kto, model, q_start, q_goal, params)
    nearest = float(distances.min())
    if (solved and goals is None and nearest >= params.margin_m - params.tolerance_m
            and within_limits(model, guess, q_start, q_goal, params)):
        return guess, nearest, [], False
    from_prior = False
    if goals is None and prior is not None and prior.num_control_points() == params.control_points:
        moved = moved_to(prior, q_start, q_goal)
        moved_times, moved_distances = clearance_profile(model, moved, params.validate_step_rad)
        if shortfall(moved_times, moved_distances, params.margin_m) < shortfall(times, distances, params.margin_m):
            guess, times, distances, from_prior = moved, moved_times, moved_distances, True
    dips = _dips(times / guess.end_time(), distances, params.margin_m) if params.free_dips else []
    return guess, None, dips, from_prior


def _free_path(kto: KinematicTrajectoryOptimization, model: BimanualModel, q_start: np.ndarray,
               q_goal: np.ndarray, params: JointSpaceParams):
    """Returns the shortest path without the distance constraint (solved from the straight line in
    joint space), whether SNOPT reported it solved, and its clearance profile (``clearance_profile``)."""
    line = [(q_start + (q_goal - q_start) * s).reshape(-1, 1) for s in np.linspace(0.0, 1.0, params.control_points)]
    kto.SetInitialGuess(BsplineTrajectory(kto.basis(), line))
    free = Solve(kto.get_mutable_prog())
    path = kto.ReconstructTrajectory(free)
    return path, free.is_success(), clearance_profile(model, path, params.validate_step_rad)


def moved_to(path: BsplineTrajectory, q_start: np.ndarray, q_goal: np.ndarray) -> BsplineTrajectory:
    """Returns ``path`` (its basis and duration) with its ends moved to ``q_start`` and ``q_goal``:
    each control point shifted by the start's change and the goal's, blended along the path; the
    first two and last two move with their end, so it still starts and ends at rest."""
    points = [np.asarray(c, dtype=float).ravel() for c in path.control_points()]
    n = len(points)
    weights = np.clip((np.arange(n) - 1) / max(n - 3, 1), 0.0, 1.0)
    d_start, d_goal = q_start - points[0], q_goal - points[-1]
    return BsplineTrajectory(path.basis(), [(c + (1 - w) * d_start + w * d_goal).reshape(-1, 1)
                                            for c, w in zip(points, weights)])


def shortfall(times: np.ndarray, distances: np.ndarray, margin: float) -> float:
    """Returns how far a clearance profile (``clearance_profile``) falls below ``margin`` on average
    over its duration (m): 0 where it keeps it."""
    below = np.maximum(0.0, margin - distances)
    span = times[-1] - times[0]
    return float(np.sum(0.5 * (below[1:] + below[:-1]) * np.diff(times)) / span) if span > 0 else float(below.max())


def collision_samples(params: JointSpaceParams) -> np.ndarray:
    """Returns where along the path parameter (in [0, 1]) the first solve bounds the distance."""
    u = np.linspace(0.0, 1.0, params.collision_samples)
    return u if params.sample_spacing == "even" else 0.5 * (1.0 - np.cos(np.pi * u))


def _snopt_options(params: JointSpaceParams) -> SolverOptions:
    """Returns SNOPT's options for the solves with the distance constraint."""
    options = SolverOptions()
    if params.optimality_tolerance is not None:
        options.SetOption(SnoptSolver.id(), "Major optimality tolerance", params.optimality_tolerance)
    if params.major_iterations_limit is not None:
        options.SetOption(SnoptSolver.id(), "Major iterations limit", params.major_iterations_limit)
    if params.feasibility_tolerance is not None:
        options.SetOption(SnoptSolver.id(), "Major feasibility tolerance", params.feasibility_tolerance)
    return options


def within_limits(model: BimanualModel, trajectory, q_start: np.ndarray, q_goal: np.ndarray,
                  params: JointSpaceParams, samples: int = 201, tolerance: float = 1e-3) -> bool:
    """True if a path starts at ``q_start`` and ends at ``q_goal`` at rest, and keeps the joint
    position limits, the velocity limits (scaled by ``velocity_scale``) and the acceleration bound
    at ``samples`` times, each within ``tolerance`` (rad, rad/s, rad/s^2; relative for the rates)."""
    plant = model.plant
    t = np.linspace(trajectory.start_time(), trajectory.end_time(), samples)
    q = np.array([trajectory.value(s).ravel() for s in t])
    v = np.array([trajectory.EvalDerivative(s, 1).ravel() for s in t])
    a = np.array([trajectory.EvalDerivative(s, 2).ravel() for s in t])
    speed = params.velocity_scale * np.nan_to_num(plant.GetVelocityUpperLimits(), posinf=np.inf)
    ends = (np.abs(q[0] - q_start).max() <= tolerance and np.abs(q[-1] - q_goal).max() <= tolerance
            and np.abs(v[[0, -1]]).max() <= tolerance)
    positions = np.all(q >= plant.GetPositionLowerLimits() - tolerance) and np.all(q <= plant.GetPositionUpperLimits() + tolerance)
    rates = np.all(np.abs(v) <= speed * (1 + tolerance) + tolerance) and np.all(
        np.abs(a) <= params.max_acceleration * (1 + tolerance) + tolerance)
    return bool(ends and positions and rates)


def _dips(s: np.ndarray, distances: np.ndarray, margin: float) -> list[float]:
    """Returns the path parameter of the smallest distance in every run of samples below ``margin``,
    and of the run's first and last samples."""
    below = distances < margin
    edges = np.flatnonzero(np.diff(np.concatenate([[0], below.astype(int), [0]])))
    found = set()
    for a, b in zip(edges[::2], edges[1::2]):
        found.update((float(s[a]), float(s[a + int(np.argmin(distances[a:b]))]), float(s[b - 1])))
    return sorted(found)


def clearance_profile(model: BimanualModel, trajectory, step_rad: float,
                      up_to: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """Samples a path so that no joint moves more than ``step_rad`` between samples and returns
    (times, distances: the smallest distance between bodies at each, over the full checker's pairs (m)).

    Args:
        model: The planning model.
        trajectory: Every plant position over time.
        step_rad: The largest joint change between samples (rad).
        up_to: Distances are searched up to this; farther reads as this (m).
    """
    coarse = np.linspace(trajectory.start_time(), trajectory.end_time(), 101)
    q = np.array([trajectory.value(t).ravel() for t in coarse])
    splits = np.maximum(1, np.ceil(np.abs(np.diff(q, axis=0)).max(axis=1) / step_rad)).astype(int)
    times = np.concatenate([np.linspace(a, b, n, endpoint=False) for a, b, n in zip(coarse[:-1], coarse[1:], splits)]
                           + [coarse[-1:]])
    return times, np.array([model.distance(trajectory.value(t).ravel(), up_to) for t in times])


def validate(model: BimanualModel, trajectory, step_rad: float) -> float:
    """Returns the smallest distance between bodies along a path, sampled so that no joint moves
    more than ``step_rad`` between samples (m; negative: the path penetrates by that much).

    Args:
        model: The planning model.
        trajectory: Every plant position over time.
        step_rad: The largest joint change between samples (rad).
    """
    return float(clearance_profile(model, trajectory, step_rad)[1].min())

"""One arm's controller of the signaling design (paper, section III-B): GIVER or RECEIVER.

Each arm has its own ``HandoverArmController``. It reads only its own arm's state, its own
gripper's state and its own cameras (its bin's and the hand-over zone's), and talks to the
other controller over the channel (``channel``). Every control step it gathers what it senses
into ``Percepts`` and runs its role's table (``giver.GIVER_TABLE`` or
``receiver.RECEIVER_TABLE``); the row taken plans the next motion and names the next mode.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.perception import PointCloud
from pydrake.systems.framework import BasicVector, Context

from bimanual.designs.signaling.arm import HandoverArm, HandoverRecord
from bimanual.designs.signaling.channel import declare_channel, peer_signal
from bimanual.designs.signaling.giver import GIVER_ACTIVITIES, GIVER_TABLE
from bimanual.designs.signaling.memory import HandoverMemory
from bimanual.designs.signaling.modes import DONE_MODES, GIVER, RECEIVER, WAIT_MODES, first_mode, role_of
from bimanual.designs.signaling.params import HandoverParams
from bimanual.designs.signaling.percepts import Percepts
from bimanual.designs.signaling.receiver import RECEIVER_ACTIVITIES, RECEIVER_TABLE
from bimanual.designs.signaling.workspace import HandoverWorkspace
from bimanual.skills import state_machine
from bimanual.skills.controller import CameraView, PlanFollowingController, RegionView, region_cloud_from
from bimanual.skills.state_machine import Transition
from bimanual.skills.trajectories import WSG_OPEN
from bimanual.station.geometry import Box

TABLES = {GIVER: (GIVER_TABLE, GIVER_ACTIVITIES), RECEIVER: (RECEIVER_TABLE, RECEIVER_ACTIVITIES)}
"""Each role's transition table and activities."""


class HandoverArmController(PlanFollowingController):
    """One arm's controller in the signaling design, GIVER or RECEIVER (roles swap per transfer).

    .. pydrake_system::

        name: HandoverArmController
        input_ports:
        - iiwa_state
        - wsg_state
        - peer_in_position
        - peer_grasped
        - <camera>.point_cloud (one per camera of its own)
        output_ports:
        - X_WG_desired
        - wsg_position
        - in_position
        - grasped
        - wsg_force_limit

    ``iiwa_state`` is its arm's [q, v], ``wsg_state`` its gripper's [opening, rate]; the peer
    inputs and ``in_position``/``grasped`` are 0/1 1-vectors; ``wsg_force_limit`` is the grip
    force of its role (N).

    Args:
        workspace: What the arm knows in advance.
        controller_plant: Its controller plant.
        bin_cameras: Its cameras of its bin.
        zone_cameras: Its cameras of the hand-over zone.
        rng: Its random generator (grasp sampling).
        params: Its settings.
    """

    def __init__(self, workspace: HandoverWorkspace, controller_plant, bin_cameras: list[CameraView],
                 zone_cameras: list[CameraView], rng: np.random.Generator, params: HandoverParams = HandoverParams()):
        start = first_mode(workspace.first_role)
        super().__init__((workspace.arm_name,), params.period_s, memory=lambda: HandoverMemory(mode=start))
        self.arm = HandoverArm(workspace, controller_plant, rng, params)
        self.arm_name = workspace.arm_name
        self.bin_cameras, self.zone_cameras = bin_cameras, zone_cameras
        self.DeclareVectorInputPort("iiwa_state", 2 * controller_plant.num_positions())
        self.DeclareVectorInputPort("wsg_state", 2)
        declare_channel(self, lambda context: self.memory(context).mode)
        for camera in [*bin_cameras, *zone_cameras]:
            self.DeclareAbstractInputPort(f"{camera.name}.point_cloud", AbstractValue.Make(PointCloud()))
        self.DeclareVectorOutputPort("wsg_force_limit", 1, self._calc_force_limit,
                                     prerequisites_of_calc={self.all_state_ticket()})

    @property
    def workspace(self) -> HandoverWorkspace:
        return self.arm.workspace

    @property
    def params(self) -> HandoverParams:
        return self.arm.params

    @property
    def record(self) -> HandoverRecord:
        """What it reports after the trial."""
        return self.arm.record

    def memory(self, context: Context) -> HandoverMemory:
        """Returns its memory in a context (read only)."""
        return self.memories(context)[self.arm_name]

    def _calc_force_limit(self, context: Context, out: BasicVector) -> None:
        receiving = role_of(self.memory(context).mode) == RECEIVER
        out.SetAtIndex(0, self.params.receiver.force_limit if receiving else self.params.pick.force_limit)

    def percepts(self, context: Context, memory: HandoverMemory) -> Percepts:
        """Returns what the arm senses in a context (clouds are rendered only when asked for)."""
        q = self.GetInputPort("iiwa_state").Eval(context)[: self.arm.plant.num_positions()]
        ws = self.workspace
        return Percepts(
            t=context.get_time(), memory=memory, arm=self.arm, q=q, X_WG=self.arm.gripper_pose(q),
            wsg=np.array(self.GetInputPort("wsg_state").Eval(context)),
            peer_in_position=peer_signal(self, context, "peer_in_position"),
            peer_grasped=peer_signal(self, context, "peer_grasped"),
            bin_cloud=lambda: self._cloud(context, self.bin_cameras, ws.own_bin),
            zone_cloud=lambda no_normals=(): self._cloud(context, self.zone_cameras, ws.zone, no_normals),
        )

    def _cloud(self, context: Context, cameras: list[CameraView], view: RegionView,
               no_normals: Sequence[Box] = ()) -> PointCloud:
        clouds = [self.GetInputPort(f"{c.name}.point_cloud").Eval(context) for c in cameras]
        return region_cloud_from(clouds, cameras, view, no_normals)

    def step(self, context: Context, memories: dict[str, HandoverMemory]) -> None:
        """Runs its role's table once: the mode's activity, then the first row whose guard holds."""
        memory = memories[self.arm_name]
        percepts = self.percepts(context, memory)
        table, activities = TABLES[role_of(memory.mode)]
        row = state_machine.step(table, activities, memory.mode, percepts)
        if row is not None:
            self._take(memory, row, percepts)

    def _take(self, memory: HandoverMemory, row: Transition, p: Percepts) -> None:
        """Enters the row's target with the action's plan, counting a channel wait as idle time."""
        if memory.mode in WAIT_MODES:
            self.record.idle_s += p.t - memory.mode_since
        why = p.why or row.label
        self.enter(memory, self.arm_name, row.target, p.t, p.plan, why=f"[{role_of(row.target)}] {why}")
        if row.target in DONE_MODES and self.record.done_time is None:
            self.record.done_time = p.t

    def initial_pose(self, context: Context, arm: str) -> RigidTransform:
        q = self.GetInputPort("iiwa_state").Eval(context)[: self.arm.plant.num_positions()]
        return self.arm.gripper_pose(q)

    def initial_opening(self, arm: str) -> float:
        return WSG_OPEN

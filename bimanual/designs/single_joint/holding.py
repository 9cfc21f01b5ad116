"""What a ``single_joint`` arm holds, as the planner's collision body: the extent its grasp saw.

``JointPicker`` is the single design's picker that also keeps, for every grasp it starts, the
chosen object's points in the gripper body frame as a box (``HeldObject.from_points``). The
planner then keeps the whole object apart from the other arm, not a ball at the pads: a cracker
box or a bottle sticks out of a 5 cm ball by 5-10 cm. The boxes are keyed by the grasp pose, which
the arm's memory (in the Context) holds while it carries, so the box read is always the one of the
grasp the memory names.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform

from bimanual.designs.single.modes import SingleArmMemory
from bimanual.designs.single.picking import GraspSearch, Picker
from bimanual.planning.joint_space import HeldObject
from bimanual.skills.grasping import open_gripper
from bimanual.skills.trajectories import KeyframePlan


class JointPicker(Picker):
    """The single design's picker that records each grasped object's box in the gripper frame.

    Args:
        *args: ``Picker``'s.
        padding_m: Added to the points' box on every side (m).
        fallback_radius_m: The ball at the pads that stands for an object whose grasp is unknown (m).
    """

    def __init__(self, *args, padding_m: float = 0.01, fallback_radius_m: float = 0.05):
        super().__init__(*args)
        self._padding_m, self._fallback_radius_m = padding_m, fallback_radius_m
        self._p_GC = np.asarray(open_gripper().pad_center_G, dtype=float)
        self._boxes: list[tuple[RigidTransform, HeldObject]] = []

    def start_grasp(self, memory: SingleArmMemory, search: GraspSearch, t: float) -> KeyframePlan:
        """Starts the grasp (``Picker.start_grasp``) and records its object's box in the gripper frame."""
        plan = super().start_grasp(memory, search, t)
        if search.target is not None and search.target.size() > 0:
            self._boxes = [*self._boxes[-7:], (search.X_WG, held_box(search.X_WG, search.target.xyzs().T,
                                                                      self._padding_m, self._p_GC))]
        return plan

    def held_object(self, memory: SingleArmMemory) -> HeldObject:
        """Returns the box of the object of the memory's grasp, or the fallback ball when no box was recorded."""
        X = memory.grasp_X_WG
        for X_WG, box in reversed(self._boxes):
            if X is not None and X.IsNearlyEqualTo(X_WG, 1e-9):
                return box
        return HeldObject.sphere(self._p_GC, self._fallback_radius_m)


def held_box(X_WG: RigidTransform, p_WO: np.ndarray, padding_m: float, p_GC: np.ndarray) -> HeldObject:
    """Returns the box around an object's world points in the frame of the gripper that grasps it at X_WG.

    Args:
        X_WG: The grasp's gripper body pose.
        p_WO: The object's points in world, shape (N, 3).
        padding_m: Added on every side (m).
        p_GC: The pads' centre in G (the box is cut to 15 cm around it).
    """
    p_GO = X_WG.inverse().multiply(np.asarray(p_WO, dtype=float).T).T
    return HeldObject.from_points(p_GO, padding_m, p_GC)

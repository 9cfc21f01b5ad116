"""The switch between the two ways an arm is commanded: differential IK's joints or a planned joint path's."""

from __future__ import annotations

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, Context, LeafSystem


class JointCommandSelector(LeafSystem):
    """Passes one arm's joint position command: the planned path's while one runs, else differential IK's.

    .. pydrake_system::

        name: JointCommandSelector
        input_ports:
        - diff_ik.joint_positions
        - planned.joint_positions
        - use_planned
        output_ports:
        - iiwa.position

    ``use_planned`` also feeds the pose controller's ``use_robot_state``: while the planned path
    runs, differential IK linearizes about the measured joints, so when the command switches back
    its integrator stands where the arm is.
    """

    def __init__(self, num_joints: int = 7):
        super().__init__()
        self._diff_ik = self.DeclareVectorInputPort("diff_ik.joint_positions", num_joints)
        self._planned = self.DeclareVectorInputPort("planned.joint_positions", num_joints)
        self._use = self.DeclareAbstractInputPort("use_planned", AbstractValue.Make(False))
        self.DeclareVectorOutputPort("iiwa.position", num_joints, self._calc)

    def _calc(self, context: Context, output: BasicVector) -> None:
        source = self._planned if self._use.Eval(context) else self._diff_ik
        output.SetFromVector(source.Eval(context))

"""The skills' SensingController and StepPercepts, and designs.base.UntilDone."""

from __future__ import annotations

import dataclasses as dc
from enum import Enum

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.perception import PointCloud

from bimanual.designs.base import UntilDone
from bimanual.skills.controller import ArmMemory, CameraView, SensingController, gripper_pose
from bimanual.skills.motion import arm_controller_plant
from bimanual.skills.trajectories import WSG_OPEN, Move, plan_moves
from bimanual.station.builder import make_station
from bimanual.station.scenario import load_scenario


class Idle(SensingController):
    def step(self, context, memories) -> None:
        pass


@pytest.fixture(scope="session")
def plants():
    scenario = load_scenario("crossing")
    station = make_station(scenario)
    return {arm: arm_controller_plant(station, scenario, arm) for arm in ("left", "right")}


def ports(system, kind):
    count = system.num_input_ports() if kind == "in" else system.num_output_ports()
    get = system.get_input_port if kind == "in" else system.get_output_port
    return sorted(get(i).get_name() for i in range(count))


def test_one_arm_ports_are_unprefixed_and_two_arms_ports_prefixed(plants):
    cam = lambda name: CameraView(name, np.zeros(3))  # noqa: E731
    one = Idle({"left": plants["left"]}, {"left": [cam("b"), cam("a")]})
    assert ports(one, "in") == ["a.point_cloud", "b.point_cloud", "iiwa_state", "wsg_state"]
    assert ports(one, "out") == ["X_WG_desired", "wsg_position"]
    two = Idle(plants, {"left": [cam("a")], "right": [cam("a"), cam("c")]})  # a shared camera: one port
    assert ports(two, "in") == ["a.point_cloud", "c.point_cloud", "left.iiwa_state", "left.wsg_state",
                                "right.iiwa_state", "right.wsg_state"]
    assert ports(two, "out") == ["left.X_WG_desired", "left.wsg_position", "right.X_WG_desired",
                                 "right.wsg_position"]


def test_it_reads_its_arms_and_holds_the_measured_pose_before_a_plan(plants):
    controller = Idle(plants, {"left": [], "right": []})
    context = controller.CreateDefaultContext()
    q = {"left": np.linspace(0.1, 0.7, 7), "right": np.linspace(-0.5, 0.4, 7)}
    for arm in plants:
        controller.GetInputPort(f"{arm}.iiwa_state").FixValue(context, np.concatenate([q[arm], np.ones(7)]))
        controller.GetInputPort(f"{arm}.wsg_state").FixValue(context, [0.03, -0.1])
    for arm, plant in plants.items():
        np.testing.assert_array_equal(controller.q(context, arm), q[arm])
        np.testing.assert_array_equal(controller.wsg(context, arm), [0.03, -0.1])
        X_WG = gripper_pose(plant, plant.CreateDefaultContext(), q[arm])
        commanded = controller.GetOutputPort(f"{arm}.X_WG_desired").Eval(context)
        np.testing.assert_allclose(commanded.GetAsMatrix4(), X_WG.GetAsMatrix4(), atol=1e-12)
        assert controller.GetOutputPort(f"{arm}.wsg_position").Eval(context)[0] == WSG_OPEN
    p = controller.percepts(context, controller.memories(context)["right"].copy(), "right")
    assert p.arm == "right" and p.plan_done and p.plan is None and p.choice is None
    np.testing.assert_array_equal(p.q, q["right"])


def test_region_cloud_fuses_only_the_cameras_the_arm_reads(plants, monkeypatch):
    import bimanual.skills.controller as module

    seen = {}
    def fuse(clouds, cameras, view, no_normals=(), thin_size=None):
        seen.update(n=len(clouds), names=[c.name for c in cameras])
        return PointCloud()

    monkeypatch.setattr(module, "region_cloud_from", fuse)
    controller = Idle(plants, {"left": [CameraView("a", np.zeros(3))], "right": [CameraView("b", np.ones(3))]})
    context = controller.CreateDefaultContext()
    for name in ("a", "b"):
        controller.GetInputPort(f"{name}.point_cloud").FixValue(context, PointCloud(3))
    controller.region_cloud(context, "right", view=None)
    assert seen == {"n": 1, "names": ["b"]}


class Mode(Enum):
    WORK = "work"
    DONE = "done"


@dc.dataclass
class FakeController:
    memory: dict

    def memories(self, context):
        return self.memory

    def GetMyContextFromRoot(self, root_context):  # noqa: N802 (pydrake's name)
        return root_context


class Root:
    def __init__(self, t):
        self.t = t

    def get_time(self):
        return self.t


def test_until_done_waits_for_every_arm_done_and_still():
    plan = plan_moves(RigidTransform(), WSG_OPEN, 0.0, [Move("park", RigidTransform([0.1, 0, 0]), WSG_OPEN)])
    done = ArmMemory(mode=Mode.DONE, plan=plan)
    working = ArmMemory(mode=Mode.WORK)
    controllers = UntilDone({"a": FakeController({"left": done}), "b": FakeController({"right": working})},
                            Mode.DONE, notes={"exempt_objects": ["x"]})
    assert not controllers.finished(Root(plan.end_time + 1))  # an arm still works
    controllers.controllers["b"].memory["right"] = ArmMemory(mode=Mode.DONE)
    assert not controllers.finished(Root(plan.end_time - 1e-3))  # done, but its park plan still runs
    assert controllers.finished(Root(plan.end_time))
    assert controllers.stats().notes == {"exempt_objects": ["x"]}

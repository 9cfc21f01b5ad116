"""Recorded grasp selections: inputs and outputs of ``select_grasp`` and ``select_handover_grasp``.

``tests/data/grasp_fixtures.npz`` holds clouds fused from the station's cameras (a bin with one
object, bins of the ``shared_bin`` task with six objects, the hand-over zone with the giver
holding an object), and cases run on them: seeds, targets, obstacles, ``prefer`` options,
parameters. For every case it holds the complete result (the chosen grasp, every candidate's
pose, cost and terms, the reasons) and the generator's state afterwards, so a faster grasp
selection can be checked to choose exactly what the recorded one chose
(``tests/test_grasp_fixtures.py``).

Record again only when a change of the selection's results is intended:

    .venv/bin/python tests/grasp_fixtures.py [--out tests/data/grasp_fixtures.npz] [--outputs-only]
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import json
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.perception import BaseField, Fields, PointCloud

from bimanual.skills.grasping import GraspParams, GraspResult, open_gripper, select_grasp, wsg_gripper_model
from bimanual.skills.handover_grasp import HandoverGraspParams, HandoverGraspResult, select_handover_grasp
from bimanual.station.geometry import Box

FIXTURE = Path(__file__).resolve().parent / "data" / "grasp_fixtures.npz"
TOLERANCE = 1e-9


# ---------------------------------------------------------------------------------------------
# Running a recorded case


def make_cloud(xyz: np.ndarray, normals: np.ndarray) -> PointCloud:
    """Returns a cloud with XYZs and normals from float32 arrays, shape (N, 3) each."""
    cloud = PointCloud(len(xyz), Fields(BaseField.kXYZs | BaseField.kNormals))
    cloud.mutable_xyzs()[:] = xyz.T
    cloud.mutable_normals()[:] = normals.T
    return cloud


def _params(cls, values: dict):
    """Returns a parameter dataclass from JSON values (lists back to tuples)."""
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in values.items()})


def _gripper(name: str | None):
    """Returns the gripper model a case names: "open", "wsg" (fully open) or None."""
    return {"open": open_gripper(), "wsg": wsg_gripper_model(), None: None}[name]


def _generator(case: dict) -> np.random.Generator:
    """Returns the case's generator: seeded, then advanced by ``advance`` draws."""
    rng = np.random.default_rng(case["seed"])
    rng.random(case.get("advance", 0))
    return rng


def run_case(arrays: dict[str, np.ndarray], case: dict) -> tuple[GraspResult | HandoverGraspResult, dict]:
    """Runs one recorded case on the current code.

    Args:
        arrays: The fixture's arrays (clouds, targets, obstacles).
        case: The case (``record`` writes them): its kind, cloud, seed and options.

    Returns:
        (the result, the generator's state afterwards).
    """
    cloud = make_cloud(arrays[f"cloud/{case['cloud']}/xyz"], arrays[f"cloud/{case['cloud']}/normals"])
    rng = _generator(case)
    if case["kind"] == "bin":
        target = None
        if case.get("target") is not None:
            rows = arrays[case["target"]]
            target = make_cloud(*(arrays[f"cloud/{case['cloud']}/{f}"][rows] for f in ("xyz", "normals")))
        obstacles = []
        if case.get("obstacles") is not None:
            X, size = arrays[f"{case['obstacles']}/X"], arrays[f"{case['obstacles']}/size"]
            obstacles = [Box(RigidTransform(x), s) for x, s in zip(X, size)]
        result = select_grasp(
            cloud, rng, case["num_candidates"], obstacles=obstacles, floor_z=case["floor_z"],
            approach_W=case["approach_W"], prefer=case["prefer"], params=_params(GraspParams, case["params"]),
            gripper=_gripper(case["gripper"]), target=target,
        )
    else:
        result = select_handover_grasp(
            cloud, RigidTransform(np.array(case["X_WG_giver"])), case["giver_opening"], rng,
            _params(HandoverGraspParams, case["params"]), gripper=_gripper(case["gripper"]),
        )
    return result, rng.bit_generator.state


def outputs(result: GraspResult | HandoverGraspResult) -> dict[str, np.ndarray]:
    """Returns every field of a result as arrays (the chosen pose as 4 x 4, NaN when none)."""
    out = {}
    for field in dc.fields(result):
        value = getattr(result, field.name)
        if field.name == "X_WG":
            value = np.full((4, 4), np.nan) if value is None else value.GetAsMatrix4()
        if isinstance(value, dict):
            for key, item in value.items():
                out[f"{field.name}.{key}"] = np.asarray(item)
        else:
            out[field.name] = np.asarray(value)
    return out


def differences(expected: dict[str, np.ndarray], actual: dict[str, np.ndarray]) -> list[str]:
    """Returns what differs between two ``outputs``: floats beyond ``TOLERANCE``, anything else at all."""
    problems = [f"{k}: missing" for k in expected if k not in actual]
    problems += [f"{k}: not recorded" for k in actual if k not in expected]
    for key in sorted(set(expected) & set(actual)):
        a, b = expected[key], actual[key]
        if a.shape != b.shape:
            problems.append(f"{key}: shape {b.shape}, recorded {a.shape}")
        elif a.dtype.kind == "f":
            with np.errstate(invalid="ignore"):  # inf - inf
                gap = np.where(a == b, 0.0, np.abs(a - b))
            same = (np.isnan(a) & np.isnan(b)) | (gap <= TOLERANCE)
            if not same.all():
                worst = np.max(np.where(same, 0.0, np.nan_to_num(gap, nan=np.inf)))
                problems.append(f"{key}: differs by up to {worst}")
        elif not np.array_equal(a, b):
            problems.append(f"{key}: {b!r}, recorded {a!r}")
    return problems


def load(path: Path = FIXTURE) -> tuple[dict[str, np.ndarray], list[dict]]:
    """Returns the fixture's arrays and its cases."""
    with np.load(path, allow_pickle=False) as data:
        arrays = {key: data[key] for key in data.files}
    return arrays, json.loads(str(arrays.pop("cases")))


# ---------------------------------------------------------------------------------------------
# Recording (needs the station's cameras)


def _bin_clouds() -> dict[str, tuple]:
    """Returns {name: (cloud, bin boxes)}: one settled object per bin (three objects), and two
    six-object bins."""
    from bimanual.evaluation.lift_trial import bin_grasp_inputs
    from bimanual.station.spawning import object_scene

    scenes = {}
    for i, name in enumerate(("003_cracker_box", "006_mustard_bottle", "005_tomato_soup_can")):
        scenes[name] = bin_grasp_inputs(object_scene(name, np.random.default_rng(i)))
    for seed in (0, 1):
        scenes[f"shared_bin_{seed}"] = _clutter_cloud(seed)
    return scenes


def _clutter_cloud(seed: int) -> tuple:
    """Returns the source bin's cloud (walls removed) and boxes of a settled ``shared_bin`` spawn."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    from bimanual.evaluation.tasks import get_task
    from bimanual.skills.perception import region_cloud, region_model_boxes
    from bimanual.station.builder import connect_constant_commands, default_commands, make_station, station_plant
    from bimanual.station.spawning import set_object_pose

    spawn = get_task("shared_bin").spawn(seed)
    builder = DiagramBuilder()
    station = builder.AddSystem(make_station(spawn.scenario))
    connect_constant_commands(builder, station, default_commands(station, spawn.scenario))
    simulator = Simulator(builder.Build())
    plant = station_plant(station)
    plant_context = plant.GetMyContextFromRoot(simulator.get_mutable_context())
    for instance, X_WO in spawn.object_poses.items():
        set_object_pose(plant, plant_context, instance, X_WO)
    simulator.AdvanceTo(1.0)
    context = station.GetMyContextFromRoot(simulator.get_context())
    region = spawn.scenario.regions["bin_source"]
    return region_cloud(station, context, spawn.scenario, "bin_source", remove_walls=True), \
        region_model_boxes(station, context, region)


def _handover_scenes() -> dict:
    """Returns {name: HandoverScene}: the giver holding each of four objects (left or right giver)."""
    from bimanual.course.scenes import handover_scene

    return {f"{name}_{giver}": handover_scene(name, giver=giver) for name, giver in (
        ("004_sugar_box", "left"), ("003_cracker_box", "left"), ("006_mustard_bottle", "left"),
        ("009_gelatin_box", "right"))}


def _arrays_of(cloud: PointCloud) -> tuple[np.ndarray, np.ndarray]:
    """Returns a cloud's XYZs and normals, shape (N, 3) each, float32 as the cloud holds them."""
    return np.ascontiguousarray(cloud.xyzs().T), np.ascontiguousarray(cloud.normals().T)


def _bin_cases(arrays: dict, scenes: dict) -> list[dict]:
    """Adds the bin clouds, targets and obstacles to ``arrays``; returns the bin cases."""
    from bimanual.skills.perception import segment_objects

    base = dict(kind="bin", num_candidates=100, floor_z=0.0, approach_W=[0.0, 0.0, -1.0], prefer=None,
                params={}, gripper="open", target=None, advance=0)
    cases = []
    for name, (cloud, walls) in scenes.items():
        arrays[f"cloud/{name}/xyz"], arrays[f"cloud/{name}/normals"] = _arrays_of(cloud)
        arrays[f"walls/{name}/X"] = np.array([b.X_WB.GetAsMatrix4() for b in walls])
        arrays[f"walls/{name}/size"] = np.array([np.asarray(b.size, float) for b in walls])
        wall = dict(base, cloud=name, obstacles=f"walls/{name}")
        if not name.startswith("shared_bin"):
            cases += [dict(wall, seed=0), dict(wall, seed=1, prefer="lower_half", advance=5),
                      dict(wall, seed=2, params={"w_balance": 3.0}, prefer="upper_half"),
                      dict(wall, seed=3, params={"slides": [0.0]}, gripper="wsg"),
                      dict(wall, seed=4, params={"center": False, "deepen": False, "num_rolls": 3}),
                      dict(wall, seed=5, approach_W=None, floor_z=None, num_candidates=40)]
            continue
        p_center = cloud.xyzs().T.mean(axis=0)
        fence = Box(RigidTransform(RotationMatrix.MakeZRotation(0.3), p_center + [0.0, -1.02, 0.0]),
                    np.array([4.0, 2.0, 4.0]))
        arrays[f"fenced/{name}/X"] = np.concatenate([arrays[f"walls/{name}/X"], [fence.X_WB.GetAsMatrix4()]])
        arrays[f"fenced/{name}/size"] = np.concatenate([arrays[f"walls/{name}/size"], [fence.size]])
        objects = sorted(segment_objects(cloud), key=lambda o: -o.xyzs()[2].max())
        p_WP = cloud.xyzs().T
        for k, target in enumerate(objects[:3]):
            key = f"target/{name}/{k}"
            arrays[key] = _mask_of(p_WP, target.xyzs().T)
            tc = dict(wall, target=key)
            cases += [dict(tc, seed=10 + k, prefer="middle", num_candidates=200),
                      dict(tc, seed=20 + k, prefer="upper_half", params={"w_balance": 3.0}),
                      dict(tc, seed=30 + k, obstacles=f"fenced/{name}")]
        cases += [dict(wall, seed=50), dict(wall, seed=51, obstacles=f"fenced/{name}", prefer="upper_half")]
    cases.append(dict(base, cloud="003_cracker_box", obstacles="walls/003_cracker_box", seed=60,
                      params={"min_points": 5000}))  # no candidate has enough points
    return [dict(c, name=f"bin/{i}") for i, c in enumerate(cases)]


def _mask_of(p_WP: np.ndarray, p_WT: np.ndarray) -> np.ndarray:
    """Returns which of the cloud's points are the target's (a subset of them, in order)."""
    index = {tuple(p): i for i, p in enumerate(p_WP)}
    mask = np.zeros(len(p_WP), dtype=bool)
    mask[[index[tuple(p)] for p in p_WT]] = True
    return mask


def _handover_cases(arrays: dict, scenes: dict) -> list[dict]:
    """Adds the hand-over clouds to ``arrays``; returns the hand-over cases."""
    cases = []
    for name, scene in scenes.items():
        arrays[f"cloud/{name}/xyz"], arrays[f"cloud/{name}/normals"] = _arrays_of(scene.cloud())
        approach, fallback = scene.receiver_axes()
        axes = {"approach_W": approach.tolist(), "fallback_W": fallback.tolist()}
        base = dict(kind="handover", cloud=name, X_WG_giver=scene.X_WG_giver.GetAsMatrix4().tolist(),
                    giver_opening=float(scene.giver_opening), gripper=None, params=axes, advance=0)
        cases += [dict(base, seed=0), dict(base, seed=3, params={**axes, "w3": 0.0}, advance=3),
                  dict(base, seed=4, params={**axes, "tie_tol": 0.0, "center": False}),
                  dict(base, seed=5, params={**axes, "num_candidates": 250}),
                  dict(base, seed=6, params={**axes, "check_hull": False, "max_lever": None, "max_pad_gap": None,
                                             "min_face_share": 0.0, "approach_distance": 0.0}, gripper="wsg")]
    cases.append(dict(cases[0], seed=7, params={**cases[0]["params"], "min_points": 5000}))  # none feasible
    return [dict(c, name=f"handover/{i}") for i, c in enumerate(cases)]


def record(path: Path = FIXTURE) -> None:
    """Renders the scenes, runs every case on the current code and writes the fixture."""
    arrays: dict[str, np.ndarray] = {}
    cases = _bin_cases(arrays, _bin_clouds()) + _handover_cases(arrays, _handover_scenes())
    for case in cases:
        result, state = run_case(arrays, case)
        case["rng_state"] = state
        for key, value in outputs(result).items():
            arrays[f"out/{case['name']}/{key}"] = value
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, cases=np.array(json.dumps(cases)), **arrays)
    found = sum(bool(arrays[f"out/{c['name']}/found"]) for c in cases)
    print(f"{path}: {len(cases)} cases ({found} found a grasp), {path.stat().st_size / 1e6:.2f} MB")


def rerun(path: Path = FIXTURE) -> None:
    """Runs every case of the fixture at ``path`` on the current code and writes its outputs back,
    keeping its clouds and cases (no cameras needed: the inputs stay as recorded)."""
    arrays, cases = load(path)
    arrays = {key: value for key, value in arrays.items() if not key.startswith("out/")}
    for case in cases:
        result, state = run_case(arrays, case)
        case["rng_state"] = state
        for key, value in outputs(result).items():
            arrays[f"out/{case['name']}/{key}"] = value
    np.savez_compressed(path, cases=np.array(json.dumps(cases)), **arrays)
    print(f"{path}: {len(cases)} cases run again on their recorded inputs")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=FIXTURE)
    parser.add_argument("--outputs-only", action="store_true",
                        help="keep the recorded clouds and cases, record the outputs again")
    args = parser.parse_args()
    rerun(args.out) if args.outputs_only else record(args.out)

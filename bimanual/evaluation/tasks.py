"""Tasks: a scenario, a seeded object spawner, a success predicate and a time limit.

A task's ``spawn(rng)`` returns the scene of one trial (which objects, where, and where each
must go); ``score(...)`` turns what the monitor saw into the trial's outcome.
"""

from __future__ import annotations

import dataclasses as dc
from typing import Callable, Sequence

import numpy as np
from pydrake.common.yaml import yaml_dump_typed
from pydrake.math import RigidTransform

from bimanual.skills.grasping import boxes_overlap
from bimanual.station.models import OBJECTS, use_canonical_models
from bimanual.evaluation.monitors import TrialLog
from bimanual.evaluation.transfers import transfers
from bimanual.station.geometry import Box
from bimanual.skills.perception import region_model_boxes
from bimanual.station.scenario import SCENARIOS_DIR, Region, Scenario, load_scenario
from bimanual.station.spawning import object_bounds, random_object_pose, scenario_with_objects
from bimanual.station.spawning import object_box as posed_object_box
from bimanual.station.builder import make_station, region_pose, station_plant
from bimanual.skills.trajectories import WSG_OPEN

DELIVERY_MARGIN_M = 0.02  # an object counts as in a bin if within this of the bin's inside box


@dc.dataclass
class Spawn:
    """One trial's scene.

    Attributes:
        scenario: The task's scenario with this trial's objects.
        object_poses: {object instance: X_WO at the start}.
        sources: {object instance: the region it starts in}.
        destinations: {object instance: the region it must end in}.
        X_WR: {region name: pose of the region's frame in world}.
    """

    scenario: Scenario
    object_poses: dict[str, RigidTransform]
    sources: dict[str, str]
    destinations: dict[str, str]
    X_WR: dict[str, RigidTransform]

    def inside(self, region_name: str, p_W: np.ndarray, margin: float = DELIVERY_MARGIN_M) -> np.ndarray:
        """Returns which world points lie inside a region's box (grown by ``margin``).

        Args:
            region_name: A region of the scenario.
            p_W: Points, shape (N, 3).
            margin: How much to grow the box on every side (m).
        """
        region: Region = self.scenario.regions[region_name]
        p_R = self.X_WR[region_name].inverse().multiply(np.atleast_2d(p_W).T).T
        return np.all(np.abs(p_R - region.center) <= 0.5 * np.asarray(region.size) + margin, axis=1)


@dc.dataclass
class Outcome:
    """A scored trial."""

    success: bool
    failure: str | None
    delivered: list[str]
    dropped: list[str]
    makespan_s: float | None
    details: dict


@dc.dataclass(frozen=True)
class Task:
    """A task: its scenario, spawner, time limit and what success means."""

    name: str
    summary: str
    scenario: str
    time_limit_s: float
    place_objects: Callable[[np.random.Generator, int], dict[str, tuple[str, str, str]]]
    start_regions: dict[str, str] = dc.field(default_factory=dict)  # {source region: the part of it objects start in}

    def spawn(self, seed: int, placement: dict[str, Region] | None = None) -> Spawn:
        """Returns the seeded scene of one trial: which objects, where, and where they must go.

        Args:
            seed: The trial's seed (the same seed gives the same scene).
            placement: Optional {source region name: a smaller box (in the same frame) to spawn
                its objects in}, e.g. one half of a bin to make an uneven distribution.
        """
        rng = np.random.default_rng(seed)
        base = load_scenario(self.scenario)
        placement = {**self.start_placement(base), **(placement or {})}
        X_WR, fixtures = region_frames(base)
        chosen = self.place_objects(rng, seed)  # {instance: (model, source, destination)}
        scenario = scenario_with_objects(base, {name: model for name, (model, _, _) in chosen.items()})
        footprints: dict[str, list[np.ndarray]] = {}
        poses = {}
        for name, (model, source, _) in chosen.items():
            region = placement.get(source, base.regions[source])
            poses[name] = place_apart(model, region, X_WR[source], footprints.setdefault(source, []), rng,
                                      fixtures=fixtures[source])
        return Spawn(scenario, poses, {n: s for n, (_, s, _) in chosen.items()},
                     {n: d for n, (_, _, d) in chosen.items()}, X_WR)

    def start_placement(self, scenario: Scenario) -> dict[str, Region]:
        """Returns {source region name: the region its objects start in} (``start_regions``).

        Raises:
            ValueError: a start region is not in the scenario, or not in its source region's frame.
        """
        placement = {}
        for source, start in self.start_regions.items():
            if start not in scenario.regions:
                raise ValueError(f"task '{self.name}': start region '{start}' (for '{source}') is not a region of "
                                 f"scenario '{scenario.name}'; regions: {', '.join(scenario.regions)}")
            if scenario.regions[start].frame != scenario.regions[source].frame:
                raise ValueError(f"task '{self.name}': start region '{start}' is in frame "
                                 f"'{scenario.regions[start].frame}', expected the frame of '{source}' "
                                 f"('{scenario.regions[source].frame}')")
            placement[source] = scenario.regions[start]
        return placement


def object_box(object_name: str, X_WO: RigidTransform) -> np.ndarray:
    """Returns an object's world-aligned bounding box at X_WO, [lower, upper], shape (2, 3)."""
    lower, upper = object_bounds(object_name)
    corners = np.array([[x, y, z] for x in (lower[0], upper[0]) for y in (lower[1], upper[1])
                        for z in (lower[2], upper[2])])
    p_W = X_WO.multiply(corners.T).T
    return np.array([p_W.min(axis=0), p_W.max(axis=0)])


def place_apart(object_name: str, region: Region, X_WR: RigidTransform, taken: list[np.ndarray],
                rng: np.random.Generator, gap: float = 0.01, tries: int = 300,
                fixtures: Sequence[Box] = ()) -> RigidTransform:
    """Samples a resting pose in a bin whose footprint keeps ``gap`` from the objects ``taken``
    and whose bounding box stays out of the bin's own geometry (``fixtures``: its ramp).

    When no free spot turns up in ``tries`` samples the object is stacked: it starts just above
    the objects its footprint overlaps and falls onto them (a cluttered bin).

    Args:
        object_name: The object.
        region: The bin's region.
        X_WR: The region's pose.
        taken: World bounding boxes of the objects placed so far (appended to).
        rng: Random generator.
        gap: Clearance between footprints (m).
        tries: Samples before stacking.
        fixtures: Boxes the object must not start inside (``region_frames``): an object started
            inside a fixture (a bin's ramp) is pressed into it by the contact solver and sticks.

    Returns:
        X_WO.

    Raises:
        ValueError: No sample keeps out of the fixtures (the region does not fit the object).
    """
    found = False
    for _ in range(tries):
        X_WO = random_object_pose(object_name, region, X_WR, rng, clearance=0.02)
        if inside_fixtures(posed_object_box(object_name, X_WO), fixtures):
            continue
        found, X_found, box = True, X_WO, object_box(object_name, X_WO)
        below = [other for other in taken if _overlap(box[:, :2], other[:, :2], gap)]
        if not below:
            break
    if not found:
        raise ValueError(f"{object_name}: none of {tries} poses in the region keeps out of the bin's geometry")
    X_WO = X_found
    if below:
        lift = max(other[1, 2] for other in below) + 0.01 - box[0, 2]
        X_WO = RigidTransform(X_WO.rotation(), X_WO.translation() + [0.0, 0.0, lift])
        box = box + [0.0, 0.0, lift]
    taken.append(box)
    return X_WO


def _overlap(a: np.ndarray, b: np.ndarray, gap: float) -> bool:
    """True if two rectangles [[x0, y0], [x1, y1]] come closer than ``gap``."""
    return bool(np.all(a[0] < b[1] + gap) and np.all(b[0] < a[1] + gap))


def inside_fixtures(box: Box, fixtures: Sequence[Box]) -> bool:
    """True if an object's posed bounding box overlaps any of the fixture boxes (one broadcast test:
    a spawn tests hundreds of samples against a bin's boxes)."""
    if not fixtures:
        return False
    R_WF = np.array([f.X_WB.rotation().matrix() for f in fixtures])
    p_WF = np.array([f.X_WB.translation() for f in fixtures])
    half_F = 0.5 * np.array([np.asarray(f.size, dtype=float) for f in fixtures])
    return bool(np.any(boxes_overlap(box.X_WB.rotation().matrix(), box.X_WB.translation(), 0.5 * np.asarray(box.size),
                                     R_WF, p_WF, half_F)))


def region_frames(scenario: Scenario) -> tuple[dict[str, RigidTransform], dict[str, list[Box]]]:
    """Returns {region name: X_WR} (regions are on welded frames) and {region name: the collision
    boxes of the model it lies in} (a bin's floor, walls and ramp; none for a world region).

    Both depend only on the scenario's welded models, so they are computed once per scenario (and
    model mode) in a process, from a station without cameras: every trial, spawn and notebook that
    asks again gets the stored answer instead of a second station build.
    """
    key = (yaml_dump_typed(scenario), use_canonical_models(None))
    if key not in _REGION_FRAMES:
        station = make_station(dc.replace(scenario, cameras=[]))
        context = station.CreateDefaultContext()
        plant = station_plant(station)
        plant_context = plant.GetMyContextFromRoot(context)
        _REGION_FRAMES[key] = (
            {name: region_pose(plant, plant_context, region) for name, region in scenario.regions.items()},
            {name: region_model_boxes(station, context, region) for name, region in scenario.regions.items()})
    poses, boxes = _REGION_FRAMES[key]
    return dict(poses), {name: list(found) for name, found in boxes.items()}


_REGION_FRAMES: dict[tuple[str, bool], tuple[dict[str, RigidTransform], dict[str, list[Box]]]] = {}
"""``region_frames``' answers, by (the scenario as YAML, canonical models or not)."""


def _random_objects(rng: np.random.Generator, count: int, prefix: str) -> list[tuple[str, str]]:
    """Returns ``count`` (instance name, model) pairs drawn from the bundled objects."""
    models = rng.choice(OBJECTS, size=count, replace=True)
    return [(f"{prefix}{i}_{model}", str(model)) for i, model in enumerate(models)]


def _shared_bin_objects(rng: np.random.Generator, seed: int) -> dict[str, tuple[str, str, str]]:
    return {name: (model, "bin_source", "bin_destination") for name, model in _random_objects(rng, 6, "object")}


def handover_object(seed: int) -> str:
    """Returns the object a ``handover`` trial hands over: consecutive seeds cycle through ``OBJECTS``."""
    return OBJECTS[seed % len(OBJECTS)]


def _handover_objects(rng: np.random.Generator, seed: int) -> dict[str, tuple[str, str, str]]:
    model = handover_object(seed)
    return {f"object_{model}": (model, "bin_left", "bin_right")}


def _crossing_objects(rng: np.random.Generator, seed: int) -> dict[str, tuple[str, str, str]]:
    chosen = {}
    for source, destination, prefix in (("bin_left", "bin_right", "left"), ("bin_right", "bin_left", "right")):
        for name, model in _random_objects(rng, 2, f"{prefix}_object"):
            chosen[name] = (model, source, destination)
    return chosen


TASKS: dict[str, Task] = {
    "shared_bin": Task("shared_bin", "both arms clear bin_source into bin_destination", "shared_bin", 120.0,
                       _shared_bin_objects),
    "handover": Task("handover", "the left arm passes one object in mid-air to the right arm", "handover", 60.0,
                     _handover_objects),
    "crossing": Task("crossing", "each arm moves its bin's objects into the other arm's bin", "crossing", 90.0,
                     _crossing_objects, {"bin_left": "start_left", "bin_right": "start_right"}),
    "crossing_side_by_side": Task("crossing_side_by_side", "crossing with the arms' bases side by side: they reach "
                                  "across each other", str(SCENARIOS_DIR / "crossing_side_by_side.yaml"), 90.0,
                                  _crossing_objects, {"bin_left": "start_left", "bin_right": "start_right"}),
}


def get_task(name: str) -> Task:
    """Returns the task called ``name``; ValueError lists the valid tasks."""
    if name not in TASKS:
        raise ValueError(f"unknown task '{name}'; valid tasks: {', '.join(TASKS)}")
    return TASKS[name]


def score(spawn: Spawn, log: TrialLog, exempt: set[str] = frozenset(), failure: str | None = None,
          timed_out: bool = False) -> Outcome:
    """Scores a trial from the monitor's log.

    Success: every object (except ``exempt`` ones, which the design declared out of its reach at
    the start) ends in its destination, nothing ends outside every bin (but in a gripper), and the
    arms never touched.

    Args:
        spawn: The trial's scene.
        log: What the monitor recorded.
        exempt: Objects the design never meant to move (e.g. in a geofence's dead band).
        failure: The controllers' own failure reason, if they gave up.
        timed_out: Whether the time limit passed before the controllers finished.

    Returns:
        The outcome, with the first failure reason that applies.
    """
    positions = log.object_positions()
    names = list(log.objects)
    final, held = (positions[-1] if len(positions) else np.zeros((0, 3))), held_at_end(log)
    delivered, dropped, delivery_times = [], [], []
    for i, name in enumerate(names):
        if name not in spawn.destinations:
            continue
        if spawn.inside(spawn.destinations[name], final[i])[0]:
            delivered.append(name)
            inside = np.array([spawn.inside(spawn.destinations[name], p[i])[0] for p in positions])
            outside = np.flatnonzero(~inside)
            delivery_times.append(log.times[outside[-1] + 1] if len(outside) else log.times[0])
        elif not held[i] and not any(spawn.inside(r, final[i])[0] for r in spawn.scenario.regions if r.startswith("bin")):
            dropped.append(name)  # an object still in a gripper is not dropped: it is short of its bin
    required = [n for n in spawn.destinations if n not in exempt]
    contacts = log.arm_contacts()
    all_delivered = all(n in delivered for n in required)
    if contacts:
        reason = "collision"
    elif spawn.scenario.name == "handover":
        reason = handover_outcome(spawn, log, failure=failure)  # the strict check (all of it)
        if timed_out and failure is None and reason in ("giver grasp failed", "receiver grasp failed"):
            reason = "timeout"  # cut short before that step, not failed at it
    elif dropped:
        reason = "dropped"
    elif all_delivered:
        reason = None  # the controllers may have given up on exempt objects: that is by design
    elif failure:
        reason = failure
    else:
        reason = "timeout" if timed_out else "objects left"
    success = reason is None
    moved = transfers(spawn, log)
    return Outcome(
        success=success,
        failure=reason,
        delivered=delivered,
        dropped=dropped,
        makespan_s=max(delivery_times) if success and delivery_times else None,
        details={"exempt": sorted(exempt), "required": required, "carried": moved.carried,
                 "drops": [dc.asdict(d) for d in moved.drops], "drops_by_phase": moved.by_phase()},
    )


def held_at_end(log: TrialLog) -> np.ndarray:
    """Returns, per object, whether a gripper touches it at the log's last sample (bool array)."""
    if not log.gripper_contact:
        return np.zeros(len(log.objects), dtype=bool)
    return np.asarray(log.gripper_contact[-1], dtype=bool).reshape(len(log.objects), -1).any(axis=1)


HANDOVER_HOLD_S = 0.25  # s: the receiver must hold the object alone this long for a hand-over to count
OPEN_TOLERANCE = 0.003  # m: fingers commanded open (WSG_OPEN) stand at least this near it


def handover_outcome(spawn: Spawn, log: TrialLog, arms: tuple[str, str] = ("left", "right"),
                     zone: str = "handover_zone", failure: str | None = None) -> str | None:
    """The strict success check of the ``handover`` task (robosuite TwoArmHandover style).

    Success: the object ends in its destination (the receiver's bin); at some moment (for
    ``HANDOVER_HOLD_S``) the receiver's fingers touched it while the giver's did not and the
    giver's fingers were open wider than when it held it (or fully open,
    ``WSG_OPEN - OPEN_TOLERANCE``, when it held something nearly as wide as the gripper), with the
    object above the zone's bottom (in the air); and it never touched the floor.

    Args:
        spawn: The trial's scene (one object, from the giver's bin to the receiver's).
        log: What the monitor recorded.
        arms: (giver, receiver) arm names.
        zone: The hand-over zone's region name.
        failure: The controllers' own reason, used when the log shows the receiver never took it.

    Returns:
        None on success, else a reason of ``bimanual.evaluation.results.FAILURES``.
    """
    name = next(n for n in log.objects if n in spawn.destinations)
    i = log.objects.index(name)
    giver, receiver = (log.arms.index(a) for a in arms)
    p_WO = log.object_positions()[:, i]
    contact = np.array(log.gripper_contact, dtype=bool).reshape(len(p_WO), len(log.objects), len(log.arms))[:, i]
    opening = log.openings()
    floor = np.array(log.floor_contact, dtype=bool).reshape(len(p_WO), len(log.objects))[:, i]
    region = spawn.scenario.regions[zone]
    z_bottom = spawn.X_WR[zone].multiply(np.asarray(region.center, float))[2] - 0.5 * region.size[2]
    aloft = p_WO[:, 2] > z_bottom
    held_by_giver = contact[:, giver] & (p_WO[:, 2] > p_WO[0, 2] + 0.05)  # lifted from its bin
    if not held_by_giver.any():
        return "giver grasp failed"
    # wider than its grip, or as open as it opens (for a grip nearly as wide as the gripper)
    wider = min(np.median(opening[held_by_giver, giver]) + 0.01, WSG_OPEN - OPEN_TOLERANCE)
    giver_open = opening[:, giver] > wider
    alone = contact[:, receiver] & ~contact[:, giver] & giver_open & aloft
    samples = max(1, int(round(HANDOVER_HOLD_S / max(np.median(np.diff(log.times)), 1e-6)))) if len(log.times) > 1 else 1
    runs = np.convolve(alone.astype(int), np.ones(samples, dtype=int), mode="valid") >= samples
    delivered = bool(spawn.inside(spawn.destinations[name], p_WO[-1])[0])
    if runs.any():
        k = int(np.argmax(runs))
        if delivered:
            return "touched the floor" if floor.any() else None
        if contact[-1, receiver]:
            return failure or "timeout"  # still in the receiver's grip, short of its bin
        lost = np.flatnonzero(~contact[k:, receiver])
        end = k + (int(lost[0]) if len(lost) else len(p_WO) - k)
        return "knocked out while retreating" if contact[k:end, giver].any() else "dropped in transfer"
    if (contact[:, receiver] & aloft).any():
        # the receiver touched it but never held it alone: did it fall as the giver let go?
        last_giver = int(np.flatnonzero(contact[:, giver])[-1])
        return "knocked out while retreating" if contact[last_giver, receiver] else "receiver grasp failed"
    if not spawn.inside(zone, p_WO[held_by_giver]).any():
        return "dropped in transfer" if not spawn.inside(spawn.sources[name], p_WO[-1])[0] else (failure or "giver grasp failed")
    return failure or "receiver grasp failed"

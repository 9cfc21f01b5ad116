"""The check of every executed swap: the arms' measured joints against the planned path's margin.

A planned path is validated on its *commanded* joints (every 0.01 rad, ``joint_space.validate``).
The arms follow it with some error, so while a swap runs the controller reads both arms' measured
joints at every control step and records, per swap: the smallest distance between bodies there
(the planning model's full checker: arms, grippers, held balls, the scene) and each arm's tracking
error (the largest distance between a body origin at the measured and at the commanded joints).
Two bodies that each stray by at most e_1 and e_2 come at most e_1 + e_2 closer, so the check is::

    executed minimum distance >= max(floor, planned minimum distance - min(e_left + e_right, allowance))

A joint-space pick (``pick_check.plan_joint_pick``: one arm's path while the other stands) is
checked the same way on the arms alone (``arms_only``: ``BimanualModel.arm_distance``, since the
fingers go into the bin among objects the model does not hold), the standing arm's commanded
joints those it stood at when the pick started.

The tracking error it may subtract is capped at ``allowance`` (``SingleJointParams.tracking_allowance_m``)
and the bound never falls below ``floor`` (``SingleJointParams.executed_floor_m``), so a swap that
tracks badly cannot make the check vacuous: it is held to its plan less the allowance (at least the
floor), and its entry says ``tracked_within_allowance`` False.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np

from bimanual.designs.single_joint.plans import JointPathPlan
from bimanual.planning.joint_space import BimanualModel


@dc.dataclass
class ExecutedSwap:
    """One swap under way: its plans, its planning model and what has been measured so far.

    Attributes:
        record: The swap's plan record; ``finish`` adds the ``executed`` entry.
        model: The planning model it was planned with.
        plans: {arm: its plan}.
        planned_min_m: The validated smallest distance along the commanded path (m).
        until_s: When sampling stops: the path's end plus the settling time (s).
        allowance_m: The most tracking error (both arms' together) the bound subtracts (m).
        floor_m: The least bound: the executed distance it holds any swap to (m).
        arms_only: Whether the distance is the arms' alone (a pick), not against the scene too.
        standing: {arm: its joints}: arms that stand still, not in ``plans`` (their first measured
            joints once sampled).
        min_distance_m: The smallest distance at the measured joints so far (m).
        tracking_m: {arm: its largest body-origin error so far (m)}.
        samples: Control steps sampled.
    """

    record: dict
    model: BimanualModel
    plans: dict[str, JointPathPlan]
    planned_min_m: float
    until_s: float
    allowance_m: float = 0.01
    floor_m: float = 0.002
    arms_only: bool = False
    standing: dict[str, np.ndarray | None] = dc.field(default_factory=dict)
    min_distance_m: float = np.inf
    tracking_m: dict[str, float] = dc.field(default_factory=dict)
    samples: int = 0

    def sample(self, t: float, q_measured: dict[str, np.ndarray]) -> None:
        """Measures the distance and the tracking error at the arms' measured joints at time t."""
        for arm in self.standing:
            if self.standing[arm] is None:
                self.standing[arm] = np.array(q_measured[arm], dtype=float)
        q_meas = self.model.full_q(q_measured)
        q_cmd = self.model.full_q({**self.standing, **{arm: plan.q_at(t) for arm, plan in self.plans.items()}})
        distance = self.model.arm_distance if self.arms_only else self.model.distance
        self.min_distance_m = min(self.min_distance_m, distance(q_meas, up_to=0.1))
        measured, commanded = self.model.body_origins(q_meas), self.model.body_origins(q_cmd)
        for arm in (*self.plans, *self.standing):
            error = float(np.linalg.norm(measured[arm] - commanded[arm], axis=1).max())
            self.tracking_m[arm] = max(self.tracking_m.get(arm, 0.0), error)
        self.samples += 1

    def finish(self) -> dict:
        """Writes and returns the swap's ``executed`` entry: the measurements, the bound and whether it held."""
        tracking = sum(self.tracking_m.values())
        bound = max(self.floor_m, self.planned_min_m - min(tracking, self.allowance_m))
        entry = {"samples": self.samples, "min_distance_m": round(float(self.min_distance_m), 4),
                 "tracking_error_m": {arm: round(e, 4) for arm, e in self.tracking_m.items()},
                 "tracked_within_allowance": bool(tracking <= self.allowance_m),
                 "bound_m": round(float(bound), 4), "ok": bool(self.min_distance_m >= bound)}
        self.record["executed"] = entry
        return entry


class ExecutedCheck:
    """Runs the check of every swap, one at a time (a new swap finishes the one before).

    Attributes:
        swaps: The finished swaps' ``executed`` entries, in order.

    Args:
        settle_s: How long after a swap's end its arms are still sampled (s).
        allowance_m: The most tracking error a swap's bound subtracts (``ExecutedSwap``) (m).
        floor_m: The least bound of any swap (m).
    """

    def __init__(self, settle_s: float, allowance_m: float = 0.01, floor_m: float = 0.002):
        if allowance_m < 0.0 or floor_m < 0.0:
            raise ValueError(f"ExecutedCheck: allowance_m and floor_m must be >= 0, got {allowance_m}, {floor_m}")
        self._settle_s, self._allowance_m, self._floor_m = settle_s, allowance_m, floor_m
        self._current: ExecutedSwap | None = None
        self.swaps: list[dict] = []

    def start(self, record: dict, model: BimanualModel, plans: dict[str, JointPathPlan], planned_min_m: float,
              arms_only: bool = False, standing: tuple[str, ...] = ()) -> None:
        """Begins the check of a swap that starts now (finishing the previous one); a pick's with
        ``arms_only`` and the ``standing`` arm (``ExecutedSwap``)."""
        self.finish()
        end = max(plan.end_time for plan in plans.values())
        self._current = ExecutedSwap(record, model, plans, planned_min_m, end + self._settle_s,
                                     self._allowance_m, self._floor_m, arms_only, {arm: None for arm in standing})

    def sample(self, t: float, q_measured: dict[str, np.ndarray], plans_now: dict[str, object]) -> None:
        """Samples the current swap while it runs and its plans are still the arms' (then finishes it).

        Args:
            t: Now (s).
            q_measured: {arm: its measured joints}.
            plans_now: {arm: its plan now}.
        """
        swap = self._current
        if swap is None:
            return
        if t > swap.until_s or not all(_same_path(plans_now[arm], plan) for arm, plan in swap.plans.items()):
            self.finish()
            return
        swap.sample(t, q_measured)

    def finish(self) -> None:
        """Finishes the current swap's check, if any."""
        if self._current is not None:
            self.swaps.append(self._current.finish())
            self._current = None


def _same_path(plan, path_plan: JointPathPlan) -> bool:
    """True if ``plan`` is (a copy of: contexts deep-copy their state) the arm's part of the swap's path."""
    return isinstance(plan, JointPathPlan) and plan.t0 == path_plan.t0

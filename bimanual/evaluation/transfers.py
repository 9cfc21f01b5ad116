"""Where objects left the grippers: every carry and every drop of a trial, by object and phase.

A *carry* starts when a gripper holds an object clear of the bin it took it from (above the
region's top face). It ends when no gripper touches the object any more: a delivery if the object
is then over the footprint of a bin, a drop otherwise. A drop's phase is ``carry`` (let go between
bins), ``release`` (let go over a bin but it is outside every bin when a gripper next takes it, or at
the end: it bounced out) or ``lift`` (the same, over the bin it came from; an object put back down
in its bin and carried again is judged by the next carry, not twice). An object that ends outside
every bin with no drop counted for its last carry (never carried, or pushed out after it landed in
a bin) was ``pushed``. Contact that breaks for less than
``FLICKER_S`` and comes back is one hold, not a let-go and a new carry: a grip whose pads chatter
at a bin's edge loses contact for a sample or two. Only the monitor's log is read: the
controllers' view plays no part.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np

from bimanual.evaluation.monitors import TrialLog

FLICKER_S = 0.2  # s: a break in a gripper's contact shorter than this, contact coming back, is no let-go


@dc.dataclass(frozen=True)
class Drop:
    """One object lost outside its bins.

    Attributes:
        object_name: The object.
        phase: ``lift``, ``carry``, ``release`` or ``pushed``.
        t: When the gripper lost it (s; the end of the trial for ``pushed``).
        arm: The arm that held it last ("" for ``pushed``).
    """

    object_name: str
    phase: str
    t: float
    arm: str


@dc.dataclass(frozen=True)
class Transfers:
    """A trial's carries and drops.

    Attributes:
        carried: How many carries started (an object lifted clear of its bin, counted each time).
        drops: Every drop, in time order.
    """

    carried: int
    drops: tuple[Drop, ...]

    def by_phase(self) -> dict[str, int]:
        """Returns {phase: drops}."""
        counts: dict[str, int] = {}
        for drop in self.drops:
            counts[drop.phase] = counts.get(drop.phase, 0) + 1
        return counts


def _over(spawn, region: str, p_W: np.ndarray) -> bool:
    """True if p_W lies over the region's footprint (any height)."""
    size = np.asarray(spawn.scenario.regions[region].size, dtype=float)
    p_R = spawn.X_WR[region].inverse().multiply(p_W) - np.asarray(spawn.scenario.regions[region].center)
    return bool(np.all(np.abs(p_R[:2]) <= 0.5 * size[:2]))


def _above(spawn, region: str, p_W: np.ndarray) -> bool:
    """True if p_W lies above the region's top face."""
    region_ = spawn.scenario.regions[region]
    p_R = spawn.X_WR[region].inverse().multiply(p_W) - np.asarray(region_.center)
    return bool(p_R[2] > 0.5 * region_.size[2])


def _settled(positions: np.ndarray, held: np.ndarray, k: int) -> np.ndarray:
    """Where an object let go at sample k lies when a gripper next touches it, or at the end.

    Args:
        positions: The object's positions per sample (N, 3).
        held: Which grippers touch it per sample (N, arms); may be empty (no contact logged).
        k: The sample it was let go at.

    Returns:
        Its position then.
    """
    touched = np.flatnonzero(held[k:].any(axis=1)) if len(held) else np.array([], dtype=int)
    return positions[k + touched[0]] if len(touched) else positions[-1]


def _bridged(touching: np.ndarray, times: np.ndarray, gap_s: float) -> np.ndarray:
    """Returns ``touching`` with every break shorter than ``gap_s`` between two touches filled in.

    Args:
        touching: Whether any gripper touches the object, per sample (N,).
        times: The samples' times (s) (N,).
        gap_s: The longest break (s) that is filled.

    Returns:
        The filled (N,) boolean array.
    """
    filled = touching.copy()
    on = np.flatnonzero(touching)
    for before, after in zip(on[:-1], on[1:]):
        if after > before + 1 and times[after] - times[before] < gap_s:
            filled[before + 1:after] = True
    return filled


def transfers(spawn, log: TrialLog) -> Transfers:
    """Finds the carries and drops of a trial in its monitor log.

    Args:
        spawn: The trial's scene (its sources, destinations and regions).
        log: The monitor's log.

    Returns:
        The trial's transfers.
    """
    positions, held = log.object_positions(), np.array(log.gripper_contact, dtype=bool)
    bins = [r for r in spawn.scenario.regions if r.startswith("bin")]
    carried, drops = 0, []
    for i, name in enumerate(log.objects):
        if name not in spawn.sources:
            continue
        carrying, source, arm, since = False, spawn.sources[name], "", len(drops)
        touching = held[:, i].any(axis=1) if len(held) else np.zeros(len(log.times), dtype=bool)
        holding = _bridged(touching, np.asarray(log.times), FLICKER_S)
        for k in range(len(log.times)):
            p = positions[k, i]
            if holding[k]:
                if touching[k]:
                    arm = log.arms[int(np.flatnonzero(held[k, i])[0])]
                if not carrying and _above(spawn, source, p):
                    carrying, since, carried = True, len(drops), carried + 1
                continue
            if carrying:
                carrying = False
                over = [r for r in bins if _over(spawn, r, p)]
                if not over:
                    drops.append(Drop(name, "carry", log.times[k], arm))
                elif not any(spawn.inside(r, _settled(positions[:, i], held[:, i] if len(held) else held, k))[0] for r in bins):
                    drops.append(Drop(name, "lift" if source in over else "release", log.times[k], arm))
                source = over[0] if over else source
        lost = len(drops) > since  # its last carry (if any) already counted a drop
        if not carrying and not lost and len(positions) and not any(spawn.inside(r, positions[-1, i])[0] for r in bins):
            drops.append(Drop(name, "pushed", log.times[-1], ""))
    return Transfers(carried, tuple(sorted(drops, key=lambda d: d.t)))

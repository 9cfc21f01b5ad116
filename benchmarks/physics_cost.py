"""Benchmark: what a trial's simulation costs per simulated second, with each driver and integrator.

Runs one seeded trial per variant, each in its own process, one after another (``--repeats``
rounds), and prints per run the CPU seconds per simulated second of the simulation (the build
left out), the simulator's steps, its integrator's derivative evaluations and the trial's
outcome. The variants:

* ``discrete``: the station as built (``DiscreteIiwaDriver``: no continuous state, so no
  integrator runs);
* ``sim_iiwa_rk3``: pydrake's ``SimIiwaDriver`` (a PID integral and a torque filter, 28
  continuous states) under Drake's default integrator (RK3, error-controlled);
* ``sim_iiwa_rk2`` and ``sim_iiwa_euler``: the same driver under a fixed-step integrator
  (``SimulatorConfig``: ``runge_kutta2`` or ``explicit_euler``, ``max_step_size`` = the plant's
  time step, no error control).

``--time-steps`` and ``--contact-approximations`` run each variant once per plant setting (the
scenario's ``plant_config`` with ``time_step`` and ``discrete_contact_approximation`` replaced;
the drivers take the plant's step), so the plant's own settings compare the same way.
``--diff-ik-periods`` runs each once per arm command period (every arm's differential IK and its
driver's velocity interpolator at that period, in place of ``command_period``'s rule): a period
that is a multiple of the plant's step puts both on the plant's simulator steps.
``--list-events`` prints the trial's periodic discrete updates (system, period, offset).
``--side-by-side`` runs those periods' trials in one process, in alternating turns of 0.5
simulated seconds, each ``--repeats`` time its own process, so the machine's load falls on all alike.

    .venv/bin/python benchmarks/physics_cost.py [--design signaling] [--task handover] [--seed 0]
        [--sim-seconds S] [--variants discrete sim_iiwa_rk3 ...] [--time-steps 0.002 0.004]
        [--contact-approximations lagged similar sap] [--diff-ik-periods 0.005 0.006] [--side-by-side]
        [--repeats 1]
        [--json FILE]
"""

import argparse
import copy
import dataclasses as dc
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

from bimanual.evaluation.store import emit_json, provenance

ROOT = Path(__file__).resolve().parent.parent
VARIANTS = ("discrete", "sim_iiwa_rk3", "sim_iiwa_rk2", "sim_iiwa_euler")
_SCHEMES = {"sim_iiwa_rk2": "runge_kutta2", "sim_iiwa_euler": "explicit_euler"}
APPROXIMATIONS = ("tamsi", "sap", "similar", "lagged")


def _override_plant(time_step: float | None, approximation: str | None) -> None:
    """Makes the trials' stations use this plant time step and contact approximation (None: the scenario's)."""
    import bimanual.evaluation.runner as runner

    make_station = runner.make_station

    def with_plant(scenario, *args, **kwargs):
        config = copy.deepcopy(scenario.plant_config)
        if time_step is not None:
            config.time_step = time_step
        if approximation is not None:
            config.discrete_contact_approximation = approximation
        return make_station(dc.replace(scenario, plant_config=config), *args, **kwargs)

    runner.make_station = with_plant


def _override_diff_ik_period(period: float | None) -> None:
    """Makes the arms' command period ``period`` s from here on (None: as built, 5 ms).

    The period is both every ``PoseController``'s differential IK's and the iiwa drivers' velocity
    interpolator's (it differences the IK's command, so the two keep one period).
    """
    if period is None:
        return
    import bimanual.station.iiwa_driver as iiwa_driver
    from bimanual.skills.motion import PoseController

    iiwa_driver.kIiwaLcmStatusPeriod = period
    if getattr(PoseController.__init__, "takes_driver_period", False):
        return
    init = PoseController.__init__

    def with_period(self, controller_plant, time_step=0.005, *args, **kwargs):
        init(self, controller_plant, iiwa_driver.kIiwaLcmStatusPeriod, *args, **kwargs)

    with_period.takes_driver_period = True
    PoseController.__init__ = with_period


def side_by_side(design: str, task: str, seed: int, sim_seconds: float, periods: list[float],
                 chunk_s: float = 0.5) -> list[dict]:
    """Runs one trial per command period in this process, in turns of ``chunk_s`` simulated seconds.

    Turns alternate in order and in reverse, so a change in the machine's load falls on every
    period alike; each trial's CPU is summed over its own turns.

    Returns:
        Per period: its CPU seconds and simulator steps per simulated second.
    """
    from bimanual.evaluation.runner import build_trial, quiet_drake_warnings

    trials, cpu = [], [0.0] * len(periods)
    for period in periods:
        _override_diff_ik_period(period)
        trials.append(build_trial(design, task, seed))
        trials[-1].simulator.Initialize()
    turns = max(1, round(sim_seconds / chunk_s))
    with quiet_drake_warnings():
        for k in range(turns):
            for i in (range(len(periods)) if k % 2 == 0 else reversed(range(len(periods)))):
                start = time.process_time()
                trials[i].simulator.AdvanceTo((k + 1) * sim_seconds / turns)
                cpu[i] += time.process_time() - start
    return [{"diff_ik_period": period, "sim_s": sim_seconds, "cpu_per_sim_s": round(c / sim_seconds, 4),
             "steps_per_sim_s": round(t.simulator.get_num_steps_taken() / sim_seconds, 1)}
            for period, t, c in zip(periods, trials, cpu)]


def run_variant(variant: str, design: str, task: str, seed: int, sim_seconds: float | None,
                time_step: float | None = None, approximation: str | None = None,
                diff_ik_period: float | None = None) -> dict:
    """Runs one trial of one variant in this process (with the plant and IK settings given); returns its figures."""
    from pydrake.systems.analysis import ApplySimulatorConfig, SimulatorConfig

    import bimanual.station.builder as station_builder
    from bimanual.evaluation.runner import build_trial, quiet_drake_warnings

    if variant != "discrete":
        station_builder.add_iiwa_driver = station_builder.add_sim_iiwa_driver
    _override_plant(time_step, approximation)
    _override_diff_ik_period(diff_ik_period)
    cpu_start = time.process_time()
    trial = build_trial(design, task, seed)
    build_cpu_s = time.process_time() - cpu_start
    if variant in _SCHEMES:
        time_step = station_builder.station_plant(trial.station).time_step()
        ApplySimulatorConfig(SimulatorConfig(integration_scheme=_SCHEMES[variant], max_step_size=time_step,
                                             use_error_control=False), trial.simulator)
    cpu_start, wall_start = time.process_time(), time.perf_counter()
    with quiet_drake_warnings():
        trial.simulate(sim_seconds)
    cpu_s, wall_s = time.process_time() - cpu_start, time.perf_counter() - wall_start
    result = trial.result(wall_s)
    simulator = trial.simulator
    sim_s = simulator.get_context().get_time()
    plant = station_builder.station_plant(trial.station)
    return {
        "variant": variant, "time_step": plant.time_step(), "diff_ik_period": diff_ik_period,
        "contact_approximation": plant.get_discrete_contact_approximation().name.removeprefix("k").lower(),
        "integrator": type(simulator.get_integrator()).__name__,
        "continuous_states": simulator.get_context().num_continuous_states(),
        "sim_s": round(sim_s, 3), "build_cpu_s": round(build_cpu_s, 2), "cpu_s": round(cpu_s, 2),
        "wall_s": round(wall_s, 2), "cpu_per_sim_s": round(cpu_s / sim_s, 4),
        "steps_per_sim_s": round(simulator.get_num_steps_taken() / sim_s, 1),
        "steps": simulator.get_num_steps_taken(),
        "derivative_evaluations": simulator.get_integrator().get_num_derivative_evaluations(),
        "success": result.success, "failure": result.failure, "makespan_s": result.makespan_s,
        "grasp_compute_s": sum(result.grasp_compute_s),
    }


def _in_subprocess(variant: str, args: argparse.Namespace, time_step: float | None, approximation: str | None,
                   diff_ik_period: float | None = None) -> dict:
    """Runs ``run_variant`` in a fresh Python process (no caches warmed by an earlier variant)."""
    command = [sys.executable, __file__, "--one", variant, "--design", args.design, "--task", args.task,
               "--seed", str(args.seed)] + ([] if args.sim_seconds is None else ["--sim-seconds", str(args.sim_seconds)])
    command += ([] if time_step is None else ["--time-steps", str(time_step)]) + (
        [] if approximation is None else ["--contact-approximations", approximation])
    command += [] if diff_ik_period is None else ["--diff-ik-periods", str(diff_ik_period)]
    done = subprocess.run(command, capture_output=True, text=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    if done.returncode != 0:
        raise RuntimeError(f"variant {variant} failed: {done.stderr.strip().splitlines()[-1:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def periodic_events(design: str, task: str, seed: int) -> list[dict]:
    """Lists the trial diagram's leaf systems with a periodic discrete update: path, period and offset (s).

    pydrake exposes only a leaf's unique periodic discrete update, so the Python systems' periodic
    publish and unrestricted updates (the design controllers', the trial monitor's) are not listed;
    the steps per simulated second show their effect.
    """
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.systems.framework import Diagram

    from bimanual.evaluation.runner import build_trial

    def leaves(system, path=""):
        path = f"{path}/{system.get_name()}"
        if isinstance(system, Diagram):
            for child in system.GetSystems():
                yield from leaves(child, path)
        else:
            yield path, system

    events = []
    for path, leaf in leaves(build_trial(design, task, seed).diagram):
        attribute = leaf.GetUniquePeriodicDiscreteUpdateAttribute()
        if isinstance(leaf, MultibodyPlant) and leaf.time_step() > 0:
            period = (leaf.time_step(), 0.0)  # the plant's step, not reported as a unique update
        else:
            period = None if attribute is None else (attribute.period_sec(), attribute.offset_sec())
        if period is not None:
            events.append({"system": path, "type": type(leaf).__name__, "period_s": period[0], "offset_s": period[1]})
    return events


def _side_by_side_in_subprocess(args: argparse.Namespace) -> list[dict]:
    """Runs ``side_by_side`` for the ``--diff-ik-periods`` in a fresh Python process; returns its runs."""
    command = [sys.executable, __file__, "--one", "discrete", "--side-by-side", "--design", args.design,
               "--task", args.task, "--seed", str(args.seed), "--sim-seconds", str(args.sim_seconds),
               "--diff-ik-periods", *map(str, args.diff_ik_periods)]
    done = subprocess.run(command, capture_output=True, text=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    if done.returncode != 0:
        raise RuntimeError(f"side by side failed: {done.stderr.strip().splitlines()[-1:]}")
    runs = json.loads(done.stdout.strip().splitlines()[-1])
    print(json.dumps(runs), file=sys.stderr)
    return [{"variant": f"discrete/side_by_side/{run['diff_ik_period']:g}", **run} for run in runs]


def _key(run: dict, plant_settings: bool) -> str:
    """Names a run's setting: ``variant``, or with plant settings ``variant/time_step/approximation/diff_ik_period``."""
    if not plant_settings:
        return run["variant"]
    period = "built" if run["diff_ik_period"] is None else f"{run['diff_ik_period']:g}"
    return f"{run['variant']}/{run['time_step']:g}/{run['contact_approximation']}/{period}"


def _parser() -> argparse.ArgumentParser:
    """Returns the command line's parser."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--design", default="signaling")
    parser.add_argument("--task", default="handover")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--sim-seconds", type=float, help="simulate this long (default: the whole trial)")
    parser.add_argument("--variants", nargs="+", choices=VARIANTS, default=list(VARIANTS))
    parser.add_argument("--time-steps", type=float, nargs="+", help="plant time steps (s) to run each variant with")
    parser.add_argument("--contact-approximations", nargs="+", choices=APPROXIMATIONS,
                        help="discrete contact approximations to run each variant with")
    parser.add_argument("--diff-ik-periods", type=float, nargs="+", help="differential-IK periods (s) to run each variant with")
    parser.add_argument("--side-by-side", action="store_true",
                        help="the --diff-ik-periods' trials in one process, in alternating turns (needs --sim-seconds)")
    parser.add_argument("--list-events", action="store_true", help="print the trial's periodic discrete updates and exit")
    parser.add_argument("--repeats", type=int, default=1, help="rounds of all variants, in turn")
    parser.add_argument("--json", type=Path, help="also write the JSON here")
    parser.add_argument("--one", choices=VARIANTS, help=argparse.SUPPRESS)  # a child process's variant
    return parser


def main(argv: list[str] | None = None) -> dict:
    parser = _parser()
    args = parser.parse_args(argv)
    steps, approximations = args.time_steps or [None], args.contact_approximations or [None]
    periods = args.diff_ik_periods or [None]
    if any(h is not None and not 0 < h <= 0.02 for h in steps + periods):
        parser.error(f"--time-steps and --diff-ik-periods must be in (0, 0.02] s, got {args.time_steps}, {args.diff_ik_periods}")
    if args.side_by_side and (args.diff_ik_periods is None or args.sim_seconds is None):
        parser.error("--side-by-side needs --diff-ik-periods and --sim-seconds")
    if args.list_events:
        events = periodic_events(args.design, args.task, args.seed)
        print(json.dumps(events, indent=1))
        return {"periodic_events": events}
    if args.one is not None and args.side_by_side:
        figures = side_by_side(args.design, args.task, args.seed, args.sim_seconds, periods)
        print(json.dumps(figures))
        return figures
    if args.one is not None:
        figures = run_variant(args.one, args.design, args.task, args.seed, args.sim_seconds, steps[0], approximations[0],
                              periods[0])
        print(json.dumps(figures))
        return figures
    if args.repeats < 1 or args.seed < 0 or (args.sim_seconds is not None and not args.sim_seconds > 0):
        parser.error("--repeats must be >= 1, --seed >= 0 and --sim-seconds > 0")
    load_before = os.getloadavg()
    runs = []
    settings = [(v, h, a, p) for v in args.variants for h in steps for a in approximations for p in periods]
    for _ in range(args.repeats):
        if args.side_by_side:
            runs += _side_by_side_in_subprocess(args)
            continue
        for variant, time_step, approximation, period in settings:
            runs.append(_in_subprocess(variant, args, time_step, approximation, period))
            print(json.dumps(runs[-1]), file=sys.stderr)
    plant_settings = not args.side_by_side and any(
        a is not None for a in (args.time_steps, args.contact_approximations, args.diff_ik_periods))
    keys = dict.fromkeys(_key(r, plant_settings) for r in runs)
    medians = {k: statistics.median(r["cpu_per_sim_s"] for r in runs if _key(r, plant_settings) == k) for k in keys}
    report = {
        "benchmark": "physics_cost", "design": args.design, "task": args.task, "seed": args.seed,
        "commit": provenance()["git_commit"], "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "load_average_1min": [round(load_before[0], 2), round(os.getloadavg()[0], 2)],
        "cpu_per_sim_s_median": {v: round(m, 4) for v, m in medians.items()},
        "runs": runs, "machine": f"{platform.machine()}, {platform.python_version()}",
    }
    emit_json(report, args.json, indent=1)
    return report


if __name__ == "__main__":
    main()

"""Trial records, summaries, and the monitor's measurements on a scripted collision."""

import json
import re

import numpy as np
import pytest
from scipy.stats import binomtest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from bimanual.evaluation.monitors import add_trial_monitor
from bimanual.evaluation.results import FAILURES, TrialResult, error_bar, summarize, wilson_interval
from bimanual.station.scenario import load_scenario
from bimanual.station.builder import connect_constant_commands, default_commands, make_station


def _result(success: bool, seed: int = 0, failure=None, grasp=(0.01,)) -> TrialResult:
    return TrialResult(seed=seed, design="geofenced", task="shared_bin", success=success, objects_total=6,
                       objects_delivered=6 if success else 3, objects_dropped=0, sim_time_s=30.0,
                       wall_time_s=12.0, makespan_s=28.0 if success else None,
                       idle_time_s={"left": 1.0, "right": 2.0}, min_ee_distance_m=0.4, min_arm_distance_m=0.2,
                       arm_contacts=0, grasp_compute_s=list(grasp), plan_compute_s=[0.001], failure=failure)


def test_wilson_interval_matches_reference_values():
    # Reference: scipy's Wilson score interval; 26/30 (the paper's hand-over) -> [0.703, 0.947].
    for successes, trials in ((26, 30), (0, 10), (10, 10), (97, 100)):
        reference = binomtest(successes, trials).proportion_ci(method="wilson")
        assert wilson_interval(successes, trials) == pytest.approx((reference.low, reference.high), abs=1e-8)
    with pytest.raises(ValueError):
        wilson_interval(1, 0)


def test_every_interval_holds_its_rate_and_every_error_bar_is_non_negative():
    for trials in range(1, 1001):
        for successes in range(trials + 1):
            rate = successes / trials
            low, high = wilson_interval(successes, trials)
            assert 0.0 <= low <= rate <= high <= 1.0, (successes, trials)
            below, above = error_bar(rate, (low, high))
            assert below >= 0.0 and above >= 0.0
        assert wilson_interval(trials, trials)[1] == 1.0 and wilson_interval(0, trials)[0] == 0.0
    with pytest.raises(ValueError, match="successes must be within 0..3"):
        wilson_interval(4, 3)


@pytest.mark.parametrize("counts", [[(1, 1)], [(4, 4), (0, 4)], [(10, 10), (0, 14), (19, 19)],
                                    [(24, 24), (999, 1000), (1, 1000), (0, 1000), (1000, 1000)]])
def test_the_report_renders_at_the_extreme_counts(counts):
    from bimanual.evaluation.report import cell_row, format_table, outcome_figure, png_data_uri

    cells = []
    for i, (successes, trials) in enumerate(counts):
        summary = summarize([_result(k < successes, k) for k in range(trials)])
        summary.update(objects_delivered=0, objects_total=0)
        cells.append({"design": f"d{i}", "task": "shared_bin", "attempted": True, "reason": None,
                      "summary": summary, "seeds": list(range(trials)), "replay": "r.html"})
    results = {"cells": cells, "trials": [], "metadata": {"time_limit_s": None, "seeds": [0, 1]}}
    assert png_data_uri(outcome_figure(results)).startswith("data:image/png;base64,")
    assert f"{counts[0][0]}/{counts[0][1]}" in cell_row(cells[0])[2] and format_table(results)


def test_result_round_trips_through_json_and_rejects_unknown_failures():
    result = _result(False, failure="timeout")
    assert TrialResult.from_json(json.loads(json.dumps(result.to_json()))) == result
    with pytest.raises(ValueError, match="not one of"):
        _result(False, failure="gremlins")
    assert "no grasp found" in FAILURES and "error" in FAILURES and "wall_time_exceeded" in FAILURES


@pytest.mark.parametrize("key, value, message", [
    ("success", "false", "key 'success': expected bool, got str"),
    ("seed", True, "key 'seed': expected int, got bool"),
    ("min_arm_distance_m", "0.2", "key 'min_arm_distance_m': expected float | null"),
    ("idle_time_s", {"left": "1"}, "key 'idle_time_s': expected dict[str, float]"),
    ("grasp_compute_s", [0.1, None], "key 'grasp_compute_s': expected list[float]"),
])
def test_a_record_of_the_wrong_types_names_the_key(key, value, message):
    record = {**_result(True).to_json(), key: value}
    with pytest.raises(ValueError, match=re.escape(f"my.json: {message}")):
        TrialResult.from_json(record, where="my.json")
    del record[key]
    with pytest.raises(ValueError, match=f"my.json: missing key\\(s\\) {key}"):
        TrialResult.from_json(record, where="my.json")


def test_summary_counts_rates_and_failures():
    results = [_result(True, 0, grasp=(0.01, 0.03)), _result(True, 1), _result(False, 2, "timeout")]
    summary = summarize(results)
    assert summary["success_rate"] == pytest.approx(2 / 3)
    assert summary["objects_delivered_rate"] == pytest.approx(15 / 18)
    assert summary["median_grasp_compute_s"] == pytest.approx(0.01)
    assert summary["failures"] == {"timeout": 1}
    assert summary["median_makespan_s"] == 28.0


def test_summary_per_object_counts_the_trials_that_required_each_object():
    def handover(seed: int, name: str, success: bool):
        r = _result(success, seed, failure=None if success else "dropped in transfer")
        r.details = {"required": [f"object_{name}"], "delivered": [f"object_{name}"] if success else []}
        return r

    results = [handover(0, "003_cracker_box", True), handover(7, "003_cracker_box", False),
               handover(1, "004_sugar_box", True)]
    table = summarize(results)["per_object"]
    assert list(table) == ["003_cracker_box", "004_sugar_box"]  # only objects some trial required
    assert table["003_cracker_box"] == {"trials": 2, "successes": 1, "required": 2, "delivered": 1}
    assert table["004_sugar_box"] == {"trials": 1, "successes": 1, "required": 1, "delivered": 1}


def test_summary_counts_drops_by_phase_and_object():
    results = [_result(True, 0), _result(False, 1, "dropped in transfer"), _result(True, 2)]
    results[0].details = {"carried": 6, "drops": []}
    results[1].details = {"carried": 7, "drops": [
        {"object_name": "object_003_cracker_box", "phase": "carry", "t": 30.0, "arm": "left"},
        {"object_name": "object_004_sugar_box", "phase": "lift", "t": 40.0, "arm": "right"}]}
    results[2].details = {"carried": 6, "drops": [
        {"object_name": "object_003_cracker_box", "phase": "release", "t": 20.0, "arm": "left"}]}
    summary = summarize(results)
    assert summary["carried"] == 19
    assert summary["drops"] == {"total": 3, "by_phase": {"carry": 1, "lift": 1, "release": 1},
                                "by_object": {"003_cracker_box": {"carry": 1, "release": 1}, "004_sugar_box": {"lift": 1}}}


def test_monitor_sees_a_commanded_arm_collision():
    """Both crossing arms (facing each other) swing to the middle and reach out into each other: the monitor must report contact and a
    negative arm distance, while objects stay in their bins and off the floor."""
    scenario = load_scenario("crossing")
    builder = DiagramBuilder()
    station = builder.AddSystem(make_station(scenario))
    commands = default_commands(station, scenario)
    commands["iiwa_left.position"] = commands["iiwa_left.position"] + [-0.5, 0.6, 0, 0.5, 0, 0, 0]
    commands["iiwa_right.position"] = commands["iiwa_right.position"] + [-0.5, 0.6, 0, 0.5, 0, 0, 0]
    connect_constant_commands(builder, station, commands)
    monitor = add_trial_monitor(builder, station, scenario, period_s=0.05)
    Simulator(builder.Build()).AdvanceTo(2.0)
    log = monitor.log
    assert len(log.times) == 41
    assert log.arm_distance[0] > 0.2  # apart at the start
    assert log.min_arm_distance() < 0 and log.arm_contacts() >= 1
    assert log.min_ee_distance() < np.linalg.norm(log.gripper_positions()[0, 0] - log.gripper_positions()[0, 1])
    assert set(log.objects) == {"foam_brick", "gelatin_box", "potted_meat_can", "tomato_soup_can"}
    assert not np.any(log.floor_contact[-1])


def test_monitor_reports_no_contact_when_arms_hold_still():
    scenario = load_scenario("handover")
    builder = DiagramBuilder()
    station = builder.AddSystem(make_station(scenario))
    connect_constant_commands(builder, station, default_commands(station, scenario))
    monitor = add_trial_monitor(builder, station, scenario)
    Simulator(builder.Build()).AdvanceTo(0.5)
    assert monitor.log.arm_contacts() == 0 and monitor.log.min_arm_distance() > 0.2

"""Sentences and tables rendered from result files (bimanual.course.results_text)."""

from __future__ import annotations

import json

import pytest

from bimanual.course.results_text import (HEADLINES, ResultsError, ablation_by_object, ablation_table, ablation_verdict,
                                          failures_text, headline_table, load_ablation, load_benchmark,
                                          paired_difference, rate_text)


def _benchmark(successes: list[bool], failures: dict) -> dict:
    return {"design": "signaling", "task": "handover", "seed": 5,
            "trials": [{"success": s} for s in successes],
            "summary": {"trials": len(successes), "success_ci95": [0.5, 0.9], "failures": failures}}


def _variant(weights, successes, trials, ci):
    return {"weights": weights, "successes": successes, "trials": trials, "success_ci95": ci,
            "failures": {"dropped": trials - successes} if successes < trials else {}, "handover_grasp_s": [0.4, 0.5]}


def test_a_benchmark_renders_its_rate_interval_and_failures(tmp_path):
    (tmp_path / "run.json").write_text(json.dumps(_benchmark([True, True, False, True], {"collision": 1})))
    run = load_benchmark("run", tmp_path)
    assert (run.first_seed, run.trials, run.successes) == (5, 4, 3)
    assert rate_text(run) == "3/4 (75%, 95% CI 50-90%)"
    assert failures_text({"a": 1, "b": 3}) == "b x3, a x1" and failures_text({}) == "none"


def test_a_missing_file_or_key_names_the_file_and_key(tmp_path):
    with pytest.raises(ResultsError, match=r"nothing\.json: no such result file"):
        load_benchmark("nothing", tmp_path)
    broken = _benchmark([True], {})
    del broken["summary"]["success_ci95"]
    (tmp_path / "broken.json").write_text(json.dumps(broken))
    with pytest.raises(ResultsError, match=r"broken\.json: expected a key 'success_ci95'"):
        load_benchmark("broken", tmp_path)
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(ResultsError, match=r"bad\.json: not valid JSON"):
        load_benchmark("bad", tmp_path)


def test_the_ablation_verdict_separates_only_non_overlapping_intervals(tmp_path):
    data = {"seed": 0, "trials": 140, "wall_s": 1.0, "variants": {
        "all terms": _variant([1, 1, 0.5], 138, 140, [0.95, 0.996]),
        "no W1 (approach)": _variant([0, 1, 0.5], 100, 140, [0.63, 0.78]),
        "no W2 (normal)": _variant([1, 0, 0.5], 137, 140, [0.94, 0.99])}}
    (tmp_path / "handover_ablation.json").write_text(json.dumps(data))
    ablation = load_ablation(tmp_path)
    verdict = ablation_verdict(ablation)
    assert "*no W1 (approach)*: 100/140 (71%, 95% CI 63-78%), differs from *all terms*" in verdict
    assert "*no W2 (normal)*: 137/140 (98%, 95% CI 94-99%), cannot be told apart from" in verdict
    assert "no term of Eq. 1 is shown to matter" not in verdict
    assert "| no W1 (approach) | (0.0, 1.0, 0.5) | 100/140" in ablation_table(ablation)
    assert "McNemar" not in verdict and ablation_by_object(ablation) == ""  # no per-seed outcomes in this file


def _outcomes(failing: set[int], trials: int = 140) -> dict[str, str]:
    return {str(seed): "dropped" if seed in failing else "success" for seed in range(trials)}


def test_the_paired_test_separates_what_overlapping_intervals_cannot(tmp_path):
    base_failures = set(range(0, 140, 14))                      # 10 failures: 130/140
    lost = base_failures | {1, 15, 29, 43, 57, 71, 85, 99}      # the same 10, and 8 more: 122/140
    same_count = (base_failures - {0, 14}) | {1, 15}            # 10 failures, 2 of them elsewhere
    data = {"seed": 0, "trials": 140, "wall_s": 1.0, "variants": {
        "all terms": {**_variant([1, 1, 0.5], 130, 140, [0.87, 0.96]), "outcomes": _outcomes(base_failures),
                      "same_trial_as_all_terms": 140},
        "no W1 (approach)": {**_variant([0, 1, 0.5], 122, 140, [0.80, 0.92]), "outcomes": _outcomes(lost),
                             "same_trial_as_all_terms": 100},
        "no W2 (normal)": {**_variant([1, 0, 0.5], 130, 140, [0.87, 0.96]), "outcomes": _outcomes(same_count)}}}
    (tmp_path / "handover_ablation.json").write_text(json.dumps(data))
    ablation = load_ablation(tmp_path)
    base, no_w1, no_w2 = ablation.variants
    paired = paired_difference(base, no_w1)
    assert (paired.seeds, paired.only_reference, paired.only_variant) == (140, 8, 0)
    assert paired.p_value == pytest.approx(2 * 0.5 ** 8)
    assert paired_difference(base, no_w2).p_value == 1.0      # 2 lost, 2 won
    verdict = ablation_verdict(ablation)
    assert "*no W1 (approach)*: 122/140" in verdict and "p = 0.01), differs from *all terms*" in verdict
    assert "2 lost, 2 won; McNemar's exact test p = 1.00), cannot be told apart from" in verdict
    assert "Its robots do something other than with *all terms* on 40 of the 140 seeds." in verdict
    assert "| all terms | (1.0, 1.0, 0.5) | 130/140 (93%, 95% CI 87-96%) | dropped x10 | 140/140 | 450 ms |" in ablation_table(ablation)
    assert "| no W1 (approach) | (0.0, 1.0, 0.5) | 122/140 (87%, 95% CI 80-92%) | dropped x18 | 100/140 |" in ablation_table(ablation)
    assert "| no W2 (normal) | (1.0, 0.0, 0.5) | 130/140 (93%, 95% CI 87-96%) | dropped x10 | - |" in ablation_table(ablation)
    rows = ablation_by_object(ablation).splitlines()
    assert len(rows) == 2 + 7 and rows[2].startswith("| 003_cracker_box | 10/20 | 10/20 | 12/20")


def test_the_committed_results_load():
    table = headline_table()
    assert len(table.splitlines()) == 2 + len(HEADLINES)
    ablation = load_ablation()
    assert ablation.variants[0].name == "all terms"
    assert ablation_verdict(ablation).startswith(f"{ablation.trials} trials per variant")

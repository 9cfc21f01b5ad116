"""Grasp selection chooses exactly what it chose when the fixture was recorded (``grasp_fixtures.py``).

For the same clouds, options and generator state, ``select_grasp`` and ``select_handover_grasp``
return the same grasp, every candidate's pose, cost and terms (within 1e-9), the same reasons and
masks, and leave the generator in the same state.
"""

import numpy as np
import pytest

from grasp_fixtures import FIXTURE, differences, load, outputs, run_case

ARRAYS, CASES = load(FIXTURE)


@pytest.mark.parametrize("case", CASES, ids=lambda c: c["name"])
def test_selection_matches_the_recording(case):
    result, state = run_case(ARRAYS, case)
    prefix = f"out/{case['name']}/"
    recorded = {key[len(prefix):]: value for key, value in ARRAYS.items() if key.startswith(prefix)}
    problems = differences(recorded, outputs(result))
    assert not problems, "\n".join(problems)
    assert state == case["rng_state"]


def test_the_fixture_covers_both_selections_found_and_not():
    kinds = {(c["kind"], bool(ARRAYS[f"out/{c['name']}/found"])) for c in CASES}
    assert kinds == {("bin", True), ("bin", False), ("handover", True), ("handover", False)}
    assert any(c.get("target") for c in CASES) and any(c.get("prefer") for c in CASES)


def test_a_changed_result_is_reported():
    case = next(c for c in CASES if c["kind"] == "bin" and ARRAYS[f"out/{c['name']}/found"])
    result, _ = run_case(ARRAYS, case)
    changed = outputs(result)
    changed["candidate_costs"] = changed["candidate_costs"] + 1e-6
    changed["reason"] = np.asarray("another reason")
    problems = differences(outputs(result), changed)
    assert any(p.startswith("candidate_costs") for p in problems) and any(p.startswith("reason") for p in problems)

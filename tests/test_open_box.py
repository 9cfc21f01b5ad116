"""The notebooks' minimal controllers, run outside the notebook, and their comparison with the library's."""

from __future__ import annotations

import json

import nbformat
import pytest

from bimanual.course import open_box
from bimanual.evaluation.results import TrialResult

NOTEBOOKS = ["notebooks/04_geofenced_controllers.ipynb", "notebooks/06_handover_controllers.ipynb",
             "notebooks/08_single_controller.ipynb"]

MINIMAL_LINE_LIMITS = [  # (notebook, most lines its minimal cells may hold in all): a controller to hold in mind
    ("notebooks/06_handover_controllers.ipynb", 110),
    ("notebooks/04_geofenced_controllers.ipynb", 110),
    ("notebooks/08_single_controller.ipynb", 110),
]


def notebook(path, cells):
    nb = nbformat.v4.new_notebook()
    for source, tags in cells:
        cell = nbformat.v4.new_code_cell(source)
        cell.metadata["tags"] = tags
        nb.cells.append(cell)
    path.write_text(json.dumps(nb))
    return path


def test_minimal_design_runs_only_the_tagged_cells(tmp_path):
    path = notebook(tmp_path / "nb.ipynb", [
        ("raise RuntimeError('an untagged cell must not run')", []),
        ("import dataclasses as dc\nfrom bimanual.designs.registry import get_design", ["minimal"]),
        ("MINIMAL = dc.replace(get_design('geofenced'), name='mine')", ["minimal"]),
    ])
    assert open_box.minimal_design(path).name == "mine"


def test_minimal_design_says_what_is_missing(tmp_path):
    with pytest.raises(ValueError, match="no code cell tagged 'minimal'"):
        open_box.minimal_design(notebook(tmp_path / "a.ipynb", [("x = 1", [])]))
    with pytest.raises(ValueError, match="define no Design named MINIMAL"):
        open_box.minimal_design(notebook(tmp_path / "b.ipynb", [("MINIMAL = 3", ["minimal"])]))
    (tmp_path / "c.ipynb").write_text("{")
    with pytest.raises(ValueError, match="c.ipynb: not a readable notebook"):
        open_box.minimal_cells(tmp_path / "c.ipynb")


@pytest.mark.parametrize("path", NOTEBOOKS)
def test_the_course_notebooks_minimal_controllers_load(repo_root, path):
    design = open_box.minimal_design(repo_root / path)
    assert design.name.startswith("minimal_")


def test_minimal_lines_counts_every_line_of_the_tagged_cells(tmp_path):
    path = notebook(tmp_path / "nb.ipynb", [
        ("x = 1\ny = 2\nz = 3", []),
        ('def f():\n    """Docstring."""\n\n    return 1', ["minimal"]),
        ("MINIMAL = None\n", ["minimal", "other"]),
    ])
    assert open_box.minimal_lines(path) == 5


@pytest.mark.parametrize("path, limit", MINIMAL_LINE_LIMITS)
def test_the_minimal_controllers_stay_small(repo_root, path, limit):
    lines = open_box.minimal_lines(repo_root / path)
    assert lines <= limit, f"{path}: its 'minimal' cells hold {lines} lines in all, more than {limit}"


def result(seed, success, failure=None, delivered=6):
    return TrialResult(seed=seed, design="d", task="shared_bin", success=success, objects_total=6,
                       objects_delivered=delivered, objects_dropped=0, sim_time_s=60.0, wall_time_s=60.0,
                       makespan_s=50.0 if success else None, idle_time_s={"left": 0.0, "right": 0.0},
                       min_ee_distance_m=0.3, min_arm_distance_m=0.1, arm_contacts=0, grasp_compute_s=[],
                       plan_compute_s=[], failure=failure)


def test_table_and_round_trip(tmp_path):
    results = open_box.OpenBoxResults("shared_bin", [0, 1], [result(0, False, "timeout", 3), result(1, True)],
                                      [result(0, True), result(1, False, "no grasp found", 5)], {"measured_at": "x"})
    path = tmp_path / "r.json"
    path.write_text(json.dumps(results.to_json()))
    again = open_box.load(path)
    text = open_box.table(again)
    assert "   0  timeout, 3/6" in text and "success, 6/6" in text
    assert "minimal: 1/2 succeeded; failures: timeout x1" in text
    assert "library: 1/2 succeeded; failures: no grasp found x1" in text
    path.write_text("{}")
    with pytest.raises(ValueError, match="cannot read the minimal-vs-library results"):
        open_box.load(path)

"""tools/lab_check.py: its explorer table matches the notebooks it drives."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def lab_check():
    spec = importlib.util.spec_from_file_location("lab_check", ROOT / "tools" / "lab_check.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["lab_check"] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def test_every_explorer_names_its_notebooks_sliders(lab_check):
    for explorer in lab_check.EXPLORERS.values():
        notebook = json.loads((ROOT / "notebooks" / explorer.notebook).read_text())
        code = "".join("".join(c["source"]) for c in notebook["cells"] if c["cell_type"] == "code")
        assert "run_explorer(" in code, explorer.notebook
        for slider, _ in explorer.moves:
            assert f'Slider("{slider}"' in code, (explorer.notebook, slider)


def test_update_lines_are_counted_by_pattern(lab_check):
    text = "W = (1.0, 1.0, 0.5): candidate 3, C = -1\n    print(f\"W = ({values})\")\nW = (0.0, 1.0, 0.5): candidate 4"
    assert lab_check.updates(text, lab_check.EXPLORERS["05"].update_line) == 2
    assert lab_check.updates("nothing here", lab_check.EXPLORERS["07"].update_line) == 0

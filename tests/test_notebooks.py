"""The notebooks run from any directory (their code cells, in order, in one namespace, from an unrelated folder), and
their committed copies carry the outputs and figures of a run (`tools/run_notebooks.py`)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parent.parent / "notebooks").glob("*.ipynb"))


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs_from_any_directory(path, monkeypatch, tmp_path):
    cells = json.loads(path.read_text())["cells"]
    code = [("".join(c["source"]), i) for i, c in enumerate(cells) if c["cell_type"] == "code"]
    assert code, f"{path.name} has no code"
    monkeypatch.chdir(tmp_path)  # not the checkout: shipped files are found through crossgrasp.paths
    namespace: dict = {"__name__": "__notebook__"}
    for source, i in code:
        exec(compile(source.replace("%matplotlib inline", ""), f"{path.name}[cell {i}]", "exec"), namespace)
    assert os.getcwd() == str(tmp_path)


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_committed_notebook_carries_its_outputs(path):
    """Every code cell ran (an execution count, in order), none failed, a figure is stored, and no banner noise."""
    cells = [c for c in json.loads(path.read_text())["cells"] if c["cell_type"] == "code"]
    counts = [c.get("execution_count") for c in cells]
    assert None not in counts and counts == sorted(counts), f"{path.name}: not run top to bottom ({counts})"
    outputs = [o for c in cells for o in c.get("outputs", [])]
    assert not [o for o in outputs if o["output_type"] == "error"], f"{path.name}: a cell failed"
    assert any("image/png" in o.get("data", {}) for o in outputs), f"{path.name}: no figure stored"
    text = "".join("".join(o.get("text", "")) for o in outputs)
    assert "Open3D" not in text and "argv[0]" not in text, f"{path.name}: native banners in the outputs"

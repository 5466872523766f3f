"""The notebooks run: their code cells, in order, in one namespace, from the notebooks/ folder."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parent.parent / "notebooks").glob("*.ipynb"))


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs(path, monkeypatch):
    cells = json.loads(path.read_text())["cells"]
    code = [("".join(c["source"]), i) for i, c in enumerate(cells) if c["cell_type"] == "code"]
    assert code, f"{path.name} has no code"
    monkeypatch.chdir(path.parent)
    namespace: dict = {"__name__": "__notebook__"}
    for source, i in code:
        exec(compile(source, f"{path.name}[cell {i}]", "exec"), namespace)
    assert os.getcwd() == str(path.parent)

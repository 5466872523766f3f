"""Bad inputs get clear errors: the library cases and the cheap command lines of benchmarks/bad_inputs.py (the whole
catalogue, each command in its own process, is the table in BENCHMARKS.md "Bad inputs")."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
import bad_inputs

CASES = [c for c in bad_inputs.cases() if c.cheap]


@pytest.fixture(scope="module")
def fixtures(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("bad")
    bad_inputs.make_fixtures(tmp, smoke_run=False)
    return tmp


def test_the_catalogue_holds_at_least_60_inputs():
    assert len(bad_inputs.cases()) >= 60
    assert len({c.what for c in bad_inputs.cases()}) == len(bad_inputs.cases())  # one line each in the table


@pytest.mark.parametrize("case", CASES, ids=[c.what for c in CASES])
def test_bad_input_gets_a_clear_error(case, fixtures, monkeypatch):
    monkeypatch.chdir(bad_inputs.ROOT)
    run = bad_inputs.run_library if case.call is not None else bad_inputs.run_cli_here
    outcome = run(case, fixtures)
    assert outcome.kind == "clear", f"{case.what}: {outcome.kind} at {outcome.where}: {outcome.message}"
    assert len(outcome.message) > 15, outcome.message  # it says something

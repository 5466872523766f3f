from __future__ import annotations

import os

# torch picks its CPU kernels (AVX2 / AVX-512) by the machine; their rounding differs, and over an episode or a few
# updates that changes trajectories. The suite pins AVX2 (set before torch is imported), so that the seeded runs it
# compares with committed records (tests/fixtures/smoke_run_951087f_avx2.json, benchmarks/results/table1_full.json)
# give the same numbers on any x86 machine.
os.environ.setdefault("ATEN_CPU_CAPABILITY", "avx2")

from pathlib import Path

import pytest
import yaml

from crossgrasp.hands import list_hands, load_hand

FIXTURES = Path(__file__).parent / "fixtures"
TOY_YAML = FIXTURES / "toy_hand" / "toy.yaml"
SHIPPED = list_hands()


@pytest.fixture
def toy_spec():
    return load_hand(TOY_YAML)


@pytest.fixture
def toy_yaml_data() -> dict:
    """The toy hand's YAML as a dict, with the URDF path made absolute so variants can be written anywhere."""
    data = yaml.safe_load(TOY_YAML.read_text())
    data["urdf"] = str((TOY_YAML.parent / data["urdf"]).resolve())
    return data


@pytest.fixture
def write_yaml(tmp_path):
    def _write(data, name: str = "hand.yaml") -> Path:
        path = tmp_path / name
        path.write_text(data if isinstance(data, str) else yaml.safe_dump(data))
        return path

    return _write

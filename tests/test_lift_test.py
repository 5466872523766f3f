"""The lift test's procedure: the grip holds what the old lift dropped, a trial does not depend on the trials before it,
the legacy procedure gives the old verdicts, and the new settings are range-checked.

The grasps are fixed candidates of the lift test benchmark (benchmarks/bench_lift_test.py: Shadow on training blob_000,
synthesised as the pipeline does and cached in benchmarks/results/lift_test_candidates.npz).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from crossgrasp.config import ConfigError, load_config
from crossgrasp.demos.validate import GraspValidator
from crossgrasp.geometry.rotations import quat_to_matrix
from crossgrasp.hands import load_hand
from crossgrasp.objects import load_object_set
from crossgrasp.sim.world import SimConfig

CANDIDATES = Path(__file__).resolve().parent.parent / "benchmarks" / "results" / "lift_test_candidates.npz"
OBJECT = "blob_000"
HELD = 1  # rank 1 on blob_000: the grip lifts it 0.59 m; the old lift never raises it (the fingers let go)
LEGACY = SimConfig(lift_procedure="legacy")
SEQUENCE = [0, 1, 2, 3]  # ranks 1 and 2 lift the object before rank 3's trial
LEGACY_SEQUENCE = list(range(8))
OLD_VERDICTS = [  # (success, rise in m) of LEGACY_SEQUENCE in one world, from the lift test at 840c0e9
    (False, 7.055327296257019e-05),
    (False, -4.57763671875e-05),
    (False, 6.810389459133148e-05),
    (False, 6.997399032115936e-05),
    (False, 0.0006020199507474899),
    (False, -0.00015916861593723297),
    (False, 3.801658749580383e-05),
    (True, 0.5940415151417255),
]


@pytest.fixture(scope="module")
def blob():
    """The object and its candidates (hand pose in the object frame, joints), by rank."""
    with np.load(CANDIDATES) as z:
        sel = z["object"] == OBJECT
        poses, q, rank = z["hand_pose_object"][sel], z["q"][sel], z["rank"][sel]
    order = np.argsort(rank)
    return load_object_set("train").get(OBJECT), poses[order], q[order]


@pytest.fixture(scope="module")
def shadow():
    return load_hand("shadow")


def _trials(spec, blob, ranks, sim: SimConfig | None = None) -> list:
    """One validator (one world): a trial of each candidate in `ranks`, in order."""
    asset, poses, q = blob
    v = GraspValidator(spec, sim)
    try:
        pos, quat = v.set_object(asset)
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = quat_to_matrix(quat), pos
        return [v.trial(T @ poses[r], q[r]) for r in ranks]
    finally:
        v.close()


def test_the_grip_keeps_a_grasp_that_the_old_lift_drops(shadow, blob):
    (new,) = _trials(shadow, blob, [HELD])
    (old,) = _trials(shadow, blob, [HELD], LEGACY)
    assert new.kept and new.rise > 0.5
    assert not old.success and old.rise < 0.02  # never rose: the old lift let go


def test_a_trial_is_the_same_alone_and_after_other_trials(shadow, blob):
    """Bit for bit: the same grasp in a fresh world, and after trials of other grasps (one of which lifts the object)
    in the same world; without the sorted pairs and the contact flush the trials before do change it."""
    (alone,) = _trials(shadow, blob, [SEQUENCE[-1]])
    after = _trials(shadow, blob, SEQUENCE)[-1]
    assert after.rise == alone.rise and np.array_equal(after.q_closed, alone.q_closed) and after.q1 == alone.q1
    history = SimConfig(deterministic_pairs=False, flush_contacts=False)
    (alone,) = _trials(shadow, blob, [SEQUENCE[-1]], history)
    after = _trials(shadow, blob, SEQUENCE, history)[-1]
    assert after.rise != alone.rise


def test_the_legacy_procedure_gives_the_old_verdicts(shadow, blob):
    """The legacy procedure gives, bit for bit, what the lift test gave before the grip (recorded at 840c0e9):
    a sequence of trials in one world, whose verdicts depend on the trials before."""
    got = [(t.success, t.rise) for t in _trials(shadow, blob, LEGACY_SEQUENCE, LEGACY)]
    assert got == OLD_VERDICTS


def test_the_lift_settings_are_range_checked():
    assert load_config(SimConfig, overrides=["grip_torque=2", "lift_procedure=legacy"]) == dataclasses.replace(
        SimConfig(), grip_torque=2.0, lift_procedure="legacy"
    )
    for override, message in (
        ("grip_torque=0", r"grip_torque: 0 is out of range: valid values are > 0 and <= 100"),
        ("grip_torque=500", r"grip_torque: 500 is out of range"),
        ("lift_procedure=squeeze", r"lift_procedure: 'squeeze' is not one of"),
        ("deterministic_pairs=maybe", r"deterministic_pairs"),
    ):
        with pytest.raises(ConfigError, match=message):
            load_config(SimConfig, overrides=[override])

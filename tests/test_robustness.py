"""Grasp robustness: the lift test under small perturbations of the hand, scored in place and resumably, and a
teacher that prefers the grasps that hold.

The grasps are the smoke fixtures (tests/fixtures/smoke_grasps, see tests/test_teacher.py).
"""

from __future__ import annotations

import shutil
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from crossgrasp.demos.robustness import perturbations, score_store
from crossgrasp.demos.store import GraspStore
from crossgrasp.demos.teacher import GraspTeacher, TeacherState
from crossgrasp.demos.teacher_config import TeacherConfig
from crossgrasp.envs import GraspEnv
from crossgrasp.hands import load_hand
from crossgrasp.objects import load_object_set

GRASPS = Path(__file__).resolve().parent / "fixtures" / "smoke_grasps"
OBJECT = "cylinder_r25mm_h100mm"


def test_perturbations_have_the_asked_size_and_are_seeded():
    a = perturbations(4, 3, 0.005, 0.05, np.random.default_rng(1))
    b = perturbations(4, 3, 0.005, 0.05, np.random.default_rng(1))
    angles = np.arccos(np.clip((np.trace(a[..., :3, :3], axis1=-2, axis2=-1) - 1) / 2, -1, 1))
    assert np.array_equal(a, b) and np.allclose(np.linalg.norm(a[..., :3, 3], axis=-1), 0.005)
    assert np.allclose(angles, 0.05) and len({tuple(np.round(t, 6)) for t in a[..., :3, 3].reshape(-1, 3)}) == 12


def test_scoring_a_store_in_place_is_resumable_and_tells_firm_from_knocked_grasps(tmp_path):
    spec = load_hand("shadow")
    shutil.copytree(GRASPS / "shadow", tmp_path / "shadow")
    store = GraspStore(tmp_path, "shadow")
    objects = load_object_set("smoke").subset([OBJECT])
    before = store.load(OBJECT)
    assert before.robustness is None
    exact = score_store(spec, store, objects, trials=1, translation=0.0, rotation=0.0)
    scored = store.load(OBJECT)
    again = score_store(spec, store, objects, trials=1, translation=0.0, rotation=0.0)
    assert exact["objects"] == 1 and again == {**again, "objects": 0, "skipped": 1}
    assert np.array_equal(scored.hand_pose, before.hand_pose) and np.array_equal(scored.q, before.q)
    # unperturbed, the trial is the one the stored grasps passed (the lift test is deterministic)
    assert scored.robustness.tolist() == [1.0] * len(before)
    far = score_store(spec, store, objects, trials=1, translation=0.08, rotation=0.0)  # the palm 8 cm off
    assert far["objects"] == 1 and store.load(OBJECT).robustness.mean() <= 0.25  # most drop (seeded directions)
    with pytest.raises(ValueError, match="trials must be >= 1"):
        score_store(spec, store, objects, trials=0)


def test_the_teacher_prefers_the_grasp_that_held_under_perturbation():
    spec = load_hand("shadow")
    env = GraspEnv(hand=spec, objects=load_object_set("smoke").subset([OBJECT]), seed=0)
    try:
        env.set_seed(0)
        env.reset()
        state = TeacherState.from_env(env)
        g = GraspStore(GRASPS, "shadow").load(OBJECT)
        twin = SimpleNamespace(
            hand_pose=np.stack([g.hand_pose[0]] * 2), q=np.stack([g.q[0]] * 2), robustness=np.array([0.5, 1.0])
        )
        chosen = {w: GraspTeacher(spec, TeacherConfig(robust_weight=w)).reset(twin, state) for w in (0.0, 50.0)}
    finally:
        env.close()
    assert chosen == {0.0: 0, 50.0: 1}


def test_the_cli_scores_a_store_and_refuses_zero_trials(tmp_path, capsys):
    from crossgrasp.cli import main

    shutil.copytree(GRASPS / "shadow", tmp_path / "shadow")
    assert main(["synth", "--hand", "shadow", "--robustness", "0", "--out", str(tmp_path)]) == 2
    assert "out of range" in capsys.readouterr().err
    args = ["synth", "--hand", "shadow", "--objects", "smoke", "--robustness", "1", "--out", str(tmp_path)]
    assert main([*args, "--no-progress", "objects.every=1"]) == 0
    assert '"objects": 2' in capsys.readouterr().out
    assert GraspStore(tmp_path, "shadow").load("sphere_r30mm").robustness is not None

"""Grasp synthesis, validation, the grasp store and demonstrations (crossgrasp.demos; the replay: test_replay.py)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from crossgrasp.demos import GraspSynthesizer, ObjectSDF, SynthConfig
from crossgrasp.demos.episodes import DemoConfig, DemoPlanner, demo_rollout
from crossgrasp.demos.pipeline import SynthOptions, synthesize_objects
from crossgrasp.demos.recipe import load_synth_recipe, recipe_objects
from crossgrasp.demos.store import GraspStore, GraspStoreError, ObjectGrasps
from crossgrasp.demos.synthesis import rotvec_matrix
from crossgrasp.demos.validate import GraspValidator
from crossgrasp.geometry.rotations import matrix_to_quat, quat_to_matrix
from crossgrasp.hands import HandKinematics, load_hand
from crossgrasp.objects import load_object_set
from crossgrasp.objects.procedural import box_mesh
from crossgrasp.objects.query import MeshQuery
from crossgrasp.sim.world import GraspWorld, SimConfig

ROOT = Path(__file__).resolve().parent.parent


# -- signed distance grid and rotations ------------------------------------------------------------------------------
def test_sdf_matches_the_exact_mesh_and_its_gradient_is_the_normal():
    q = MeshQuery(box_mesh((0.1, 0.06, 0.04)))
    sdf = ObjectSDF.from_query(q, (-0.05, -0.03, -0.02), (0.05, 0.03, 0.02), cell=0.004, margin=0.03)
    rng = np.random.default_rng(0)
    pts = rng.uniform([-0.07, -0.05, -0.04], [0.07, 0.05, 0.04], size=(2000, 3))
    exact = q.signed_distance(pts)
    grid = sdf(torch.tensor(pts, dtype=torch.float32)).numpy()
    near = np.abs(exact) < 0.01
    assert np.median(np.abs(grid - exact)[near]) < 5e-4
    # outside the grid the field keeps growing with the distance to the grid box
    far = sdf(torch.tensor([[0.5, 0.0, 0.0]]))
    assert 0.4 < float(far) < 0.46
    # the normal on a face of the box is the face's normal, and the field is differentiable in the points
    p = torch.tensor([[0.06, 0.0, 0.0]], requires_grad=True)
    n = sdf.normals(p.detach())
    assert torch.allclose(n, torch.tensor([[1.0, 0.0, 0.0]]), atol=0.05)
    sdf(p).sum().backward()
    assert torch.allclose(p.grad, torch.tensor([[1.0, 0.0, 0.0]]), atol=0.05)


def test_sdf_refuses_broken_grids():
    with pytest.raises(ValueError, match="non-finite"):
        ObjectSDF(np.full((3, 3, 3), np.nan), np.zeros(3), 0.01)
    with pytest.raises(ValueError, match="3-D grid"):
        ObjectSDF(np.zeros((3, 3)), np.zeros(3), 0.01)


def test_rotvec_matrix_is_a_rotation_and_inverts_axis_angle():
    from scipy.spatial.transform import Rotation

    w = torch.randn(64, 3, generator=torch.Generator().manual_seed(0))
    w = w / w.norm(dim=1, keepdim=True) * torch.rand(64, 1) * 3.0
    R = rotvec_matrix(w)
    assert torch.allclose(R @ R.transpose(1, 2), torch.eye(3).expand(64, 3, 3), atol=1e-5)
    ref = torch.as_tensor(Rotation.from_rotvec(w.double().numpy()).as_matrix(), dtype=torch.float32)
    assert torch.allclose(R, ref, atol=1e-5)
    tiny = torch.tensor([[1e-6, -2e-6, 3e-6]])
    assert torch.allclose(
        rotvec_matrix(tiny),
        torch.as_tensor(Rotation.from_rotvec(tiny.double().numpy()).as_matrix(), dtype=torch.float32),
        atol=1e-7,
    )
    z = torch.zeros(1, 3, requires_grad=True)
    rotvec_matrix(z).sum().backward()
    assert torch.isfinite(z.grad).all()


def test_synth_config_refuses_bad_values():
    with pytest.raises(ValueError, match="batch"):
        SynthConfig(batch=0)
    with pytest.raises(ValueError, match="init_distance"):
        SynthConfig(init_distance=(0.05, 0.01))


# -- synthesis and validation ----------------------------------------------------------------------------------------
def test_synthesis_on_a_simple_object_yields_a_grasp_that_passes_the_lift_test(tmp_path):
    spec = load_hand("shadow")
    objects = load_object_set("smoke").subset(["sphere_r30mm"])
    store = GraspStore(tmp_path, "shadow")
    opts = SynthOptions(synth=SynthConfig(batch=24), grasps_per_object=1, max_rounds=2, max_validate=12)
    stats = synthesize_objects(spec, objects, store, opts)
    assert stats["objects_done"] == 1 and stats["grasps"] >= 1
    g = store.load("sphere_r30mm")
    assert len(g) >= 1 and g.q1[0] >= 0.04 and g.rise[0] >= 0.2
    assert g.meta["validated"] >= 1 and g.meta["proposed"] >= 24 and g.meta["code"]
    # the stored grasp (in the object's frame) passes the lift test again when replayed on the settled object (in a
    # fresh world, whose solver history differs from the synthesis run's: see crossgrasp.demos.validate)
    v = GraspValidator(spec, repeats=1)
    try:
        pos, quat = v.set_object(objects.get("sphere_r30mm"))
        from crossgrasp.geometry.rotations import quat_to_matrix

        T_obj = np.eye(4)
        T_obj[:3, :3], T_obj[:3, 3] = quat_to_matrix(quat), pos
        checks = [v.check(T_obj @ g.hand_pose[0], g.q[0]) for _ in range(3)]
        assert any(c.success for c in checks) and all(c.q1 >= 0.04 for c in checks)
        # a hand far above the object lifts nothing
        far = T_obj @ g.hand_pose[0]
        far[2, 3] += 0.3
        assert not v.check(far, g.q[0]).kept
        with pytest.raises(ValueError, match="expected a"):
            v.check(np.eye(3), g.q[0])
    finally:
        v.close()


def test_synthesis_works_for_every_hand_and_reduces_the_energy():
    asset = load_object_set("smoke").get("cylinder_r25mm_h100mm")
    for hand in ("allegro", "schunk_svh", "mano", "rutgers"):
        spec = load_hand(hand)
        synth = GraspSynthesizer(spec, SynthConfig(batch=8, steps=60))
        short = GraspSynthesizer(spec, SynthConfig(batch=8, steps=1))
        out, start = synth.run(asset, seed=1), short.run(asset, seed=1)
        assert out.q.shape == (8, spec.dof) and np.all(np.isfinite(out.hand_pose))
        assert np.all(out.q >= spec.lower - 1e-6) and np.all(out.q <= spec.upper + 1e-6)
        assert np.median(out.energy) < np.median(start.energy), hand
        assert np.median(out.contact_distance) < np.median(start.contact_distance), hand


def test_early_give_up_in_the_lift_ends_failures_sooner_with_the_same_verdict():
    spec = load_hand("allegro")
    kin = HandKinematics(spec, num_surface_points=256)
    results = {}
    for label, cfg in (("full", SimConfig(give_up_height=None)), ("early", SimConfig())):
        world = GraspWorld(spec, cfg)
        try:
            world.set_object(load_object_set("smoke").get("cube_50mm").urdf_path())
            world.reset_hand(np.array([0.0, 0.0, 0.3]), np.array([0.0, 0.0, 0.0, 1.0]), spec.rest_pose)
            steps = [0]
            step = world.client.stepSimulation

            def counted(*a, _step=step, _n=steps):
                _n[0] += 1
                return _step(*a)

            world.client.stepSimulation = counted
            closing = kin.closing_directions(kin.rest_pose()).numpy()
            results[label] = (world.lift(closing, np.zeros(spec.dof, dtype=bool)), steps[0])
        finally:
            world.close()
    (full, n_full), (early, n_early) = results["full"], results["early"]
    assert not full.success and not early.success
    assert abs(full.rise - early.rise) < 0.01
    assert n_early < n_full / 2


# -- the store -------------------------------------------------------------------------------------------------------
def _grasps(n: int, C: int = 16) -> ObjectGrasps:
    rng = np.random.default_rng(n)
    return ObjectGrasps(
        np.tile(np.eye(4), (n, 1, 1)), rng.normal(size=(n, C)), rng.normal(size=(n, C)), rng.uniform(size=n),
        rng.uniform(size=n), {"object": "x", "proposed": 3 * n, "validated": 2 * n, "kept": n, "seconds": 1.0},
    )  # fmt: skip


def test_store_round_trip_summary_and_errors(tmp_path):
    store = GraspStore(tmp_path, "allegro")
    store.save("a", _grasps(3))
    store.save("b", _grasps(0))
    assert store.done() == ["a", "b"]
    a = store.load("a")
    assert np.allclose(a.q, _grasps(3).q) and a.meta["kept"] == 3
    assert len(store.load("b")) == 0
    s = store.summary()
    assert s["objects"] == 2 and s["grasps"] == 3 and s["kept_per_validated"] == 0.5
    assert not [p for p in store.folder.iterdir() if p.name.startswith(".")]  # no temporary files left
    with pytest.raises(GraspStoreError, match="no grasps"):
        store.load("missing")
    (store.folder / "c.npz").write_bytes(b"not a zip")
    with pytest.raises(GraspStoreError, match="unreadable"):
        store.load("c")
    (store.folder / ".tmp-d.npz.x1y2").write_bytes(b"half")  # what a kill in the middle of a write leaves
    assert store.done() == ["a", "b", "c"]  # not an object
    grasps = store.scan(repair=True)  # a writer resuming removes it
    assert set(grasps) == {"a", "b"} and (store.folder / "c.npz.corrupt").exists()
    assert not [p for p in store.folder.iterdir() if p.name.startswith(".")]
    with pytest.raises(ValueError, match="plain name"):
        store.path("../x")
    with pytest.raises(GraspStoreError, match="disagree"):
        ObjectGrasps(np.eye(4)[None], np.zeros((2, 3)), np.zeros((2, 3)), np.zeros(2), np.zeros(2), {})


def test_synth_killed_midway_resumes_without_redoing_or_corrupting(tmp_path):
    recipe = tmp_path / "r.yaml"
    recipe.write_text(
        "hand: allegro\nobjects: {set: smoke}\nsynth: {batch: 4, steps: 10}\n"
        f"select: {{grasps_per_object: 1, max_rounds: 1, max_validate: 1}}\nworkers: 1\nout: {tmp_path / 'store'}\n"
    )
    cmd = [sys.executable, "-m", "crossgrasp.cli", "synth", "--recipe", str(recipe), "--no-progress"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    folder = tmp_path / "store" / "allegro"
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 240
        while time.time() < deadline and not (folder.exists() and list(folder.glob("*.npz"))):
            time.sleep(0.2)
        assert folder.exists() and list(folder.glob("*.npz")), "the first object never finished"
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    first = {p.name: p.stat().st_mtime_ns for p in folder.glob("*.npz")}
    assert 1 <= len(first) < 4
    for p in folder.glob("*.npz"):  # every file written before the kill is complete
        GraspStore(tmp_path / "store", "allegro").load(p.stem)
    out = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout + out.stderr
    assert f"{len(first)} already in" in out.stdout
    after = {p.name: p.stat().st_mtime_ns for p in folder.glob("*.npz")}
    assert len(after) == 4
    assert all(after[n] == t for n, t in first.items())  # finished objects were not redone
    assert not [p for p in folder.iterdir() if p.name.startswith(".")]


def test_recipes_load_and_refuse_unknown_settings(tmp_path):
    r = load_synth_recipe(hand="shadow")
    assert r.hand == "shadow" and r.options.grasps_per_object >= 10
    objs = recipe_objects(r)
    assert len(objs) >= 200 and any(n.startswith("proc_") for n in objs.names)
    bad = tmp_path / "bad.yaml"
    bad.write_text("synth: {batchh: 3}\n")
    with pytest.raises(ValueError, match="batchh"):
        load_synth_recipe(bad)
    bad.write_text("selekt: {}\n")
    with pytest.raises(ValueError, match="unknown key 'selekt'"):
        load_synth_recipe(bad)
    with pytest.raises(ValueError, match="not found"):
        load_synth_recipe(tmp_path / "none.yaml")


# -- demonstrations --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(("start", "joint_tol"), [("pregrasp", 0.1), ("initial", 0.2)])
def test_demo_actions_through_the_adapter_reproduce_the_planned_joint_trajectory(start, joint_tol):
    from crossgrasp.demos.record import RecordConfig, make_demo_env
    from crossgrasp.geometry.ibs import IBSConfig
    from crossgrasp.transforms import AdapterTransform

    spec = load_hand("allegro")
    kin = HandKinematics(spec, num_surface_points=256)
    planner = DemoPlanner(kin, DemoConfig(start=start, start_distance=0.15))
    objects = load_object_set("smoke")
    env = make_demo_env(spec, objects, RecordConfig(ibs=IBSConfig(v=8, num_points=128), num_surface_points=1000))
    try:
        # a grasp-like target: palm 6 cm above the cube's centre, facing down, fingers half closed
        T = np.eye(4)
        T[:3, :3] = np.diag([1.0, -1.0, -1.0])
        T[:3, 3] = [0.0, 0.0, 0.06] - T[:3, :3] @ kin.palm_centre.numpy()
        q = np.clip(np.asarray(spec.rest_pose) + 0.5 * planner.closing, spec.lower, spec.upper)
        traj, plan = demo_rollout(env, planner, "cube_50mm", T, q)
    finally:
        env.close()
    n = len(plan.q) - 1
    assert len(traj) >= n
    K, C = spec.num_fingers, spec.dof
    action, env_action = traj["action"], traj["env_action"]
    assert action.shape[-1] == 6 * K + 7 and env_action.shape[-1] == C + 7
    assert torch.all(action[:n, -1] == -1.0) and torch.all(action[n:, -1] == 1.0)
    assert float(action[:, : 6 * K].abs().max()) <= 0.005 + 1e-6  # the policy's per-step key point bound
    assert float(env_action[:, 6 : 6 + C].abs().max()) <= 0.025 + 1e-6  # the env's per-step joint bound
    assert torch.allclose(action[:, 6 * K : 6 * K + 6], env_action[:, :6])  # dp, dr pass through unchanged
    # the executed joint targets follow the plan exactly (the demo acts in joint space)
    assert "ibs" in traj and traj["ibs"].shape[-2] == 128
    # replayed through the AdapterTransform (default Jacobian adapter), the recorded policy-side actions give back the
    # executed joint changes: accumulated along the whole demo, the joint trajectory stays within a tolerance
    adapter = AdapterTransform(spec)
    q_exec = plan.q[0] + np.cumsum(env_action[:n, 6 : 6 + C].numpy(), axis=0)
    assert np.abs(q_exec[-1] - plan.q[n]).max() < 1e-4
    q_replay = [plan.q[0]]
    for k in range(n):
        qk = torch.as_tensor(q_replay[-1], dtype=torch.float32)[None]
        step = adapter.joint_action(action[k : k + 1], qk)[0, 6 : 6 + C].double().numpy()
        q_replay.append(q_replay[-1] + step)
    q_replay = np.array(q_replay[1:])
    kp_dev = np.linalg.norm(planner.key_points(q_replay) - planner.key_points(q_exec), axis=-1).max()
    kp_moved = np.linalg.norm(planner.key_points(q_exec[-1:]) - planner.key_points(plan.q[:1]), axis=-1).max()
    # the key points, what the policy controls (measured: 0.9 mm of 92 mm from the pre-grasp)
    assert kp_dev < 0.05 * kp_moved, (kp_dev, kp_moved)
    # the joints, up to the adapter's null-space drift, which grows with the trajectory (measured: 0.13 rad after the
    # 160 steps from an initial pose, where the joints also go rest -> open -> grasp)
    assert np.abs(q_replay - q_exec).max() < joint_tol


def test_initial_demos_start_from_the_env_distribution_and_reach_the_pregrasp_within_the_bounds():
    from crossgrasp.envs.grasp_env import EnvConfig
    from crossgrasp.geometry.rotations import quat_to_rotvec

    spec = load_hand("allegro")
    kin = HandKinematics(spec, num_surface_points=256)
    planner = DemoPlanner(kin)
    cfg, env_cfg, pc = planner.cfg, EnvConfig(), kin.palm_centre.double().numpy()
    assert cfg.start == "initial"
    # a grasp from above and the side (elevation 45 degrees), turned about its palm normal, so that the reach must
    # translate and rotate
    from crossgrasp.envs.poses import initial_pose

    T = initial_pose(np.zeros(3), 0.07, np.pi / 4, 2.0, pc)
    palm = T[:3, :3] @ pc + T[:3, 3]
    T[:3, :3] = T[:3, :3] @ quat_to_matrix(np.array([0.0, 0.0, np.sin(0.5), np.cos(0.5)]))
    T[:3, 3] = palm - T[:3, :3] @ pc
    q_g = np.clip(np.asarray(spec.rest_pose) + 0.5 * planner.closing, spec.lower, spec.upper)
    starts = [planner.sample_start(T, np.zeros(3), q_g, env_cfg, np.random.default_rng(i)) for i in range(4)]
    for start, q0, steps in starts:
        palm = start[:3, :3] @ pc + start[:3, 3]
        r = np.linalg.norm(palm)
        assert 0.19 - 1e-9 <= r <= 0.21 + 1e-9  # the env's radius x U[0.95, 1.05]
        assert 20 - 1e-6 <= np.degrees(np.arcsin(palm[2] / r)) <= 80 + 1e-6  # the env's elevations
        assert np.allclose(start[:3, 2], -palm / r)  # palm facing the centre
        assert np.abs(q0 - np.asarray(spec.rest_pose)).max() <= env_cfg.joint_noise + 1e-9
        assert steps <= env_cfg.max_steps
    assert len({round(float(s[0][0, 3]), 6) for s in starts}) == 4  # drawn, not fixed
    start, q0, steps = starts[0]
    plan = planner.plan(T, np.zeros(3), q_g, q_start=q0, start_pose=start)
    legs = plan.legs
    assert len(plan.q) - 1 + cfg.stop_steps == steps and legs["reach"] > 0
    assert np.allclose(plan.start_hand_pose, start) and np.allclose(plan.q[0], q0)
    # per-step bounds: root translation per coordinate, rotation angle, joints
    assert np.abs(np.diff(plan.root_pos, axis=0)).max() <= cfg.margin * cfg.max_translation + 1e-9
    angles = [
        np.linalg.norm(quat_to_rotvec(matrix_to_quat(quat_to_matrix(b) @ quat_to_matrix(a).T)))
        for a, b in zip(plan.root_quat[:-1], plan.root_quat[1:], strict=True)
    ]
    assert max(angles) <= cfg.margin * cfg.max_rotation + 1e-9
    assert np.abs(np.diff(plan.q, axis=0)).max() <= cfg.margin * cfg.max_joint + 1e-9
    # the reach ends at the pre-grasp (the grasp backed off along its approach, hand open); the plan at the grasp
    root_in_hand = kin.root_in_hand.double().numpy()
    pre, back = planner.pregrasp(T, np.zeros(3))
    k = legs["reach"]
    assert back == cfg.pregrasp_distance
    assert np.allclose(plan.root_pos[k], (pre @ root_in_hand)[:3, 3], atol=1e-9)
    assert np.allclose(plan.q[k], planner.open_pose(q_g))
    assert np.allclose(plan.root_pos[-1], (T @ root_in_hand)[:3, 3], atol=1e-9) and np.allclose(plan.q[-1], q_g)
    assert np.allclose(quat_to_matrix(plan.root_quat[-1]), (T @ root_in_hand)[:3, :3], atol=1e-6)
    # the palm swings around the object on the way (never closer to its centre than the pre-grasp)
    hand_R = np.stack([quat_to_matrix(qq) for qq in plan.root_quat[: k + 1]]) @ root_in_hand[:3, :3].T
    origins = plan.root_pos[: k + 1] - hand_R @ root_in_hand[:3, 3]
    palms = origins + hand_R @ pc
    assert np.linalg.norm(palms, axis=1).min() >= np.linalg.norm(pre[:3, :3] @ pc + pre[:3, 3]) - 1e-6


def test_queue_episode_starts_the_next_episode_where_asked_and_refuses_bad_input():
    from crossgrasp.envs import GraspEnv

    env = GraspEnv(hand="allegro", objects="smoke", seed=0)
    try:
        T = np.eye(4)
        T[:3, 3] = [0.0, 0.0, 0.25]
        env.queue_episode("cube_50mm", T, np.asarray(env.spec.rest_pose))
        td = env.reset()
        assert env.object_name == "cube_50mm"
        T_hand = env.kin.hand_to_world(td["base_pos"][None].double(), td["base_quat"][None].double())[0].numpy()
        obj_z = float(td["object_pos"][2])
        assert np.allclose(T_hand[:3, 3], [0.0, 0.0, obj_z + 0.25], atol=2e-3)
        # frame="centre": relative to the settled centre with the world's axes (how the env places its own starts)
        R = quat_to_matrix(np.array([0.0, 0.0, np.sin(0.6), np.cos(0.6)]))
        T_c = np.eye(4)
        T_c[:3, :3], T_c[:3, 3] = R, [0.05, -0.02, 0.2]
        env.queue_episode("cube_50mm", T_c, np.asarray(env.spec.rest_pose), frame="centre")
        td = env.reset()
        T_hand = env.kin.hand_to_world(td["base_pos"][None].double(), td["base_quat"][None].double())[0].numpy()
        assert np.allclose(T_hand[:3, :3], R, atol=1e-4)
        assert np.allclose(T_hand[:3, 3], td["object_pos"].double().numpy() + T_c[:3, 3], atol=2e-3)
        with pytest.raises(ValueError, match="frame must be"):
            env.queue_episode("cube_50mm", T, np.asarray(env.spec.rest_pose), frame="table")
        with pytest.raises(ValueError, match="not in the env's set"):
            env.queue_episode("no_such_object", T, np.asarray(env.spec.rest_pose))
        with pytest.raises(ValueError, match="expected a"):
            env.queue_episode("cube_50mm", np.eye(3), np.asarray(env.spec.rest_pose))
        with pytest.raises(ValueError, match="non-finite"):
            env.queue_episode("cube_50mm", np.full((4, 4), np.nan), np.asarray(env.spec.rest_pose))
    finally:
        env.close()

"""Grasps mapped from Shadow's store to another hand (crossgrasp.demos.mapping, key_point_ik, map_pipeline): the key
point IK recovers a hand's own poses, a committed Shadow grasp maps to Allegro close to its key points and inside
the joint limits, the mapped grasps are written like synthesised ones (resumable), and mapping recipes refuse bad
values."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from crossgrasp.config import ConfigError, list_recipes
from crossgrasp.demos.key_point_ik import fit_key_points, fit_rigid
from crossgrasp.demos.map_pipeline import MapOptions, map_objects, validation_order
from crossgrasp.demos.mapping import START_KINDS, GraspMapper, MapConfig, finger_pairs
from crossgrasp.demos.pipeline import SynthOptions
from crossgrasp.demos.recipe import load_map_recipe, load_synth_recipe, map_store, synth_job
from crossgrasp.demos.store import GraspStore
from crossgrasp.demos.synthesis import SynthConfig, rotvec_matrix
from crossgrasp.hands import HandKinematics, KeyPointJacobian, load_hand
from crossgrasp.objects import load_object_set

SHADOW_STORE = GraspStore("data/grasps", "shadow")
OBJECT = "blob_060"  # a committed Shadow file with 9 grasps (10 before the re-validation)


def _posed(kin: HandKinematics, T: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
    return torch.einsum("bij,bpj->bpi", T[:, :3, :3], kin.key_points(q)) + T[:, None, :3, 3]


@pytest.mark.parametrize("hand", ["allegro", "schunk_svh"])  # Shadow: the next test
def test_key_point_ik_recovers_a_random_pose_of_the_hand_itself(hand):
    """Random joints (half way from rest to a uniform draw inside the limits) and a random base pose: from the rest
    pose and the rest pose a quarter closed, rigidly fitted, the better of the two fits reaches every key point to
    within 2 mm (measured: ~0 in all 16 of each hand)."""
    kin = HandKinematics(load_hand(hand), num_surface_points=256)
    gen = torch.Generator().manual_seed(0)
    B, P = 16, 2 * kin.spec.num_fingers + 1
    q_true = kin.rest_pose() + 0.5 * (kin.random_pose(B, gen) - kin.rest_pose())
    T_true = torch.eye(4).repeat(B, 1, 1)
    T_true[:, :3, :3] = rotvec_matrix(torch.randn(B, 3, generator=gen))
    T_true[:, :3, 3] = 0.1 * torch.randn(B, 3, generator=gen)
    targets = _posed(kin, T_true, q_true).detach()
    weights, jac = torch.ones(P), KeyPointJacobian(kin)
    closing = kin.closing_directions(kin.rest_pose())
    errors = []
    for q0 in (kin.rest_pose(), kin.rest_pose() + 0.25 * closing * (kin.upper - kin.lower)):
        q0 = torch.minimum(torch.maximum(q0, kin.lower), kin.upper).expand(B, -1)
        with torch.no_grad():
            T0 = fit_rigid(kin.key_points(q0), targets, weights)
        T, q = fit_key_points(jac, targets, weights, T0, q0, iterations=40)
        assert torch.all(q >= kin.lower - 1e-6) and torch.all(q <= kin.upper + 1e-6)
        with torch.no_grad():
            errors.append((_posed(kin, T, q) - targets).norm(dim=-1).max(dim=1).values)
    best = torch.stack(errors).min(0).values
    assert float(best.max()) < 2e-3, (hand, best)


def test_shadow_grasps_map_onto_shadow_itself_exactly():
    """Shadow onto Shadow from its own committed grasps, the IK alone (no object terms): from the joint-matched starts
    (the grasp's own joints) every key point stays put, and from the rest pose and the rest pose a quarter closed (a
    real IK problem) the better of the two puts every key point back within 2 mm (measured: ~0 for 10 of 10)."""
    g = SHADOW_STORE.load(OBJECT)
    spec = load_hand("shadow")
    mapper = GraspMapper(spec, MapConfig(starts=4), SynthConfig(hand_points=256), source=spec)
    T = torch.as_tensor(g.hand_pose, dtype=torch.float32)
    targets = mapper.source_key_points(T, g.q)
    T0, q0, rows, kinds = mapper.initial(targets, T, g.q, gen=np.random.default_rng(0))
    names = [START_KINDS[k] for k in kinds]
    assert names[:4] == ["match_fit", "rest_fit", "match_frame", "closed_fit"]
    res = mapper.solve(targets[rows], T0, q0, fit_iterations=40, steps=0)
    err = res.key_error.max(1).reshape(len(g), 4)  # (grasp, start)
    assert err[:, [0, 2]].max() < 1e-4
    assert err[:, [1, 3]].min(1).max() < 2e-3, err


def test_a_committed_shadow_grasp_maps_to_allegro_near_its_key_points_inside_the_limits():
    """Allegro takes Shadow's thumb, index, middle and ring (the little finger has no partner). Hands of other
    proportions cannot match exactly: per Shadow grasp (its closed joints, the default), the best candidate's mean
    key point distance is under 20 mm in the median and under 60 mm for every grasp (measured: 10-25 mm, and 54 mm
    for one grasp whose closed thumb Allegro cannot reach); joints are inside the limits; some candidates pass the
    synthesis filter, and the validation order puts each Shadow grasp's best candidate before any second one."""
    spec = load_hand("allegro")
    mapper = GraspMapper(spec, MapConfig(starts=2, steps=30))
    assert mapper.source_fingers == ("thumb", "index", "middle", "ring")
    g = SHADOW_STORE.load(OBJECT)
    rest = g.meta["object_rest_pose"]
    pose = (np.array(rest["position"]), np.array(rest["quaternion_xyzw"]))
    asset = load_object_set("train").get(OBJECT)
    cand = mapper.run(asset, g.hand_pose, g.q_closed, pose, seed=0)
    assert cand.q.shape == (2 * len(g), spec.dof) and np.all(np.isfinite(cand.hand_pose))
    assert np.all(cand.q >= spec.lower - 1e-6) and np.all(cand.q <= spec.upper + 1e-6)
    assert np.allclose(cand.hand_pose[:, :3, :3] @ cand.hand_pose[:, :3, :3].transpose(0, 2, 1), np.eye(3), atol=1e-5)
    best = np.array([cand.key_error[cand.source_index == s].mean(1).min() for s in range(len(g))])
    assert np.median(best) < 0.020 and best.max() < 0.060, best
    assert cand.passed.sum() >= 2 and cand.ik_seconds > 0
    order = validation_order(cand, cand.passed, 0.005)
    assert len(order) == len(set(order)) and all(cand.passed[i] for i in order)
    sources = set(cand.source_index[cand.passed].tolist())
    assert set(cand.source_index[order[: len(sources)]].tolist()) == sources


def test_finger_pairs_by_order_and_by_name():
    shadow, allegro, svh = load_hand("shadow"), load_hand("allegro"), load_hand("schunk_svh")
    assert finger_pairs(shadow, allegro) == (0, 1, 2, 3)
    assert finger_pairs(shadow, svh) == (0, 1, 2, 3, 4)
    assert finger_pairs(shadow, allegro, ("thumb", "index", "middle", "little")) == (0, 1, 2, 4)
    with pytest.raises(ValueError, match="only 4"):
        finger_pairs(allegro, svh)
    with pytest.raises(ValueError, match="valid: thumb, index"):
        finger_pairs(shadow, allegro, ("thumb", "index", "middle", "pinky"))


def test_mapped_grasps_are_written_like_synthesised_ones_and_a_rerun_skips_them(tmp_path):
    """One object end to end into a fresh store: the same arrays and meta fields as a synthesised file (a committed
    Allegro one), plus the mapping's provenance; an object of which Shadow has no grasps gets no file; a rerun
    redoes nothing."""
    spec = load_hand("allegro")
    objects = load_object_set("train").subset([OBJECT, "blob_002", "blob_001"])  # Shadow grasps, 0, no file
    store = GraspStore(tmp_path, "allegro")
    select = SynthOptions(grasps_per_object=1, max_rounds=1, max_validate=4)
    opts = MapOptions(select, MapConfig(starts=2, steps=30), "data/grasps")
    stats = map_objects(spec, objects, store, opts)
    assert stats["objects_done"] == 1 and stats["no_source"] == 2 and store.done() == [OBJECT]
    g = store.load(OBJECT)
    assert stats["grasps"] == len(g) and 1 <= g.meta["validated"] <= 4
    assert g.q.shape[1] == spec.dof and g.hand_pose.shape == (len(g), 4, 4)
    assert np.all(g.q1 >= 0.04) and np.all(g.rise >= 0.2)
    synthesised = GraspStore("data/grasps", "allegro").load("blob_008").meta
    assert set(synthesised) <= set(g.meta)
    assert set(synthesised["options"]) <= set(g.meta["options"])
    shadow_grasps = len(GraspStore("data/grasps", "shadow").load(OBJECT))  # 9 since the store's re-validation
    assert g.meta["source"] == "mapped from shadow" and g.meta["mapped_from"]["grasps"] == shadow_grasps
    assert len(g.meta["source_index"]) == len(g.meta["ik_residual_mm"]) == len(g)
    assert g.meta["ik_seconds"] <= g.meta["synth_seconds"] <= g.meta["seconds"]
    again = map_objects(spec, objects, store, opts)
    assert again["objects_done"] == 0 and again["skipped"] == 1 and again["no_source"] == 2
    with pytest.raises(ValueError, match="onto itself"):
        map_objects(load_hand("shadow"), objects, GraspStore("data/grasps", "shadow"), MapOptions())


def test_map_recipes_load_for_every_hand_and_refuse_bad_values():
    assert "map_default" in list_recipes("synth")
    for hand in ("allegro", "schunk_svh", "mano", "rutgers"):
        r = load_map_recipe(hand=hand)
        assert r.hand == hand and r.map is not None and r.map.source == "shadow" and r.source_root == r.out
    assert load_synth_recipe(hand="allegro").map is None  # a synthesis recipe stays one
    bad = [
        ("map.steps=-1", "map.steps: -1 is out of range"),
        ("map.starts=0", "map.starts"),
        ("map.lr_joints=0", "map.lr_joints: 0 is out of range"),
        ("map.source_joints=open", "map.source_joints: 'open' is not one of"),
        ("map.fingers=[thumb,index]", "allegro has 4 fingers"),
        ("map.fingers=[thumb,index,middle,pinky]", "not fingers of shadow"),
        ("map.source=nohand", "unknown hand 'nohand'"),
        ("map.stepz=3", "unknown key 'map.stepz'"),
    ]
    for override, message in bad:
        with pytest.raises(ConfigError, match=message):
            load_map_recipe(hand="allegro", overrides=[override])
    with pytest.raises(ConfigError, match="not a mapping recipe"):
        load_map_recipe("synth/default")
    with pytest.raises(ConfigError, match=r"map\.w_pen: -1 is out of range"):
        map_store(hand="allegro", overrides=["map.w_pen=-1"])  # refused before any work


def test_map_store_runs_a_mapping_recipe_through_the_synthesis_job(monkeypatch, tmp_path):
    """`map_store` (what a CLI verb calls) and a plain `synth_job` of a mapping recipe both run `map_objects` with
    the recipe's options, its store under ``out`` and its source store root (``out`` when not given)."""
    import crossgrasp.demos.map_pipeline as mp

    calls = []

    def fake(spec, objects, store, opts, *, workers, progress):
        calls.append((spec.name, len(objects), store.folder, opts, workers))
        return {"objects_done": 0}

    monkeypatch.setattr(mp, "map_objects", fake)
    out = map_store(hand="schunk_svh", overrides=[f"out={tmp_path}", "objects.limit=3", "workers=1"])
    assert out["store"]["objects"] == 0
    ((hand, n, folder, opts, workers),) = calls
    assert hand == "schunk_svh" and n == 3 and folder == tmp_path / "schunk_svh" and workers == 1
    assert opts.source_root == str(tmp_path) and opts.map.source == "shadow" and opts.select.grasps_per_object == 10
    synth_job(load_map_recipe(hand="mano", overrides=[f"out={tmp_path}", "map.source_root=data/grasps"])).run()
    assert calls[-1][0] == "mano" and calls[-1][3].source_root == "data/grasps"

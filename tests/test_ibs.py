"""The IBS sampler (crossgrasp.geometry.ibs): exactness of the narrow band, accuracy against exact meshes, edge cases."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest
import torch

from crossgrasp.envs.static_scene import make_static_scene
from crossgrasp.geometry.ibs import (
    IBSConfig,
    IBSSampler,
    ibs_contacts,
    ibs_dense_reference,
    ibs_feature_dim,
    ibs_features,
)
from crossgrasp.hands import HandKinematics, load_hand
from crossgrasp.objects import load_object_set
from tests.conftest import SHIPPED


@pytest.fixture(scope="module")
def kins():
    return {h: HandKinematics(load_hand(h), num_surface_points=13000, dtype=torch.float64) for h in SHIPPED}


@pytest.fixture(scope="module")
def ycb():
    return load_object_set("ycb")


def _random_scenes(kins, ycb, n: int, seed: int = 0):
    """n random hand-object configurations, cycling through the shipped hands."""
    rng = np.random.default_rng(seed)
    for i in range(n):
        kin = kins[SHIPPED[i % len(SHIPPED)]]
        lo, hi = kin.lower.numpy(), kin.upper.numpy()
        rest = np.asarray(kin.spec.rest_pose)
        q = np.clip(rest + rng.uniform(-0.15, 0.15, len(rest)) * (hi - lo), lo, hi)
        asset = ycb.get(ycb.names[rng.integers(len(ycb.names))])
        yield make_static_scene(
            kin, asset, distance=rng.uniform(0.05, 0.12), elevation_deg=rng.uniform(20, 80),
            azimuth_deg=rng.uniform(0, 360), q=q, seed=i,
        )  # fmt: skip


def _sample(scene, config: IBSConfig | None = None, seed: int = 0):
    return IBSSampler(config, seed=seed).sample(
        scene.palm_centre, scene.hand_points, scene.scene_points,
        hand_normals=scene.hand_normals, scene_normals=scene.scene_normals,
    )  # fmt: skip


def test_accuracy_against_exact_meshes(kins, ycb):
    """|d_hand - d_scene| of the refined points, measured on the exact meshes: median <= 1 mm, 95th <= 3 mm."""
    errors = []
    for scene in _random_scenes(kins, ycb, 20):
        ibs = _sample(scene)
        assert ibs.valid and ibs.count > 100
        pts = np.unique(ibs.points, axis=0)
        mesh = scene.hand_mesh()
        rs = o3d.t.geometry.RaycastingScene()
        rs.add_triangles(
            o3d.core.Tensor(np.asarray(mesh.vertices, dtype=np.float32)),
            o3d.core.Tensor(np.asarray(mesh.faces, dtype=np.uint32)),
        )
        d_hand = rs.compute_distance(o3d.core.Tensor(pts.astype(np.float32))).numpy()
        errors.append(np.abs(d_hand - scene.exact_scene_distance(pts)))
    err = np.concatenate(errors)
    assert np.median(err) <= 1e-3, np.median(err)
    assert np.percentile(err, 95) <= 3e-3, np.percentile(err, 95)


def test_every_near_finger_has_ibs_points_toward_the_object(kins, ycb):
    """A finger within 3 cm of the object has IBS points whose nearest hand point is on it and scene point on the object."""
    checked = 0
    for scene in _random_scenes(kins, ycb, 20, seed=1):
        ibs = _sample(scene)
        T = scene.object_pose
        local = (scene.hand_points - T[:3, 3]) @ T[:3, :3]
        d_obj = scene.asset.query().unsigned_distance(local)
        comp = scene.kin.surface_component.numpy()
        ibs_comp = comp[ibs.hand_index]
        on_obj = scene.scene_is_object[ibs.scene_index]
        for k in range(1, scene.kin.spec.num_components):
            if d_obj[comp == k].min() < 0.03:
                checked += 1
                assert np.any((ibs_comp == k) & on_obj), (scene.kin.spec.name, scene.asset.name, k)
    assert checked >= 10  # the configurations do bring fingers near objects


@pytest.mark.parametrize("backend", ["numba", "pykdtree"])
def test_narrow_band_equals_dense_grid(kins, ycb, backend):
    """Pruning never loses a candidate: the same cells as every cell of the dense grid, with far fewer evaluated."""
    cfg = IBSConfig(num_points=20000, refine_steps=0, backend=backend)
    for scene in _random_scenes(kins, ycb, 3, seed=2):
        fast = _sample(scene, cfg)
        dense = ibs_dense_reference(
            scene.palm_centre, scene.hand_points, scene.scene_points, cfg,
            hand_normals=scene.hand_normals, scene_normals=scene.scene_normals, brute_force=False,
        )  # fmt: skip
        assert fast.count == dense.count > 0
        assert np.array_equal(np.unique(fast.points, axis=0), np.unique(dense.points, axis=0))
        assert fast.evaluated < 0.5 * dense.evaluated


def test_brute_force_reference_agrees_with_kd_tree():
    rng = np.random.default_rng(0)
    hand = rng.normal(size=(600, 3)) * 0.01 + [0.0, 0.0, 0.05]
    g = np.linspace(-0.1, 0.1, 30)
    table = np.stack(np.meshgrid(g, g, [0.0], indexing="ij"), -1).reshape(-1, 3)
    cfg = IBSConfig(radius=0.08, v=8, num_points=256, refine_steps=0)  # refined points depend on ties between sites
    centre = np.array([0.0, 0.0, 0.05])
    a = ibs_dense_reference(centre, hand, table, cfg, brute_force=True)
    b = ibs_dense_reference(centre, hand, table, cfg, brute_force=False)
    assert a.count == b.count > 0
    np.testing.assert_allclose(a.points, b.points, atol=1e-12)
    np.testing.assert_allclose(a.d_hand, b.d_hand, atol=1e-12)
    np.testing.assert_allclose(a.d_scene, b.d_scene, atol=1e-12)
    # the IBS of a blob above a plane lies between them: about half-way up
    assert 0.01 < np.median(a.points[:, 2]) < 0.04


def test_refinement_moves_points_onto_the_bisector(kins, ycb):
    scene = next(_random_scenes(kins, ycb, 1, seed=3))
    raw = _sample(scene, IBSConfig(refine_steps=0))
    refined = _sample(scene, IBSConfig(refine_steps=1))
    gap_raw = np.abs(raw.d_hand - raw.d_scene)
    gap = np.abs(refined.d_hand - refined.d_scene)
    assert np.median(gap) < 0.2 * np.median(gap_raw)
    assert np.median(gap) < 2e-4


def test_resampling_to_num_points_and_documented_padding():
    rng = np.random.default_rng(0)
    hand = rng.normal(size=(500, 3)) * 0.01 + [0.0, 0.0, 0.05]
    g = np.linspace(-0.2, 0.2, 40)
    table = np.stack(np.meshgrid(g, g, [0.0], indexing="ij"), -1).reshape(-1, 3)
    for n in (64, 8192):
        ibs = IBSSampler(IBSConfig(num_points=n)).sample(np.array([0.0, 0.0, 0.05]), hand, table)
        assert ibs.valid and ibs.points.shape == (n, 3) and ibs.d_hand.shape == (n,)
        assert len(np.unique(ibs.points, axis=0)) == min(n, ibs.count)
    # the hand 1 m above the table: nothing within the sphere is equally far from both
    far = IBSSampler().sample(np.array([0.0, 0.0, 1.0]), hand + np.array([0, 0, 0.95]), table)
    assert not far.valid and far.count == 0 and far.evaluated > 0
    assert far.points.shape == (4096, 3) and not far.points.any()
    # an empty cloud is the same documented padding, never a crash
    empty = IBSSampler().sample(np.zeros(3), hand, np.zeros((0, 3)))
    assert not empty.valid and empty.points.shape == (4096, 3)
    feats = ibs_features(empty, np.eye(4), np.zeros(500, int), np.zeros(500), np.zeros(0, bool), 6)
    assert feats.shape == (4096, ibs_feature_dim(6)) and not feats.any()


def test_deep_inside_points_are_dropped():
    """Below a hand touching a thick slab, points deep inside are about as far from the hand as from the slab's face."""
    rng = np.random.default_rng(1)
    g = np.linspace(-0.15, 0.15, 61)
    top = np.stack(np.meshgrid(g, g, [0.0], indexing="ij"), -1).reshape(-1, 3)
    bottom = top - [0, 0, 0.1]  # a 10 cm slab: its mid-plane z = -0.05 is 5 cm from either face
    scene = np.concatenate([top, bottom])
    normals = np.concatenate([np.tile([0, 0, 1.0], (len(top), 1)), np.tile([0, 0, -1.0], (len(top), 1))])
    hand = rng.normal(size=(400, 3)) * 0.002 + [0.0, 0.0, 0.008]  # a blob resting on the top face
    centre = np.array([0.0, 0.0, 0.0])
    cfg = IBSConfig(radius=0.12, v=12)  # 1 cm cells
    without = IBSSampler(cfg).sample(centre, hand, scene)
    with_normals = IBSSampler(cfg).sample(centre, hand, scene, scene_normals=normals)
    assert (without.points[:, 2] < -0.02).any()
    assert with_normals.valid and with_normals.points[:, 2].min() > -0.011  # at most max_inside_depth (one cell)


def test_features_and_contacts(kins, ycb):
    scene = next(_random_scenes(kins, ycb, 1, seed=4))
    ibs = _sample(scene)
    spec = scene.kin.spec
    K1 = spec.num_components
    comp, side = scene.kin.surface_component.numpy(), scene.kin.surface_side.numpy()
    f = ibs_features(ibs, scene.palm_frame, comp, side, scene.scene_is_object, K1, unit_vectors=True)
    assert f.shape == (4096, ibs_feature_dim(K1, unit_vectors=True)) == (4096, K1 + 13)
    np.testing.assert_allclose(
        np.linalg.norm(f[:, :3], axis=1), np.linalg.norm(ibs.points - scene.palm_centre, axis=1), atol=1e-5
    )
    assert np.linalg.norm(f[:, :3], axis=1).max() < 0.18 + 0.02
    np.testing.assert_allclose(f[:, 6 : 6 + K1].sum(1), 1.0)
    np.testing.assert_allclose(np.linalg.norm(f[:, K1 + 7 : K1 + 10], axis=1), 1.0, atol=1e-5)
    assert set(np.unique(f[:, 5])) <= {0.0, 1.0}
    near, inner, coll = ibs_contacts(ibs, comp, side, scene.scene_is_object, K1, scene_normals=scene.scene_normals)
    manual = np.bincount(
        comp[ibs.hand_index][(ibs.d_scene < 0.005) & scene.scene_is_object[ibs.scene_index]], minlength=K1
    )
    np.testing.assert_array_equal(near, manual)
    assert (inner <= near).all() and coll.dtype == bool and coll.shape == (K1,)


def test_a_hand_pushed_into_the_object_collides(kins, ycb):
    """Fingers inside the object: near-contact IBS points inside it, so the component is flagged as colliding."""
    kin = kins["allegro"]
    scene = make_static_scene(kin, ycb.get("004_sugar_box"), distance=0.02, elevation_deg=30, seed=0)
    ibs = _sample(scene)
    comp, side = kin.surface_component.numpy(), kin.surface_side.numpy()
    _, _, coll = ibs_contacts(ibs, comp, side, scene.scene_is_object, 5, scene_normals=scene.scene_normals)
    assert coll.any()
    far = make_static_scene(kin, ycb.get("004_sugar_box"), distance=0.15, elevation_deg=30, seed=0)
    _, _, coll_far = ibs_contacts(_sample(far), comp, side, far.scene_is_object, 5, scene_normals=far.scene_normals)
    assert not coll_far.any()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"radius": 0.0}, "radius"),
        ({"v": 0}, "v must"),
        ({"threshold": -1.0}, "threshold"),
        ({"num_points": 0}, "num_points"),
        ({"coarsest_stride": 3}, "power of 2"),
        ({"prune_eps": -0.1}, "prune_eps"),
        ({"prune_slack": -1.0}, "prune_slack"),
        ({"backend": "faiss"}, "backend must be one of"),
    ],
)
def test_config_errors_name_the_field(kwargs, message):
    with pytest.raises(ValueError, match=message):
        IBSConfig(**kwargs)


def test_bad_inputs_raise_clear_errors():
    s = IBSSampler()
    pts = np.zeros((10, 3))
    with pytest.raises(ValueError, match=r"hand_points must be an \(N, 3\)"):
        s.sample(np.zeros(3), np.zeros((10, 2)), pts)
    bad = pts.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="scene_points has non-finite"):
        s.sample(np.zeros(3), pts, bad)
    with pytest.raises(ValueError, match="normals must have the points' shape"):
        s.sample(np.zeros(3), pts, pts, scene_normals=np.zeros((4, 3)))
    with pytest.raises(ValueError, match="centre must be a finite"):
        s.sample(np.array([np.inf, 0, 0]), pts, pts)

"""The compiled IBS kernels (crossgrasp.geometry.ibs_kernels): exact nearest neighbours, refits, refinement, backends."""

from __future__ import annotations

import math

import numpy as np
import pytest

from crossgrasp.geometry import ibs_kernels as kern
from crossgrasp.geometry.ibs import IBSConfig, IBSSampler, ibs_dense_reference


def _brute(x: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    d = np.linalg.norm(x[:, None] - pts[None], axis=-1)
    return d.min(1), d.argmin(1)


def _clouds():
    rng = np.random.default_rng(0)
    yield "blob", rng.normal(size=(3000, 3)) * 0.05
    g = np.linspace(-0.1, 0.1, 25)
    yield "plane", np.stack(np.meshgrid(g, g, [0.0], indexing="ij"), -1).reshape(-1, 3)  # flat boxes, many ties
    yield "duplicates", np.repeat(rng.normal(size=(40, 3)), 30, axis=0)  # 30 copies of each point
    yield "one point", np.array([[0.1, -0.2, 0.3]])


@pytest.mark.parametrize("leaf_size", [1, 4, 16])
def test_nearest_equals_brute_force(leaf_size):
    rng = np.random.default_rng(1)
    for name, pts in _clouds():
        tree = kern.build_tree(pts, leaf_size)
        assert sorted(tree[1]) == list(range(len(pts))), name  # a permutation of the rows
        np.testing.assert_array_equal(tree[0], pts[tree[1]])
        x = rng.normal(size=(500, 3)) * 0.1
        want_d, _ = _brute(x, pts)
        for hint in (None, rng.integers(len(pts), size=len(x)), np.full(len(x), -1)):
            d, i = kern.nearest(tree, x, hint)
            np.testing.assert_allclose(d, want_d, rtol=0, atol=1e-15, err_msg=name)
            np.testing.assert_allclose(np.linalg.norm(pts[tree[1][i]] - x, axis=1), want_d, atol=1e-15)


def test_tree_boxes_hold_their_points_and_depth_is_logarithmic():
    pts = np.random.default_rng(2).normal(size=(5000, 3))
    P, _, lo, hi, child, start, end = kern.build_tree(pts, 8)
    for node in range(len(child)):
        seg = P[start[node] : end[node]]
        np.testing.assert_array_equal(seg.min(0), lo[node])
        np.testing.assert_array_equal(seg.max(0), hi[node])
        if child[node] >= 0:
            c = child[node]
            assert start[c] == start[node] and end[c] == start[c + 1] and end[c + 1] == end[node]
    assert (end - start)[child < 0].max() <= 8
    depth = np.zeros(len(child), dtype=int)
    for node in range(len(child)):
        if child[node] >= 0:
            depth[child[node]] = depth[child[node] + 1] = depth[node] + 1
    assert depth.max() <= math.ceil(math.log2(5000 / 4)) + 1


def test_refit_stays_exact_after_the_points_move():
    rng = np.random.default_rng(3)
    pts = rng.normal(size=(4000, 3)) * 0.05
    tree = kern.build_tree(pts)
    c, s = math.cos(0.7), math.sin(0.7)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    moved = pts @ R.T + [0.1, 0.0, -0.2] + rng.normal(size=pts.shape) * 0.01  # rigid motion + jitter
    refit = kern.refit_tree(tree, moved)
    x = rng.normal(size=(400, 3)) * 0.1 + [0.1, 0.0, -0.2]
    d, _ = kern.nearest(refit, x)
    np.testing.assert_allclose(d, _brute(x, moved)[0], atol=1e-15)
    np.testing.assert_array_equal(refit[0], moved[refit[1]])
    assert kern.leaf_extent(refit) > kern.leaf_extent(tree)  # the jitter spread the leaves
    with pytest.raises(ValueError, match="refit_tree needs points of the tree's shape"):
        kern.refit_tree(tree, moved[:10])


def test_bad_inputs_raise_clear_errors():
    with pytest.raises(ValueError, match=r"non-empty \(N, 3\)"):
        kern.build_tree(np.zeros((0, 3)))
    with pytest.raises(ValueError, match="leaf_size"):
        kern.build_tree(np.zeros((4, 3)), 0)
    tree = kern.build_tree(np.zeros((4, 3)))
    with pytest.raises(ValueError, match="one index per query"):
        kern.nearest(tree, np.zeros((3, 3)), np.zeros(2, dtype=int))
    with pytest.raises(ValueError, match="hint indices"):
        kern.nearest(tree, np.zeros((1, 3)), np.array([4]))
    with pytest.raises(ValueError, match="int32 array"):
        kern.narrow_band(np.zeros(3), 0.01, 4, 0.01, 2, tree, tree, np.zeros(10, dtype=np.int32))
    with pytest.raises(ValueError, match="steps must be >= 0"):
        kern.refine(tree, tree, np.zeros((1, 3)), np.ones(1), np.zeros(1), np.ones(1), np.zeros(1), -1)


def _blob_and_table(seed: int = 0):
    rng = np.random.default_rng(seed)
    hand = rng.normal(size=(1500, 3)) * [0.02, 0.01, 0.005] + [0.0, 0.0, 0.05]
    g = np.linspace(-0.2, 0.2, 50)
    table = np.stack(np.meshgrid(g, g, [0.0], indexing="ij"), -1).reshape(-1, 3)
    table[:, :2] += rng.uniform(-1e-4, 1e-4, (len(table), 2))  # no exact ties between sites (refinement follows them)
    ball = rng.normal(size=(800, 3))
    ball = ball / np.linalg.norm(ball, axis=1, keepdims=True) * 0.03 + [0.06, 0.0, 0.03]
    return np.array([0.0, 0.0, 0.05]), hand, np.concatenate([table, ball])


@pytest.mark.parametrize("slack", [0.0, 0.25, 2.0])
def test_narrow_band_is_the_dense_grid_for_any_slack(slack):
    centre, hand, scene = _blob_and_table()
    cfg = IBSConfig(radius=0.12, v=12, num_points=10000, refine_steps=0, prune_slack=slack)
    fast = IBSSampler(cfg).sample(centre, hand, scene)
    dense = ibs_dense_reference(centre, hand, scene, cfg, brute_force=True)
    assert fast.count == dense.count > 100
    assert np.array_equal(np.unique(fast.points, axis=0), np.unique(dense.points, axis=0))
    # exact distances and sites: the same as brute force at every point
    np.testing.assert_allclose(fast.d_hand, _brute(fast.points, hand)[0], atol=1e-15)
    np.testing.assert_allclose(fast.d_scene, _brute(fast.points, scene)[0], atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(hand[fast.hand_index] - fast.points, axis=1), fast.d_hand, atol=1e-15)
    assert fast.evaluated < dense.evaluated


def test_refine_reports_exact_nearest_sites():
    """The far side is not searched again after a step (its site stays a nearest one); both sides are still exact."""
    centre, hand, scene = _blob_and_table(1)
    cfg = IBSConfig(radius=0.12, v=12, num_points=10000, refine_steps=2)
    ibs = IBSSampler(cfg).sample(centre, hand, scene)
    assert ibs.valid and ibs.count > 100
    np.testing.assert_allclose(ibs.d_hand, _brute(ibs.points, hand)[0], atol=1e-15)
    np.testing.assert_allclose(ibs.d_scene, _brute(ibs.points, scene)[0], atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(scene[ibs.scene_index] - ibs.points, axis=1), ibs.d_scene, atol=1e-15)
    assert np.median(np.abs(ibs.d_hand - ibs.d_scene)) < 1e-4


def test_backends_give_the_same_ibs():
    centre, hand, scene = _blob_and_table(2)
    normals = np.tile([0.0, 0.0, 1.0], (len(scene), 1))
    out = {}
    for backend in ("numba", "pykdtree"):
        cfg = IBSConfig(radius=0.12, v=12, num_points=2048, backend=backend)
        out[backend] = IBSSampler(cfg, seed=5).sample(centre, hand, scene, scene_normals=normals)
    a, b = out["numba"], out["pykdtree"]
    assert a.valid and a.count == b.count
    for field in ("points", "d_hand", "d_scene", "u_hand", "u_scene"):
        np.testing.assert_allclose(getattr(a, field), getattr(b, field), atol=1e-12, err_msg=field)
    np.testing.assert_array_equal(a.hand_index, b.hand_index)
    np.testing.assert_array_equal(a.scene_index, b.scene_index)


def test_sampler_refits_the_hand_tree_and_rebuilds_it_when_it_degrades():
    centre, hand, scene = _blob_and_table(3)
    cfg = IBSConfig(radius=0.12, v=12, num_points=10000)  # more than the IBS has: every point is kept
    sampler = IBSSampler(cfg)
    sampler.sample(centre, hand, scene)
    moved = hand + np.array([0.01, 0.0, 0.005])  # the same cloud, moved: refit
    a = sampler.sample(centre, moved, scene)
    assert sampler.hand_tree_builds == 1
    fresh = IBSSampler(cfg).sample(centre, moved, scene)  # (its resampling draws differ: compare the sets)
    assert a.count == fresh.count
    np.testing.assert_array_equal(np.unique(a.points, axis=0), np.unique(fresh.points, axis=0))
    np.testing.assert_allclose(a.d_hand, _brute(a.points, moved)[0], atol=1e-15)
    shuffled = moved[np.random.default_rng(0).permutation(len(moved))]  # same shape, leaves scattered: rebuild
    b = sampler.sample(centre, shuffled, scene)
    assert sampler.hand_tree_builds == 2
    fresh = IBSSampler(cfg).sample(centre, shuffled, scene)
    np.testing.assert_array_equal(np.unique(b.points, axis=0), np.unique(fresh.points, axis=0))
    sampler.sample(centre, moved[:1000], scene)  # another size: rebuild
    assert sampler.hand_tree_builds == 3
    with pytest.raises(ValueError, match="rebuild_ratio"):
        IBSSampler(cfg, rebuild_ratio=1.0)

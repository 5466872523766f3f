"""The dense-grid IBS reference: every cell centre evaluated (slow; the tests check the sampler against it)."""

from __future__ import annotations

import numpy as np

from crossgrasp.geometry.ibs import _bisector_step, _check_cloud, _Cloud, _drop_inside, _evaluate, _resample
from crossgrasp.geometry.ibs_types import IBS, IBSConfig

__all__ = ["ibs_dense_reference"]


def ibs_dense_reference(
    centre: np.ndarray,
    hand_points: np.ndarray,
    scene_points: np.ndarray,
    config: IBSConfig | None = None,
    *,
    hand_normals: np.ndarray | None = None,
    scene_normals: np.ndarray | None = None,
    brute_force: bool = True,
    seed: int = 0,
) -> IBS:
    """The same IBS from every cell of the dense grid inside the sphere (no pruning), for tests and benchmarks.

    With `brute_force` the nearest neighbours come from exhaustive distance computation (chunked), otherwise from the
    same KD-trees as `IBSSampler`. The candidate set before refinement equals the narrow band's exactly.
    """
    cfg = config or IBSConfig()
    hand_points, hand_normals = _check_cloud("hand_points", hand_points, hand_normals)
    scene_points, scene_normals = _check_cloud("scene_points", scene_points, scene_normals)
    centre = np.asarray(centre, dtype=np.float64).reshape(3)
    hand, scene = _Cloud(hand_points, hand_normals), _Cloud(scene_points, scene_normals)
    if brute_force:
        hand.query = lambda x, eps=0.0, c=hand: _brute_nn(x, c.pts)  # type: ignore[method-assign]
        scene.query = lambda x, eps=0.0, c=scene: _brute_nn(x, c.pts)  # type: ignore[method-assign]
    r = np.arange(-cfg.v, cfg.v + 1)
    idx = np.stack(np.meshgrid(r, r, r, indexing="ij"), -1).reshape(-1, 3)
    idx = idx[np.linalg.norm(idx, axis=1) <= cfg.v]
    x, dh, ih, ds, is_ = _evaluate(centre, idx, cfg.spacing, hand, scene)
    c = np.abs(dh - ds) <= cfg.threshold * cfg.spacing
    cand = _drop_inside((x[c], dh[c], ih[c], ds[c], is_[c]), hand, scene, cfg)
    if cand is None:
        return IBS.empty(cfg.num_points, len(idx))
    x, dh, ih, ds, is_ = cand
    for _ in range(cfg.refine_steps):
        x = _bisector_step(x, hand.pts[ih], dh, scene.pts[is_], ds)
        dh, ih = hand.query(x)
        ds, is_ = scene.query(x)
    return _resample(x, dh, ih, ds, is_, hand, scene, cfg, np.random.default_rng(seed), len(idx))


def _brute_nn(x: np.ndarray, pts: np.ndarray, chunk: int = 512) -> tuple[np.ndarray, np.ndarray]:
    d = np.empty(len(x))
    i = np.empty(len(x), dtype=np.int64)
    p2 = np.einsum("ij,ij->i", pts, pts)
    for s in range(0, len(x), chunk):
        q = x[s : s + chunk]
        d2 = np.einsum("ij,ij->i", q, q)[:, None] - 2 * q @ pts.T + p2[None]
        j = np.argmin(d2, axis=1)
        i[s : s + chunk] = j
        d[s : s + chunk] = np.linalg.norm(q - pts[j], axis=1)
    return d, i

"""Object and gripper contact maps (the paper's ablation of the IBS), in the IBS's data layout, in numpy.

- Object contact map (OCM): `num_points` points on the object's surface (its share of the scene cloud), each with its
  distance to the hand and the component and side of its nearest hand point.
- Gripper contact map (GCM): `num_points` points on the hand's surface, each with its distance to the scene and
  whether its nearest scene point is on the object.

Both come back as an `IBS` record, so `ibs_features` gives them the IBS's feature columns (xyz in the palm frame, d_s,
d_g, b_s, one-hot c_g, a_g, optionally the unit vectors) and the same network reads any of the three; a point's own
distance to the surface it lies on is 0.

Example:
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> hand, scene = rng.normal(size=(300, 3)), rng.normal(size=(500, 3)) + 3.0
    >>> cm = contact_map("object", hand, scene, np.ones(500, bool), 128, rng)
    >>> cm.points.shape, bool((cm.d_scene == 0).all())
    ((128, 3), True)
"""

from __future__ import annotations

import numpy as np
from pykdtree.kdtree import KDTree

from crossgrasp.geometry.ibs import IBS

__all__ = ["CONTACT_MAP_MODES", "contact_map"]

CONTACT_MAP_MODES = ("object", "gripper")


def _pick(n_avail: int, n: int, rng: np.random.Generator) -> np.ndarray:
    if n_avail >= n:
        return np.sort(rng.choice(n_avail, n, replace=False))
    return np.concatenate([np.arange(n_avail), rng.integers(n_avail, size=n - n_avail)])


def contact_map(
    mode: str,
    hand_points: np.ndarray,
    scene_points: np.ndarray,
    scene_is_object: np.ndarray,
    num_points: int,
    rng: np.random.Generator,
) -> IBS:
    """`num_points` contact-map points with their nearest sites on the other side; `valid` False when a side is empty.

    Args:
        mode: "object" (points on the object) or "gripper" (points on the hand).
        hand_points: (Nh, 3); scene_points: (Ns, 3); scene_is_object: (Ns,) bool.
        rng: picks the points (all of them, plus random repeats, when there are fewer than `num_points`).
    """
    if mode not in CONTACT_MAP_MODES:
        raise ValueError(f"contact map mode must be one of {CONTACT_MAP_MODES}, got {mode!r}")
    hand_points = np.asarray(hand_points, dtype=np.float64)
    scene_points = np.asarray(scene_points, dtype=np.float64)
    scene_is_object = np.asarray(scene_is_object, dtype=bool)
    obj_idx = np.flatnonzero(scene_is_object)
    if len(hand_points) == 0 or len(scene_points) == 0 or (mode == "object" and len(obj_idx) == 0):
        return IBS.empty(num_points)
    zeros3 = np.zeros((num_points, 3))
    if mode == "object":
        own = obj_idx[_pick(len(obj_idx), num_points, rng)]
        x = scene_points[own]
        d, near = KDTree(hand_points).query(x, k=1)
        d, near = d.astype(np.float64), near.astype(np.int64)
        u = (hand_points[near] - x) / np.maximum(d, 1e-12)[:, None]
        return IBS(x, d, np.zeros(num_points), near, own, u, zeros3, len(obj_idx), num_points, True)
    own = _pick(len(hand_points), num_points, rng)
    x = hand_points[own]
    d, near = KDTree(scene_points).query(x, k=1)
    d, near = d.astype(np.float64), near.astype(np.int64)
    u = (scene_points[near] - x) / np.maximum(d, 1e-12)[:, None]
    return IBS(x, np.zeros(num_points), d, own, near, zeros3, u, len(hand_points), num_points, True)

"""Per-point IBS features (the policy's input) and per-component contact counts, from a sampled `IBS`.

Columns of `ibs_features` (F = 3 + 3 + (K+1) + 1 [+ 6]): the point in the palm frame, d_s (distance to the scene),
d_g (to the hand), b_s (1 when the nearest scene point is the object), the one-hot component c_g of the nearest hand
point, its side a_g, and optionally the unit vectors toward the two nearest points.
"""

from __future__ import annotations

import numpy as np

from crossgrasp.geometry.ibs_types import IBS

__all__ = ["ibs_contacts", "ibs_feature_dim", "ibs_features"]


def ibs_feature_dim(num_components: int, unit_vectors: bool = False) -> int:
    """Channels per IBS point: xyz, d_s, d_g, b_s, one-hot c_g (K+1), a_g, and optionally the two unit vectors."""
    return 3 + 3 + num_components + 1 + (6 if unit_vectors else 0)


def ibs_features(
    ibs: IBS,
    palm_frame: np.ndarray,
    hand_component: np.ndarray,
    hand_side: np.ndarray,
    scene_is_object: np.ndarray,
    num_components: int,
    *,
    unit_vectors: bool = False,
) -> np.ndarray:
    """(n, F) per-point features of the paper, F = `ibs_feature_dim(num_components, unit_vectors)`.

    Columns: xyz in the palm frame (3; origin the palm centre, axes the hand's), d_s, d_g, b_s (the nearest scene point
    is on the object), one-hot c_g over the K+1 components of the nearest hand point, a_g (its rest-pose normal . d_up),
    then optionally the unit vectors toward the nearest hand and scene points, in the palm frame (6).
    All zeros when `ibs.valid` is False.

    Args:
        palm_frame: (4, 4) the palm frame in the points' frame.
        hand_component: (Nh,) component id of each hand point (0 = palm, k = finger k).
        hand_side: (Nh,) a_g of each hand point.
        scene_is_object: (Ns,) bool per scene point.
    """
    n = len(ibs.points)
    out = np.zeros((n, ibs_feature_dim(num_components, unit_vectors)), dtype=np.float32)
    if not ibs.valid:
        return out
    R, t = palm_frame[:3, :3], palm_frame[:3, 3]
    out[:, 0:3] = (ibs.points - t) @ R
    out[:, 3] = ibs.d_scene
    out[:, 4] = ibs.d_hand
    out[:, 5] = np.asarray(scene_is_object)[ibs.scene_index]
    comp = np.asarray(hand_component)[ibs.hand_index]
    out[np.arange(n), 6 + comp] = 1.0
    out[:, 6 + num_components] = np.asarray(hand_side)[ibs.hand_index]
    if unit_vectors:
        c = 7 + num_components
        out[:, c : c + 3] = ibs.u_hand @ R
        out[:, c + 3 : c + 6] = ibs.u_scene @ R
    return out


def ibs_contacts(
    ibs: IBS,
    hand_component: np.ndarray,
    hand_side: np.ndarray,
    scene_is_object: np.ndarray,
    num_components: int,
    *,
    scene_normals: np.ndarray | None = None,
    near_distance: float = 0.005,
    min_inside: int = 3,
    inside_cos: float = 0.5,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-component near-contact, inner near-contact counts (K+1,) and collision flags (K+1,) of the reward.

    A near-contact is an IBS point closer than `near_distance` to the object (its nearest scene point is on the object),
    counted for the component of its nearest hand point; "inner" when that hand point's a_g > 0. A component collides
    when more than `min_inside` of its near-contacts are inside the object: the object's normal at the nearest object
    point . the unit vector toward it > `inside_cos` (needs `scene_normals`; without them no collision is reported).
    Counted over the resampled points, as the predecessor did.
    """
    K1 = num_components
    zeros = np.zeros(K1, dtype=np.int64)
    if not ibs.valid:
        return zeros, zeros.copy(), np.zeros(K1, dtype=bool)
    on_obj = np.asarray(scene_is_object, dtype=bool)[ibs.scene_index]
    near = on_obj & (ibs.d_scene < near_distance)
    comp = np.asarray(hand_component)[ibs.hand_index]
    inner = near & (np.asarray(hand_side)[ibs.hand_index] > 0)
    n_near = np.bincount(comp[near], minlength=K1)
    n_inner = np.bincount(comp[inner], minlength=K1)
    if scene_normals is None:
        return n_near, n_inner, np.zeros(K1, dtype=bool)
    cos = np.einsum("ij,ij->i", np.asarray(scene_normals)[ibs.scene_index], ibs.u_scene)
    n_inside = np.bincount(comp[near & (cos > inside_cos)], minlength=K1)
    return n_near, n_inner, n_inside > min_inside

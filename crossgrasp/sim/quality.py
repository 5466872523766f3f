"""Grasp quality of the hand as PyBullet holds it: the generalized Q1 of its contact candidates on the exact mesh."""

from __future__ import annotations

import numpy as np

from crossgrasp.geometry.q1 import generalized_q1
from crossgrasp.geometry.rotations import quat_to_matrix

__all__ = ["closed_hand_q1"]


def closed_hand_q1(world, kin, query) -> float:
    """Generalized Q1 of the hand in `world` (a `GraspWorld`) around its object.

    Args:
        world: the `GraspWorld`, after `close_hand` (the paper measures Q1 on the closed hand, before the lift).
        kin: the hand's `HandKinematics`; its `contact_index` points (inner-side surface samples) are the candidate
            contacts, and their signed distances to the exact object mesh weigh them (crossgrasp.geometry.q1).
        query: the object's `MeshQuery` (its mesh frame).
    """
    T = world.hand.link_poses(kin.link_names)
    idx = kin.contact_index.numpy()
    Tp = T[kin.surface_link.numpy()[idx]]
    local_pts = kin.surface_local.numpy()[idx].astype(np.float64)
    pts = np.einsum("nij,nj->ni", Tp[:, :3, :3], local_pts) + Tp[:, :3, 3]
    obj_pos, obj_quat = world.object_pose()
    local = (pts - obj_pos) @ quat_to_matrix(obj_quat)
    d = query.signed_distance(local)
    _, normals = query.closest(local)
    return float(generalized_q1(local, -normals, d))

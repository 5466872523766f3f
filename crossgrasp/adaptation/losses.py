"""The adapter's self-supervised losses (paper section 4): L = L_point + w L_self, w = 1.

Per sample (j the joint angles, p the current finger key points, dp the requested displacements, dj the adapter's
output):

    L_point = 1/2 sum over the 2K finger key points |FK(j + dj) - p - dp|^2        (m^2; differentiable FK, float32)
    L_self  = kin.self_collision(j + dj)                                            (m; summed penetration depth)

Example:
    >>> from crossgrasp.adaptation.requests import FingerKeyPoints, sample_requests
    >>> from crossgrasp.hands import HandKinematics, load_hand
    >>> kin = HandKinematics(load_hand("allegro"), num_surface_points=500)
    >>> fk = FingerKeyPoints(kin)
    >>> req = sample_requests(kin, 8, torch.Generator().manual_seed(0), reachable_fraction=1.0, fk=fk)
    >>> float(point_loss(fk, req, req.dq_true)) < 1e-10  # the exact joint change has no miss
    True
"""

from __future__ import annotations

import torch

from crossgrasp.adaptation.requests import FingerKeyPoints, Requests
from crossgrasp.hands.kinematics import HandKinematics

__all__ = ["point_error", "point_loss", "self_collision_loss"]


def point_error(fk: FingerKeyPoints, req: Requests, dq: torch.Tensor) -> torch.Tensor:
    """(B, 2K, 3) FK(j + dq) - p - dp, the per key point miss of a joint change `dq` (B, C)."""
    B = len(req)
    target = req.key_points[:, 1:] + req.displacement.reshape(B, -1, 3)
    return fk(req.qpos + dq) - target


def point_loss(
    fk: FingerKeyPoints,
    req: Requests,
    dq: torch.Tensor,
    *,
    policy_weight: float = 1.0,
    miss: torch.Tensor | None = None,
) -> torch.Tensor:
    """L_point averaged over the batch, a policy-like (unreachable) request's term weighted by `policy_weight`.

    Args:
        fk: the hand's `FingerKeyPoints`.
        req: the requests (B samples).
        dq: (B, C) joint changes.
        policy_weight: the weight of a sample with `req.reachable` False (a reachable one's is 1).
        miss: `point_error(fk, req, dq)` if already computed (saves an FK).

    Returns:
        A scalar in m^2.
    """
    miss = point_error(fk, req, dq) if miss is None else miss
    per_sample = 0.5 * miss.square().sum((1, 2))
    if policy_weight != 1.0:
        per_sample = per_sample * torch.where(req.reachable, 1.0, policy_weight)
    return per_sample.mean()


def self_collision_loss(kin: HandKinematics, qpos: torch.Tensor, dq: torch.Tensor) -> torch.Tensor:
    """L_self(j + dq) averaged over the batch (m): `kin.self_collision` of the (B, C) poses after the step."""
    return kin.self_collision(qpos + dq).mean()

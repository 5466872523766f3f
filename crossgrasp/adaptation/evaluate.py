"""Held-out evaluation of an adapter: key point residual and self-collision rate at the policy's per-step scale.

Requests are reachable by construction (dp = FK(j + dj_true) - FK(j), dj_true ~ U[-0.025, 0.025] rad per joint, the
env's per-step bound; a few mm per key point) from start poses j drawn uniformly inside the limits and kept only when
they are free of self-collision (a start that already penetrates says nothing about the adapter).

Example:
    >>> from crossgrasp.hands import HandKinematics, JacobianAdapter, load_hand
    >>> kin = HandKinematics(load_hand("allegro"), num_surface_points=500)
    >>> r = evaluate_adapter(kin, JacobianAdapter(kin), samples=64)
    >>> r["median_residual"] < 0.2
    True
"""

from __future__ import annotations

import torch
from torch import nn

from crossgrasp.adaptation.train import FingerKeyPoints, sample_requests
from crossgrasp.hands import HandKinematics

__all__ = ["collision_free_poses", "evaluate_adapter"]


@torch.no_grad()
def collision_free_poses(
    kin: HandKinematics, n: int, generator: torch.Generator, threshold: float = 1e-4, max_rounds: int = 50
) -> torch.Tensor:
    """(n, C) poses uniform inside the limits with L_self <= threshold (m)."""
    kept: list[torch.Tensor] = []
    total = 0
    for _ in range(max_rounds):
        q = kin.random_pose(max(2 * n, 64), generator)
        q = q[kin.self_collision(q) <= threshold]
        kept.append(q)
        total += len(q)
        if total >= n:
            return torch.cat(kept)[:n]
    raise RuntimeError(
        f"found only {total} self-collision-free poses of {kin.spec.name} in {max_rounds} rounds: check its "
        "joint limits and collision meshes (crossgrasp hands check)"
    )


@torch.no_grad()
def evaluate_adapter(
    kin: HandKinematics, adapter: nn.Module, *, samples: int = 2048, seed: int = 12345, threshold: float = 1e-4
) -> dict:
    """Median and 90th-percentile residual |FK(j + dq) - FK(j) - dp| / |dp| (over all 2K key points of a sample),
    and the fraction of samples with L_self > `threshold` (m) after the step (the starts have none)."""
    gen = torch.Generator().manual_seed(seed)
    q0 = collision_free_poses(kin, samples, gen, threshold)
    fk = FingerKeyPoints(kin)
    req = sample_requests(kin, samples, gen, reachable_fraction=1.0, scale="full", qpos=q0, fk=fk)
    dq = adapter(req.qpos, req.key_points, req.displacement).to(kin.lower.dtype)
    q1 = torch.minimum(torch.maximum(req.qpos + dq, kin.lower), kin.upper)
    want = req.displacement.reshape(samples, -1, 3)
    miss = fk(q1) - req.key_points[:, 1:] - want
    residual = miss.norm(dim=(1, 2)) / want.norm(dim=(1, 2)).clamp_min(1e-9)
    after = kin.self_collision(q1) > threshold
    return {
        "samples": samples,
        "median_residual": float(residual.median()),
        "p90_residual": float(residual.quantile(0.9)),
        "median_request_mm": float(want.norm(dim=-1).median() * 1e3),
        "self_collision_rate": float(after.float().mean()),
    }

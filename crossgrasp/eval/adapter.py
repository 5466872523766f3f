"""Held-out evaluation of an adapter: key point residual and self-collision rate at the policy's per-step scale.

Held-out requests (`held_out_requests`) are reachable by construction, dp = FK(j + dj_true) - FK(j) with dj_true ~
U[-0.025, 0.025] rad per joint (the env's per-step bound; a few mm per key point, j + dj_true clipped to the limits),
and both ends of the exact motion are free of self-collision (L_self <= 1e-4 m):

- the start j, drawn uniformly inside the limits and kept only when free: a start that already penetrates says
  nothing about the adapter;
- the target j + dj_true, kept only when free too: where the requested motion itself penetrates (2-7 % of free
  starts on the shipped hands, measured with `benchmarks/bench_adaptation.py`), an adapter that tracks the request
  exactly self-collides, so the rate would measure the request distribution, not the adapter. Such *contact
  requests* are measured separately (`crossgrasp.adaptation.contacts`, the benchmark's "contact" set).

The self-collision rate is therefore the fraction of steps that penetrate although an exact, collision-free answer
exists (the zero action's is 0 and so is dj_true's).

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

from crossgrasp.adaptation.contacts import COLLISION_THRESHOLD
from crossgrasp.adaptation.losses import point_error
from crossgrasp.adaptation.requests import FingerKeyPoints, Requests, sample_requests
from crossgrasp.hands import HandKinematics
from crossgrasp.layout import ACTION_LAYOUT

__all__ = ["collision_free_poses", "evaluate_adapter", "held_out_requests"]


@torch.no_grad()
def collision_free_poses(
    kin: HandKinematics,
    n: int,
    generator: torch.Generator,
    threshold: float = COLLISION_THRESHOLD,
    max_rounds: int = 50,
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
def held_out_requests(
    kin: HandKinematics,
    n: int,
    generator: torch.Generator,
    *,
    threshold: float = COLLISION_THRESHOLD,
    max_joint: float = ACTION_LAYOUT.max_joint,
    fk: FingerKeyPoints | None = None,
    max_rounds: int = 50,
) -> tuple[Requests, float]:
    """`n` full-size reachable requests whose start j and exact target j + dj_true both have L_self <= threshold.

    Args:
        kin: the hand.
        n: requests wanted.
        generator: the torch generator every draw uses.
        threshold: the self-collision threshold (m of summed penetration depth).
        max_joint: the bound on dj_true per joint (rad).
        fk: a `FingerKeyPoints(kin)` to reuse.
        max_rounds: rounds of candidates (n each) before giving up.

    Returns:
        The requests, and the fraction of candidates from free starts whose target was free too.

    Raises:
        RuntimeError: if `max_rounds` rounds did not find `n` such requests.
    """
    fk = fk or FingerKeyPoints(kin)
    kept: list[Requests] = []
    found = tried = 0
    for _ in range(max_rounds):
        m = max(n - found, 64) + 8
        q0 = collision_free_poses(kin, m, generator, threshold)
        req = sample_requests(
            kin, m, generator, reachable_fraction=1.0, max_joint=max_joint, scale="full", qpos=q0, fk=fk
        )
        free = kin.self_collision(req.qpos + req.dq_true) <= threshold
        kept.append(req.select(free))
        found += int(free.sum())
        tried += m
        if found >= n:
            return Requests.cat(kept).head(n), found / tried
    raise RuntimeError(
        f"found only {found} of {n} requests of {kin.spec.name} with a collision-free start and target in "
        f"{tried} candidates: check its joint limits and collision meshes (crossgrasp hands check)"
    )


@torch.no_grad()
def evaluate_adapter(
    kin: HandKinematics,
    adapter: nn.Module,
    *,
    samples: int = 2048,
    seed: int = 12345,
    threshold: float = COLLISION_THRESHOLD,
) -> dict:
    """Residuals and self-collision rate of `adapter` on `samples` held-out requests (module docstring).

    Args:
        kin: the hand.
        adapter: any adapter module, `adapter(qpos, key_points, displacement) -> dq`.
        samples: held-out requests.
        seed: their generator's seed.
        threshold: the self-collision threshold (m).

    Returns:
        samples; median_residual and p90_residual: |FK(j + dq) - FK(j) - dp| / |dp| over all 2K key points of a sample
        (the zero action's is 1, dj_true's 0); median_request_mm: the median key point request; self_collision_rate:
        the fraction of samples with L_self(j + dq) > threshold after the step; target_free_fraction: the fraction of
        candidate requests (from free starts) whose exact target was free too.
    """
    gen = torch.Generator().manual_seed(seed)
    fk = FingerKeyPoints(kin)
    req, target_free = held_out_requests(kin, samples, gen, threshold=threshold, fk=fk)
    dq = adapter(req.qpos, req.key_points, req.displacement).to(kin.lower.dtype)
    dq = torch.minimum(torch.maximum(req.qpos + dq, kin.lower), kin.upper) - req.qpos
    want = req.displacement.reshape(samples, -1, 3)
    residual = point_error(fk, req, dq).norm(dim=(1, 2)) / want.norm(dim=(1, 2)).clamp_min(1e-9)
    after = kin.self_collision(req.qpos + dq) > threshold
    return {
        "samples": samples,
        "median_residual": float(residual.median()),
        "p90_residual": float(residual.quantile(0.9)),
        "median_request_mm": float(want.norm(dim=-1).median() * 1e3),
        "self_collision_rate": float(after.float().mean()),
        "target_free_fraction": target_free,
    }

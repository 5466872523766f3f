"""`OptimisationIK`: optimisation-based adapters, OB-IK and OB-IK+SC of the paper's Table 2.

After Qin et al. 2022 ("From one hand to multiple hands"), whose retargeting solves, per frame, a small optimisation
over the joint angles with the previous frame as the start. Here, per call and per sample, the joint change dq is
optimised from dq = 0 to minimise the adapter objective of `crossgrasp.adaptation.losses`:

    OB-IK:     1/2 sum over the 2K finger key points |FK(j + dq) - FK(j) - dp|^2
    OB-IK+SC:  the same + w * kin.self_collision(j + dq)           (w = 0.01 by default, see below)

by Adam with a fixed iteration count and a learning rate decayed linearly to 0 (so the last steps settle rather than
oscillate), projecting dq after every step onto the box [-m, m] (m = 0.025 rad, the per-step joint bound) intersected
with the joint limits. Adam's per-coordinate scaling treats the samples of a batch independently, so a batched call
gives each sample the result it would get alone.

Defaults (measured): 50 iterations, lr 0.005 rad (on Shadow, reachable requests: median residual 0.14 after 20
iterations, 0.035 after 50, 0.007 after 100; lr 0.0025 / 0.01 give 0.058 / 0.027 at 50). Self-collision weight
w = 0.01: the penetration gradient is ~1000x the key point one, and at w = 1 (the learned adapter's weight) its
spikes inflate Adam's second moments so that the key point error barely falls afterwards: on contact requests (the
exact change penetrates) w = 1 left a median miss of 0.59-0.88 x the zero action's, w = 0.01 0.16-0.18, both
ending collision-free (Allegro, Shadow; 32 requests each). At batch 1 on one thread a call
costs one FK forward + backward per iteration for OB-IK and additionally one `self_collision` forward + backward for
OB-IK+SC; the measured times per hand are in `benchmarks/results/adaptation.json` (tens of ms for OB-IK, a few
hundred for OB-IK+SC, against about 0.2 ms for the learned adapter; the paper reports 6.0 / 182.7 / 0.4 ms).

Example:
    >>> import torch
    >>> from crossgrasp.hands import HandKinematics, load_hand
    >>> kin = HandKinematics(load_hand("allegro"), num_surface_points=500)
    >>> ik = OptimisationIK(kin, iterations=10)
    >>> q = kin.rest_pose().unsqueeze(0)
    >>> dq = ik(q, kin.key_points(q), torch.full((1, 4, 2, 3), 0.001))
    >>> dq.shape, bool(dq.abs().max() <= 0.025)
    (torch.Size([1, 16]), True)
"""

from __future__ import annotations

import torch
from torch import nn

from crossgrasp.adaptation.learned import check_adapter_inputs
from crossgrasp.adaptation.requests import FingerKeyPoints
from crossgrasp.hands.kinematics import HandKinematics
from crossgrasp.layout import ACTION_LAYOUT

__all__ = ["OptimisationIK"]


class OptimisationIK(nn.Module):
    """Per-call optimisation of the joint change: OB-IK (key points only) or OB-IK+SC (plus self-collision).

    Args:
        kin: the hand's kinematics (its dtype is used for the optimisation).
        self_collision: add w * `kin.self_collision(j + dq)` to the objective (OB-IK+SC).
        iterations: Adam steps per call (fixed).
        lr: Adam's initial learning rate (rad), decayed linearly to 0 over the iterations.
        max_joint: m, the per-step bound on each joint change (rad).
        self_collision_weight: w.

    Shapes: qpos (B, C); key_points (B, 2K+1, 3) (accepted for the interface and checked for shape and finiteness:
    the start key points are recomputed from qpos, as `JacobianAdapter` does); displacement (B, K, 2, 3), metres;
    -> dq (B, C), detached (the optimisation is not differentiated through). Unbatched inputs are treated as B = 1.

    Example:
        >>> import torch
        >>> from crossgrasp.hands import HandKinematics, load_hand
        >>> kin = HandKinematics(load_hand("shadow"), num_surface_points=500)
        >>> ik = OptimisationIK(kin, self_collision=True, iterations=5)
        >>> q = kin.rest_pose().unsqueeze(0)
        >>> ik(q, kin.key_points(q), torch.zeros(1, 5, 2, 3)).abs().max().item()
        0.0
    """

    needs_autograd = True  # it runs Adam inside forward: not callable under torch.inference_mode (AdapterTransform)

    def __init__(
        self,
        kin: HandKinematics,
        *,
        self_collision: bool = False,
        iterations: int = 50,
        lr: float = 0.005,
        max_joint: float = ACTION_LAYOUT.max_joint,
        self_collision_weight: float = 0.01,
    ) -> None:
        super().__init__()
        if int(iterations) != iterations or iterations < 1:
            raise ValueError(f"iterations must be a positive integer, got {iterations}")
        if not lr > 0:
            raise ValueError(f"lr must be > 0 (radians), got {lr}")
        if not max_joint > 0:
            raise ValueError(f"max_joint must be > 0 (radians), got {max_joint}")
        if not self_collision_weight >= 0:
            raise ValueError(f"self_collision_weight must be >= 0, got {self_collision_weight}")
        self.fk = FingerKeyPoints(kin)  # holds `kin`
        self.self_collision = bool(self_collision)
        self.iterations = int(iterations)
        self.lr = float(lr)
        self.max_joint = float(max_joint)
        self.self_collision_weight = float(self_collision_weight)

    @property
    def kin(self) -> HandKinematics:
        """The hand's kinematics."""
        return self.fk.kin

    def forward(self, qpos: torch.Tensor, key_points: torch.Tensor, displacement: torch.Tensor) -> torch.Tensor:
        """(B, C) joints, (B, 2K+1, 3) key points, (B, K, 2, 3) displacements -> (B, C) joint change."""
        if torch.is_inference_mode_enabled():
            raise RuntimeError(
                "OptimisationIK optimises dq with autograd inside forward: call it outside torch.inference_mode "
                "(torch.no_grad is fine)"
            )
        kin = self.kin
        C, K = kin.spec.dof, kin.spec.num_fingers
        qpos, key_points, displacement = check_adapter_inputs(qpos, key_points, displacement, C, K)
        B, dtype, m = qpos.shape[0], kin.lower.dtype, self.max_joint
        q0 = qpos.detach().to(dtype)
        lo = (kin.lower - q0).clamp(-m, m)
        hi = (kin.upper - q0).clamp(-m, m)
        with torch.enable_grad():
            with torch.no_grad():
                target = self.fk(q0) + displacement.detach().to(dtype).reshape(B, 2 * K, 3)
            dq = torch.zeros_like(q0).clamp_(lo, hi).requires_grad_(True)  # 0, or into the limits from outside
            opt = torch.optim.Adam([dq], lr=self.lr)
            for it in range(self.iterations):
                opt.param_groups[0]["lr"] = self.lr * (1 - it / self.iterations)
                q = q0 + dq
                loss = 0.5 * (self.fk(q) - target).square().sum()  # summed over the batch: samples stay independent
                if self.self_collision and self.self_collision_weight > 0:
                    loss = loss + self.self_collision_weight * kin.self_collision(q).sum()
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                with torch.no_grad():
                    dq.copy_(torch.minimum(torch.maximum(dq, lo), hi))
        return dq.detach().to(qpos.dtype)

    def extra_repr(self) -> str:
        return (
            f"hand={self.kin.spec.name}, self_collision={self.self_collision}, iterations={self.iterations}, "
            f"lr={self.lr}, max_joint={self.max_joint}, self_collision_weight={self.self_collision_weight}"
        )

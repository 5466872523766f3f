"""Key point IK of one hand: a weighted rigid fit (Kabsch) and Levenberg-Marquardt over base pose and joints.

`fit_key_points` solves, batched, for the base pose (translation, rotation) and the actuated joints that put a hand's
key points (`HandKinematics.key_points`: p_0, then per finger the middle phalanx and the fingertip) on given targets,
minimising sum_i w_i |T x_i(q) - y_i|^2. The key points' joint Jacobian is `KeyPointJacobian`'s (analytic, one FK
pass); the base's is that of a translation and of a rotation about the world axes applied on the left. A hand's own
key points from a random pose are recovered to well under a millimetre in ~30 iterations from the rest pose
(tests/test_mapping.py); the grasp mapper (`crossgrasp.demos.mapping`) uses it as its first phase. Pure torch.

Example:
    >>> import torch
    >>> from crossgrasp.hands import HandKinematics, KeyPointJacobian, load_hand
    >>> kin = HandKinematics(load_hand("allegro"), num_surface_points=256)
    >>> targets = kin.key_points(kin.rest_pose()[None] + 0.1) + torch.tensor([0.01, 0.0, 0.0])
    >>> rest, w = kin.rest_pose()[None], torch.ones(9)
    >>> T, q = fit_key_points(KeyPointJacobian(kin), targets, w, fit_rigid(kin.key_points(rest), targets, w), rest,
    ...                       iterations=30)
    >>> fitted = torch.einsum("bij,bpj->bpi", T[:, :3, :3], kin.key_points(q)) + T[:, None, :3, 3]
    >>> bool((fitted - targets).norm(dim=-1).max() < 1e-3)
    True
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from crossgrasp.demos.synthesis import rotvec_matrix
from crossgrasp.hands import KeyPointJacobian

__all__ = ["fit_key_points", "fit_rigid"]


def fit_rigid(x: torch.Tensor, y: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """(B, P, 3) points x, (B, P, 3) targets y, (P,) weights -> (B, 4, 4) the rigid T minimising sum w |T x - y|^2."""
    w = (weights / weights.sum()).to(x)[None, :, None]
    cx, cy = (w * x).sum(1), (w * y).sum(1)
    H = ((x - cx[:, None]) * w).transpose(1, 2) @ (y - cy[:, None])  # (B, 3, 3)
    U, _, Vh = torch.linalg.svd(H)
    V = Vh.transpose(1, 2)
    d = torch.sign(torch.linalg.det(V @ U.transpose(1, 2)))
    D = torch.diag_embed(torch.stack([torch.ones_like(d), torch.ones_like(d), torch.where(d == 0, 1.0, d)], -1))
    R = V @ D @ U.transpose(1, 2)
    T = torch.eye(4, dtype=x.dtype).repeat(len(x), 1, 1)
    T[:, :3, :3] = R
    T[:, :3, 3] = cy - (R @ cx[..., None])[..., 0]
    return T


def fit_key_points(
    jac: KeyPointJacobian,
    targets: torch.Tensor,
    weights: torch.Tensor,
    T0: torch.Tensor,
    q0: torch.Tensor,
    *,
    iterations: int,
    clamp: Callable[[torch.Tensor], torch.Tensor] | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Levenberg-Marquardt on the weighted key point error: (B, 4, 4) base poses and (B, C) joints.

    Per iteration and problem: the damped normal equations (Marquardt's scaling by the diagonal; the damping divided
    by 3 after a step that lowers the error and multiplied by 4 after one that does not, which is then not taken),
    solved in float64.

    Args:
        jac: the hand's `KeyPointJacobian` (its `kin` gives the key points).
        targets: (B, 2K + 1, 3) key point targets, in the frame the poses live in.
        weights: (2K + 1,) per key point weights.
        T0: (B, 4, 4) start poses of the hand frame; q0: (B, C) start joints.
        iterations: iterations (0: the start is returned).
        clamp: applied to the joints after every step (default: the joint limits).
    """
    kin = jac.kin
    dt = kin.lower.dtype
    if clamp is None:

        def clamp(q: torch.Tensor) -> torch.Tensor:
            return torch.minimum(torch.maximum(q, kin.lower), kin.upper)

    targets, T0 = targets.to(dt), T0.to(dt)
    B, P = targets.shape[:2]
    sw = weights.to(dt).sqrt()[None, :, None]
    R, t, q = T0[:, :3, :3].clone(), T0[:, :3, 3].clone(), clamp(q0.to(dt).clone())

    def residual(R, t, q):
        kp = torch.cat([q.new_zeros(len(q), 1, 3), jac.jacobian_and_points(q)[1]], 1)
        rotated = torch.einsum("bij,bpj->bpi", R, kp)
        return ((targets - rotated - t[:, None]) * sw), rotated

    with torch.no_grad():
        e, rotated = residual(R, t, q)
        cost = e.square().sum((1, 2))
        lam = torch.full((B,), 1e-3, dtype=torch.float64)
        eye3 = torch.eye(3, dtype=dt).expand(B, P, 3, 3)
        for _ in range(iterations):
            Jq = jac(q)  # (B, 2K, 3, C), hand frame
            Jq = torch.cat([torch.zeros_like(Jq[:, :1]), Jq], 1)
            x, y, z = rotated.unbind(-1)
            zero = torch.zeros_like(x)
            skew = torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], -1).reshape(B, P, 3, 3)
            J = torch.cat([eye3, -skew, torch.einsum("bij,bpjc->bpic", R, Jq)], -1) * sw[..., None]
            J = J.reshape(B, 3 * P, -1).double()
            A = J.transpose(1, 2) @ J
            g = (J.transpose(1, 2) @ e.reshape(B, -1, 1).double())[..., 0]
            diag = torch.diagonal(A, dim1=1, dim2=2).clamp_min(1e-9)
            step = torch.linalg.solve(A + torch.diag_embed(lam[:, None] * diag), g).to(dt)
            R_new = rotvec_matrix(step[:, 3:6]) @ R
            t_new, q_new = t + step[:, :3], clamp(q + step[:, 6:])
            e_new, rotated_new = residual(R_new, t_new, q_new)
            cost_new = e_new.square().sum((1, 2))
            better = cost_new < cost
            b3, b2 = better[:, None, None], better[:, None]
            R, t, q = torch.where(b3, R_new, R), torch.where(b2, t_new, t), torch.where(b2, q_new, q)
            e, rotated = torch.where(b3, e_new, e), torch.where(b3, rotated_new, rotated)
            cost = torch.where(better, cost_new, cost)
            lam = torch.where(better, lam / 3, lam * 4).clamp(1e-7, 1e7)
    T = torch.eye(4, dtype=dt).repeat(B, 1, 1)
    T[:, :3, :3], T[:, :3, 3] = R, t
    return T, q

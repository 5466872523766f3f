"""Key point Jacobians and the damped-least-squares adapter from key point displacements to joint changes.

`KeyPointJacobian` gives d p / d q for the 2K finger key points (middle phalanx and fingertip of every finger, in
`HandKinematics.key_points` order without p_0), in the hand frame, with respect to the *actuated* joints: the
geometric Jacobian over the full joint vector from pytorch_kinematics (one FK pass over the hand, or one
`SerialChain.jacobian` per key point), pushed through the coupling matrix (chain rule for coupled joints) and rotated
into the hand frame.

`JacobianAdapter` is the default adapter: it turns requested key point displacements into a joint change by damped least
squares, dq = J^T (J J^T + lambda^2 I)^-1 e. A learned adapter implements the same `forward` signature.

No PyBullet and no TorchRL here.
"""

from __future__ import annotations

import logging

import pytorch_kinematics as pk
import torch
from pytorch_kinematics import transforms as tf
from torch import nn

from crossgrasp.hands.kinematics import HandKinematics

__all__ = ["JacobianAdapter", "KeyPointJacobian", "check_adapter_inputs"]

logger = logging.getLogger(__name__)


class KeyPointJacobian(nn.Module):
    """Batched Jacobian of the 2K finger key points with respect to the actuated joints, in the hand frame.

    Two ways, the same numbers (to ~1e-16 in float64; the tests check both against autograd and finite differences):

    - ``method="tree"`` (default): one pytorch_kinematics FK pass over the whole hand
      (`Chain.forward_kinematics_tensor`) and the geometric Jacobian of every key point at once, z_j x (p_i - o_j) for
      the movable joints j above key point i (z_j, o_j: joint axis and origin from FK). One FK instead of 2K: ~10x
      faster than "serial" at B = 1, ~5x at 256.
    - ``method="serial"``: one `pk.SerialChain` per key point (root link -> key point link) and
      `SerialChain.jacobian(th, locations=offset)`, whose columns (the chain's movable joints, root -> end) are
      scattered onto the full joint vector. The reference implementation.

    Either way the full-joint Jacobian is multiplied by `kin.coupling` (chain rule for coupled joints, which follow
    their drivers) and rotated from the root frame into the hand frame. Chains, index maps and masks are built once
    here. The computation uses `kin`'s dtype: inputs of another floating dtype are cast to it, and the output has
    `kin`'s dtype.

    Args:
        kin: the hand's kinematics (its `chain`, `coupling`, `kp_link`, `kp_offset` and `root_in_hand` are used).
        method: "tree" or "serial", see above.

    Shapes: q is (B, C) actuated joint angles in `spec.joint_names` order (a (C,) input is treated as B = 1); the output
    is (B, 2K, 3, C) with [b, i, :, c] = d p_i / d q_c (metres per radian) for finger key point i = 2 k + (0 middle,
    1 tip), i.e. `kin.key_points(q)[:, 1:]` differentiated.

    Example:
        >>> import torch
        >>> from crossgrasp.hands import HandKinematics, load_hand
        >>> kin = HandKinematics(load_hand("allegro"), num_surface_points=500)
        >>> jac = KeyPointJacobian(kin)
        >>> jac(kin.rest_pose()).shape  # (B, 2K, 3, C)
        torch.Size([1, 8, 3, 16])
    """

    METHODS = ("tree", "serial")

    def __init__(self, kin: HandKinematics, *, method: str = "tree") -> None:
        super().__init__()
        if method not in self.METHODS:
            raise ValueError(f"method must be one of {self.METHODS}, got {method!r}")
        self.kin = kin
        self.method = method
        dtype, device = kin.coupling.dtype, kin.coupling.device
        self._dtype, self._device = dtype, device
        chain = kin.chain
        root = chain._root.name
        full_index = {n: j for j, n in enumerate(kin.full_joint_names)}
        kp_links = [kin.link_names[i] for i in kin.kp_link.tolist()]

        # tree: per movable joint its frame, axis and type; per key point its frame; the (key point, joint above it)
        # pairs, and per pair its coupling row placed at its key point: J[b, n, :, :] = sum_p v_p[b] x W[n, p]
        names = list(chain.get_joint_parameter_names())
        if names != kin.full_joint_names:  # pragma: no cover - both come from the same chain
            raise RuntimeError("chain joint order differs from kin.full_joint_names")
        dof_frame = [0] * len(names)
        for fi, ji in enumerate(chain.joint_indices.tolist()):
            if ji >= 0:
                dof_frame[ji] = fi
        kp_frame = [chain.frame_to_idx[n] for n in kp_links]
        pair_kp, pair_joint = [], []
        for i, f in enumerate(kp_frame):
            above = set(chain.parents_indices[f].tolist())
            for j, fj in enumerate(dof_frame):
                if fj in above:
                    pair_kp.append(i)
                    pair_joint.append(j)
        revolute_type = pk.frame.Joint.TYPES.index("revolute")
        revolute = [chain.joint_type_indices[dof_frame[j]].item() == revolute_type for j in pair_joint]
        W = torch.zeros(len(kp_frame), len(pair_kp), kin.spec.dof, dtype=dtype)
        for p_i, (i, j) in enumerate(zip(pair_kp, pair_joint, strict=True)):
            W[i, p_i] = kin.coupling[j]
        self.register_buffer("_kp_frame", torch.tensor(kp_frame, dtype=torch.long), persistent=False)
        self.register_buffer("_frames", torch.tensor(kp_frame + dof_frame, dtype=torch.long), persistent=False)
        self.register_buffer("_dof_axis", chain.axes.detach().clone().to(dtype), persistent=False)
        self.register_buffer("_pair_kp", torch.tensor(pair_kp, dtype=torch.long), persistent=False)
        self.register_buffer("_pair_joint", torch.tensor(pair_joint, dtype=torch.long), persistent=False)
        self.register_buffer("_pair_revolute", torch.tensor(revolute).reshape(-1, 1, 1), persistent=False)
        self.register_buffer("_pair_weight", W.to(device), persistent=False)

        # serial: one chain per key point, its joints' columns in the full vector, and their rows of the coupling
        self._chains: list[pk.SerialChain] = []
        self._tools: list[tf.Transform3d] = []
        self._joint_index: list[torch.Tensor] = []
        if method == "serial":
            for k, (link, offset) in enumerate(zip(kp_links, kin.kp_offset, strict=True)):
                serial = pk.SerialChain(chain, end_frame_name=link, root_frame_name=root, dtype=dtype, device=device)
                serial_names = list(serial.get_joint_parameter_names())
                # `jacobian` orders its columns by the movable frames root -> end; the parameter names must agree
                order = [f.joint.name for f in serial._serial_frames if f.joint.joint_type != "fixed"]
                if serial_names != order:  # pragma: no cover - a pytorch_kinematics invariant
                    raise RuntimeError(f"serial chain to {link!r}: joints {serial_names} != Jacobian columns {order}")
                self._chains.append(serial)
                self._tools.append(tf.Transform3d(pos=offset.reshape(1, 3), dtype=dtype, device=device))
                idx = torch.tensor([full_index[n] for n in serial_names], dtype=torch.long, device=device)
                self._joint_index.append(idx)
                self.register_buffer(f"_coupling_{k}", kin.coupling[idx].clone(), persistent=False)  # (n_k, C)

        # FK's base frame (tree) and the root link frame (serial: SerialChain resets the root's own offset) in the hand
        # frame; both are rigid with the palm, so any q gives the same rotation
        zero = torch.zeros(1, kin.spec.dof, dtype=dtype, device=device)
        with torch.no_grad():
            T_root = kin.link_poses_full(kin.full_joints(zero), frame="root")[0, kin.link_names.index(root)]
        self.register_buffer("_rot_base", kin.root_in_hand[:3, :3].clone(), persistent=False)
        self.register_buffer("_rot_root_link", (kin.root_in_hand @ T_root)[:3, :3].clone(), persistent=False)
        self.to(device)

    @property
    def num_key_points(self) -> int:
        """2K, the number of finger key points."""
        return len(self._kp_frame)

    def _follow_device(self, device: torch.device) -> None:
        if device != self._device:
            for serial in self._chains:
                serial.to(dtype=self._dtype, device=device)
            self._tools = [t.to(device=device, dtype=self._dtype, copy=True) for t in self._tools]
            self._joint_index = [i.to(device) for i in self._joint_index]
            self._device = device

    def forward(self, q: torch.Tensor) -> torch.Tensor:
        """(B, C) actuated joint angles -> (B, 2K, 3, C) finger key point Jacobians in the hand frame."""
        return self.jacobian_and_points(q)[0]

    def jacobian_and_points(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, C) joints -> (B, 2K, 3, C) Jacobian and (B, 2K, 3) finger key points (`kin.key_points(q)[:, 1:]`).

        With method "tree" the key points come from the same FK pass as the Jacobian, at no extra cost.
        """
        q = q.unsqueeze(0) if q.dim() == 1 else q
        C = self.kin.spec.dof
        if q.dim() != 2 or q.shape[-1] != C:
            raise ValueError(f"q must have shape (B, {C}) or ({C},), got {tuple(q.shape)}")
        q = q.to(self._dtype)
        if self.method == "tree":
            return self._tree(self.kin.full_joints(q))
        return self._serial(self.kin.full_joints(q)), self.kin.key_points(q)[:, 1:]

    def _tree(self, q_full: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, J) full joints -> (B, 2K, 3, C) Jacobian and (B, 2K, 3) key points, both in the hand frame."""
        N = len(self._kp_frame)
        T = self.kin.chain.forward_kinematics_tensor(q_full)[self._frames]  # (N + J, B, 4, 4), base frame
        rot, pos = T[..., :3, :3], T[..., :3, 3]
        p = (rot[:N] * self.kin.kp_offset[:, None, None, :]).sum(-1) + pos[:N]  # (N, B, 3) key points
        z = (rot[N:] * self._dof_axis[:, None, None, :]).sum(-1)  # (J, B, 3) joint axes
        R, t = self._rot_base, self.kin.root_in_hand[:3, 3]
        p, o, z = p @ R.T + t, pos[N:] @ R.T + t, z @ R.T  # into the hand frame
        zp = z[self._pair_joint]  # (P, B, 3) per (key point, joint above it) pair
        lever = p[self._pair_kp] - o[self._pair_joint]  # (P, B, 3) from the joint origin to the key point
        cross = torch.stack(
            [
                zp[..., 1] * lever[..., 2] - zp[..., 2] * lever[..., 1],
                zp[..., 2] * lever[..., 0] - zp[..., 0] * lever[..., 2],
                zp[..., 0] * lever[..., 1] - zp[..., 1] * lever[..., 0],
            ],
            dim=-1,
        )
        v = torch.where(self._pair_revolute, cross, zp)  # (P, B, 3): revolute z x lever, prismatic z
        jac = torch.einsum("pbx,npc->bnxc", v, self._pair_weight)  # summed per key point, through the coupling
        return jac, p.transpose(0, 1)

    def _serial(self, q_full: torch.Tensor) -> torch.Tensor:
        self._follow_device(q_full.device)
        cols = []
        for k, (serial, tool, idx) in enumerate(zip(self._chains, self._tools, self._joint_index, strict=True)):
            J = serial.jacobian(q_full[:, idx], locations=tool)[:, :3]  # (B, 3, n_k), in the root link frame
            cols.append(J @ getattr(self, f"_coupling_{k}"))  # (B, 3, C)
        return self._rot_root_link @ torch.stack(cols, dim=1)

    def extra_repr(self) -> str:
        return (
            f"hand={self.kin.spec.name}, key_points={self.num_key_points}, C={self.kin.spec.dof}, method={self.method}"
        )


def _batched(name: str, x: torch.Tensor, shape: tuple[int, ...], pretty: str) -> torch.Tensor:
    if not torch.is_tensor(x):
        raise TypeError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
    x = x.unsqueeze(0) if x.dim() == len(shape) else x
    if x.dim() != len(shape) + 1 or tuple(x.shape[1:]) != shape:
        raise ValueError(f"{name} must have shape {pretty} (or without the batch dimension), got {tuple(x.shape)}")
    return x


def check_adapter_inputs(
    qpos: torch.Tensor,
    key_points: torch.Tensor,
    displacement: torch.Tensor,
    dof: int,
    num_fingers: int,
    *,
    finite: bool = True,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Validate (and batch) the adapter interface's inputs; returns them as (B, C), (B, 2K+1, 3), (B, K, 2, 3).

    Unbatched inputs (no leading B) are treated as B = 1. Raises `ValueError` naming the expected shape, or the input
    with NaN / inf values when `finite`.
    """
    C, K = dof, num_fingers
    qpos = _batched("qpos", qpos, (C,), f"(B, {C})")
    key_points = _batched("key_points", key_points, (2 * K + 1, 3), f"(B, {2 * K + 1}, 3)")
    displacement = _batched("displacement", displacement, (K, 2, 3), f"(B, {K}, 2, 3)")
    B = qpos.shape[0]
    if key_points.shape[0] != B or displacement.shape[0] != B:
        raise ValueError(
            f"batch sizes differ: qpos {tuple(qpos.shape)}, key_points {tuple(key_points.shape)}, "
            f"displacement {tuple(displacement.shape)}"
        )
    if finite:
        for name, x in (("qpos", qpos), ("key_points", key_points), ("displacement", displacement)):
            if not torch.isfinite(x).all():
                raise ValueError(f"{name} has non-finite values (NaN or inf)")
    return qpos, key_points, displacement


class JacobianAdapter(nn.Module):
    """Key point displacements -> joint change, by damped least squares on the key point Jacobian.

    With J (6K x C) the stacked Jacobian of the 2K finger key points and e (6K,) the requested displacements,
    one step is dq = J^T (J J^T + lambda^2 I)^-1 e (solved in the equivalent, smaller C x C or 6K x 6K form). With
    `iterations` > 1 the step is repeated: linearise at the new pose and solve for the remaining error to the same
    target, p(q) + e. After every step the total change is clipped to `max_step` per joint and the pose to the limits.

    Damping. J is in metres per radian, so lambda is in metres: directions whose singular value is well above lambda are
    followed fully, weaker ones are damped (a direction's step is at most |e| / (2 lambda) rad). The default 0.01 m was
    picked by measurement on every shipped hand (float64, 256 random poses at lower + (0.1..0.9) x range each):

    - reachable requests (e = p(q + dq_true) - p(q), dq_true ~ U[-0.03, 0.03] rad, |e| about 1-2 mm per point): one
      step leaves a median error ratio |p(q + dq) - p(q) - e| / |e| of 0.03-0.06 at lambda = 0.01 m, against 0.017-0.02
      at 0.003 m (the linearisation floor) and 0.11-0.22 at 0.03 m;
    - unreachable requests (every key point asked to move 1 cm in its own random direction): the residual ratio is
      lowest near lambda = 0.005-0.01 m (0.64-0.72), while the largest joint step is about 0.5-0.6 rad at 0.01 m against
      1.6-2 rad at 0.003 m and 4-6 rad at 0.001 m (which then overshoot the linearisation and end worse).

    So 0.01 m is the compromise: close to the floor on what the hand can do, bounded steps on what it cannot. More
    `iterations` recover accuracy on reachable targets (median 0.005-0.015 after 3 at 0.01 m); `max_step` bounds the
    step outright.

    Args:
        kin: the hand's kinematics.
        damping: lambda, metres.
        iterations: linearise-solve steps toward the same target (1 = plain DLS).
        max_step: if set, |dq| per joint is clipped to this (radians).
        clip_to_limits: keep q + dq inside [kin.lower, kin.upper], up to rounding (a qpos outside is pulled back in).

    Shapes: qpos (B, C); key_points (B, 2K+1, 3), the current key points in the hand frame with p_0 first (accepted
    for interface compatibility and only checked for shape and finiteness: this adapter recomputes them from qpos);
    displacement (B, K, 2, 3), the requested per-finger (middle, tip) displacements in the hand frame, metres;
    -> dq (B, C). Unbatched inputs (no B) are treated as B = 1 and the output is still (1, C).

    Example:
        >>> import torch
        >>> from crossgrasp.hands import HandKinematics, load_hand
        >>> kin = HandKinematics(load_hand("shadow"), num_surface_points=500)
        >>> adapter = JacobianAdapter(kin)
        >>> q = kin.rest_pose().unsqueeze(0)
        >>> dq = adapter(q, kin.key_points(q), torch.full((1, 5, 2, 3), 0.002))
        >>> dq.shape
        torch.Size([1, 18])
    """

    def __init__(
        self,
        kin: HandKinematics,
        *,
        damping: float = 0.01,
        iterations: int = 1,
        max_step: float | None = None,
        clip_to_limits: bool = True,
    ) -> None:
        super().__init__()
        if not damping >= 0:
            raise ValueError(f"damping must be >= 0 (metres), got {damping}")
        if int(iterations) != iterations or iterations < 1:
            raise ValueError(f"iterations must be a positive integer, got {iterations}")
        if max_step is not None and not max_step > 0:
            raise ValueError(f"max_step must be > 0 (radians) or None, got {max_step}")
        self.jacobian = KeyPointJacobian(kin)  # holds `kin` (a submodule once, not twice in the state dict)
        self.damping = float(damping)
        self.iterations = int(iterations)
        self.max_step = None if max_step is None else float(max_step)
        self.clip_to_limits = bool(clip_to_limits)

    @property
    def kin(self) -> HandKinematics:
        """The hand's kinematics."""
        return self.jacobian.kin

    def solve(self, J: torch.Tensor, e: torch.Tensor) -> torch.Tensor:
        """One damped least-squares solve: J (B, M, C), e (B, M) -> dq (B, C) = J^T (J J^T + lambda^2 I)^-1 e.

        Solved by Cholesky in whichever of the equivalent forms is smaller, (J^T J + lambda^2 I)^-1 J^T e (C x C) or
        the one above (M x M); where that fails (damping 0 at a singular pose) by the pseudo-inverse.
        """
        M, C = J.shape[-2:]
        Jt = J.transpose(-1, -2)
        if C <= M:
            A, rhs = Jt @ J, Jt @ e.unsqueeze(-1)
        else:
            A, rhs = J @ Jt, e.unsqueeze(-1)
        A = A + self.damping**2 * torch.eye(A.shape[-1], dtype=J.dtype, device=J.device)
        L, info = torch.linalg.cholesky_ex(A)
        if bool((info != 0).any()):
            logger.debug(
                "DLS system not positive definite (damping %g): falling back to the pseudo-inverse", self.damping
            )
            return (torch.linalg.pinv(J) @ e.unsqueeze(-1)).squeeze(-1)
        x = torch.cholesky_solve(rhs, L)
        return (x if C <= M else Jt @ x).squeeze(-1)

    def forward(self, qpos: torch.Tensor, key_points: torch.Tensor, displacement: torch.Tensor) -> torch.Tensor:
        """(B, C) joints, (B, 2K+1, 3) key points, (B, K, 2, 3) displacements -> (B, C) joint change."""
        spec = self.kin.spec
        C, K = spec.dof, spec.num_fingers
        qpos, key_points, displacement = check_adapter_inputs(qpos, key_points, displacement, C, K)
        B = qpos.shape[0]
        dtype = self.kin.coupling.dtype
        q0 = qpos.to(dtype)
        e = displacement.to(dtype).reshape(B, 6 * K)
        lower, upper = self.kin.lower, self.kin.upper
        q, p0 = q0, None
        for it in range(self.iterations):
            J, p = self.jacobian.jacobian_and_points(q)
            if it == 0:
                p0, r = p, e
            else:  # the part of the request not achieved yet, measured on the true kinematics
                r = e - (p - p0).reshape(B, 6 * K)
            q = q + self.solve(J.reshape(B, 6 * K, C), r)
            if self.max_step is not None:
                q = q0 + (q - q0).clamp(-self.max_step, self.max_step)
            if self.clip_to_limits:
                q = torch.minimum(torch.maximum(q, lower), upper)
        return (q - q0).to(qpos.dtype)

    def extra_repr(self) -> str:
        return (
            f"damping={self.damping}, iterations={self.iterations}, max_step={self.max_step}, "
            f"clip_to_limits={self.clip_to_limits}"
        )

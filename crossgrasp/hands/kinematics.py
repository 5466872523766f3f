"""`HandKinematics`: batched, differentiable forward kinematics of a hand on pytorch_kinematics.

Frames. FK gives every link in the URDF root frame; crossgrasp works in the *hand frame* of the spec (origin at the palm root
p_0, +x forward, +z the palm's outward normal d_up), which is the same construction on every hand so that key points mean
the same thing across hands. `hand_in_root` (4x4) is that frame's pose in the root link frame.

No PyBullet and no TorchRL here; tests check every number against PyBullet.
"""

from __future__ import annotations

import functools

import numpy as np
import pytorch_kinematics as pk
import torch
from torch import nn

from crossgrasp.hands.spec import HandSpec
from crossgrasp.hands.surface import farthest_point_sampling, link_hulls, link_meshes, sample_link_surfaces

__all__ = ["HandKinematics"]


@functools.lru_cache(maxsize=32)
def _chain(urdf_path: str, dtype: torch.dtype) -> pk.Chain:
    """One chain per (URDF, dtype): `Chain.to` converts in place, so chains of different dtypes must not be shared."""
    with open(urdf_path, "rb") as f:
        return pk.build_chain_from_urdf(f.read()).to(dtype=dtype)


class HandKinematics(nn.Module):
    """Key points, posed surface points, palm centre and self-collision loss of one hand, batched and differentiable.

    Args:
        spec: the hand.
        num_surface_points: points sampled evenly over the collision meshes (once, at construction).
        seed: sampling seed (the sample is deterministic given spec, count and seed).
        hull_vertices: vertices kept per link convex hull for the self-collision loss.
        hull_samples: points sampled on each link's hull, tested against the other links' hulls.
        dtype: floating dtype of every output.

    Shapes: q is (B, C) actuated joint angles in `spec.joint_names` order (a (C,) input is treated as B = 1).

    Example:
        >>> from crossgrasp.hands import load_hand
        >>> kin = HandKinematics(load_hand("shadow"), num_surface_points=2000)
        >>> q = kin.rest_pose().unsqueeze(0)
        >>> kin.key_points(q).shape  # (B, 2K+1, 3): p_0, then per finger middle phalanx and fingertip
        torch.Size([1, 11, 3])
        >>> kin.s_key(q, torch.zeros(1, 3)).shape
        torch.Size([1, 36])
    """

    def __init__(
        self,
        spec: HandSpec,
        *,
        num_surface_points: int = 13000,
        seed: int = 0,
        hull_vertices: int = 32,
        hull_samples: int = 24,
        dtype: torch.dtype = torch.float32,
    ) -> None:
        super().__init__()
        self.spec = spec
        chain = self.chain = _chain(str(spec.urdf_path), dtype)
        self.full_joint_names: list[str] = list(chain.get_joint_parameter_names())
        self.link_names: list[str] = list(chain.get_link_names())
        self._frame_idx = chain.get_frame_indices(*self.link_names)
        L = len(self.link_names)

        # actuated (C) -> full (J) joint vector: q_full = q @ A^T + b
        C, J = spec.dof, len(self.full_joint_names)
        A, b = torch.zeros(J, C, dtype=dtype), torch.zeros(J, dtype=dtype)
        act = {n: i for i, n in enumerate(spec.joint_names)}
        coupled = {cj.joint: cj for cj in spec.coupled}
        for j, name in enumerate(self.full_joint_names):
            if name in act:
                A[j, act[name]] = 1.0
            elif name in coupled:
                A[j, act[coupled[name].driver]] = coupled[name].ratio
                b[j] = coupled[name].offset
            else:  # pragma: no cover - the spec requires every movable joint to be in a finger
                raise ValueError(f"joint {name!r} is neither actuated nor coupled in {spec.name}")
        self.register_buffer("coupling", A)
        self.register_buffer("coupling_offset", b)
        self.register_buffer("lower", torch.tensor(spec.lower, dtype=dtype))
        self.register_buffer("upper", torch.tensor(spec.upper, dtype=dtype))

        # the hand frame in the root frame (the palm is rigid with the root, so any q gives the same pose)
        T_root = self._root_poses(torch.zeros(1, C, dtype=dtype))[0]
        palm_i = self.link_names.index(spec.palm.link)
        hand_in_palm = torch.tensor(spec.palm.hand_frame(), dtype=dtype)
        hand_in_root = T_root[palm_i] @ hand_in_palm
        self.register_buffer("hand_in_root", hand_in_root)
        self.register_buffer("root_in_hand", torch.linalg.inv(hand_in_root))
        centre = torch.tensor([*spec.palm.centre, 1.0], dtype=dtype)
        self.register_buffer("palm_centre", (torch.linalg.inv(hand_in_palm) @ centre)[:3])

        # key points: p_0 (the hand frame origin) then per finger (middle, tip)
        kp_links, kp_offsets = [], []
        for f in spec.fingers:
            for kp in (f.middle, f.tip):
                kp_links.append(self.link_names.index(kp.link))
                kp_offsets.append(kp.offset)
        self.register_buffer("kp_link", torch.tensor(kp_links, dtype=torch.long))
        self.register_buffer("kp_offset", torch.tensor(kp_offsets, dtype=dtype))

        # surface samples with component id and side indicator a_g (rest-pose normal . d_up)
        meshes = link_meshes(str(spec.urdf_path))
        geo = sample_link_surfaces(meshes, self.link_names, num_surface_points, seed=seed)
        self.register_buffer("surface_link", torch.as_tensor(geo.link_index, dtype=torch.long))
        self.register_buffer("surface_local", torch.as_tensor(geo.points, dtype=dtype))
        self.register_buffer("surface_normal_local", torch.as_tensor(geo.normals, dtype=dtype))
        comp = torch.tensor([spec.link_component[n] for n in self.link_names], dtype=torch.long)
        self.register_buffer("link_component", comp)
        self.register_buffer("surface_component", comp[self.surface_link])
        with torch.no_grad():
            _, n_rest = self.surface_points(self.rest_pose().unsqueeze(0), normals=True)
        self.register_buffer("surface_side", n_rest[0, :, 2].clone())

        # Q1 contact candidates: per link with geometry, `per_link` inner-side surface points spread by FPS
        cand = []
        for li in range(L):
            idx = torch.nonzero((self.surface_link == li) & (self.surface_side > 0.3)).flatten().numpy()
            if len(idx):
                pick = farthest_point_sampling(geo.points[idx], spec.contact_per_link, seed=li)
                cand.extend(idx[pick].tolist())
        self.register_buffer("contact_index", torch.tensor(cand, dtype=torch.long))

        # self-collision: hull half-spaces per link, hull surface samples, and the link pairs to test
        hulls = link_hulls(meshes, max_vertices=hull_vertices, surface_points=hull_samples)
        geo_links = [n for n in self.link_names if n in hulls]
        F = max(len(hulls[n].offsets) for n in geo_links)
        planes = torch.zeros(L, F, 4, dtype=dtype)
        planes[..., 3] = 1e3  # padding planes never bind: d - n.x = 1e3
        samples = torch.zeros(L, hull_samples, 3, dtype=dtype)
        for n in geo_links:
            i, h = self.link_names.index(n), hulls[n]
            planes[i, : len(h.offsets), :3] = torch.as_tensor(h.normals, dtype=dtype)
            planes[i, : len(h.offsets), 3] = torch.as_tensor(h.offsets, dtype=dtype)
            samples[i] = torch.as_tensor(h.surface[:hull_samples], dtype=dtype)
        # bounding spheres of the hull samples and vertices, for the broad phase
        centre, radius = torch.zeros(L, 3, dtype=dtype), torch.zeros(L, dtype=dtype)
        for n in geo_links:
            i, h = self.link_names.index(n), hulls[n]
            c = (h.vertices.max(0) + h.vertices.min(0)) / 2
            centre[i] = torch.as_tensor(c, dtype=dtype)
            radius[i] = float(np.linalg.norm(h.vertices - c, axis=1).max()) + 1e-4
        self.register_buffer("hull_centre", centre)
        self.register_buffer("hull_radius", radius)
        self.register_buffer("hull_planes", planes)
        self.register_buffer("hull_samples", samples)
        pairs = self._candidate_pairs([self.link_names.index(n) for n in geo_links])
        self.register_buffer("pair_m", torch.tensor([p[0] for p in pairs], dtype=torch.long))
        self.register_buffer("pair_n", torch.tensor([p[1] for p in pairs], dtype=torch.long))
        with torch.no_grad():
            rest_depth = self._pair_penetration(self.link_poses(self.rest_pose().unsqueeze(0)))[0]
        keep = rest_depth <= 1e-7
        #: link pairs that already touch at the rest pose (e.g. where fingers rest against each other); not tested
        self.rest_contact_pairs = [
            (self.link_names[m], self.link_names[n])
            for m, n, k in zip(self.pair_m.tolist(), self.pair_n.tolist(), keep.tolist(), strict=True)
            if not k
        ]
        self.pair_m, self.pair_n = self.pair_m[keep], self.pair_n[keep]

    # ---------------------------------------------------------------------------------------------------------------
    def _candidate_pairs(self, geo_idx: list[int]) -> list[tuple[int, int]]:
        """Ordered link pairs (m, n) that can move relative to each other and are not neighbours across one joint.

        Links are grouped into rigid bodies (connected by fixed joints or geometry-less links); pairs within a body, and
        pairs of bodies joined by a single movable joint, are skipped: they touch at the joint by design.
        """
        from crossgrasp.hands.urdf import read_urdf

        model = read_urdf(self.spec.urdf_path)
        # chain of movable joints from each link to the root
        chains = {n: [j.name for j in model.chain_to_root(n) if j.movable] for n in self.link_names}
        pairs = []
        for m in geo_idx:
            for n in geo_idx:
                if m == n:
                    continue
                a, b = chains[self.link_names[m]], chains[self.link_names[n]]
                common = 0
                while common < min(len(a), len(b)) and a[-1 - common] == b[-1 - common]:
                    common += 1
                between = (len(a) - common) + (len(b) - common)
                if between >= 2:
                    pairs.append((m, n))
        return pairs

    def rest_pose(self) -> torch.Tensor:
        """(C,) the spec's rest pose."""
        return torch.tensor(self.spec.rest_pose, dtype=self.lower.dtype, device=self.lower.device)

    def flexed_pose(self, share: float = 0.6) -> torch.Tensor:
        """(C,) every actuated joint moved `share` of the way from rest toward the end of its range farther from rest.

        A finger's range toward flexion is the larger one, so this curls the fingers whatever the palm normal says;
        `crossgrasp hands check` uses it to test that the normal points to where the fingers close.
        """
        rest = self.rest_pose()
        far = torch.where((self.upper - rest).abs() >= (rest - self.lower).abs(), self.upper, self.lower)
        return rest + share * (far - rest)

    def random_pose(self, batch: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """(B, C) joint angles uniform inside the limits."""
        u = torch.rand(batch, self.spec.dof, generator=generator, dtype=self.lower.dtype)
        return self.lower + u.to(self.lower.device) * (self.upper - self.lower)

    def full_joints(self, q: torch.Tensor) -> torch.Tensor:
        """(B, C) actuated -> (B, J) every movable joint, in `full_joint_names` order (coupled joints follow drivers)."""
        return q @ self.coupling.T + self.coupling_offset

    def _root_poses(self, q: torch.Tensor) -> torch.Tensor:
        return self.link_poses_full(self.full_joints(q), frame="root")

    def link_poses_full(self, q_full: torch.Tensor, frame: str = "hand") -> torch.Tensor:
        """(B, L, 4, 4) link frames from a full (B, J) joint vector (coupling not applied), in the hand or root frame."""
        fk = self.chain.forward_kinematics(q_full, frame_indices=self._frame_idx)
        T = torch.stack([fk[n].get_matrix() for n in self.link_names], dim=1)
        return T if frame == "root" else self.root_in_hand @ T

    def link_poses(self, q: torch.Tensor) -> torch.Tensor:
        """(B, L, 4, 4) every link frame in the hand frame, links in `link_names` order."""
        q = q.unsqueeze(0) if q.dim() == 1 else q
        return self.root_in_hand @ self._root_poses(q)

    def key_points(self, q: torch.Tensor, link_poses: torch.Tensor | None = None) -> torch.Tensor:
        """(B, 2K+1, 3) key points in the hand frame: p_0 (the origin), then per finger middle phalanx and fingertip."""
        T = self.link_poses(q) if link_poses is None else link_poses
        Tk = T[:, self.kp_link]
        pts = (Tk[..., :3, :3] @ self.kp_offset.unsqueeze(-1)).squeeze(-1) + Tk[..., :3, 3]
        return torch.cat([torch.zeros_like(pts[:, :1]), pts], dim=1)

    def s_key(self, q: torch.Tensor, rotvec: torch.Tensor, link_poses: torch.Tensor | None = None) -> torch.Tensor:
        """(B, 6(K+1)) s_key = [r, p_0, p_1^0, p_1^1, ..., p_K^0, p_K^1] with r (B, 3) the hand's rotation vector."""
        kp = self.key_points(q, link_poses)
        return torch.cat([rotvec.reshape(kp.shape[0], 3), kp.flatten(1)], dim=1)

    def surface_points(self, q: torch.Tensor, *, normals: bool = False, link_poses: torch.Tensor | None = None):
        """(B, N, 3) posed surface points in the hand frame (and (B, N, 3) unit normals when `normals`).

        Per point: `surface_component` (N,) (0 = palm, k = finger k) and `surface_side` (N,) a_g = n_rest . d_up.
        """
        T = self.link_poses(q) if link_poses is None else link_poses
        Tp = T[:, self.surface_link]
        R, t = Tp[..., :3, :3], Tp[..., :3, 3]
        pts = (R @ self.surface_local.unsqueeze(-1)).squeeze(-1) + t
        if not normals:
            return pts
        return pts, (R @ self.surface_normal_local.unsqueeze(-1)).squeeze(-1)

    def contact_points(
        self, q: torch.Tensor, link_poses: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Q1 contact candidates: (B, M, 3) positions and (B, M, 3) outward normals in the hand frame."""
        pts, nrm = self.surface_points(q, normals=True, link_poses=link_poses)
        return pts[:, self.contact_index], nrm[:, self.contact_index]

    def _pair_penetration(self, T: torch.Tensor) -> torch.Tensor:
        """(B, P) summed penetration depth of link n's hull samples into link m's hull, per tested pair.

        Broad phase first: only (configuration, pair) entries whose hulls' bounding spheres overlap are evaluated (the
        others are exactly 0), which skips most of the work at ordinary poses without changing the value or gradient.
        """
        Tm, Tn = T[:, self.pair_m], T[:, self.pair_n]
        cm = (Tm[..., :3, :3] @ self.hull_centre[self.pair_m].unsqueeze(-1)).squeeze(-1) + Tm[..., :3, 3]
        cn = (Tn[..., :3, :3] @ self.hull_centre[self.pair_n].unsqueeze(-1)).squeeze(-1) + Tn[..., :3, 3]
        reach = self.hull_radius[self.pair_m] + self.hull_radius[self.pair_n]
        b, p = torch.nonzero((cm - cn).norm(dim=-1) < reach, as_tuple=True)
        out = T.new_zeros(Tm.shape[:2])
        if len(b) == 0:
            return out
        Tm, Tn = Tm[b, p], Tn[b, p]  # (E, 4, 4)
        Rm_t = Tm[:, :3, :3].transpose(-1, -2)
        R_rel = Rm_t @ Tn[:, :3, :3]
        t_rel = (Rm_t @ (Tn[:, :3, 3] - Tm[:, :3, 3]).unsqueeze(-1)).squeeze(-1)
        x = torch.einsum("eij,ekj->eki", R_rel, self.hull_samples[self.pair_n[p]]) + t_rel.unsqueeze(1)
        planes = self.hull_planes[self.pair_m[p]]  # (E, F, 4)
        signed = planes[:, None, :, 3] - torch.einsum("eki,efi->ekf", x, planes[..., :3])
        depth = signed.min(dim=-1).values.clamp_min(0.0).sum(-1)  # (E,): > 0 inside
        return out.index_put((b, p), depth)

    def _pair_penetration_dense(self, T: torch.Tensor) -> torch.Tensor:
        """The same as `_pair_penetration` without the broad phase: every pair for every configuration.

        The reference the tests and benchmarks compare the broad-phase version against.
        """
        Tm, Tn = T[:, self.pair_m], T[:, self.pair_n]
        Rm_t = Tm[..., :3, :3].transpose(-1, -2)
        R_rel = Rm_t @ Tn[..., :3, :3]
        t_rel = (Rm_t @ (Tn[..., :3, 3] - Tm[..., :3, 3]).unsqueeze(-1)).squeeze(-1)
        x = torch.einsum("bpij,pkj->bpki", R_rel, self.hull_samples[self.pair_n]) + t_rel.unsqueeze(2)
        planes = self.hull_planes[self.pair_m]
        signed = planes[:, None, :, 3] - torch.einsum("bpki,pfi->bpkf", x, planes[..., :3])
        return signed.min(dim=-1).values.clamp_min(0.0).sum(-1)

    def self_collision(self, q: torch.Tensor, link_poses: torch.Tensor | None = None) -> torch.Tensor:
        """(B,) L_self: summed penetration depth (m) of points on each link into the other links' convex hulls."""
        T = self.link_poses(q) if link_poses is None else link_poses
        if len(self.pair_m) == 0:
            return T.new_zeros(T.shape[0])
        return self._pair_penetration(T).sum(-1)

    def closing_directions(self, q: torch.Tensor, threshold: float = 0.25) -> torch.Tensor:
        """(C,) +1 / -1 / 0 per actuated joint: the direction that curls its finger toward the palm side (+z), or 0.

        A joint closes its finger when it moves the fingertip toward the palm normal; joints whose effect on that is
        below `threshold` x the finger's strongest joint (e.g. abduction) stay put. Evaluated at `q` (C,).
        """
        q = q.detach().reshape(1, -1)
        jac = torch.autograd.functional.jacobian(lambda x: self.key_points(x)[0, 2::2, 2], q)[:, 0]  # (K, C)
        out = torch.zeros(self.spec.dof, dtype=q.dtype)
        for k, finger in enumerate(self.spec.fingers):
            cols = [i for i, n in enumerate(self.spec.joint_names) if n in finger.joints]
            g = jac[k, cols]
            strong = g.abs() > threshold * g.abs().max().clamp_min(1e-9)
            out[cols] = torch.where(strong, torch.sign(g), torch.zeros_like(g))
        return out

    def hand_to_world(self, base_pos: torch.Tensor, base_quat_xyzw: torch.Tensor) -> torch.Tensor:
        """(B, 4, 4) the hand frame in the world, from the root link's world pose (position, quaternion x y z w)."""
        quat_wxyz = torch.cat([base_quat_xyzw[..., 3:], base_quat_xyzw[..., :3]], dim=-1)
        T = torch.zeros(*base_pos.shape[:-1], 4, 4, dtype=base_pos.dtype, device=base_pos.device)
        T[..., :3, :3] = pk.quaternion_to_matrix(quat_wxyz)
        T[..., :3, 3] = base_pos
        T[..., 3, 3] = 1.0
        return T @ self.hand_in_root

    @staticmethod
    def rotvec(T: torch.Tensor) -> torch.Tensor:
        """(B, 3) rotation vector of (B, 4, 4) or (B, 3, 3) poses."""
        return pk.matrix_to_axis_angle(T[..., :3, :3])

    def extra_repr(self) -> str:
        return (
            f"hand={self.spec.name}, K={self.spec.num_fingers}, C={self.spec.dof}, links={len(self.link_names)}, "
            f"surface_points={len(self.surface_link)}, self_collision_pairs={len(self.pair_m)}"
        )

    def numpy_link_poses(self, q: np.ndarray) -> np.ndarray:
        """Convenience: link poses for numpy joint angles (no grad)."""
        with torch.no_grad():
            return self.link_poses(torch.as_tensor(q, dtype=self.lower.dtype)).numpy()

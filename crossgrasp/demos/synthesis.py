"""Static grasp synthesis for any hand: batched gradient descent on an energy over hand pose and joints.

The paper seeds SAC with demonstrations built from the static grasps of Liu et al. 2020, which cannot be obtained here,
so crossgrasp makes its own, for any `HandSpec`. A batch of candidates starts around the object (palm facing a random
surface point, fingers half open) and Adam minimises, per candidate,

    E = w_contact E_contact + w_pen E_pen + w_self L_self + w_table E_table + w_fc E_fc

- E_contact: per finger, the distance to the object's surface of that finger's nearest Q1 contact candidate (the
  inner-side points of `HandKinematics.contact_index`): every finger touches; with `w_palm`, the palm's too.
- E_pen: the summed depth of hand surface points inside the object (hand into object). Object into hand is covered
  by the density of the hand sample and, finally, by the PyBullet validation.
- L_self: `HandKinematics.self_collision` (every `self_every` steps; it is the most expensive term).
- E_table: the summed depth of hand points below `table_clearance` (the table top is z = 0).
- E_fc: force closure relaxed to thumb opposition: unit forces f_k along the hand's inward normals at each finger's
  contact point x_k, the thumb's balancing the mean of the other fingers' (|f_0 + mean f_k|^2 + the same for the
  torques x_k x f_k / length), plus the misalignment 1 + f_k . n_k with the object's outward normals n_k.
- Joint limits hold by construction: q = lower + (upper - lower) sigmoid(u).

The object's signed distance comes from a grid sampled once per object (`crossgrasp.demos.sdf.ObjectSDF`). Candidates
that end with at least `min_contact_fingers` fingers within `contact_tolerance`, no hand point deeper than
`max_penetration` (exact mesh query), L_self <= `max_self_collision` and above the table go on, lowest energy first, to
the PyBullet validation (`crossgrasp.demos.validate`). The filter's thresholds were set on 256 Shadow candidates on 8
training objects, all validated: it drops about a quarter of the candidates, of which about 2 % would have passed.
Pure torch/numpy: no PyBullet here.

Example:
    >>> from crossgrasp.hands import load_hand
    >>> from crossgrasp.objects import load_object_set
    >>> synth = GraspSynthesizer(load_hand("allegro"), SynthConfig(batch=8, steps=20))
    >>> out = synth.run(load_object_set("smoke").get("sphere_r30mm"), seed=0)
    >>> out.hand_pose.shape, out.q.shape
    ((8, 4, 4), (8, 16))
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import torch

from crossgrasp.demos.sdf import ObjectSDF
from crossgrasp.geometry.rotations import quat_to_matrix
from crossgrasp.hands import HandKinematics, HandSpec

__all__ = ["Candidates", "GraspSynthesizer", "SynthConfig", "rotvec_matrix"]


def rotvec_matrix(w: torch.Tensor) -> torch.Tensor:
    """(..., 3) rotation vectors -> (..., 3, 3) rotation matrices (Rodrigues), smooth and differentiable at 0."""
    theta2 = (w * w).sum(-1, keepdim=True)[..., None]
    theta = torch.sqrt(theta2 + 1e-12)
    small = theta2 < 1e-8
    # sin(t)/t and (1 - cos(t))/t^2, with their Taylor series near 0
    a = torch.where(small, 1 - theta2 / 6, torch.sin(theta) / theta)
    b = torch.where(small, 0.5 - theta2 / 24, (1 - torch.cos(theta)) / (theta2 + 1e-30))
    zero = torch.zeros_like(w[..., 0])
    Kx = torch.stack(
        [zero, -w[..., 2], w[..., 1], w[..., 2], zero, -w[..., 0], -w[..., 1], w[..., 0], zero], dim=-1
    ).reshape(*w.shape[:-1], 3, 3)
    eye = torch.eye(3, dtype=w.dtype, device=w.device).expand_as(Kx)
    return eye + a * Kx + b * (Kx @ Kx)


@dataclasses.dataclass(frozen=True)
class SynthConfig:
    """Grasp synthesis settings (lengths in metres, angles in radians).

    Attributes:
        batch: candidates optimised together per object (one restart each).
        steps: Adam steps.
        lr_translation, lr_rotation, lr_joints: Adam learning rates of the hand frame translation (m), its rotation
            (rotation vector, rad) and the joints' unconstrained parameters.
        hand_points: hand surface points used for the penetration and table terms.
        init_distance: the palm centre starts this far (range) from the chosen surface point, along its normal.
        init_tilt: the palm normal is tilted up to this much from the surface normal at the start.
        init_min_normal_z: surface points whose normal points down more than this are not chosen for the start
            (the table is under them).
        init_closure: the joints start at rest + closing direction x U(range) x the joint's range.
        w_contact, w_pen, w_self, w_table, w_fc: energy weights.
        w_palm: weight of the palm's contact term (its nearest inner-side candidate touches the surface; 0: off).
        self_every: the self-collision term is evaluated every this many steps.
        fc_length: the length (m) that scales torques against forces in E_fc.
        table_clearance: hand points must stay this high above the table top.
        sdf_cell, sdf_margin: the signed distance grid's spacing and its margin around the object.
        contact_tolerance: a finger is in contact when its nearest candidate is this close to the surface (exact).
        min_contact_fingers: candidates with fewer fingers in contact are dropped before validation.
        max_penetration: candidates with a hand point deeper than this inside the object (exact) are dropped.
        max_self_collision: candidates whose L_self exceeds this (m) are dropped.
    """

    batch: int = 64
    steps: int = 150
    lr_translation: float = 0.004
    lr_rotation: float = 0.03
    lr_joints: float = 0.08
    hand_points: int = 1024
    init_distance: tuple[float, float] = (0.02, 0.05)
    init_tilt: float = 0.3
    init_min_normal_z: float = -0.2
    init_closure: tuple[float, float] = (0.0, 0.3)
    w_contact: float = 100.0
    w_pen: float = 300.0
    w_self: float = 100.0
    w_table: float = 300.0
    w_fc: float = 1.0
    w_palm: float = 0.0
    self_every: int = 4
    fc_length: float = 0.05
    table_clearance: float = 0.004
    sdf_cell: float = 0.004
    sdf_margin: float = 0.04
    contact_tolerance: float = 0.01
    min_contact_fingers: int = 2
    max_penetration: float = 0.005
    max_self_collision: float = 1e-3

    def __post_init__(self) -> None:
        for name in ("batch", "steps", "hand_points", "self_every", "min_contact_fingers"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"SynthConfig.{name} must be >= 1, got {getattr(self, name)}")
        for name in ("sdf_cell", "contact_tolerance", "max_penetration", "fc_length"):
            if not getattr(self, name) > 0:
                raise ValueError(f"SynthConfig.{name} must be positive, got {getattr(self, name)}")
        lo, hi = self.init_distance
        if not 0 <= lo <= hi:
            raise ValueError(
                f"SynthConfig.init_distance must be (low, high) with 0 <= low <= high, got {self.init_distance}"
            )


@dataclasses.dataclass
class Candidates:
    """The result of one synthesis run on one object (world frame of the settled object; table top at z = 0).

    Attributes:
        hand_pose: (B, 4, 4) hand frame poses in the world.
        q: (B, C) joint angles.
        energy: (B,) the final energy.
        contact_distance: (B, K) exact distance of each finger's nearest contact candidate to the surface (m).
        penetration: (B,) the deepest hand point inside the object (m, exact; 0 when none is inside).
        self_collision: (B,) L_self (m).
        passed: (B,) bool, the candidates that pass the geometric filter and go on to the PyBullet validation.
        seconds: wall time of the optimisation and the filter.
        terms: the final energy's terms, unweighted, each (B,): contact, pen, table, fc, self.
    """

    hand_pose: np.ndarray
    q: np.ndarray
    energy: np.ndarray
    contact_distance: np.ndarray
    penetration: np.ndarray
    self_collision: np.ndarray
    passed: np.ndarray
    seconds: float
    terms: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)


class GraspSynthesizer:
    """Batched grasp synthesis for one hand; `run(asset, object_pose)` optimises a batch on one object.

    Args:
        spec: the hand.
        config: synthesis settings.
    """

    def __init__(self, spec: HandSpec, config: SynthConfig | None = None) -> None:
        self.spec, self.cfg = spec, config or SynthConfig()
        cfg = self.cfg
        self.kin = HandKinematics(spec, num_surface_points=max(cfg.hand_points, 256), dtype=torch.float32)
        kin = self.kin
        # contact candidates per finger (links of component k), padded with -1
        contact = kin.contact_index.numpy()
        comp = kin.surface_component.numpy()[contact]
        K = spec.num_fingers
        per = [contact[comp == k + 1] for k in range(K)]
        missing = [spec.fingers[k].name for k in range(K) if len(per[k]) == 0]
        if missing:
            raise ValueError(
                f"hand {spec.name!r}: fingers {missing} have no contact candidates (inner-side surface points); "
                "check the palm frame's +z (the palm normal) and the fingers' links in the YAML"
            )
        M = max(len(p) for p in per)
        cand = torch.full((K, M), -1, dtype=torch.long)
        for k, p in enumerate(per):
            cand[k, : len(p)] = torch.as_tensor(p)
        self._cand = cand
        palm = contact[comp == 0]
        self._palm_cand = torch.as_tensor(palm if len(palm) else contact, dtype=torch.long)
        self._closing = kin.closing_directions(kin.rest_pose())
        self._range = kin.upper - kin.lower

    @property
    def finger_candidates(self) -> torch.Tensor:
        """(K, M) per finger the surface point indices of its Q1 contact candidates, padded with -1 (the points
        E_contact and the filter's per-finger contact distance take the nearest of)."""
        return self._cand

    # -- helpers -------------------------------------------------------------------------------------------------
    def _posed_points(self, T: torch.Tensor, normals: bool = False):
        """(B, L, 4, 4) link poses (hand frame) -> (B, N, 3) surface points (hand frame), in kin's surface order."""
        Tp = T[:, self.kin.surface_link]  # (B, N, 4, 4)
        R = Tp[..., :3, :3]
        p = (R * self.kin.surface_local[:, None, :]).sum(-1) + Tp[..., :3, 3]
        if not normals:
            return p
        return p, (R * self.kin.surface_normal_local[:, None, :]).sum(-1)

    def _initial(self, sdf_pts: np.ndarray, sdf_nrm: np.ndarray, R_obj: np.ndarray, pos_obj: np.ndarray, gen):
        """Initial hand frame poses (B, 4, 4) and joints (B, C): palm facing a random upward-ish surface point."""
        cfg, kin, B = self.cfg, self.kin, self.cfg.batch
        pts_w = sdf_pts @ R_obj.T + pos_obj
        nrm_w = sdf_nrm @ R_obj.T
        ok = np.flatnonzero(nrm_w[:, 2] >= cfg.init_min_normal_z)
        if len(ok) == 0:
            ok = np.arange(len(pts_w))
        pick = ok[gen.integers(len(ok), size=B)]
        s, n = pts_w[pick], nrm_w[pick]
        # tilt the approach a little and spin the hand about it
        tilt = gen.normal(size=(B, 3)) * cfg.init_tilt / math.sqrt(3)
        z = -n + np.cross(tilt, -n)
        z /= np.linalg.norm(z, axis=1, keepdims=True)
        a = gen.normal(size=(B, 3))
        x = a - (a * z).sum(1, keepdims=True) * z
        x /= np.linalg.norm(x, axis=1, keepdims=True)
        y = np.cross(z, x)
        R = np.stack([x, y, z], axis=2)
        d = gen.uniform(*cfg.init_distance, size=(B, 1))
        palm = s - z * d
        palm[:, 2] = np.maximum(palm[:, 2], cfg.table_clearance + 0.02)
        t = palm - np.einsum("bij,j->bi", R, kin.palm_centre.numpy())
        T = np.tile(np.eye(4), (B, 1, 1))
        T[:, :3, :3], T[:, :3, 3] = R, t
        lo, hi = cfg.init_closure
        amount = torch.as_tensor(gen.uniform(lo, hi, size=(B, self.spec.dof)), dtype=torch.float32)
        q = kin.rest_pose() + self._closing * amount * self._range
        q = torch.minimum(torch.maximum(q, kin.lower + 1e-3 * self._range), kin.upper - 1e-3 * self._range)
        return torch.as_tensor(T, dtype=torch.float32), q

    # -- the run ---------------------------------------------------------------------------------------------------
    def run(self, asset, object_pose: tuple[np.ndarray, np.ndarray] | None = None, *, seed: int = 0) -> Candidates:
        """Optimise one batch of grasps on an object resting on the table.

        Args:
            asset: a `crossgrasp.objects.ObjectAsset`.
            object_pose: the settled object's pose (position (3,), quaternion x y z w) in the world, as
                `GraspWorld.set_object` returns it; default: the mesh frame at the origin with its lowest point on the
                table.
            seed: seeds the initial poses.
        """
        import time

        cfg, kin = self.cfg, self.kin
        start = time.perf_counter()
        mesh = asset.mesh
        if object_pose is None:
            object_pose = (np.array([0.0, 0.0, -mesh.bounds[0][2]]), np.array([0.0, 0.0, 0.0, 1.0]))
        pos_obj = np.asarray(object_pose[0], dtype=np.float64)
        R_obj = quat_to_matrix(np.asarray(object_pose[1], dtype=np.float64))
        query = asset.query()
        sdf = ObjectSDF.from_query(query, mesh.bounds[0], mesh.bounds[1], cell=cfg.sdf_cell, margin=cfg.sdf_margin)
        surf_pts, surf_nrm = asset.surface_points()
        gen = np.random.default_rng(seed)
        T0, q0 = self._initial(surf_pts, surf_nrm, R_obj, pos_obj, gen)

        Ro = torch.as_tensor(R_obj, dtype=torch.float32)
        po = torch.as_tensor(pos_obj, dtype=torch.float32)
        t = T0[:, :3, 3].clone().requires_grad_()
        w = torch.zeros(cfg.batch, 3, requires_grad=True)
        frac = ((q0 - kin.lower) / self._range).clamp(1e-4, 1 - 1e-4)
        u = torch.log(frac / (1 - frac)).requires_grad_()
        opt = torch.optim.Adam(
            [
                {"params": [t], "lr": cfg.lr_translation},
                {"params": [w], "lr": cfg.lr_rotation},
                {"params": [u], "lr": cfg.lr_joints},
            ]
        )
        cand = self._cand.clamp_min(0)
        cand_valid = self._cand >= 0
        energy = torch.zeros(cfg.batch)
        for step in range(cfg.steps):
            opt.zero_grad(set_to_none=True)
            energy, _ = self._energy(T0, t, w, u, sdf, Ro, po, cand, cand_valid, self_term=step % cfg.self_every == 0)
            energy.sum().backward()
            opt.step()
        with torch.no_grad():
            energy, parts = self._energy(T0, t, w, u, sdf, Ro, po, cand, cand_valid, self_term=True)
            R = T0[:, :3, :3] @ rotvec_matrix(w)
            T = torch.eye(4).repeat(cfg.batch, 1, 1)
            T[:, :3, :3], T[:, :3, 3] = R, t
            q = kin.lower + self._range * torch.sigmoid(u)
        T_np, q_np = T.double().numpy(), q.double().numpy()
        contact, depth = self._exact_check(T_np, q_np, query, R_obj, pos_obj)
        self_col = parts["self"].double().numpy()
        passed = self.passes(contact, depth, self_col, parts["table"].double().numpy())
        terms = {k: v.double().numpy() for k, v in parts.items()}
        return Candidates(
            T_np, q_np, energy.double().numpy(), contact, depth, self_col, passed, time.perf_counter() - start, terms
        )

    def passes(
        self, contact: np.ndarray, depth: np.ndarray, self_collision: np.ndarray, table: np.ndarray
    ) -> np.ndarray:
        """The geometric filter: (B,) bool from (B, K) finger contact distances, (B,) deepest penetration, (B,) L_self
        and (B,) the table term (summed depth of hand points below `table_clearance`)."""
        cfg = self.cfg
        in_contact = np.asarray(contact) <= cfg.contact_tolerance
        return (
            (in_contact.sum(1) >= min(cfg.min_contact_fingers, self.spec.num_fingers))
            & (np.asarray(depth) <= cfg.max_penetration)
            & (np.asarray(self_collision) <= cfg.max_self_collision)
            & (np.asarray(table) <= 1e-9)
        )

    def geometric_check(
        self, hand_pose: np.ndarray, q: np.ndarray, query, object_pose: tuple[np.ndarray, np.ndarray]
    ) -> dict[str, np.ndarray]:
        """The filter `run` applies, for grasps made elsewhere (e.g. mapped from another hand).

        Args:
            hand_pose: (B, 4, 4) hand frame poses in the world; q: (B, C) joints.
            query: the object's `MeshQuery`; object_pose: its pose in the world (position, quaternion x y z w).

        Returns:
            ``contact`` (B, K), ``penetration`` (B,), ``self_collision`` (B,), ``table`` (B,) and ``passed`` (B,).
        """
        kin = self.kin
        T = np.asarray(hand_pose, dtype=np.float64).reshape(-1, 4, 4)
        q = np.asarray(q, dtype=np.float64).reshape(len(T), self.spec.dof)
        pos_obj = np.asarray(object_pose[0], dtype=np.float64)
        R_obj = quat_to_matrix(np.asarray(object_pose[1], dtype=np.float64))
        contact, depth = self._exact_check(T, q, query, R_obj, pos_obj)
        with torch.no_grad():
            qt = torch.as_tensor(q, dtype=kin.lower.dtype)
            links = kin.link_poses(qt)
            self_col = kin.self_collision(qt, link_poses=links).double().numpy()
            p_hand = self._posed_points(links).double().numpy()
        z = np.einsum("bj,bnj->bn", T[:, 2, :3], p_hand) + T[:, 2, None, 3]
        table = np.maximum(self.cfg.table_clearance - z, 0.0).sum(1)
        passed = self.passes(contact, depth, self_col, table)
        return {"contact": contact, "penetration": depth, "self_collision": self_col, "table": table, "passed": passed}

    def _energy(self, T0, t, w, u, sdf, Ro, po, cand, cand_valid, *, self_term: bool):
        cfg, kin = self.cfg, self.kin
        R = T0[:, :3, :3] @ rotvec_matrix(w)
        q = kin.lower + self._range * torch.sigmoid(u)
        T_links = kin.link_poses(q)
        p_hand, n_hand = self._posed_points(T_links, normals=True)  # (B, N, 3) hand frame
        p_world = torch.einsum("bij,bnj->bni", R, p_hand) + t[:, None]
        p_obj = (p_world - po) @ Ro  # object frame
        d = sdf(p_obj)  # (B, N)
        pen = torch.relu(-d).sum(1)
        table = torch.relu(cfg.table_clearance - p_world[..., 2]).sum(1)
        # contact candidates per finger: (B, K, M)
        dc = d[:, cand]
        dc = torch.where(cand_valid, dc, torch.full_like(dc, 1.0))
        best, arg = dc.clamp_min(0.0).min(dim=-1)  # (B, K)
        contact = best.sum(1)
        if cfg.w_palm > 0:  # the palm's nearest inner-side candidate touches too (enveloping grasps)
            contact = contact + (cfg.w_palm / cfg.w_contact) * d[:, self._palm_cand].clamp_min(0.0).min(-1).values
        # force closure, relaxed to thumb opposition: a unit force along the hand's inward normal at each finger's
        # contact, the thumb's (finger 0) balancing the mean of the others' (zero net force and torque); and each
        # pushing into the object (against its outward normal there)
        idx = torch.gather(cand.expand(len(d), -1, -1), 2, arg[..., None])[..., 0]  # (B, K) point indices
        g = idx[..., None].expand(-1, -1, 3)
        x = torch.gather(p_obj, 1, g)  # (B, K, 3) object frame
        f = -torch.einsum("bij,bkj->bki", R, torch.gather(n_hand, 1, g)) @ Ro  # inward hand normals, object frame
        n_obj = sdf.normals(x.detach())
        tau = torch.cross(x, f, dim=-1) / cfg.fc_length
        force = f[:, 0] + f[:, 1:].mean(1)
        torque = tau[:, 0] + tau[:, 1:].mean(1)
        align = (1.0 - (f * -n_obj).sum(-1)).mean(1)
        fc = (force**2).sum(-1) + (torque**2).sum(-1) + align
        total = cfg.w_contact * contact + cfg.w_pen * pen + cfg.w_table * table + cfg.w_fc * fc
        self_col = torch.zeros_like(total)
        if self_term:
            self_col = kin.self_collision(q, link_poses=T_links)
            total = total + cfg.w_self * self_col
        return total, {"contact": contact, "pen": pen, "table": table, "fc": fc, "self": self_col}

    def _exact_check(self, T: np.ndarray, q: np.ndarray, query, R_obj: np.ndarray, pos_obj: np.ndarray):
        """Exact mesh distances: (B, K) per-finger contact distance and (B,) deepest penetration of the hand sample."""
        kin, K = self.kin, self.spec.num_fingers
        with torch.no_grad():
            p_hand = self._posed_points(kin.link_poses(torch.as_tensor(q, dtype=torch.float32))).double().numpy()
        p_world = np.einsum("bij,bnj->bni", T[:, :3, :3], p_hand) + T[:, None, :3, 3]
        p_obj = (p_world - pos_obj) @ R_obj
        B, N, _ = p_obj.shape
        d = query.signed_distance(p_obj.reshape(-1, 3)).reshape(B, N)
        depth = np.maximum(-d.min(axis=1), 0.0)
        cand, valid = self._cand.numpy(), self._cand.numpy() >= 0
        dc = np.where(valid[None], d[:, np.maximum(cand, 0)], np.inf)
        contact = np.maximum(dc.min(axis=-1), 0.0)
        return contact.reshape(B, K), depth

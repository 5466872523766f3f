"""Grasps of one hand mapped to another through the semantic key points: IK on the key points, then the filter.

A validated grasp of the source hand (Shadow's store: the hand frame pose in the object's frame and the joints, by
default those after the lift test's closing, `MapConfig.source_joints`) gives its key points in the world of the
settled object: the palm root p_0 and, per finger, the middle phalanx and the fingertip
(`HandKinematics.key_points`). The target hand's base pose (6-DOF) and joints are then solved, batched, in two phases:

1. Levenberg-Marquardt on the key points alone (`crossgrasp.demos.key_point_ik.fit_key_points`): the least-squares
   fit of the target's key points to the source's, in ~30 iterations;
2. Adam on the whole energy, from there:

    E = w_key sum_i w_i |x_i(T, q) - y_i|^2 + w_pen E_pen + w_table E_table + w_self L_self - w_close E_close
        (+ w_contact E_contact, off by default)

- the key point term: x_i the target's key points, y_i the source's matched ones, w_i = `w_root` / `w_middle` /
  `w_tip` by kind (contacts are made mostly at the fingertips);
- E_pen, E_table: the summed depth of the target's surface points inside the object (its sampled signed distance,
  `ObjectSDF`, as synthesis scores it) and below the table clearance;
- L_self: `HandKinematics.self_collision`;
- E_close: the joints' travel along their closing directions (in units of their ranges), a small bias toward a hand
  a little more closed than the key points alone ask, so that fingers end touching rather than hovering (the
  penetration term stops them at the surface);
- E_contact: synthesis's contact term (per finger, its nearest contact candidate's distance to the surface).

In phase 2 joint limits hold by construction (q = lower + (upper - lower) sigmoid(u)), the rotation is a rotation
vector on top of phase 1's, and the learning rates decay linearly to a tenth so that the last steps settle. Hands of
other sizes cannot match Shadow's key points exactly: the residual left is the price of the hand's proportions
(Shadow onto Shadow: 0; onto Schunk SVH, Allegro, MANO, Rutgers: a mean 10-16 mm per key point on Shadow grasps).

Finger correspondence (target order, thumb first): by default the target's k-th finger takes the source's k-th, so a
5-finger hand takes Shadow's thumb, index, middle, ring and little, and Allegro (4 fingers) takes thumb, index,
middle and ring: Shadow's little finger has no partner. `MapConfig.fingers` names other source fingers (e.g.
``[thumb, index, middle, little]`` to spread Allegro's wider fingers over Shadow's whole span).

Starts, per source grasp (`MapConfig.starts` of them, in this order; beyond four, and in every later round, jittered
copies of the first two): the target's joints matched to the source's (`HandSpec.shadow_joint_map`; the source's
own joints when both hands are the same; the rest pose otherwise) with the base pose fitted to the key points by a
weighted rigid fit (Kabsch); the rest pose, fitted likewise; the matched joints with the source's hand frame as the
target's (both frames are built the same way on every hand); the rest pose a quarter closed, fitted.

The candidates then go through the synthesis filter (`GraspSynthesizer.geometric_check`: the same exact mesh
queries and thresholds), and the pipeline (`crossgrasp.demos.map_pipeline`) sends them to the same lift test.
Pure torch/numpy: no PyBullet here.

Example:
    >>> from crossgrasp.hands import load_hand
    >>> mapper = GraspMapper(load_hand("allegro"), MapConfig(steps=5), SynthConfig(hand_points=256))
    >>> mapper.source_fingers
    ('thumb', 'index', 'middle', 'ring')
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import torch

from crossgrasp.demos.key_point_ik import fit_key_points, fit_rigid
from crossgrasp.demos.map_config import START_KINDS, MapConfig, finger_pairs
from crossgrasp.demos.sdf import ObjectSDF
from crossgrasp.demos.synthesis import Candidates, GraspSynthesizer, SynthConfig, rotvec_matrix
from crossgrasp.geometry.rotations import quat_to_matrix
from crossgrasp.hands import HandKinematics, HandSpec, KeyPointJacobian
from crossgrasp.hands.registry import REFERENCE_HAND

__all__ = ["START_KINDS", "GraspMapper", "IKResult", "MapConfig", "MappedCandidates", "finger_pairs"]


@dataclasses.dataclass
class IKResult:
    """The IK's solution for a batch (frames: those of the targets).

    Attributes:
        hand_pose: (B, 4, 4) hand frame poses; q: (B, C) joints (inside the limits).
        energy: (B,) the final energy; terms: its unweighted terms, each (B,): key, pen, table, self, close.
        key_error: (B, P) the distance (m) of each target key point to its target, P = 2K + 1.
        key_points: (B, P, 3) the solution's key points.
    """

    hand_pose: np.ndarray
    q: np.ndarray
    energy: np.ndarray
    terms: dict[str, np.ndarray]
    key_error: np.ndarray
    key_points: np.ndarray

    @property
    def residual(self) -> np.ndarray:
        """(B,) the mean key point distance (m)."""
        return self.key_error.mean(1)


@dataclasses.dataclass
class MappedCandidates(Candidates):
    """`Candidates` (world frame of the settled object) with where each came from.

    Attributes:
        source_index: (B,) the source grasp each candidate was mapped from (its row in the source's file).
        start: (B,) the start's kind, an index into `START_KINDS`.
        key_error: (B, 2K + 1) key point distances to the source's matched key points (m).
        key_points: (B, 2K + 1, 3) the candidates' key points (world).
        ik_seconds: wall time of the IK alone (`seconds` adds the sampled signed distance field and the filter).
    """

    source_index: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    start: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    key_error: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 0)))
    key_points: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 0, 3)))
    ik_seconds: float = 0.0

    @property
    def residual(self) -> np.ndarray:
        """(B,) the mean key point distance (m)."""
        return self.key_error.mean(1)


class GraspMapper:
    """Maps grasps of a source hand (Shadow by default) to `target` by key point IK; `run` does one object.

    Args:
        target: the hand the grasps are made for.
        config: the mapping settings (`config.source` names the source hand unless `source` is given).
        synth: the synthesis settings whose surface sample, signed distance grid and filter thresholds apply.
        source: the source hand's spec (default: ``load_hand(config.source)``).
    """

    def __init__(
        self,
        target: HandSpec,
        config: MapConfig | None = None,
        synth: SynthConfig | None = None,
        *,
        source: HandSpec | None = None,
    ) -> None:
        from crossgrasp.hands import load_hand

        self.cfg = cfg = config or MapConfig()
        self.target = target
        self.source = source if source is not None else load_hand(cfg.source)
        self.pairs = finger_pairs(self.source, target, cfg.fingers)
        self.synth = GraspSynthesizer(target, synth)
        self.kin = kin = self.synth.kin
        self.src_kin = HandKinematics(self.source, num_surface_points=256, dtype=kin.lower.dtype)
        # the source key points the target's take: p_0, then per target finger its source's (middle, tip)
        self._src_kp = torch.tensor([0, *[1 + 2 * s + i for s in self.pairs for i in (0, 1)]], dtype=torch.long)
        K = target.num_fingers
        self.weights = torch.tensor([cfg.w_root, *[cfg.w_middle, cfg.w_tip] * K], dtype=kin.lower.dtype)
        self._range = kin.upper - kin.lower
        self._closing = kin.closing_directions(kin.rest_pose())
        self._match = self._joint_match()
        self._jac = KeyPointJacobian(kin)

    @property
    def source_fingers(self) -> tuple[str, ...]:
        """The source finger each target finger takes, in the target's order."""
        return tuple(self.source.fingers[s].name for s in self.pairs)

    def _joint_match(self):
        """(A (C, J_source), b (C,), mask (C,)): matched target joints = A q_source_full + b where mask, else rest."""
        C, src = self.target.dof, self.src_kin
        A = torch.zeros(C, len(src.full_joint_names), dtype=self.kin.lower.dtype)
        b, mask = torch.zeros(C, dtype=A.dtype), torch.zeros(C, dtype=torch.bool)
        same = self.source.name == self.target.name
        for i, name in enumerate(self.target.joint_names):
            if same:
                A[i, src.full_joint_names.index(name)], mask[i] = 1.0, True
            elif self.source.name == REFERENCE_HAND and name in self.target.shadow_joint_map:
                m = self.target.shadow_joint_map[name]
                if m.shadow in src.full_joint_names:
                    A[i, src.full_joint_names.index(m.shadow)], b[i], mask[i] = m.scale, m.offset, True
        return A, b, mask

    # -- the pieces ------------------------------------------------------------------------------------------------
    def source_key_points(self, hand_pose: np.ndarray | torch.Tensor, q: np.ndarray | torch.Tensor) -> torch.Tensor:
        """(N, 4, 4) source hand poses and (N, C_source) joints -> (N, 2K + 1, 3) the key points the target takes
        (in the poses' frame): p_0, then per target finger its source finger's middle phalanx and fingertip."""
        dt = self.kin.lower.dtype
        T = torch.as_tensor(np.asarray(hand_pose), dtype=dt).reshape(-1, 4, 4)
        with torch.no_grad():
            kp = self.src_kin.key_points(torch.as_tensor(np.asarray(q), dtype=dt).reshape(len(T), -1))
        kp = kp[:, self._src_kp]
        return torch.einsum("nij,npj->npi", T[:, :3, :3], kp) + T[:, None, :3, 3]

    def matched_joints(self, q_source: np.ndarray | torch.Tensor) -> torch.Tensor:
        """(N, C_source) source joints -> (N, C) the target's joints by joint matching (rest where unmatched),
        clamped a little inside the limits."""
        kin, (A, b, mask) = self.kin, self._match
        qs = torch.as_tensor(np.asarray(q_source), dtype=kin.lower.dtype).reshape(-1, self.source.dof)
        q = torch.where(mask, self.src_kin.full_joints(qs) @ A.T + b, kin.rest_pose())
        return self._inside(q)

    def _inside(self, q: torch.Tensor) -> torch.Tensor:
        eps = 1e-3 * self._range
        return torch.minimum(torch.maximum(q, self.kin.lower + eps), self.kin.upper - eps)

    def align(self, targets: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
        """(B, P, 3) targets and (B, C) joints -> (B, 4, 4) the base pose fitting the key points to them (Kabsch)."""
        with torch.no_grad():
            return fit_rigid(self.kin.key_points(q), targets, self.weights)

    def initial(self, targets: torch.Tensor, source_pose: torch.Tensor, source_q, *, gen, jitter_only: bool = False):
        """Starts for N source grasps: (N S, 4, 4) poses, (N S, C) joints, (N S,) source rows, (N S,) start kinds."""
        cfg, kin, N = self.cfg, self.kin, len(targets)
        S = cfg.starts
        matched = self.matched_joints(source_q)
        rest = self._inside(kin.rest_pose().expand(N, -1))
        closed = self._inside(rest + 0.25 * self._closing * self._range)
        builders = {
            "match_fit": lambda: (self.align(targets, matched), matched),
            "rest_fit": lambda: (self.align(targets, rest), rest),
            "match_frame": lambda: (source_pose.to(matched), matched),
            "closed_fit": lambda: (self.align(targets, closed), closed),
        }
        Ts, qs, kinds = [], [], []
        for s in range(S):
            kind = START_KINDS[s] if s < 4 and not jitter_only else "jitter"
            if kind == "jitter":
                base = ("match_fit", "rest_fit")[s % 2]
                T, q = builders[base]()
                T = self._jitter(T, gen)
            else:
                T, q = builders[kind]()
            Ts.append(T)
            qs.append(q)
            kinds.append(START_KINDS.index(kind))
        T0 = torch.stack(Ts, 1).reshape(N * S, 4, 4)
        q0 = torch.stack(qs, 1).reshape(N * S, -1)
        rows = torch.arange(N).repeat_interleave(S)
        return T0, q0, rows, torch.tensor(kinds).repeat(N)

    def _jitter(self, T: torch.Tensor, gen) -> torch.Tensor:
        """Rotate each pose about its palm centre and shift it, by normal draws of the configured spread."""
        cfg = self.cfg
        rv = torch.as_tensor(gen.normal(size=(len(T), 3)) * cfg.jitter_rotation, dtype=T.dtype)
        dt = torch.as_tensor(gen.normal(size=(len(T), 3)) * cfg.jitter_translation, dtype=T.dtype)
        R = T[:, :3, :3] @ rotvec_matrix(rv)
        c = self.kin.palm_centre.to(T)
        out = T.clone()
        out[:, :3, :3] = R
        out[:, :3, 3] = T[:, :3, 3] + (T[:, :3, :3] @ c) - (R @ c) + dt
        return out

    # -- the IK ----------------------------------------------------------------------------------------------------
    def solve(
        self,
        targets: torch.Tensor,
        T0: torch.Tensor,
        q0: torch.Tensor,
        *,
        sdf: ObjectSDF | None = None,
        object_pose: tuple[np.ndarray, np.ndarray] | None = None,
        fit_iterations: int | None = None,
        steps: int | None = None,
    ) -> IKResult:
        """Solve (B, 4, 4) base poses and (B, C) joints from (T0, q0) for (B, P, 3) key point targets.

        With `sdf` (the object's signed distance in its frame) and `object_pose` (its world pose: position,
        quaternion x y z w; targets and poses are then in the world, the table top at z = 0), the penetration,
        table and closing terms join; without, the problem is the key points alone (plus self-collision).
        Two phases: `fit` (Levenberg-Marquardt on the key points, `fit_iterations`), then Adam on the whole energy
        (`steps`); the arguments override the config's counts.
        """
        cfg, kin = self.cfg, self.kin
        dt = kin.lower.dtype
        targets, T0, q0 = targets.to(dt), T0.to(dt), q0.to(dt)
        Ro = po = None
        if sdf is not None:
            if object_pose is None:
                raise ValueError("GraspMapper.solve: an sdf needs the object's world pose (object_pose)")
            Ro = torch.as_tensor(quat_to_matrix(np.asarray(object_pose[1], dtype=np.float64)), dtype=dt)
            po = torch.as_tensor(np.asarray(object_pose[0], dtype=np.float64), dtype=dt)
        B = len(T0)
        n_fit = cfg.fit_iterations if fit_iterations is None else int(fit_iterations)
        n_steps = cfg.steps if steps is None else int(steps)
        if n_fit > 0:
            T0, q0 = self.fit(targets, T0, q0, iterations=n_fit)
        t = T0[:, :3, 3].clone().requires_grad_()
        w = torch.zeros(B, 3, dtype=dt, requires_grad=True)
        frac = ((q0 - kin.lower) / self._range).clamp(1e-4, 1 - 1e-4)
        u = torch.log(frac / (1 - frac)).requires_grad_()
        lrs = (cfg.lr_translation, cfg.lr_rotation, cfg.lr_joints)
        opt = torch.optim.Adam([{"params": [p], "lr": lr} for p, lr in zip((t, w, u), lrs, strict=True)])
        for step in range(n_steps):
            for g, lr in zip(opt.param_groups, lrs, strict=True):
                g["lr"] = lr * (1.0 - 0.9 * step / n_steps)
            opt.zero_grad(set_to_none=True)
            energy, *_ = self._energy(T0, t, w, u, targets, sdf, Ro, po, self_term=step % cfg.self_every == 0)
            energy.sum().backward()
            opt.step()
        with torch.no_grad():
            energy, parts, err, kp = self._energy(T0, t, w, u, targets, sdf, Ro, po, self_term=True)
            T = torch.eye(4, dtype=dt).repeat(B, 1, 1)
            T[:, :3, :3], T[:, :3, 3] = T0[:, :3, :3] @ rotvec_matrix(w), t
            q = kin.lower + self._range * torch.sigmoid(u)
        return IKResult(
            T.double().numpy(),
            q.double().numpy(),
            energy.double().numpy(),
            {k: v.double().numpy() for k, v in parts.items()},
            err.double().numpy(),
            kp.double().numpy(),
        )

    def fit(
        self, targets: torch.Tensor, T0: torch.Tensor, q0: torch.Tensor, *, iterations: int
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The first phase: `fit_key_points` (Levenberg-Marquardt on the weighted key point error alone) from
        (B, 4, 4) poses and (B, C) joints; joints kept a little inside their limits."""
        return fit_key_points(self._jac, targets, self.weights, T0, q0, iterations=iterations, clamp=self._inside)

    def _energy(self, T0, t, w, u, targets, sdf, Ro, po, *, self_term: bool):
        cfg, kin = self.cfg, self.kin
        R = T0[:, :3, :3] @ rotvec_matrix(w)
        q = kin.lower + self._range * torch.sigmoid(u)
        links = kin.link_poses(q)
        kp = torch.einsum("bij,bpj->bpi", R, kin.key_points(q, link_poses=links)) + t[:, None]
        sq = (kp - targets).square().sum(-1)  # (B, P)
        key = (sq * self.weights).sum(1)
        zero = torch.zeros_like(key)
        pen = table = close = contact = zero
        total = cfg.w_key * key
        if sdf is not None:
            p_world = torch.einsum("bij,bnj->bni", R, kin.surface_points(q, link_poses=links)) + t[:, None]
            d = sdf((p_world - po) @ Ro)
            pen = torch.relu(-d).sum(1)
            table = torch.relu(self.synth.cfg.table_clearance - p_world[..., 2]).sum(1)
            close = (self._closing * (q - kin.lower) / self._range).sum(1)
            total = total + cfg.w_pen * pen + cfg.w_table * table - cfg.w_close * close
            if cfg.w_contact > 0:
                cand = self.synth.finger_candidates
                dc = d[:, cand.clamp_min(0)]
                dc = torch.where(cand >= 0, dc, torch.ones_like(dc))
                contact = dc.clamp_min(0.0).min(-1).values.sum(1)
                total = total + cfg.w_contact * contact
        self_col = zero
        if self_term and cfg.w_self > 0:
            self_col = kin.self_collision(q, link_poses=links)
            total = total + cfg.w_self * self_col
        parts = {"key": key, "pen": pen, "table": table, "self": self_col, "close": close, "contact": contact}
        return total, parts, sq.detach().sqrt(), kp.detach()

    # -- one object ------------------------------------------------------------------------------------------------
    def run(
        self,
        asset,
        source_pose: np.ndarray,
        source_q: np.ndarray,
        object_pose: tuple[np.ndarray, np.ndarray] | None = None,
        *,
        seed: int = 0,
        jitter_only: bool = False,
    ) -> MappedCandidates:
        """Map a batch of source grasps on one object resting on the table to candidates of the target hand.

        Args:
            asset: a `crossgrasp.objects.ObjectAsset`.
            source_pose: (N, 4, 4) the source hand frame poses in the object's frame (as the store keeps them).
            source_q: (N, C_source) their joints.
            object_pose: the settled object's world pose (position, quaternion x y z w), default as in
                `GraspSynthesizer.run`.
            seed: seeds the jittered starts.
            jitter_only: every start jittered (the rounds after the first).
        """
        start = time.perf_counter()
        mesh = asset.mesh
        if object_pose is None:
            object_pose = (np.array([0.0, 0.0, -mesh.bounds[0][2]]), np.array([0.0, 0.0, 0.0, 1.0]))
        source_pose = np.asarray(source_pose, dtype=np.float64).reshape(-1, 4, 4)
        T_obj = np.eye(4)
        T_obj[:3, :3] = quat_to_matrix(np.asarray(object_pose[1], dtype=np.float64))
        T_obj[:3, 3] = np.asarray(object_pose[0], dtype=np.float64)
        src_world = torch.as_tensor(T_obj @ source_pose, dtype=self.kin.lower.dtype)
        targets = self.source_key_points(src_world, source_q)
        gen = np.random.default_rng(seed)
        T0, q0, rows, kinds = self.initial(targets, src_world, source_q, gen=gen, jitter_only=jitter_only)
        query = asset.query()
        sc = self.synth.cfg
        sdf = ObjectSDF.from_query(query, mesh.bounds[0], mesh.bounds[1], cell=sc.sdf_cell, margin=sc.sdf_margin)
        t_ik = time.perf_counter()
        res = self.solve(targets[rows], T0, q0, sdf=sdf, object_pose=object_pose)
        ik_seconds = time.perf_counter() - t_ik
        check = self.synth.geometric_check(res.hand_pose, res.q, query, object_pose)
        terms = {**res.terms, "self": check["self_collision"], "table": check["table"]}
        return MappedCandidates(
            hand_pose=res.hand_pose,
            q=res.q,
            energy=res.energy,
            contact_distance=check["contact"],
            penetration=check["penetration"],
            self_collision=check["self_collision"],
            passed=check["passed"],
            seconds=time.perf_counter() - start,
            terms=terms,
            source_index=rows.numpy(),
            start=kinds.numpy(),
            key_error=res.key_error,
            key_points=res.key_points,
            ik_seconds=ik_seconds,
        )

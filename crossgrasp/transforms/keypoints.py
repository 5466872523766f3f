"""`KeyPointTransform`: joint angles + base pose -> s_key, key points, posed hand surface points, palm frame.

Example:
    >>> import torch
    >>> from tensordict import TensorDict
    >>> from crossgrasp.hands import load_hand
    >>> t = KeyPointTransform("allegro", num_surface_points=1000)
    >>> spec = load_hand("allegro")
    >>> td = TensorDict(qpos=torch.tensor(spec.rest_pose), base_pos=torch.zeros(3), base_quat=torch.tensor([0.0, 0, 0, 1]))
    >>> out = t(td)
    >>> out["s_key"].shape, out["hand_points"].shape  # 6 (K + 1) with K = 4
    (torch.Size([30]), torch.Size([1000, 3]))
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.envs import Transform

from crossgrasp import keys
from crossgrasp.hands import HandKinematics, HandSpec
from crossgrasp.transforms._common import batch_of, flat, require, resolve_kinematics, set_specs, unflat

__all__ = ["KeyPointTransform"]


class KeyPointTransform(Transform):
    """The paper's semantic key points (PAPER_FACTS.md section 2) and the posed hand cloud the IBS needs.

    Reads the actuated joint angles and the root link's world pose; writes (per item of the batch)
    - `s_key` (6(K+1),): [r, p_0, p_1^0, p_1^1, ..., p_K^0, p_K^1], r the hand frame's rotation vector in the world,
      the key points in the hand frame (origin p_0 at the palm root);
    - `key_points` (2K+1, 3): the same key points;
    - `palm_frame` (4, 4): the hand frame moved to the palm centre, in the world;
    - with `surface=True`: `hand_points` / `hand_normals` (Nh, 3) world frame, `hand_component` (Nh,) (0 = palm,
      k = finger k) and `hand_side` (Nh,) (a_g = rest-pose normal . d_up), for the IBS and contact-map transforms.

    Args:
        hand: a hand name, YAML path, `HandSpec` or `HandKinematics`.
        num_surface_points: Nh, points sampled evenly over the link meshes (the paper: 13,000).
        surface: also write the posed surface points (needed by `IBSTransform` / `ContactMapTransform`).
        dtype: the kinematics' dtype (float32 is accurate to ~1e-7 m here and twice as fast).
        qpos_key, base_pos_key, base_quat_key: the inputs (quaternion x y z w).
        key_point_qpos_key: the joints the key points (`s_key`, `key_points`) are taken at when not `qpos_key`'s,
            e.g. `keys.JOINT_TARGET` (where the hand is driven to, beside an adapter that stands there); the surface
            points, which the IBS is computed against, stay at `qpos_key`'s (the hand where it is).
    """

    def __init__(
        self,
        hand: str | HandSpec | HandKinematics,
        *,
        num_surface_points: int = 13000,
        surface: bool = True,
        dtype: torch.dtype = torch.float32,
        qpos_key: str = keys.QPOS,
        base_pos_key: str = keys.BASE_POS,
        base_quat_key: str = keys.BASE_QUAT,
        key_point_qpos_key: str | None = None,
    ) -> None:
        out = [keys.S_KEY, keys.KEY_POINTS, keys.PALM_FRAME]
        if surface:
            out += [keys.HAND_POINTS, keys.HAND_NORMALS, keys.HAND_COMPONENT, keys.HAND_SIDE]
        extra = [key_point_qpos_key] if key_point_qpos_key not in (None, qpos_key) else []
        super().__init__(in_keys=[qpos_key, base_pos_key, base_quat_key, *extra], out_keys=out)
        self.kin = resolve_kinematics(hand, num_surface_points, dtype)
        self.surface = surface

    @property
    def spec(self) -> HandSpec:
        return self.kin.spec

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        qk, pk, rk = self.in_keys[:3]
        hint = "GraspEnv emits it; any env must provide qpos (C,), base_pos (3,) and base_quat (4,: x y z w)"
        q = require(next_tensordict, qk, type(self).__name__, hint)
        q_kp = q if len(self.in_keys) == 3 else require(next_tensordict, self.in_keys[3], type(self).__name__, hint)
        batch = batch_of(next_tensordict, qk, 1, type(self).__name__, hint)
        dt = self.kin.lower.dtype
        C = self.spec.dof
        checked = [(qk, q)] if q_kp is q else [(qk, q), (self.in_keys[3], q_kp)]
        for key, v in checked:
            if v.shape[-1] != C:
                raise ValueError(f"{key} has {v.shape[-1]} joint angles, but the hand {self.spec.name!r} has {C}")
        qf = flat(q, batch).to(dt)
        pos = flat(require(next_tensordict, pk, type(self).__name__, hint), batch).to(dt)
        quat = flat(require(next_tensordict, rk, type(self).__name__, hint), batch).to(dt)
        with torch.no_grad():
            T_world = self.kin.hand_to_world(pos, quat)  # (B, 4, 4) the hand frame
            links = self.kin.link_poses(qf)
            kp = self.kin.key_points(qf, links) if q_kp is q else self.kin.key_points(flat(q_kp, batch).to(dt))
            s_key = torch.cat([self.kin.rotvec(T_world), kp.flatten(1)], dim=1)
            palm = T_world.clone()
            palm[:, :3, 3] = (T_world[:, :3, :3] @ self.kin.palm_centre) + T_world[:, :3, 3]
            out = {keys.S_KEY: s_key, keys.KEY_POINTS: kp, keys.PALM_FRAME: palm}
            if self.surface:
                pts, nrm = self.kin.surface_points(qf, normals=True, link_poses=links)
                R, t = T_world[:, None, :3, :3], T_world[:, None, :3, 3]
                out[keys.HAND_POINTS] = (R @ pts.unsqueeze(-1)).squeeze(-1) + t
                out[keys.HAND_NORMALS] = (R @ nrm.unsqueeze(-1)).squeeze(-1)
                B = len(qf)
                out[keys.HAND_COMPONENT] = self.kin.surface_component.expand(B, -1).clone()
                out[keys.HAND_SIDE] = self.kin.surface_side.to(torch.float32).expand(B, -1).clone()
        for k, v in out.items():
            v = v.to(torch.float32) if v.is_floating_point() else v
            next_tensordict.set(k, unflat(v, batch))
        return next_tensordict

    forward = _call

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict_reset)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        K, Nh = self.spec.num_fingers, len(self.kin.surface_link)
        f32 = torch.float32
        specs = {
            keys.S_KEY: Unbounded(shape=(6 * (K + 1),), dtype=f32),
            keys.KEY_POINTS: Unbounded(shape=(2 * K + 1, 3), dtype=f32),
            keys.PALM_FRAME: Unbounded(shape=(4, 4), dtype=f32),
        }
        if self.surface:
            specs[keys.HAND_POINTS] = Unbounded(shape=(Nh, 3), dtype=f32)
            specs[keys.HAND_NORMALS] = Unbounded(shape=(Nh, 3), dtype=f32)
            specs[keys.HAND_COMPONENT] = Bounded(low=0, high=K, shape=(Nh,), dtype=torch.int64)
            specs[keys.HAND_SIDE] = Bounded(low=-1.0, high=1.0, shape=(Nh,), dtype=f32)
        return set_specs(observation_spec, specs)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(hand={self.spec.name!r}, surface_points={len(self.kin.surface_link)})"

"""`ToyGraspEnv`: a tiny TorchRL env without physics that emits GraspEnv's raw keys (a template for your own env).

A sphere rests on a table; a hand hovers above it and moves kinematically: each action's deltas are added to the base
pose and the joints (clipped to the limits). There is no contact, no reward (always 0) and no stop rule. It exists to
test the transforms (`crossgrasp.transforms`) away from PyBullet, and to show what an env needs to emit to use them:
`qpos`, `base_pos`, `base_quat` (x y z w) and `scene_points`, `scene_is_object` (and optionally `scene_normals`).

Example:
    >>> from torchrl.envs.utils import check_env_specs
    >>> env = ToyGraspEnv(hand="allegro")
    >>> check_env_specs(env)
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Bounded, Composite, Unbounded
from torchrl.envs import EnvBase

from crossgrasp import keys
from crossgrasp.envs.poses import initial_pose
from crossgrasp.envs.specs import done_spec
from crossgrasp.envs.static_scene import table_grid
from crossgrasp.geometry.rotations import matrix_to_quat, quat_to_matrix, rotvec_to_quat
from crossgrasp.hands import HandKinematics, HandSpec, load_hand
from crossgrasp.layout import ACTION_LAYOUT

__all__ = ["ToyGraspEnv"]


def _sphere(radius: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    i = np.arange(n) + 0.5
    phi, theta = np.arccos(1 - 2 * i / n), np.pi * (1 + 5**0.5) * i
    nrm = np.stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)], axis=1)
    return radius * nrm, nrm


class ToyGraspEnv(EnvBase):
    """A hand above a sphere on a table, moved kinematically by joint-space deltas (GraspEnv's action layout).

    Args:
        hand: a hand name, YAML path or spec.
        radius: the sphere's radius (m); distance: the palm centre's start distance from the sphere centre (m).
        sphere_points, table_spacing: the scene cloud.
        max_steps: truncation.
    """

    _has_frame_skip = True
    batch_locked = True

    def __init__(
        self,
        *,
        hand: str | HandSpec = "shadow",
        radius: float = 0.03,
        distance: float = 0.09,
        sphere_points: int = 512,
        table_spacing: float = 0.02,
        max_steps: int = 50,
        seed: int = 0,
        device: str | torch.device = "cpu",
    ) -> None:
        super().__init__(device=device, batch_size=torch.Size([]))
        self.spec = hand if isinstance(hand, HandSpec) else load_hand(hand)
        self.max_steps = max_steps
        pts, nrm = _sphere(radius, sphere_points)
        centre = np.array([0.0, 0.0, radius])
        table = table_grid(0.3, table_spacing)
        self._scene = torch.as_tensor(np.concatenate([pts + centre, table]), dtype=torch.float32)
        self._normals = torch.as_tensor(
            np.concatenate([nrm, np.tile([0, 0, 1.0], (len(table), 1))]), dtype=torch.float32
        )
        self._is_obj = torch.zeros(len(self._scene), dtype=torch.bool)
        self._is_obj[:sphere_points] = True
        kin = HandKinematics(self.spec, num_surface_points=100, dtype=torch.float64)
        T_hand = initial_pose(centre, distance, np.deg2rad(60), 0.0, kin.palm_centre.numpy())
        self._T0 = T_hand @ kin.root_in_hand.numpy()  # the root link's start pose
        self._lower, self._upper = np.asarray(self.spec.lower), np.asarray(self.spec.upper)
        C, ns = self.spec.dof, len(self._scene)
        f32 = torch.float32
        self.observation_spec = Composite(
            {
                keys.QPOS: Unbounded(shape=(C,), dtype=f32),
                keys.JOINT_TARGET: Unbounded(shape=(C,), dtype=f32),
                keys.BASE_POS: Unbounded(shape=(3,), dtype=f32),
                keys.BASE_QUAT: Unbounded(shape=(4,), dtype=f32),
                keys.SCENE_POINTS: Unbounded(shape=(ns, 3), dtype=f32),
                keys.SCENE_NORMALS: Unbounded(shape=(ns, 3), dtype=f32),
                keys.SCENE_IS_OBJECT: Binary(n=ns, shape=(ns,), dtype=torch.bool),
            }
        )
        high = ACTION_LAYOUT.env_high(C, dtype=f32)  # GraspEnv's default bounds
        self.action_spec = Bounded(low=-high, high=high, shape=(ACTION_LAYOUT.env_dim(C),), dtype=f32)
        self.reward_spec = Unbounded(shape=(1,), dtype=f32)
        self.full_done_spec = done_spec()
        self._set_seed(seed)

    def _set_seed(self, seed: int | None) -> None:
        self.rng = np.random.default_rng(0 if seed is None else seed)

    def _obs(self) -> dict:
        f32 = torch.float32
        return {
            keys.QPOS: torch.as_tensor(self._q, dtype=f32),
            keys.JOINT_TARGET: torch.as_tensor(self._q, dtype=f32),  # no lag: the joints are where they are set
            keys.BASE_POS: torch.as_tensor(self._pos, dtype=f32),
            keys.BASE_QUAT: torch.as_tensor(self._quat, dtype=f32),
            keys.SCENE_POINTS: self._scene.clone(),
            keys.SCENE_NORMALS: self._normals.clone(),
            keys.SCENE_IS_OBJECT: self._is_obj.clone(),
        }

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        noise = self.rng.uniform(-0.05, 0.05, self.spec.dof)
        self._q = np.clip(np.asarray(self.spec.rest_pose) + noise, self._lower, self._upper)
        self._pos, self._quat = self._T0[:3, 3].copy(), matrix_to_quat(self._T0[:3, :3])
        self._t = 0
        false = torch.tensor([False])
        return TensorDict({**self._obs(), "done": false, "terminated": false.clone(), "truncated": false.clone()}, [])

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        a = tensordict.get("action").detach().double().cpu().numpy()
        if not np.all(np.isfinite(a)):
            raise ValueError("ToyGraspEnv: the action has non-finite entries")
        a = np.clip(a, -self.action_spec.space.high.double().numpy(), self.action_spec.space.high.double().numpy())
        dp, dr, dq, _ = ACTION_LAYOUT.split_env(a, self.spec.dof)
        self._pos = self._pos + dp
        R = quat_to_matrix(rotvec_to_quat(dr)) @ quat_to_matrix(self._quat)
        self._quat = matrix_to_quat(R)
        self._q = np.clip(self._q + dq, self._lower, self._upper)
        self._t += 1
        trunc = torch.tensor([self._t >= self.max_steps])
        out = {**self._obs(), "reward": torch.zeros(1), "done": trunc, "terminated": torch.tensor([False])}
        out["truncated"] = trunc.clone()
        return TensorDict(out, [])

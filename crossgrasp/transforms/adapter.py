"""`AdapterTransform`: the policy's gripper-agnostic action -> the env's joint-space action (the action side).

Policy action (6K + 7,), per step: the displacements of each finger's two key points in the hand frame
[finger 1 middle xyz, finger 1 tip xyz, ..., finger K tip xyz] (6K, m), the base translation dp (3, world, m), the base
rotation change dr (3, rotation vector, world, rad) and the stop value (1, in [-1, 1]).
Env action (C + 7,): [dp, dr, dq (C), stop], as `GraspEnv` takes it. Both layouts and their default bounds are
`crossgrasp.layout.ActionLayout`'s.

Any adapter module with the interface `adapter(qpos (B, C), key_points (B, 2K+1, 3), displacement (B, K, 2, 3)) ->
dq (B, C)` plugs in: the damped least-squares `JacobianAdapter` is the default, the learned MLP adapter of
`crossgrasp.adaptation` the paper's choice. The adapter runs under `torch.inference_mode` (the joint change is an env
action, never differentiated; the action returned is an ordinary tensor); an adapter that needs autograd inside its
forward (`OptimisationIK`) says so with a true `needs_autograd` attribute and then runs under `torch.no_grad`. The
transform follows TorchRL's `ActionDiscretizer` pattern: the policy-side spec goes to `full_action_spec`; with a
distinct `env_action_key`, the env-side one moves to `full_state_spec`.

Example:
    >>> t = AdapterTransform("allegro")
    >>> t.action_dim  # 6 K + 7 with K = 4
    31
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torch import nn
from torchrl.data import Bounded, Composite
from torchrl.envs import Transform

from crossgrasp import keys
from crossgrasp.hands import HandKinematics, HandSpec
from crossgrasp.hands.jacobian import JacobianAdapter
from crossgrasp.layout import ACTION_LAYOUT, ActionLayout
from crossgrasp.transforms._common import batch_of, flat, require, resolve_kinematics, unflat

__all__ = ["AdapterTransform"]


class AdapterTransform(Transform):
    """Turns key point displacements into joint changes through an adapter module; passes dp, dr, stop through.

    Args:
        hand: a hand name, YAML path, `HandSpec` or `HandKinematics`.
        adapter: the adapter module (see the module docstring); `JacobianAdapter(kin)` when None.
        max_keypoint: the policy's per-step bound on each key point displacement coordinate (m).
        max_translation, max_rotation: the policy's bounds on dp (m) and dr (rad); the env clips again.
        max_joint: joint changes are clipped to this (rad), the env's per-step bound.
        (The four bounds default to `crossgrasp.layout.ACTION_LAYOUT`'s.)
        action_key: the policy's action; env_action_key: the env's (the same key by default: the env then sees the joint
            action while the data the collector returns, and the replay buffer stores, keep the policy's action).
        qpos_key: the current joint angles, read from the data the policy acted on.
        override_key: where the data holds a joint-space action under this key (an expert acting in joint space
            beside a policy, e.g. DAgger's teacher), the env gets that action instead of the adapter's (checked for
            its size and finite values); the policy's action stays in the data.
    """

    def __init__(
        self,
        hand: str | HandSpec | HandKinematics,
        adapter: nn.Module | None = None,
        *,
        max_keypoint: float = ACTION_LAYOUT.max_keypoint,
        max_translation: float = ACTION_LAYOUT.max_translation,
        max_rotation: float = ACTION_LAYOUT.max_rotation,
        max_joint: float = ACTION_LAYOUT.max_joint,
        action_key: str = "action",
        env_action_key: str = "action",
        qpos_key: str = keys.QPOS,
        override_key: str = "expert_env_action",
    ) -> None:
        super().__init__(in_keys=[], out_keys=[], in_keys_inv=[env_action_key], out_keys_inv=[action_key])
        for name, v in (("max_keypoint", max_keypoint), ("max_translation", max_translation),
                        ("max_rotation", max_rotation), ("max_joint", max_joint)):  # fmt: skip
            if not v > 0:
                raise ValueError(f"{name} must be > 0, got {v!r}")
        self.kin = resolve_kinematics(hand, 2000, torch.float32)
        self.adapter = adapter if adapter is not None else JacobianAdapter(self.kin)
        self.qpos_key, self.max_joint, self.override_key = qpos_key, max_joint, override_key
        self.layout = ActionLayout(
            max_keypoint=max_keypoint, max_translation=max_translation, max_rotation=max_rotation, max_joint=max_joint
        )
        self.register_buffer("high", self.layout.policy_high(self.kin.spec.num_fingers))

    @property
    def action_dim(self) -> int:
        """6K + 7, the policy's action size."""
        return len(self.high)

    @property
    def spec(self) -> HandSpec:
        return self.kin.spec

    def joint_action(self, action: torch.Tensor, qpos: torch.Tensor) -> torch.Tensor:
        """(B, 6K+7) policy actions at (B, C) joint angles -> (B, C+7) env actions."""
        K, C = self.spec.num_fingers, self.spec.dof
        if action.shape[-1] != self.action_dim:
            raise ValueError(
                f"AdapterTransform({self.spec.name!r}) expects policy actions of size 6K+7 = {self.action_dim}, "
                f"got {action.shape[-1]}"
            )
        if qpos.shape[-1] != C:
            raise ValueError(f"{self.qpos_key} has {qpos.shape[-1]} joint angles, the hand {self.spec.name!r} has {C}")
        if not torch.isfinite(action).all():
            bad = torch.nonzero(~torch.isfinite(action).all(0)).flatten().tolist()
            raise ValueError(f"the policy action has non-finite entries at indices {bad}; expected finite values")
        a = torch.maximum(torch.minimum(action.to(self.high.dtype), self.high), -self.high)
        q = qpos.to(self.kin.lower.dtype)
        disp, dp, dr, stop = self.layout.split_policy(a, K)
        # inference mode (cheaper per call than no_grad: ~0.02 ms of the learned adapter's ~0.2) unless the adapter
        # optimises with autograd inside (OptimisationIK); its result is used outside as a plain, grad-free tensor
        with torch.no_grad() if getattr(self.adapter, "needs_autograd", False) else torch.inference_mode():
            kp = self.kin.key_points(q)
            dq = self.adapter(q, kp, disp)
        dq = dq.to(a.dtype).clamp(-self.max_joint, self.max_joint)
        return self.layout.join_env(dp, dr, dq, stop)

    def _inv_call(self, tensordict: TensorDictBase) -> TensorDictBase:
        who = type(self).__name__
        action = require(tensordict, self.out_keys_inv[0], who, "the policy writes it")
        qpos = require(tensordict, self.qpos_key, who, "the env's observation; keep it in the data the policy reads")
        batch = batch_of(tensordict, self.out_keys_inv[0], 1, who, "the policy writes it")
        override = tensordict.get(self.override_key, None) if self.override_key else None
        if override is not None:
            want = self.layout.env_dim(self.spec.dof)
            if override.shape[-1] != want or not torch.isfinite(override).all():
                raise ValueError(
                    f"{who}: {self.override_key!r} must be a finite joint-space action of size C+7 = {want} for "
                    f"{self.spec.name!r}, got shape {tuple(override.shape)}"
                )
            tensordict.set(self.in_keys_inv[0], override.to(action.dtype))
            return tensordict
        env_action = self.joint_action(flat(action, batch), flat(qpos, batch))
        tensordict.set(self.in_keys_inv[0], unflat(env_action.to(action.dtype), batch))
        return tensordict

    def transform_input_spec(self, input_spec: Composite) -> Composite:
        env_key, policy_key = self.in_keys_inv[0], self.out_keys_inv[0]
        env_spec = input_spec["full_action_spec", env_key]
        expected = self.layout.env_dim(self.spec.dof)
        if env_spec.shape[-1] != expected:
            raise ValueError(
                f"AdapterTransform({self.spec.name!r}) needs an env action of size C+7 = {expected} under "
                f"{env_key!r}, but the env's is {tuple(env_spec.shape)}: is the env driving the same hand?"
            )
        batch = env_spec.shape[:-1]
        policy_spec = Bounded(low=-self.high, high=self.high, shape=(self.action_dim,), dtype=env_spec.dtype)
        if len(batch):
            policy_spec = policy_spec.expand(*batch, self.action_dim)
        if policy_key != env_key:
            input_spec["full_state_spec", env_key] = env_spec.clone()
            del input_spec["full_action_spec", env_key]
        input_spec["full_action_spec", policy_key] = policy_spec
        return input_spec

    def __repr__(self) -> str:
        return f"{type(self).__name__}(hand={self.spec.name!r}, adapter={type(self.adapter).__name__})"

"""`ActionLayout`: the order and the per-step bounds of crossgrasp's two action vectors, defined once.

Two actions describe one step (the paper, docs/PAPER_FACTS.md; `crossgrasp.transforms.AdapterTransform` turns the
first into the second):

- the policy's gripper-agnostic action, (6K + 7,) for a hand of K fingers:
  ``[finger 1 middle xyz, finger 1 tip xyz, ..., finger K tip xyz (6K, m, hand frame), dp (3, m, world),
  dr (3, rad, rotation vector, world), stop (1, in [-1, 1])]``; the first 6K reshape to (K, 2, 3) (finger, key point,
  xyz);
- the env's joint-space action, (C + 7,) for a hand of C actuated joints: ``[dp (3), dr (3), dq (C, rad), stop (1)]``,
  as `crossgrasp.envs.GraspEnv` takes it.

Each entry is bounded per step by +-high: key point displacements by `max_keypoint`, dp by `max_translation`, dr by
`max_rotation`, joint changes by `max_joint` and the stop value by `max_stop`. The defaults (`ACTION_LAYOUT`) are the
numbers every default configuration uses (`EnvConfig`, `ModelConfig`, `AdapterTransform`, `DemoConfig`, the toy env,
the adapters); a configuration that sets its own bounds builds its layout with `ActionLayout.from_config`.

Pure: numpy and torch only (no PyBullet, no TorchRL), so that every layer can import it.

Example:
    >>> layout = ActionLayout()
    >>> layout.policy_dim(4), layout.env_dim(16)
    (31, 23)
    >>> layout.policy_slices(4).stop
    slice(30, 31, None)
    >>> layout.env_high_values(2)
    [0.0025, 0.0025, 0.0025, 0.025, 0.025, 0.025, 0.025, 0.025, 1.0]
    >>> layout.env_high(2).dtype, layout.env_high(2, dtype=torch.float64).shape
    (torch.float32, torch.Size([9]))
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import torch

__all__ = ["ACTION_LAYOUT", "ActionLayout", "EnvSlices", "PolicySlices"]

Array = Any  # a torch.Tensor or a numpy array (every helper keeps the kind it is given)


class PolicySlices(NamedTuple):
    """Where each part of the policy's (6K + 7,) action lies (slices of the last axis)."""

    keypoints: slice
    dp: slice
    dr: slice
    stop: slice


class EnvSlices(NamedTuple):
    """Where each part of the env's (C + 7,) action lies (slices of the last axis)."""

    dp: slice
    dr: slice
    joints: slice
    stop: slice


@dataclass(frozen=True)
class ActionLayout:
    """The two action vectors' order (see the module docstring) and their per-step bounds.

    Attributes:
        max_keypoint: the bound on each key point displacement coordinate (m) of the policy's action.
        max_translation: the bound on each coordinate of the base translation dp (m), in both actions.
        max_rotation: the bound on each coordinate of the base rotation change dr (rad), in both actions.
        max_joint: the bound on each joint change (rad) of the env's action.
        max_stop: the bound on the stop value, in both actions.

    Example:
        >>> import torch
        >>> layout = ActionLayout()
        >>> kp, dp, dr, stop = layout.split_policy(torch.arange(31.0), 4)
        >>> kp.shape, stop.tolist()
        (torch.Size([4, 2, 3]), [30.0])
        >>> bool((layout.join_policy(kp, dp, dr, stop) == torch.arange(31.0)).all())
        True
    """

    max_keypoint: float = 0.005
    max_translation: float = 0.0025
    max_rotation: float = 0.025
    max_joint: float = 0.025
    max_stop: float = 1.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not value > 0:
                raise ValueError(f"ActionLayout.{f.name} must be > 0, got {value!r}")

    @classmethod
    def from_config(cls, config: Any) -> ActionLayout:
        """The layout whose bounds are `config`'s attributes of the same names (`max_translation`, ...); a bound the
        config does not have keeps its default (e.g. `EnvConfig` has no `max_keypoint`)."""
        names = [f.name for f in dataclasses.fields(cls)]
        return cls(**{name: getattr(config, name) for name in names if hasattr(config, name)})

    # ----------------------------------------------------------------------------------------------- sizes, slices

    @staticmethod
    def policy_dim(num_fingers: int) -> int:
        """6K + 7, the size of the policy's action for K fingers."""
        return 6 * num_fingers + 7

    @staticmethod
    def env_dim(dof: int) -> int:
        """C + 7, the size of the env's action for C actuated joints."""
        return dof + 7

    @staticmethod
    def policy_slices(num_fingers: int) -> PolicySlices:
        """The slices of the policy's action: key points [0, 6K), dp, dr, stop (the last entry)."""
        n = 6 * num_fingers
        return PolicySlices(slice(0, n), slice(n, n + 3), slice(n + 3, n + 6), slice(n + 6, n + 7))

    @staticmethod
    def env_slices(dof: int) -> EnvSlices:
        """The slices of the env's action: dp [0, 3), dr [3, 6), joints [6, 6 + C), stop (the last entry)."""
        return EnvSlices(slice(0, 3), slice(3, 6), slice(6, 6 + dof), slice(6 + dof, 7 + dof))

    # ------------------------------------------------------------------------------------------------------ bounds

    def policy_high_values(self, num_fingers: int) -> list[float]:
        """The policy action's upper bounds (6K + 7 Python floats; the lower bounds are their negatives)."""
        return (
            [self.max_keypoint] * 6 * num_fingers
            + [self.max_translation] * 3
            + [self.max_rotation] * 3
            + [self.max_stop]
        )

    def env_high_values(self, dof: int) -> list[float]:
        """The env action's upper bounds (C + 7 Python floats; the lower bounds are their negatives)."""
        return [self.max_translation] * 3 + [self.max_rotation] * 3 + [self.max_joint] * dof + [self.max_stop]

    def policy_high(
        self, num_fingers: int, *, dtype: torch.dtype | None = None, device: torch.device | str | None = None
    ) -> torch.Tensor:
        """(6K + 7,) the policy action's upper bounds as a tensor (torch's default dtype unless `dtype` is given)."""
        return torch.tensor(self.policy_high_values(num_fingers), dtype=dtype, device=device)

    def env_high(
        self, dof: int, *, dtype: torch.dtype | None = None, device: torch.device | str | None = None
    ) -> torch.Tensor:
        """(C + 7,) the env action's upper bounds as a tensor (torch's default dtype unless `dtype` is given)."""
        return torch.tensor(self.env_high_values(dof), dtype=dtype, device=device)

    def policy_high_np(self, num_fingers: int) -> np.ndarray:
        """(6K + 7,) float64 the policy action's upper bounds as a numpy array."""
        return np.array(self.policy_high_values(num_fingers), dtype=np.float64)

    def env_high_np(self, dof: int) -> np.ndarray:
        """(C + 7,) float64 the env action's upper bounds as a numpy array."""
        return np.array(self.env_high_values(dof), dtype=np.float64)

    # ------------------------------------------------------------------------------------------------- split, join

    @staticmethod
    def split_policy(action: Array, num_fingers: int) -> tuple[Array, Array, Array, Array]:
        """(..., 6K + 7) policy actions -> (key points (..., K, 2, 3), dp (..., 3), dr (..., 3), stop (..., 1)).

        Works on torch tensors and numpy arrays alike (slices and reshapes, no copy where the layout allows)."""
        K = num_fingers
        _check_size(action, 6 * K + 7, f"6K + 7 for K = {K}")
        s = ActionLayout.policy_slices(K)
        kp = action[..., s.keypoints].reshape(*action.shape[:-1], K, 2, 3)
        return kp, action[..., s.dp], action[..., s.dr], action[..., s.stop]

    @staticmethod
    def join_policy(keypoints: Array, dp: Array, dr: Array, stop: Array) -> Array:
        """The inverse of `split_policy`: key points (..., K, 2, 3), dp, dr (..., 3), stop (..., 1) -> (..., 6K + 7).

        A torch tensor among the parts gives a tensor (`torch.cat`), else a numpy array (`np.concatenate`; lists such
        as ``[1.0]`` are accepted)."""
        kp = keypoints.reshape(*keypoints.shape[:-3], -1)
        return _concat([kp, dp, dr, stop])

    @staticmethod
    def split_env(action: Array, dof: int) -> tuple[Array, Array, Array, Array]:
        """(..., C + 7) env actions -> (dp (..., 3), dr (..., 3), joint changes (..., C), stop (..., 1))."""
        _check_size(action, dof + 7, f"C + 7 for C = {dof}")
        s = ActionLayout.env_slices(dof)
        return action[..., s.dp], action[..., s.dr], action[..., s.joints], action[..., s.stop]

    @staticmethod
    def join_env(dp: Array, dr: Array, joints: Array, stop: Array) -> Array:
        """The inverse of `split_env`: dp, dr (..., 3), joint changes (..., C), stop (..., 1) -> (..., C + 7)."""
        return _concat([dp, dr, joints, stop])


ACTION_LAYOUT = ActionLayout()
"""The default layout: the bounds every default configuration uses."""


def _check_size(action: Array, expected: int, what: str) -> None:
    if action.shape[-1] != expected:
        raise ValueError(f"action must be (..., {expected}) ({what}), got shape {tuple(action.shape)}")


def _concat(parts: list) -> Array:
    if any(isinstance(p, torch.Tensor) for p in parts):
        return torch.cat([torch.as_tensor(p) for p in parts], dim=-1)
    return np.concatenate([np.asarray(p) for p in parts], axis=-1)

"""`grasp_transforms`: the standard chain of the paper, as one `Compose`.

[DepthSceneTransform] -> KeyPointTransform -> IBSTransform | ContactMapTransform -> AdapterTransform
[-> ExcludeTransform of the large intermediates].
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torch import nn
from torchrl.data import Composite
from torchrl.envs import Compose, Transform

from crossgrasp import keys
from crossgrasp.geometry.ibs import IBSConfig
from crossgrasp.hands import HandKinematics, HandSpec
from crossgrasp.transforms._common import resolve_kinematics
from crossgrasp.transforms.adapter import AdapterTransform
from crossgrasp.transforms.depth import DepthSceneTransform
from crossgrasp.transforms.ibs import ContactMapTransform, IBSTransform
from crossgrasp.transforms.keypoints import KeyPointTransform

__all__ = ["INTERMEDIATES", "REPRESENTATIONS", "DropKeys", "grasp_transforms"]

REPRESENTATIONS = ("ibs", "object_contact", "gripper_contact")

#: what the chain drops with `drop_intermediates`: point clouds the policy and critic never read
INTERMEDIATES = (
    keys.HAND_POINTS, keys.HAND_NORMALS, keys.HAND_COMPONENT, keys.HAND_SIDE,
    keys.SCENE_POINTS, keys.SCENE_NORMALS, keys.SCENE_IS_OBJECT,
    keys.DEPTH, keys.SEGMENTATION, keys.CAMERA_INTRINSICS, keys.CAMERA_POSE,
)  # fmt: skip


class DropKeys(Transform):
    """Remove keys from the data and the observation spec where they are present (TorchRL's `ExcludeTransform`
    requires every key to exist, but which intermediates an env emits depends on the env and the options)."""

    def __init__(self, *drop: str) -> None:
        super().__init__(in_keys=[], out_keys=[])
        self.drop = list(drop)

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        present = [k for k in self.drop if k in next_tensordict]
        return next_tensordict.exclude(*present) if present else next_tensordict

    forward = _call

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict_reset)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        for k in self.drop:
            if k in observation_spec:
                del observation_spec[k]
        return observation_spec


ADAPTER_JOINTS = {"measured": keys.QPOS, "target": keys.JOINT_TARGET}  # where the adapter / the key points stand


def grasp_transforms(
    hand: str | HandSpec | HandKinematics,
    *,
    representation: str = "ibs",
    ibs: IBSConfig | None = None,
    num_surface_points: int = 13000,
    unit_vectors: bool = False,
    depth: bool = False,
    depth_points: int = 4096,
    adapter: nn.Module | None = None,
    adapter_joints: str = "measured",
    key_points_at: str = "measured",
    drop_intermediates: bool = False,
    seed: int = 0,
) -> Compose:
    """The observation and action transforms of one hand.

    Args:
        hand: the hand (name, YAML path, spec or kinematics).
        representation: "ibs" (the paper), "object_contact" or "gripper_contact" (its ablations); the contact maps
            are written under the key `ibs`, so the same network reads any of them.
        ibs: IBS sampling parameters (the paper's by default); its `num_points` also sizes the contact maps.
        num_surface_points: the posed hand cloud (the paper: 13,000).
        unit_vectors: add the 6 unit-vector channels.
        depth: partial observation: the scene cloud comes from the env's depth camera (`GraspEnv(camera=...)`).
        adapter: the action adapter (`JacobianAdapter` when None).
        adapter_joints: the joints the adapter stands at: "measured" (`keys.QPOS`) or "target" (`keys.JOINT_TARGET`).
        key_points_at: the joints the key points of the state are taken at (the same two; the IBS is always computed
            against the hand where it is).
        drop_intermediates: remove the large point clouds and images from the output (keeps replay buffers small).
    """
    if representation not in REPRESENTATIONS:
        raise ValueError(f"representation must be one of {REPRESENTATIONS}, got {representation!r}")
    ibs = ibs or IBSConfig()
    kin = resolve_kinematics(hand, num_surface_points, torch.float32)
    K1 = kin.spec.num_components
    parts = [DepthSceneTransform(depth_points, seed=seed)] if depth else []
    for name, value in (("adapter_joints", adapter_joints), ("key_points_at", key_points_at)):
        if value not in ADAPTER_JOINTS:
            raise ValueError(f"{name} must be one of {tuple(ADAPTER_JOINTS)}, got {value!r}")
    parts.append(KeyPointTransform(kin, key_point_qpos_key=ADAPTER_JOINTS[key_points_at]))
    if representation == "ibs":
        parts.append(IBSTransform(K1, ibs, unit_vectors=unit_vectors, seed=seed))
    else:
        mode = "object" if representation == "object_contact" else "gripper"
        parts.append(
            ContactMapTransform(
                K1, mode, num_points=ibs.num_points, unit_vectors=unit_vectors, out_key=keys.IBS, seed=seed
            )
        )
    parts.append(AdapterTransform(kin, adapter, qpos_key=ADAPTER_JOINTS[adapter_joints]))
    if drop_intermediates:
        parts.append(DropKeys(*INTERMEDIATES))
    return Compose(*parts)

"""`DepthSceneTransform`: partial observation. The scene cloud becomes what a fixed depth camera sees.

The env renders a depth image with its segmentation (`GraspEnv(camera=CameraConfig(...))`); this transform
back-projects the object and table pixels, estimates their normals from the image, and replaces `scene_points`,
`scene_normals` and `scene_is_object` with `num_points` of them. Hand pixels are dropped: the IBS takes the hand from
its model, never from the camera (DESIGN.md).

Example:
    >>> t = DepthSceneTransform(num_points=2048)
    >>> t.out_keys
    ['scene_points', 'scene_normals', 'scene_is_object']
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import Binary, Composite, Unbounded
from torchrl.envs import Transform

from crossgrasp import keys
from crossgrasp.geometry.depth import depth_normals, depth_to_points
from crossgrasp.transforms._common import batch_of, flat, require, set_specs, unflat

__all__ = ["DepthSceneTransform"]

_HINT = "create GraspEnv with camera=CameraConfig(...) so that it renders the depth image"


class DepthSceneTransform(Transform):
    """Replace the full scene cloud by the camera's visible object and table points.

    Args:
        num_points: points kept per frame (a random subset, or all plus random repeats when fewer are visible).
        object_share: the fraction of `num_points` reserved for object pixels when enough are visible (the object
            covers few pixels next to the table; without a reserve it would get a few percent of the points).
        seed: picks the points.

    When nothing of the object is visible (hidden behind the hand), every point is a table point and
    `scene_is_object` is all False; when no pixel at all is valid the cloud is zeros (documented padding).
    """

    def __init__(self, num_points: int = 4096, *, object_share: float = 0.5, seed: int = 0) -> None:
        if num_points < 1:
            raise ValueError(f"num_points must be >= 1, got {num_points}")
        if not 0.0 <= object_share <= 1.0:
            raise ValueError(f"object_share must be in [0, 1], got {object_share}")
        in_keys = [keys.DEPTH, keys.SEGMENTATION, keys.CAMERA_INTRINSICS, keys.CAMERA_POSE]
        super().__init__(in_keys=in_keys, out_keys=[keys.SCENE_POINTS, keys.SCENE_NORMALS, keys.SCENE_IS_OBJECT])
        self.num_points, self.object_share = num_points, object_share
        self.rng = np.random.default_rng(seed)

    def reseed(self, seed: int) -> None:
        """Restart the point picking's random stream (`crossgrasp.eval.episodes.reseed_episode`)."""
        self.rng = np.random.default_rng(seed)

    def _pick(self, n_obj: int, n_tab: int) -> tuple[np.ndarray, np.ndarray]:
        """Indices into the object and table pixel lists, num_points in all."""
        n = self.num_points
        want_obj = min(n_obj, round(n * self.object_share)) if n_tab else n_obj
        if n_tab == 0:
            want_obj = n
        want_tab = n - want_obj

        def take(avail: int, k: int) -> np.ndarray:
            if k == 0 or avail == 0:
                return np.zeros(0, dtype=np.int64)
            if avail >= k:
                return self.rng.choice(avail, k, replace=False)
            return np.concatenate([np.arange(avail), self.rng.integers(avail, size=k - avail)])

        return take(n_obj, want_obj), take(n_tab, want_tab)

    def _frame(self, depth, seg, K, T) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n = self.num_points
        normals = depth_normals(depth, K, T)
        out = []
        for label in (keys.SEG_OBJECT, keys.SEG_TABLE):
            pts, pix = depth_to_points(depth, K, T, seg == label, return_pixels=True)
            out.append((pts, normals[pix[:, 0], pix[:, 1]]))
        (po, no), (pt, nt) = out
        io, it = self._pick(len(po), len(pt))
        pts = np.concatenate([po[io], pt[it]]) if len(io) + len(it) else np.zeros((n, 3))
        nrm = np.concatenate([no[io], nt[it]]) if len(io) + len(it) else np.zeros((n, 3))
        is_obj = np.zeros(n, dtype=bool)
        is_obj[: len(io)] = True
        return pts, nrm, is_obj

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        who = type(self).__name__
        batch = batch_of(next_tensordict, keys.DEPTH, 2, who, _HINT)
        depth = flat(require(next_tensordict, keys.DEPTH, who, _HINT), batch).double().numpy()
        seg = flat(require(next_tensordict, keys.SEGMENTATION, who, _HINT), batch).numpy()
        Ks = flat(require(next_tensordict, keys.CAMERA_INTRINSICS, who, _HINT), batch).double().numpy()
        Ts = flat(require(next_tensordict, keys.CAMERA_POSE, who, _HINT), batch).double().numpy()
        res = [self._frame(depth[b], seg[b], Ks[b], Ts[b]) for b in range(len(depth))]
        for i, key in enumerate(self.out_keys):
            value = torch.from_numpy(np.stack([r[i] for r in res]))
            next_tensordict.set(key, unflat(value.float() if value.is_floating_point() else value, batch))
        return next_tensordict

    forward = _call

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict_reset)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        n = self.num_points
        specs = {
            keys.SCENE_POINTS: Unbounded(shape=(n, 3), dtype=torch.float32),
            keys.SCENE_NORMALS: Unbounded(shape=(n, 3), dtype=torch.float32),
            keys.SCENE_IS_OBJECT: Binary(n=n, shape=(n,), dtype=torch.bool),
        }
        return set_specs(observation_spec, specs)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(num_points={self.num_points}, object_share={self.object_share})"

"""`IBSTransform` and `ContactMapTransform`: the interaction representation the policy sees, from point clouds.

Both read the posed hand cloud written by `KeyPointTransform` and the scene cloud of the env (or of
`DepthSceneTransform`), and never touch a simulator, so any env that emits those keys can use them.

Example:
    >>> from crossgrasp.geometry.ibs import IBSConfig
    >>> t = IBSTransform(6, IBSConfig(num_points=512))
    >>> t.out_keys[:2]
    ['ibs', 'ibs_valid']
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import Binary, Composite, Unbounded
from torchrl.envs import Transform

from crossgrasp import keys
from crossgrasp.geometry.contact_map import CONTACT_MAP_MODES, contact_map
from crossgrasp.geometry.ibs import IBSConfig, IBSSampler, ibs_contacts, ibs_feature_dim, ibs_features
from crossgrasp.hands import HandSpec
from crossgrasp.transforms._common import batch_of, flat, require, set_specs, unflat

__all__ = ["ContactMapTransform", "IBSTransform"]

_HAND_HINT = "put a KeyPointTransform (surface=True) before this transform"
_SCENE_HINT = "GraspEnv emits the scene cloud; with a depth camera, put DepthSceneTransform before this transform"


def _components(hand: int | HandSpec) -> int:
    n = hand.num_components if isinstance(hand, HandSpec) else int(hand)
    if n < 2:
        raise ValueError(f"a hand has at least 2 components (palm + one finger), got {n}")
    return n


class _PointFeatureTransform(Transform):
    """Reads hand + scene clouds per batch item, writes an (n, F) feature block (shared by IBS and contact maps)."""

    def __init__(self, num_components: int, num_points: int, unit_vectors: bool, out_keys: list[str]) -> None:
        in_keys = [keys.HAND_POINTS, keys.HAND_COMPONENT, keys.HAND_SIDE, keys.PALM_FRAME]
        in_keys += [keys.SCENE_POINTS, keys.SCENE_IS_OBJECT]
        super().__init__(in_keys=in_keys, out_keys=out_keys)
        self.num_components, self.num_points, self.unit_vectors = num_components, num_points, unit_vectors

    @property
    def feature_dim(self) -> int:
        """F, channels per point (see `crossgrasp.geometry.ibs.ibs_feature_dim`)."""
        return ibs_feature_dim(self.num_components, self.unit_vectors)

    def _items(self, td: TensorDictBase):
        """Per batch item: numpy arrays of the inputs (and the batch shape)."""
        who = type(self).__name__
        batch = batch_of(td, keys.HAND_POINTS, 2, who, _HAND_HINT)

        def get(key: str, hint: str, optional: bool = False):
            v = td.get(key, None) if optional else require(td, key, who, hint)
            return None if v is None else flat(v, batch).detach().cpu().numpy()

        raw_scene = td.get(keys.SCENE_POINTS, None)
        if raw_scene is not None and (raw_scene.ndim < 2 or raw_scene.shape[-2] == 0):
            raise ValueError(
                f"{who}: {keys.SCENE_POINTS} is empty (shape {tuple(raw_scene.shape)}); the IBS needs a scene cloud "
                "(..., N, 3) with N >= 1 (the object's and the table's points)"
            )
        hand = get(keys.HAND_POINTS, _HAND_HINT)
        out = {
            "hand": hand,
            "hand_normals": get(keys.HAND_NORMALS, _HAND_HINT, optional=True),
            "comp": get(keys.HAND_COMPONENT, _HAND_HINT),
            "side": get(keys.HAND_SIDE, _HAND_HINT),
            "palm": get(keys.PALM_FRAME, _HAND_HINT),
            "scene": get(keys.SCENE_POINTS, _SCENE_HINT),
            "scene_normals": get(keys.SCENE_NORMALS, _SCENE_HINT, optional=True),
            "is_obj": get(keys.SCENE_IS_OBJECT, _SCENE_HINT).astype(bool),
        }
        scene, is_obj = out["scene"], out["is_obj"]
        if is_obj.shape[:-1] != scene.shape[:-2] or is_obj.shape[-1] != scene.shape[-2]:
            raise ValueError(
                f"{who}: {keys.SCENE_IS_OBJECT} has shape {tuple(is_obj.shape)}, {keys.SCENE_POINTS} "
                f"{tuple(scene.shape)}: it must flag each scene point, shape {tuple(scene.shape[:-1])}"
            )
        if out["comp"].max(initial=0) >= self.num_components:
            raise ValueError(
                f"{who} was built for {self.num_components} hand components, but the hand cloud has component ids up "
                f"to {int(out['comp'].max())}: pass the hand's num_components (HandSpec.num_components)"
            )
        return batch, len(hand), out

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict_reset)


class IBSTransform(_PointFeatureTransform):
    """The sampled Interaction Bisector Surface and its per-point features (PAPER_FACTS.md section 2).

    Writes `ibs` (n, F) (columns: `crossgrasp.geometry.ibs.ibs_features`), `ibs_valid` (1,) (False when no IBS exists:
    the hand far from everything; the features are then zeros), and the reward's per-component IBS counts
    `ibs_near_contact`, `ibs_inner_contact` (K+1,) and `ibs_collision` (K+1,). With `points=True` also `ibs_points`
    (n, 3), world frame, for pictures and debugging.

    Args:
        hand: the hand's spec, or its number of components K+1 (for the one-hot c_g and the counts).
        config: sampling parameters (the paper's by default: 0.18 m, v = 20, n = 4096, one refinement step).
        unit_vectors: add the unit vectors toward the nearest hand and scene points (6 channels; the predecessor did).
        near_distance, min_inside: near-contact distance (m) and the collision count threshold of the reward.
        seed: seeds the resampling to n points.
    """

    def __init__(
        self,
        hand: int | HandSpec,
        config: IBSConfig | None = None,
        *,
        unit_vectors: bool = False,
        near_distance: float = 0.005,
        min_inside: int = 3,
        points: bool = False,
        seed: int = 0,
    ) -> None:
        self.config = config or IBSConfig()
        out = [keys.IBS, keys.IBS_VALID, keys.IBS_NEAR_CONTACT, keys.IBS_INNER_CONTACT, keys.IBS_COLLISION]
        if points:
            out.append(keys.IBS_POINTS)
        super().__init__(_components(hand), self.config.num_points, unit_vectors, out)
        self.near_distance, self.min_inside, self.seed = near_distance, min_inside, seed
        self._samplers: list[IBSSampler] = []

    def reseed(self, seed: int) -> None:
        """Restart every batch item's resampling stream from `seed` (`crossgrasp.eval.episodes.reseed_episode`)."""
        self.seed = seed
        for i, sampler in enumerate(self._samplers):
            sampler.rng = np.random.default_rng(seed + i)

    def _sampler(self, i: int) -> IBSSampler:
        while len(self._samplers) <= i:  # one per batch item, so each keeps its own scene tree
            self._samplers.append(IBSSampler(self.config, seed=self.seed + len(self._samplers)))
        return self._samplers[i]

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        batch, B, d = self._items(next_tensordict)
        K1, n = self.num_components, self.num_points
        feats = np.zeros((B, n, self.feature_dim), dtype=np.float32)
        valid = np.zeros((B, 1), dtype=bool)
        near = np.zeros((B, K1), dtype=np.int64)
        inner, coll = near.copy(), np.zeros((B, K1), dtype=bool)
        pts = np.zeros((B, n, 3), dtype=np.float32)
        for b in range(B):
            hn = None if d["hand_normals"] is None else d["hand_normals"][b]
            sn = None if d["scene_normals"] is None else d["scene_normals"][b]
            centre = d["palm"][b][:3, 3]
            ibs = self._sampler(b).sample(centre, d["hand"][b], d["scene"][b], hand_normals=hn, scene_normals=sn)
            feats[b] = ibs_features(
                ibs, d["palm"][b], d["comp"][b], d["side"][b], d["is_obj"][b], K1, unit_vectors=self.unit_vectors
            )
            valid[b] = ibs.valid
            near[b], inner[b], coll[b] = ibs_contacts(
                ibs, d["comp"][b], d["side"][b], d["is_obj"][b], K1,
                scene_normals=sn, near_distance=self.near_distance, min_inside=self.min_inside,
            )  # fmt: skip
            pts[b] = ibs.points
        values = [feats, valid, near, inner, coll] + ([pts] if keys.IBS_POINTS in self.out_keys else [])
        for key, value in zip(self.out_keys, values, strict=True):
            next_tensordict.set(key, unflat(torch.from_numpy(value), batch))
        return next_tensordict

    forward = _call

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        K1, n = self.num_components, self.num_points
        specs = {
            keys.IBS: Unbounded(shape=(n, self.feature_dim), dtype=torch.float32),
            keys.IBS_VALID: Binary(n=1, shape=(1,), dtype=torch.bool),
            keys.IBS_NEAR_CONTACT: Unbounded(shape=(K1,), dtype=torch.int64),
            keys.IBS_INNER_CONTACT: Unbounded(shape=(K1,), dtype=torch.int64),
            keys.IBS_COLLISION: Binary(n=K1, shape=(K1,), dtype=torch.bool),
        }
        if keys.IBS_POINTS in self.out_keys:
            specs[keys.IBS_POINTS] = Unbounded(shape=(n, 3), dtype=torch.float32)
        return set_specs(observation_spec, specs)

    def __repr__(self) -> str:
        c = self.config
        return f"{type(self).__name__}(components={self.num_components}, radius={c.radius}, v={c.v}, n={c.num_points})"


class ContactMapTransform(_PointFeatureTransform):
    """Object or gripper contact map (the paper's UNI+OCM / UNI+GCM ablations), with the IBS's feature layout.

    Writes `out_key` (default `contact_map`) (n, F) and `<out_key>_valid` (1,). Pass `out_key="ibs"` to feed it to a
    network built for the IBS unchanged.

    Args:
        hand: the hand's spec, or its number of components K+1.
        mode: "object" (points on the object surface) or "gripper" (points on the hand surface).
        num_points: n, as the IBS (4096 by default).
        unit_vectors: as for `IBSTransform`.
        seed: picks the points.
    """

    def __init__(
        self,
        hand: int | HandSpec,
        mode: str = "object",
        *,
        num_points: int = 4096,
        unit_vectors: bool = False,
        out_key: str = keys.CONTACT_MAP,
        seed: int = 0,
    ) -> None:
        if mode not in CONTACT_MAP_MODES:
            raise ValueError(f"ContactMapTransform mode must be one of {CONTACT_MAP_MODES}, got {mode!r}")
        if num_points < 1:
            raise ValueError(f"num_points must be >= 1, got {num_points}")
        super().__init__(_components(hand), num_points, unit_vectors, [out_key, f"{out_key}_valid"])
        self.mode = mode
        self.rng = np.random.default_rng(seed)

    def reseed(self, seed: int) -> None:
        """Restart the point picking's random stream (`crossgrasp.eval.episodes.reseed_episode`)."""
        self.rng = np.random.default_rng(seed)

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        batch, B, d = self._items(next_tensordict)
        feats = np.zeros((B, self.num_points, self.feature_dim), dtype=np.float32)
        valid = np.zeros((B, 1), dtype=bool)
        for b in range(B):
            cm = contact_map(self.mode, d["hand"][b], d["scene"][b], d["is_obj"][b], self.num_points, self.rng)
            feats[b] = ibs_features(
                cm, d["palm"][b], d["comp"][b], d["side"][b], d["is_obj"][b], self.num_components,
                unit_vectors=self.unit_vectors,
            )  # fmt: skip
            valid[b] = cm.valid
        next_tensordict.set(self.out_keys[0], unflat(torch.from_numpy(feats), batch))
        next_tensordict.set(self.out_keys[1], unflat(torch.from_numpy(valid), batch))
        return next_tensordict

    forward = _call

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        specs = {
            self.out_keys[0]: Unbounded(shape=(self.num_points, self.feature_dim), dtype=torch.float32),
            self.out_keys[1]: Binary(n=1, shape=(1,), dtype=torch.bool),
        }
        return set_specs(observation_spec, specs)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(mode={self.mode!r}, components={self.num_components}, n={self.num_points})"

"""`GraspEnv`: the paper's reaching-and-grasping task as a TorchRL `EnvBase` over PyBullet.

An object rests on a table; a floating hand starts 0.20 m from it (palm facing it, thumb up) and must reach, grasp,
decide to stop, and pass the lift test. The env speaks joint space and emits raw state; the gripper-agnostic
observation and action come from transforms (`crossgrasp.transforms`).

Differences from the predecessor (SIGGRAPH 2022 code), and why:
- Units are metres (the predecessor worked in decimetres); every number of docs/PAPER_FACTS.md is converted.
- Near-contact and collision counts are taken on the hand's surface points (the posed sample of `HandKinematics`),
  measured against the exact object mesh, instead of on IBS points: the env must not depend on the IBS transform, and a
  hand point within 5 mm of the object marks the same contact region as an IBS point within 5 mm. "Inside" is a signed
  distance below -1 mm (PyBullet keeps a ~1 mm contact margin), instead of the predecessor's normal test.
- Deltas move the *targets* of the base and joints, not the measured state, so tracking lag does not accumulate.
- Training poses sample elevations in [20, 80] degrees (the predecessor: the whole upper hemisphere) so that a hand
  never starts inside the table; the 24 test poses use elevations 30, 50, 70 degrees.

Example:
    >>> from torchrl.envs.utils import check_env_specs
    >>> env = GraspEnv(hand="allegro", objects="smoke", seed=0)
    >>> check_env_specs(env)
    >>> env.close()
"""

from __future__ import annotations

import logging

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Bounded, Composite, Unbounded
from torchrl.envs import EnvBase

from crossgrasp import keys
from crossgrasp.envs.config import EnvConfig
from crossgrasp.envs.poses import sample_start_joints, sample_start_pose, test_poses
from crossgrasp.envs.specs import done_spec
from crossgrasp.geometry.rotations import matrix_to_quat, quat_to_matrix
from crossgrasp.hands import HandKinematics, HandSpec, load_hand
from crossgrasp.layout import ActionLayout
from crossgrasp.objects import ObjectSet, load_object_set
from crossgrasp.sim.camera import CameraConfig, render_depth
from crossgrasp.sim.quality import closed_hand_q1
from crossgrasp.sim.world import GraspWorld, SimConfig

__all__ = ["EnvConfig", "GraspEnv"]

log = logging.getLogger(__name__)


class GraspEnv(EnvBase):
    """Reach, grasp, stop, lift: one floating hand, one object on a table.

    Args:
        hand: a hand name, a YAML path, or a `HandSpec`.
        objects: an object-set name (`crossgrasp.objects.list_object_sets()`) or an `ObjectSet`.
        split: "train" (random object and pose each episode) or "test" (every object x its 24 fixed poses, in order).
        seed: seeds the episode sampling and the stop draws.
        config: episode and reward settings; sim: physics and lift-test settings.
        camera: when given, every observation also carries a depth image of this fixed camera with its segmentation
            (table / object / hand) and the camera's intrinsics and pose (keys in `crossgrasp.keys`), for the partial
            observation transform `crossgrasp.transforms.DepthSceneTransform`. Rendering costs ~10-13 ms per step.

    Action (joint space, bounded per step; `crossgrasp.layout.ActionLayout`'s env side): [base dp (3, world, m), base
    dr (3, rotation vector, world, rad), joint changes (C, rad), stop (1, in [-1, 1])]. Out-of-bound actions are
    clipped; NaN or infinite ones raise.
    """

    _has_frame_skip = True  # physics substeps are ours (SimConfig.substeps), not TorchRL's frame skip
    batch_locked = True

    def __init__(
        self,
        *,
        hand: str | HandSpec = "shadow",
        objects: str | ObjectSet = "smoke",
        split: str = "train",
        seed: int = 0,
        config: EnvConfig | None = None,
        sim: SimConfig | None = None,
        camera: CameraConfig | None = None,
        device: str | torch.device = "cpu",
    ) -> None:
        super().__init__(device=device, batch_size=torch.Size([]))
        if split not in ("train", "test"):
            raise ValueError(f"split must be 'train' or 'test', got {split!r}")
        self.spec = hand if isinstance(hand, HandSpec) else load_hand(hand)
        self.objects = objects if isinstance(objects, ObjectSet) else load_object_set(objects)
        if len(self.objects) == 0:
            raise ValueError(f"object set {self.objects.name!r} is empty")
        self.split, self.cfg = split, config or EnvConfig()
        self.world = GraspWorld(self.spec, sim)
        self.camera = camera
        self.kin = HandKinematics(self.spec, num_surface_points=self.cfg.contact_points, dtype=torch.float64)
        self._palm_centre = self.kin.palm_centre.numpy()
        self._root_in_hand = self.kin.root_in_hand.numpy()
        self._surface_local = self.kin.surface_local.numpy()
        self._surface_link = self.kin.surface_link.numpy()
        self._surface_comp = self.kin.surface_component.numpy()
        self._inner = self.kin.surface_side.numpy() > 0
        self._closing = self.kin.closing_directions(self.kin.rest_pose()).numpy()
        self._table = self._table_grid()
        self._scene_is_object = torch.zeros(self.cfg.object_points + len(self._table), dtype=torch.bool)
        self._scene_is_object[: self.cfg.object_points] = True  # the layout never changes: build it once
        self._table_normals = np.tile([0.0, 0.0, 1.0], (len(self._table), 1))
        self._asset = None
        self._episode = 0
        self._step_count = 0
        self._resets = 0  # every reset, queued or not (the look-ahead's memo is keyed by it)
        self._memo = None  # (key, world state after the step, outcome): the last look-ahead's stop
        self._make_specs()
        self._set_seed(seed)

    # -- specs ----------------------------------------------------------------------------------------------------
    def _make_specs(self) -> None:
        C, K1 = self.spec.dof, self.spec.num_components
        ns = self.cfg.object_points + len(self._table)
        f32 = torch.float32
        self.observation_spec = Composite(
            {
                keys.QPOS: Unbounded(shape=(C,), dtype=f32),
                keys.JOINT_TARGET: Unbounded(shape=(C,), dtype=f32),
                keys.BASE_POS: Unbounded(shape=(3,), dtype=f32),
                keys.BASE_QUAT: Unbounded(shape=(4,), dtype=f32),
                keys.OBJECT_POS: Unbounded(shape=(3,), dtype=f32),
                keys.OBJECT_QUAT: Unbounded(shape=(4,), dtype=f32),
                keys.SCENE_POINTS: Unbounded(shape=(ns, 3), dtype=f32),
                keys.SCENE_IS_OBJECT: Binary(n=ns, shape=(ns,), dtype=torch.bool),
                keys.SCENE_NORMALS: Unbounded(shape=(ns, 3), dtype=f32),
                keys.NEAR_CONTACT: Unbounded(shape=(K1,), dtype=torch.int64),
                keys.INNER_CONTACT: Unbounded(shape=(K1,), dtype=torch.int64),
                keys.COLLISION: Binary(n=K1, shape=(K1,), dtype=torch.bool),
                keys.STEP_COUNT: Unbounded(shape=(1,), dtype=torch.int64),
                keys.REWARD_TERMS: Unbounded(shape=(K1 + 1,), dtype=f32),
                keys.STOPPED: Binary(n=1, shape=(1,), dtype=torch.bool),
                keys.SUCCESS: Binary(n=1, shape=(1,), dtype=torch.bool),
                keys.Q1: Unbounded(shape=(1,), dtype=f32),
                keys.OBJECT_LOST: Binary(n=1, shape=(1,), dtype=torch.bool),
            }
        )
        if self.camera is not None:
            H, W = self.camera.height, self.camera.width
            self.observation_spec[keys.DEPTH] = Unbounded(shape=(H, W), dtype=f32)
            self.observation_spec[keys.SEGMENTATION] = Bounded(low=0, high=3, shape=(H, W), dtype=torch.int8)
            self.observation_spec[keys.CAMERA_INTRINSICS] = Unbounded(shape=(3, 3), dtype=f32)
            self.observation_spec[keys.CAMERA_POSE] = Unbounded(shape=(4, 4), dtype=f32)
        self.layout = ActionLayout.from_config(self.cfg)
        high = self.layout.env_high(C, dtype=f32)
        self.action_spec = Bounded(low=-high, high=high, shape=(self.layout.env_dim(C),), dtype=f32)
        self.reward_spec = Unbounded(shape=(1,), dtype=f32)
        self.full_done_spec = done_spec()

    def _set_seed(self, seed: int | None) -> None:
        self._seed = 0 if seed is None else int(seed)
        self.rng = np.random.default_rng(self._seed)

    # -- scene ------------------------------------------------------------------------------------------------------
    def _table_grid(self) -> np.ndarray:
        half = self.cfg.table_extent / 2
        g = np.arange(-half, half + 1e-9, self.cfg.table_spacing)
        xx, yy = np.meshgrid(g, g, indexing="ij")
        return np.stack([xx.ravel(), yy.ravel(), np.zeros(xx.size)], axis=1)

    def queue_episode(self, object_name: str, hand_in_object: np.ndarray, q: np.ndarray, frame: str = "object") -> None:
        """Make the next reset start on `object_name` with the hand at a given pose (for demonstrations).

        Args:
            object_name: an object of the env's set.
            hand_in_object: (4, 4) the hand frame's pose in the settled object's frame (`frame="object"`), or
                relative to the settled object's centre with the world's axes (`frame="centre"`, how the env places
                its own starts).
            q: (C,) initial joint angles (clipped into the limits).

        The queued episode is used once, by the next reset; training and test episodes follow as before.
        """
        if object_name not in self.objects:
            raise ValueError(f"object {object_name!r} is not in the env's set {self.objects.name!r}")
        T = np.asarray(hand_in_object, dtype=np.float64)
        q = np.asarray(q, dtype=np.float64)
        if T.shape != (4, 4) or q.shape != (self.spec.dof,):
            raise ValueError(f"expected a (4, 4) hand pose and ({self.spec.dof},) joints, got {T.shape} and {q.shape}")
        if not (np.all(np.isfinite(T)) and np.all(np.isfinite(q))):
            raise ValueError("queue_episode: the hand pose or the joints have non-finite entries")
        if frame not in ("object", "centre"):
            raise ValueError(f"queue_episode: frame must be 'object' or 'centre', got {frame!r}")
        self._queued = (object_name, T, np.clip(q, self.spec.lower, self.spec.upper), frame)

    def set_test_episode(self, index: int) -> None:
        """split="test": the next reset runs test episode `index` (object `index // 24`, fixed pose `index % 24`);
        the episodes after it follow in order."""
        if self.split != "test":
            raise ValueError("set_test_episode needs split='test'")
        total = len(self.objects) * 24
        if not 0 <= int(index) < total:
            raise ValueError(f"test episode {index} out of range: {len(self.objects)} objects x 24 poses = {total}")
        self._episode = int(index)

    def _choose_episode(self) -> tuple[str, np.ndarray, np.ndarray]:
        """(object name, hand frame pose (4, 4), initial joints (C,)) of the next episode."""
        names = self.objects.names
        q0 = np.asarray(self.spec.rest_pose)
        if self.split == "test":
            obj_i, pose_i = divmod(self._episode % (len(names) * 24), 24)
            return names[obj_i], pose_i, q0  # the pose needs the settled object; see _reset
        name = names[int(self.rng.integers(len(names)))]
        return name, -1, sample_start_joints(self.rng, q0, self.spec.lower, self.spec.upper, self.cfg)

    def _object_scene_points(self) -> tuple[np.ndarray, np.ndarray]:
        pts, normals = self._asset.surface_points()
        n = self.cfg.object_points
        idx = self.rng.permutation(len(pts))[:n] if len(pts) >= n else self.rng.integers(len(pts), size=n)
        return pts[idx], normals[idx]

    # -- TorchRL API ----------------------------------------------------------------------------------------------------
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        queued, self._queued = getattr(self, "_queued", None), None
        if queued is not None:
            name, hand_in_object, q0, frame = queued
            pose_i = -2
        else:
            name, pose_i, q0 = self._choose_episode()
            self._episode += 1  # a queued episode does not advance the test split's order
        self._forget_lookahead()
        self._resets += 1
        self._asset = self.objects.get(name)
        self._query = self._asset.query()
        pos, quat = self.world.set_object(self._asset.urdf_path())
        centre = pos.copy()
        if pose_i == -2:
            T_obj = np.eye(4)
            T_obj[:3, 3] = pos
            if frame == "object":
                T_obj[:3, :3] = quat_to_matrix(quat)
            T_hand = T_obj @ hand_in_object
        elif pose_i >= 0:
            T_hand = test_poses(centre, self.cfg.radius, self._palm_centre)[pose_i]
        else:
            T_hand = sample_start_pose(self.rng, centre, self._palm_centre, self.cfg)
        T_root = T_hand @ self._root_in_hand  # root link pose = hand frame pose x (root in the hand frame)
        self.world.reset_hand(T_root[:3, 3], matrix_to_quat(T_root[:3, :3]), q0)
        self._obj_points_local, self._obj_normals_local = self._object_scene_points()
        self._step_count = 0
        self._object_name = name
        obs = self._observe()
        return self._pack(
            obs, np.zeros(self.spec.num_components + 1), stopped=False, success=False, q1=0.0, lost=False, reward=None
        )

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        if self._asset is None:
            raise RuntimeError("GraspEnv.step before reset: call env.reset() first (it places the object and the hand)")
        action = tensordict.get("action").detach().cpu().double().numpy()
        want = (self.layout.env_dim(self.spec.dof),)
        if action.shape != want:
            raise ValueError(
                f"GraspEnv: the action has shape {action.shape}, {self.spec.name} takes {want}: [base dp (3), base dr "
                f"(3), joint changes ({self.spec.dof}), stop (1)] (a policy-side key point action goes through "
                "AdapterTransform first)"
            )
        if not np.all(np.isfinite(action)):
            bad = np.flatnonzero(~np.isfinite(action)).tolist()
            raise ValueError(
                f"GraspEnv: the action has non-finite entries at indices {bad}; expected finite values within the action spec"
            )
        high = self.action_spec.space.high.double().numpy()
        action = np.clip(action, -high, high)
        if self._memo is not None and self._memo[0] == self._lookahead_key(action) and action[-1] >= 1.0:
            # the look-ahead simulated this very stop from this very state: its world and outcome are the step's
            # (a certain stop: the env's draw, taken as the step takes it, cannot refuse it)
            _, state, outcome = self._memo
            self.world.restore_state(state)
            self._forget_lookahead()
            self._step_count += 1
            if outcome["stopped"]:
                self.rng.random()
            return self._pack(**outcome)
        self._forget_lookahead()
        outcome = self._advance(action, self.rng.random)
        self._step_count += 1
        return self._pack(**outcome)

    def _advance(self, action: np.ndarray, draw) -> dict:
        """The physics of one step of the (clipped) env action, and what it earns: `_pack`'s keyword arguments.
        `draw()` is the stop's random draw, taken only where the env may stop (the stop happens when it is below the
        action's stop value)."""
        C, cfg = self.spec.dof, self.cfg
        dp, dr, dq, stop = self.layout.split_env(action, C)
        self.world.apply_delta(dp, dr, dq)
        self.world.step()
        terms = np.zeros(self.spec.num_components + 1)
        terms[0] = cfg.step_penalty
        lost = self.world.object_lost()
        obs = self._observe() if lost is None else self._observe(contacts=False)
        stopped = success = False
        q1 = 0.0
        if lost is None:
            near, inner, coll = obs["near"], obs["inner"], obs["collision"]
            reach = np.where(inner > cfg.min_contacts, cfg.reach_weight * np.minimum(cfg.reach_cap, inner), 0.0)
            terms[1:] = np.where(coll, cfg.collision_penalty, reach)
            if self._may_stop(near) and draw() < float(stop[0]):
                stopped = True
                touched = self.world.close_hand(self._closing)
                q1 = self._grasp_q1()
                result = self.world.lift(self._closing, touched)
                success = result.success
                terms[0] += cfg.q1_weight * q1 + cfg.success_bonus * float(success) + cfg.stop_penalty
                obs = self._observe(contacts=False)
        else:
            log.warning("episode %d: object %s %s; ending the episode", self._episode, self._object_name, lost)
        reward = float(terms.sum())
        return {"obs": obs, "terms": terms, "stopped": stopped, "success": success, "q1": q1, "lost": lost is not None,
                "reward": reward}  # fmt: skip

    # -- observation -----------------------------------------------------------------------------------------------
    def _observe(self, contacts: bool = True) -> dict:
        hand = self.world.hand
        base_pos, base_quat = hand.root_pose()
        obj_pos, obj_quat = self.world.object_pose()
        R_obj = quat_to_matrix(obj_quat)
        K1 = self.spec.num_components
        near = np.zeros(K1, dtype=np.int64)
        inner = np.zeros(K1, dtype=np.int64)
        collision = np.zeros(K1, dtype=bool)
        if contacts:
            T = hand.link_poses(self.kin.link_names)
            Tp = T[self._surface_link]
            pts = np.einsum("nij,nj->ni", Tp[:, :3, :3], self._surface_local) + Tp[:, :3, 3]
            local = (pts - obj_pos) @ R_obj  # into the object frame
            lo, hi = self._asset_bounds
            m = self.cfg.near_distance
            cand = np.flatnonzero(np.all((local > lo - m) & (local < hi + m), axis=1))
            if len(cand):
                d = self._query.signed_distance(local[cand])
                is_near = d < self.cfg.near_distance
                comp = self._surface_comp[cand]
                near = np.bincount(comp[is_near], minlength=K1)
                inner = np.bincount(comp[is_near & self._inner[cand]], minlength=K1)
                inside = np.bincount(comp[d < -self.cfg.inside_distance], minlength=K1)
                collision = inside > self.cfg.min_contacts
        obj_world = self._obj_points_local @ R_obj.T + obj_pos
        scene = np.concatenate([obj_world, self._table])
        scene_normals = np.concatenate([self._obj_normals_local @ R_obj.T, self._table_normals])
        out = {
            "qpos": hand.joint_positions(),
            "q_target": np.array(self.world.q_target, dtype=float),
            "base_pos": base_pos,
            "base_quat": base_quat,
            "object_pos": obj_pos,
            "object_quat": obj_quat,
            "scene": scene,
            "scene_normals": scene_normals,
            "near": near,
            "inner": inner,
            "collision": collision,
        }
        if self.camera is not None:
            w = self.world
            labels = {w.table: keys.SEG_TABLE, w.object: keys.SEG_OBJECT, w.hand.body: keys.SEG_HAND}
            out["frame"] = render_depth(w.client, self.camera, labels)
        return out

    @property
    def _asset_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        b = self._asset.mesh.bounds
        return b[0], b[1]

    def _may_stop(self, near: np.ndarray) -> bool:
        """Whether the env takes a stop: at least `stop_components` of the hand's components touch the object (more
        than `min_contacts` near-contact points each)."""
        return int((near > self.cfg.min_contacts).sum()) >= self.cfg.stop_components

    def _grasp_q1(self) -> float:
        """Generalized Q1 of the closed hand: its contact candidates against the exact object mesh."""
        return closed_hand_q1(self.world, self.kin, self._query)

    def _pack(self, obs: dict, terms: np.ndarray, *, stopped, success, q1, lost, reward) -> TensorDictBase:
        f32 = torch.float32
        truncated = self._step_count >= self.cfg.max_steps
        terminated = bool(stopped or lost)
        out = {
            keys.QPOS: torch.as_tensor(obs["qpos"], dtype=f32),
            keys.JOINT_TARGET: torch.as_tensor(obs["q_target"], dtype=f32),
            keys.BASE_POS: torch.as_tensor(obs["base_pos"], dtype=f32),
            keys.BASE_QUAT: torch.as_tensor(obs["base_quat"], dtype=f32),
            keys.OBJECT_POS: torch.as_tensor(obs["object_pos"], dtype=f32),
            keys.OBJECT_QUAT: torch.as_tensor(obs["object_quat"], dtype=f32),
            keys.SCENE_POINTS: torch.as_tensor(obs["scene"], dtype=f32),
            keys.SCENE_IS_OBJECT: self._scene_is_object.clone(),
            keys.SCENE_NORMALS: torch.as_tensor(obs["scene_normals"], dtype=f32),
            keys.NEAR_CONTACT: torch.as_tensor(obs["near"], dtype=torch.int64),
            keys.INNER_CONTACT: torch.as_tensor(obs["inner"], dtype=torch.int64),
            keys.COLLISION: torch.as_tensor(obs["collision"], dtype=torch.bool),
            keys.STEP_COUNT: torch.tensor([self._step_count], dtype=torch.int64),
            keys.REWARD_TERMS: torch.as_tensor(terms, dtype=f32),
            keys.STOPPED: torch.tensor([stopped]),
            keys.SUCCESS: torch.tensor([success]),
            keys.Q1: torch.tensor([q1], dtype=f32),
            keys.OBJECT_LOST: torch.tensor([lost]),
            "done": torch.tensor([terminated or truncated]),
            "terminated": torch.tensor([terminated]),
            "truncated": torch.tensor([truncated and not terminated]),
        }
        if reward is not None:
            out["reward"] = torch.tensor([reward], dtype=f32)
        frame = obs.get("frame")
        if frame is not None:
            depth = np.where(np.isfinite(frame.depth), frame.depth, 0.0)  # 0 = no return, as depth sensors report
            out[keys.DEPTH] = torch.as_tensor(depth, dtype=f32)
            out[keys.SEGMENTATION] = torch.as_tensor(frame.segmentation, dtype=torch.int8)
            out[keys.CAMERA_INTRINSICS] = torch.as_tensor(frame.intrinsics, dtype=f32)
            out[keys.CAMERA_POSE] = torch.as_tensor(frame.camera_to_world, dtype=f32)
        return TensorDict(out, batch_size=torch.Size([]), device=self.device)

    # -- lifecycle -------------------------------------------------------------------------------------------------
    @property
    def object_name(self) -> str | None:
        """The current episode's object."""
        return getattr(self, "_object_name", None)

    @property
    def object_query(self):
        """The current episode's object mesh queries (`MeshQuery`, object frame), or None before the first reset."""
        return getattr(self, "_query", None)

    def lookahead_stop(self, action=None) -> bool:
        """Privileged look-ahead: whether a stop now would pass the lift test, the world put back as it was after.

        Simulates the env's stop step: `action` (an env action; its base and joint changes, default none; its stop
        value is taken as 1) is applied and stepped and the step observed as `step` does, and where the env would take
        the stop (enough components touching: a refused stop is a False here) the stop's close, squeeze and lift run.
        The episode is not advanced and no random draw is used; the world is restored (contact caches flushed,
        `GraspWorld.restore_state`) before the simulation and after it.

        The simulated step is kept: the next `step`, if it is this stop (the same action, as the env receives it,
        with stop value 1) from this state, restores the world the simulation ended in and returns its outcome, so
        that a stop taken after a look-ahead gets the look-ahead's verdict (PyBullet's solver keeps warm-start state
        that no snapshot restores, so simulating the same step twice may end differently)."""
        if self._asset is None:
            raise RuntimeError("GraspEnv.lookahead_stop before reset: call env.reset() first")
        w = self.world
        high = self.action_spec.space.high.double().numpy()
        a = np.zeros(len(high)) if action is None else np.asarray(action, dtype=np.float32).astype(np.float64)
        a = np.clip(a.reshape(-1), -high, high)
        a[-1] = high[-1]
        self._forget_lookahead()
        snapshot = w.save_state()
        try:
            w.restore_state(snapshot)
            outcome = self._advance(a, lambda: -np.inf)
            self._memo = (self._lookahead_key(a), w.save_state(), outcome)
            return bool(outcome["success"])
        finally:
            w.restore_state(snapshot)
            w.discard_state(snapshot)

    def _lookahead_key(self, action: np.ndarray) -> tuple:
        """What a step must match to take the look-ahead's outcome: the episode, its step, the action's bytes."""
        return (self._resets, self._step_count, np.asarray(action, dtype=np.float32).tobytes())

    def _forget_lookahead(self) -> None:
        memo, self._memo = self._memo, None
        if memo is not None:
            self.world.discard_state(memo[1])

    @property
    def steps_left(self) -> int:
        """The steps the current episode has left before it is truncated."""
        return self.cfg.max_steps - self._step_count

    def close(self, *, raise_if_closed: bool = False) -> None:
        """Release the PyBullet world; safe to call twice."""
        world = getattr(self, "world", None)
        if world is not None:
            world.close()
        try:
            super().close(raise_if_closed=raise_if_closed)
        except TypeError:  # older signature
            super().close()

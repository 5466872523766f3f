"""Interpolated reach-and-grasp demonstrations from static grasps, recorded with the policy-side action.

A demonstration of one grasp (hand frame pose in the object's frame, joints q_g) interpolates initial pose ->
pre-grasp -> grasp (the paper, docs/PAPER_FACTS.md section 7):

1. start (`DemoConfig.start = "initial"`, the default): a start drawn from the env's own training distribution (palm
   centre on the hemisphere around the object at the env's radius, palm facing the centre, thumb up, rest joints plus
   the env's joint noise), among those from which the whole demonstration fits the episode (`DemoPlanner.sample_start`);
   reach: the palm centre swings around the object's centre to the pre-grasp (its direction interpolated on the
   sphere, its distance linearly), the orientation slerps to the grasp's, and the joints open to q_open (q_g opened by
   `open_amount` rad against each joint's closing direction, clipped into the limits). The pre-grasp is the grasp
   backed off `pregrasp_distance` along its approach (the palm normal), hand open.
   With `start = "pregrasp"` (the predecessor's code) the episode starts at a pre-grasp `start_distance` from the
   object's centre instead, and there is no reach leg;
2. approach: translate along the approach line, at most `max_translation` per step, until the grasp pose;
3. close: joints q_open -> q_g, at most `max_joint` per step (and at most `max_keypoint` per key point coordinate),
   then `settle_steps` steps without motion;
4. stop: zero motion with stop = 1 until the env stops (the lift test), for at most `stop_steps` steps. Before that
   the stop value is -1.

The plan is a sequence of targets (root link pose, joints). Each step is executed in joint space (the env's action,
within its bounds: the change from the env's current targets to the next planned ones) and recorded with the same
step in the policy's action space: per-finger key point displacements from FK in the hand frame, base dp and dr in the
world, and the stop value. Observations come from the transform chain (without its `AdapterTransform`), so
`demo_rollout` returns the TensorDict trajectory a policy behind the full chain would have produced, ready for a replay
buffer. Replayed through the `AdapterTransform`, the recorded key point displacements give back the executed joint
changes up to the adapter's error (tested).

Example:
    >>> plan = DemoPlanner(HandKinematics(load_hand("allegro"), num_surface_points=256))
    >>> len(plan.plan(np.eye(4), np.zeros(4), np.array([0.0, 0.0, 0.1]), load_hand("allegro").rest_pose).q) > 1
    True
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.envs.utils import step_mdp

from crossgrasp.envs.poses import sample_start_joints, sample_start_pose
from crossgrasp.geometry.rotations import matrix_to_quat, quat_to_matrix, quat_to_rotvec, rotvec_to_matrix
from crossgrasp.hands import HandKinematics, load_hand  # noqa: F401  (load_hand: used by the docstring example)
from crossgrasp.layout import ACTION_LAYOUT, ActionLayout

__all__ = ["DemoConfig", "DemoPlan", "DemoPlanner", "demo_rollout", "record_step"]


@dataclasses.dataclass(frozen=True)
class DemoConfig:
    """Demonstration settings (m, rad); the per-step bounds are GraspEnv's and AdapterTransform's, with `margin`.

    Attributes:
        start: "initial" (start from the env's training start distribution, reach the pre-grasp, then approach) or
            "pregrasp" (the predecessor's: start at the pre-grasp `start_distance` from the object's centre).
        start_distance: "pregrasp" starts: the palm centre starts this far from the object's centre, on the approach
            line.
        pregrasp_distance: "initial" starts: the pre-grasp is the grasp backed off this far along its approach.
        start_tries: "initial" starts: draws from the env's start distribution before taking the shortest.
        fit_share: "initial" starts: a drawn start is taken when the whole demonstration (with its stop steps) fits
            in this share of the env's `max_steps` (the rest is the slack a policy imitating it has).
        open_amount: the pre-grasp opens each closing joint by this much from the grasp.
        max_translation, max_rotation, max_joint, max_keypoint: per-step bounds (base translation, base rotation
            angle, joint change, key point displacement coordinate; `crossgrasp.layout.ACTION_LAYOUT`'s by default);
            the plan uses `margin` x each.
        margin: the share of each bound the plan uses (< 1 leaves room for the closed-loop correction).
        settle_steps: zero-motion steps (stop -1) after the closing, for the PD controllers to reach the grasp.
        stop_steps: at most this many stop steps at the end.
    """

    start: str = "initial"
    start_distance: float = 0.20
    pregrasp_distance: float = 0.06
    start_tries: int = 64
    fit_share: float = 0.9
    open_amount: float = 0.4
    max_translation: float = ACTION_LAYOUT.max_translation
    max_rotation: float = ACTION_LAYOUT.max_rotation
    max_joint: float = ACTION_LAYOUT.max_joint
    max_keypoint: float = ACTION_LAYOUT.max_keypoint
    margin: float = 0.8
    settle_steps: int = 5
    stop_steps: int = 10

    def __post_init__(self) -> None:
        if self.start not in ("initial", "pregrasp"):
            raise ValueError(f"DemoConfig.start must be 'initial' or 'pregrasp', got {self.start!r}")
        if not 0 < self.margin <= 1:
            raise ValueError(f"DemoConfig.margin must be in (0, 1], got {self.margin}")


@dataclasses.dataclass
class DemoPlan:
    """The planned targets of one demonstration, one row per step boundary (T + 1 rows for T motion steps).

    Attributes:
        root_pos: (T+1, 3) root link positions (world); root_quat: (T+1, 4) orientations (x y z w).
        q: (T+1, C) joint targets.
        start_hand_pose: (4, 4) the hand frame's start pose in the world; start_q: (C,).
        legs: steps of each leg, {"reach", "approach", "close", "settle"} (reach is 0 for "pregrasp" starts).
    """

    root_pos: np.ndarray
    root_quat: np.ndarray
    q: np.ndarray
    start_hand_pose: np.ndarray
    start_q: np.ndarray
    legs: dict = dataclasses.field(default_factory=dict)


class DemoPlanner:
    """Plans demonstrations for one hand (see the module docstring).

    Args:
        kin: the hand's kinematics (key points and the closing directions).
        config: demonstration settings.
    """

    def __init__(self, kin: HandKinematics, config: DemoConfig | None = None) -> None:
        self.kin, self.cfg = kin, config or DemoConfig()
        with torch.no_grad():
            self.closing = kin.closing_directions(kin.rest_pose()).double().numpy()
        self.lower, self.upper = kin.lower.double().numpy(), kin.upper.double().numpy()
        self.palm_centre = kin.palm_centre.double().numpy()
        self.root_in_hand = kin.root_in_hand.double().numpy()

    def key_points(self, q: np.ndarray) -> np.ndarray:
        """(T, C) joints -> (T, K, 2, 3) per-finger (middle, tip) key points in the hand frame."""
        with torch.no_grad():
            kp = self.kin.key_points(torch.as_tensor(np.atleast_2d(q), dtype=self.kin.lower.dtype))
        return kp[:, 1:].double().numpy().reshape(len(kp), -1, 2, 3)

    def open_pose(self, q_grasp: np.ndarray) -> np.ndarray:
        """The open hand at the start: each closing joint backed off by `open_amount` (within the limits)."""
        return np.clip(q_grasp - self.cfg.open_amount * self.closing, self.lower, self.upper)

    def _joint_steps(self, q0: np.ndarray, q1: np.ndarray) -> int:
        """Steps to go q0 -> q1 linearly within the joint and key point bounds."""
        cfg = self.cfg
        n = max(1, math.ceil(np.abs(q1 - q0).max() / (cfg.margin * cfg.max_joint)))
        return self._steps_within(
            lambda s: self.key_points(q0 + (q1 - q0) * s[:, None]), cfg.margin * cfg.max_keypoint, n
        )

    def _steps_within(self, path, bound: float, n: int) -> int:
        """The fewest steps n' >= n with every coordinate of `path(s)` (s in [0, 1]) moving at most `bound` per step."""
        while n < 10_000:
            step = np.abs(np.diff(path(np.linspace(0.0, 1.0, n + 1)), axis=0)).max()
            if step <= bound:
                return n
            n = math.ceil(n * step / bound) + 1
        raise RuntimeError("DemoPlanner: no step count keeps the motion within the per-step bound")

    def _root_positions(self, hand_pos: np.ndarray, R: np.ndarray) -> np.ndarray:
        """(T, 3) hand frame origins and (T, 3, 3) or (3, 3) orientations -> (T, 3) root link positions."""
        return hand_pos + np.einsum("...ij,j->...i", R, self.root_in_hand[:3, 3])

    def pregrasp(self, hand_pose: np.ndarray, object_centre: np.ndarray) -> tuple[np.ndarray, float]:
        """(the pre-grasp hand pose (4, 4), its distance back from the grasp along the approach)."""
        cfg = self.cfg
        approach = hand_pose[:3, 2]  # the palm normal: the hand moves along it toward the object
        if cfg.start == "initial":
            back = cfg.pregrasp_distance
        else:  # back off along -approach until the palm centre is start_distance from the centre (|p - s a - c| = D)
            rel = hand_pose[:3, :3] @ self.palm_centre + hand_pose[:3, 3] - np.asarray(object_centre, dtype=np.float64)
            b = rel @ approach
            disc = b * b - (rel @ rel - cfg.start_distance**2)
            back = max(0.0, b + math.sqrt(disc)) if disc > 0 else 0.0
        pre = hand_pose.copy()
        pre[:3, 3] -= back * approach
        return pre, back

    def _reach(self, start: np.ndarray, q_start: np.ndarray, pre: np.ndarray, q_open: np.ndarray, centre):
        """The reach leg start -> pre-grasp: (steps, function s -> (hand frame origins, orientations, joints))."""
        cfg = self.cfg
        c = np.asarray(centre, dtype=np.float64)
        p0 = start[:3, :3] @ self.palm_centre + start[:3, 3] - c
        p1 = pre[:3, :3] @ self.palm_centre + pre[:3, 3] - c
        r0, r1 = np.linalg.norm(p0), np.linalg.norm(p1)
        u0, u1 = p0 / max(r0, 1e-9), p1 / max(r1, 1e-9)
        arc = math.acos(float(np.clip(u0 @ u1, -1.0, 1.0)))
        axis = np.cross(u0, u1)
        axis = axis / np.linalg.norm(axis) if np.linalg.norm(axis) > 1e-9 else np.zeros(3)
        R0 = start[:3, :3]
        rel = quat_to_rotvec(matrix_to_quat(R0.T @ pre[:3, :3]))  # in the start's frame

        def at(s: np.ndarray):
            s = np.atleast_1d(s)
            R = np.stack([R0 @ rotvec_to_matrix(t * rel) for t in s])
            u = np.stack([rotvec_to_matrix(t * arc * axis) @ u0 for t in s])
            palm = c + (r0 + s[:, None] * (r1 - r0)) * u
            origin = palm - np.einsum("tij,j->ti", R, self.palm_centre)
            return origin, R, q_start + s[:, None] * (q_open - q_start)

        n = max(1, math.ceil(np.linalg.norm(rel) / (cfg.margin * cfg.max_rotation)), self._joint_steps(q_start, q_open))
        n = self._steps_within(lambda s: self._root_positions(*at(s)[:2]), cfg.margin * cfg.max_translation, n)
        return n, at

    def plan(
        self, hand_pose: np.ndarray, object_centre: np.ndarray, q_grasp: np.ndarray, q_start=None, start_pose=None
    ) -> DemoPlan:
        """Plan the demonstration of one grasp.

        Args:
            hand_pose: (4, 4) the grasp's hand frame pose in the world.
            object_centre: (3,) the object's centre in the world (where distances are measured from).
            q_grasp: (C,) the grasp's joints.
            q_start: (C,) the joints at the start (default: the open pose).
            start_pose: (4, 4) the hand frame's pose at the start: the plan reaches the pre-grasp from it first
                (default: start at the pre-grasp).
        """
        cfg = self.cfg
        hand_pose = np.asarray(hand_pose, dtype=np.float64)
        q_grasp = np.clip(np.asarray(q_grasp, dtype=np.float64), self.lower, self.upper)
        q_open = self.open_pose(q_grasp)
        q0 = q_open if q_start is None else np.clip(np.asarray(q_start, dtype=np.float64), self.lower, self.upper)
        R = hand_pose[:3, :3]
        approach = R[:, 2]
        pre, back = self.pregrasp(hand_pose, object_centre)
        origins, rots, qs = [pre[:3, 3][None]], [R[None]], [q_open[None] if start_pose is not None else q0[None]]
        n_reach = 0
        if start_pose is not None:
            n_reach, at = self._reach(np.asarray(start_pose, dtype=np.float64), q0, pre, q_open, object_centre)
            o, Rs, q = at(np.linspace(0.0, 1.0, n_reach + 1))
            origins, rots, qs = [o], [Rs], [q]
        q_pre = qs[0][-1]
        n_approach = max(1, math.ceil(back / (cfg.margin * cfg.max_translation)))
        s = np.linspace(0, 1, n_approach + 1)[1:]
        origins.append(pre[:3, 3] + s[:, None] * back * approach)
        qs.append(np.tile(q_pre, (n_approach, 1)))
        n_close = self._joint_steps(q_pre, q_grasp)
        n_settle = cfg.settle_steps
        origins.append(np.tile(hand_pose[:3, 3], (n_close + n_settle, 1)))
        qs.append(q_pre + (q_grasp - q_pre) * np.linspace(0, 1, n_close + 1)[1:, None])
        qs.append(np.tile(q_grasp, (n_settle, 1)))
        n_fixed = n_approach + n_close + n_settle
        rots.append(np.broadcast_to(R, (n_fixed, 3, 3)))
        hand_pos, rots, qs = np.concatenate(origins), np.concatenate(rots), np.concatenate(qs)
        root_R = rots @ self.root_in_hand[:3, :3]
        root_pos = self._root_positions(hand_pos, rots)
        root_quat = np.stack([matrix_to_quat(r) for r in root_R])
        start = np.eye(4)
        start[:3, :3], start[:3, 3] = rots[0], hand_pos[0]
        legs = {"reach": n_reach, "approach": n_approach, "close": n_close, "settle": n_settle}
        return DemoPlan(root_pos, root_quat, qs, start, qs[0].copy(), legs)

    def sample_start(
        self,
        hand_pose: np.ndarray,
        object_centre: np.ndarray,
        q_grasp: np.ndarray,
        env_config,
        rng: np.random.Generator,
    ) -> tuple[np.ndarray, np.ndarray, int]:
        """A start for an "initial" demonstration: (hand frame pose (4, 4), joints (C,), planned steps).

        Draws `start_tries` starts from the env's training distribution (`env_config`: radius and its jitter, the
        elevation range, the joint noise around the rest pose) and returns the first from which the whole
        demonstration (with its stop steps) fits in `fit_share` x `env_config.max_steps`, else the one with the
        shortest plan (measured on 76 Shadow grasps of the store: 96 % fit the whole 200 steps, mean 166 steps).
        """
        cfg = self.cfg
        centre = np.asarray(object_centre, dtype=np.float64)
        best = None
        for _ in range(max(1, cfg.start_tries)):
            T0 = sample_start_pose(rng, centre, self.palm_centre, env_config)
            q0 = sample_start_joints(rng, self.kin.spec.rest_pose, self.lower, self.upper, env_config)
            steps = len(self.plan(hand_pose, centre, q_grasp, q_start=q0, start_pose=T0).q) - 1 + cfg.stop_steps
            if best is None or steps < best[2]:
                best = (T0, q0, steps)
            if steps <= cfg.fit_share * env_config.max_steps:
                return T0, q0, steps
        return best

    def actions(
        self, plan: DemoPlan, k: int, target_pos: np.ndarray, target_quat: np.ndarray, q_target: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(env action (C + 7,), policy-side action (6K + 7,)) moving the env's current targets to the plan's row k + 1.

        The env action is the joint-space step [dp, dr, dq, stop]; the policy-side action is the same step as the
        policy speaks it: the key point displacements FK(q + dq) - FK(q) in the hand frame, dp, dr, stop. Past the
        plan's end both are zero motion with stop = 1; before it the stop value is -1.
        """
        K, C = self.kin.spec.num_fingers, self.kin.spec.dof
        if k + 1 >= len(plan.q):  # zero motion, stop = 1
            zero = np.zeros(3)
            env_action = ActionLayout.join_env(zero, zero, np.zeros(C), [1.0])
            return env_action, ActionLayout.join_policy(np.zeros((K, 2, 3)), zero, zero, [1.0])
        dq = np.clip(plan.q[k + 1] - q_target, -self.cfg.max_joint, self.cfg.max_joint)
        disp = np.diff(self.key_points(np.stack([q_target, q_target + dq])), axis=0)[0]
        dp = np.clip(plan.root_pos[k + 1] - target_pos, -self.cfg.max_translation, self.cfg.max_translation)
        dr = quat_to_rotvec(matrix_to_quat(quat_to_matrix(plan.root_quat[k + 1]) @ quat_to_matrix(target_quat).T))
        dr = np.clip(dr, -self.cfg.max_rotation, self.cfg.max_rotation)
        return ActionLayout.join_env(dp, dr, dq, [-1.0]), ActionLayout.join_policy(disp, dp, dr, [-1.0])


def record_step(env, td, env_action, policy_action, frames: list, on_step=None):
    """Step `env` with the joint-space `env_action`; append the transition to `frames` with the policy-side action
    under ``"action"`` and the executed one under ``"env_action"``; returns the stepped TensorDict."""
    td.set("action", torch.as_tensor(env_action, dtype=torch.float32))
    td = env.step(td)
    if on_step is not None:
        on_step(env)
    rec = td.clone()
    rec.set("env_action", rec.get("action"))
    rec.set("action", torch.as_tensor(policy_action, dtype=torch.float32))
    frames.append(rec)
    return td


def demo_rollout(
    env,
    planner: DemoPlanner,
    object_name: str,
    hand_in_object: np.ndarray,
    q_grasp: np.ndarray,
    *,
    rng: np.random.Generator | None = None,
    on_step=None,
):
    """Run one demonstration in `env`, GraspEnv behind the observation transforms (no `AdapterTransform`).

    The demonstration is executed in joint space, with the env's own action bounds; each recorded transition carries
    the policy-side action of the same step under ``"action"`` (and the executed joint-space one under
    ``"env_action"``), so the data are what the policy would see and do behind the full chain.

    Args:
        env: a `TransformedEnv` over `GraspEnv` with the observation transforms (`make_demo_env`).
        planner: the hand's planner.
        object_name: the grasp's object (must be in the env's object set).
        hand_in_object: (4, 4) the grasp's hand frame pose in the object's frame; q_grasp: (C,) its joints.
        rng: draws the start of "initial" demonstrations (default: seeded with 0).
        on_step: called with the env after the reset and after every step (e.g. to render a frame).

    Returns:
        (trajectory TensorDict [T] as `env.rollout` returns it, the plan).
    """
    base = env.base_env
    hand_in_object = np.asarray(hand_in_object, dtype=np.float64)
    if planner.cfg.start == "initial":
        # the start is drawn around the object's centre with world axes (as the env draws its own); the object's
        # settled orientation is not known before the reset, so the draw takes the object frame for the world's
        rng = np.random.default_rng(0) if rng is None else rng
        start, q0, _ = planner.sample_start(hand_in_object, np.zeros(3), q_grasp, base.cfg, rng)
        base.queue_episode(object_name, start, q0, frame="centre")
    else:
        plan0 = planner.plan(hand_in_object, np.zeros(3), q_grasp)
        base.queue_episode(object_name, plan0.start_hand_pose, plan0.start_q)
    td = env.reset()
    if on_step is not None:
        on_step(env)
    obj_pos, obj_quat = base.world.object_pose()
    T_obj = np.eye(4)
    T_obj[:3, :3], T_obj[:3, 3] = quat_to_matrix(obj_quat), obj_pos
    if planner.cfg.start == "initial":  # plan from where the env put the hand
        root_pos, root_quat = base.world.base_target
        T_root = np.eye(4)
        T_root[:3, :3], T_root[:3, 3] = quat_to_matrix(root_quat), root_pos
        start_pose = T_root @ np.linalg.inv(planner.root_in_hand)
        plan = planner.plan(
            T_obj @ hand_in_object, obj_pos, q_grasp, q_start=base.world.q_target, start_pose=start_pose
        )
    else:
        plan = planner.plan(T_obj @ hand_in_object, obj_pos, q_grasp)
    steps = len(plan.q) - 1 + planner.cfg.stop_steps
    frames: list[TensorDictBase] = []
    for k in range(steps):
        pos, quat = base.world.base_target
        env_action, policy_action = planner.actions(plan, k, pos, quat, base.world.q_target)
        td = record_step(env, td, env_action, policy_action, frames, on_step)
        if bool(td.get(("next", "done"))):
            break
        td = step_mdp(td)
    return torch.stack(frames), plan

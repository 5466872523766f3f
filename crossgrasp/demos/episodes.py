"""Interpolated reach-and-grasp demonstrations from static grasps, recorded with the policy-side action.

A demonstration of one grasp (hand frame pose in the object's frame, joints q_g), after the predecessor's scheme
(../shared/PAPER_FACTS.md section 7):

1. start: the grasp's orientation, backed off along its approach (the palm normal) until the palm centre is
   `start_distance` from the object's centre, hand open (q_open = q_g opened by `open_amount` rad against each joint's
   closing direction, clipped into the limits);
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

from crossgrasp.geometry.rotations import matrix_to_quat, quat_to_matrix
from crossgrasp.hands import HandKinematics, load_hand  # noqa: F401  (load_hand: used by the docstring example)

__all__ = ["DemoConfig", "DemoPlan", "DemoPlanner", "demo_rollout"]


@dataclasses.dataclass(frozen=True)
class DemoConfig:
    """Demonstration settings (m, rad); the per-step bounds are GraspEnv's and AdapterTransform's, with `margin`.

    Attributes:
        start_distance: the palm centre starts this far from the object's centre, on the approach line.
        open_amount: the start opens each closing joint by this much from the grasp.
        max_translation, max_joint, max_keypoint: per-step bounds (base translation, joint change, key point
            displacement coordinate); the plan uses `margin` x each.
        margin: the share of each bound the plan uses (< 1 leaves room for the closed-loop correction).
        settle_steps: zero-motion steps (stop -1) after the closing, for the PD controllers to reach the grasp.
        stop_steps: at most this many stop steps at the end.
    """

    start_distance: float = 0.20
    open_amount: float = 0.4
    max_translation: float = 0.0025
    max_joint: float = 0.025
    max_keypoint: float = 0.005
    margin: float = 0.8
    settle_steps: int = 5
    stop_steps: int = 10


@dataclasses.dataclass
class DemoPlan:
    """The planned targets of one demonstration, one row per step boundary (T + 1 rows for T motion steps).

    Attributes:
        root_pos: (T+1, 3) root link positions (world); root_quat: (T+1, 4) orientations (x y z w).
        q: (T+1, C) joint targets.
        start_hand_pose: (4, 4) the hand frame's start pose in the world; start_q: (C,).
    """

    root_pos: np.ndarray
    root_quat: np.ndarray
    q: np.ndarray
    start_hand_pose: np.ndarray
    start_q: np.ndarray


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
        while n < 10_000:
            qs = q0 + (q1 - q0) * np.linspace(0, 1, n + 1)[:, None]
            disp = np.abs(np.diff(self.key_points(qs), axis=0)).max()
            if disp <= cfg.margin * cfg.max_keypoint:
                return n
            n = math.ceil(n * disp / (cfg.margin * cfg.max_keypoint)) + 1
        raise RuntimeError("DemoPlanner: no step count keeps the key point displacements within the bound")

    def plan(self, hand_pose: np.ndarray, object_centre: np.ndarray, q_grasp: np.ndarray, q_start=None) -> DemoPlan:
        """Plan the demonstration of one grasp.

        Args:
            hand_pose: (4, 4) the grasp's hand frame pose in the world.
            object_centre: (3,) the object's centre in the world (where `start_distance` is measured from).
            q_grasp: (C,) the grasp's joints.
            q_start: (C,) the joints at the start (default: the open pose).
        """
        cfg = self.cfg
        hand_pose = np.asarray(hand_pose, dtype=np.float64)
        q_grasp = np.clip(np.asarray(q_grasp, dtype=np.float64), self.lower, self.upper)
        q_open = self.open_pose(q_grasp) if q_start is None else np.asarray(q_start, dtype=np.float64)
        R = hand_pose[:3, :3]
        approach = R[:, 2]  # the palm normal: the hand moves along it toward the object
        palm = hand_pose[:3, :3] @ self.palm_centre + hand_pose[:3, 3]
        # back off along -approach until the palm centre is start_distance from the centre (|palm - s a - c| = D)
        rel = palm - np.asarray(object_centre, dtype=np.float64)
        b = rel @ approach
        disc = b * b - (rel @ rel - cfg.start_distance**2)
        back = max(0.0, b + math.sqrt(disc)) if disc > 0 else 0.0
        start = hand_pose.copy()
        start[:3, 3] -= back * approach
        n_reach = max(1, math.ceil(back / (cfg.margin * cfg.max_translation)))
        n_close = self._joint_steps(q_open, q_grasp)
        n_settle = cfg.settle_steps
        s = np.concatenate([np.linspace(0, 1, n_reach + 1), np.ones(n_close + n_settle)])
        hand_pos = start[:3, 3] + s[:, None] * back * approach
        closing = q_open + (q_grasp - q_open) * np.linspace(0, 1, n_close + 1)[1:, None]
        qs = np.concatenate([np.tile(q_open, (n_reach + 1, 1)), closing, np.tile(q_grasp, (n_settle, 1))])
        root_R = R @ self.root_in_hand[:3, :3]
        root_pos = hand_pos + (R @ self.root_in_hand[:3, 3])
        root_quat = np.tile(matrix_to_quat(root_R), (len(root_pos), 1))
        return DemoPlan(root_pos, root_quat, qs, start, q_open)

    def actions(
        self, plan: DemoPlan, k: int, target_pos: np.ndarray, target_quat: np.ndarray, q_target: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(env action (C + 7,), policy-side action (6K + 7,)) moving the env's current targets to the plan's row k + 1.

        The env action is the joint-space step [dp, dr, dq, stop]; the policy-side action is the same step as the
        policy speaks it: the key point displacements FK(q + dq) - FK(q) in the hand frame, dp, dr, stop. Past the
        plan's end both are zero motion with stop = 1; before it the stop value is -1.
        """
        K, C = self.kin.spec.num_fingers, self.kin.spec.dof
        if k + 1 >= len(plan.q):
            return np.concatenate([np.zeros(C + 6), [1.0]]), np.concatenate([np.zeros(6 * K + 6), [1.0]])
        dq = np.clip(plan.q[k + 1] - q_target, -self.cfg.max_joint, self.cfg.max_joint)
        disp = np.diff(self.key_points(np.stack([q_target, q_target + dq])), axis=0)[0]
        dp = np.clip(plan.root_pos[k + 1] - target_pos, -self.cfg.max_translation, self.cfg.max_translation)
        dr = _rotvec(quat_to_matrix(plan.root_quat[k + 1]) @ quat_to_matrix(target_quat).T)
        env_action = np.concatenate([dp, dr, dq, [-1.0]])
        return env_action, np.concatenate([disp.reshape(-1), dp, dr, [-1.0]])


def _rotvec(R: np.ndarray) -> np.ndarray:
    cos = np.clip((np.trace(R) - 1) / 2, -1.0, 1.0)
    angle = math.acos(cos)
    if angle < 1e-9:
        return np.zeros(3)
    axis = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / (2 * math.sin(angle))
    return axis * angle


def demo_rollout(
    env, planner: DemoPlanner, object_name: str, hand_in_object: np.ndarray, q_grasp: np.ndarray, *, on_step=None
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
        on_step: called with the env after the reset and after every step (e.g. to render a frame).

    Returns:
        (trajectory TensorDict [T] as `env.rollout` returns it, the plan).
    """
    base = env.base_env
    # plan in the object frame for the start pose; the env places it on the settled object
    plan0 = planner.plan(hand_in_object, np.zeros(3), q_grasp)
    base.queue_episode(object_name, plan0.start_hand_pose, plan0.start_q)
    td = env.reset()
    if on_step is not None:
        on_step(env)
    obj_pos, obj_quat = base.world.object_pose()
    T_obj = np.eye(4)
    T_obj[:3, :3], T_obj[:3, 3] = quat_to_matrix(obj_quat), obj_pos
    plan = planner.plan(T_obj @ hand_in_object, obj_pos, q_grasp)
    steps = len(plan.q) - 1 + planner.cfg.stop_steps
    frames: list[TensorDictBase] = []
    for k in range(steps):
        pos, quat = base.world.base_target
        env_action, policy_action = planner.actions(plan, k, pos, quat, base.world.q_target)
        td.set("action", torch.as_tensor(env_action, dtype=torch.float32))
        td = env.step(td)
        if on_step is not None:
            on_step(env)
        rec = td.clone()
        rec.set("env_action", rec.get("action"))
        rec.set("action", torch.as_tensor(policy_action, dtype=torch.float32))
        frames.append(rec)
        if bool(td.get(("next", "done"))):
            break
        td = step_mdp(td)
    return torch.stack(frames), plan

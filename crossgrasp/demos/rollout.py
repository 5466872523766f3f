"""Expert episodes in GraspEnv from the env's own starts: the closed-loop teacher, the open-loop interpolated expert, and
either taking over from a state another policy (or random actions) reached.

`expert_episode` resets the env (its own start distribution: the object, the start pose and joints drawn from its
seeded generator, so the same seed gives the same episode to every expert), optionally runs `prefix` steps of another
policy, then lets the expert act until the episode ends. Each recorded transition carries the policy-side action under
``"action"`` and the executed joint-space one under ``"env_action"`` (as `demo_rollout` records), so a trajectory is
ready for a replay buffer, and the episode's summary (success, stop, steps, phases, the grasp) comes with it.

Example:
    >>> # traj, info = expert_episode(env, TeacherExpert(GraspTeacher(spec)), store, seed=3)
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from torchrl.envs.utils import step_mdp

from crossgrasp import keys
from crossgrasp.demos.episodes import DemoConfig, DemoPlanner, record_step
from crossgrasp.demos.teacher import GraspTeacher, TeacherState
from crossgrasp.layout import ActionLayout

__all__ = ["OpenLoopExpert", "TeacherExpert", "expert_episode", "random_prefix"]


class TeacherExpert:
    """The closed-loop teacher as an expert: `start` picks the grasp, `act` is `GraspTeacher.act`."""

    name = "teacher"

    def __init__(self, teacher: GraspTeacher) -> None:
        self.teacher = teacher

    def start(self, env, grasps) -> int:
        base = getattr(env, "base_env", env)
        probe = base.lookahead_stop if self.teacher.cfg.lookahead else None
        return self.teacher.reset(grasps, TeacherState.from_env(env), base.object_query, probe)

    def act(self, env) -> tuple[np.ndarray, np.ndarray, str]:
        a = self.teacher.act(TeacherState.from_env(env))
        return a.env_action, a.policy_action, a.phase


class OpenLoopExpert:
    """The paper's interpolated demonstration (`DemoPlanner`), planned once from where the expert takes over, toward the
    grasp the teacher would choose there (the same grasp, so the two differ only in being closed-loop)."""

    name = "open_loop"

    def __init__(self, teacher: GraspTeacher, config: DemoConfig | None = None) -> None:
        self.teacher, self.planner = teacher, DemoPlanner(teacher.kin, config or DemoConfig())
        self.plan, self.k = None, 0

    def start(self, env, grasps) -> int:
        state = TeacherState.from_env(env)
        index = self.teacher.reset(grasps, state)
        G = self.teacher.grasp_pose(state)
        start_pose = state.root_target @ self.teacher.hand_in_root
        self.plan = self.planner.plan(
            G, state.object_pose[:3, 3], self.teacher.grasps[1][index], q_start=state.q_target, start_pose=start_pose
        )
        self.k = 0
        return index

    def act(self, env) -> tuple[np.ndarray, np.ndarray, str]:
        world = getattr(env, "base_env", env).world
        pos, quat = world.base_target
        env_action, policy_action = self.planner.actions(self.plan, self.k, pos, quat, world.q_target)
        self.k += 1
        return env_action, policy_action, "plan" if self.k < len(self.plan.q) else "stop"


def random_prefix(rng: np.random.Generator, scale: float = 1.0) -> Callable:
    """A prefix policy: uniform random env actions within `scale` x the bounds, stop -1 (it never stops)."""

    def act(env) -> np.ndarray:
        high = getattr(env, "base_env", env).action_spec.space.high.double().numpy() * scale
        a = rng.uniform(-high, high)
        a[-1] = -1.0
        return a

    return act


def expert_episode(
    env,
    expert,
    store,
    *,
    seed: int,
    prefix: Callable | None = None,
    prefix_steps: int = 0,
    on_step: Callable | None = None,
):
    """One episode: reset with `seed`, `prefix_steps` of `prefix` (env actions), then `expert` to the end.

    Args:
        env: `GraspEnv`, or a `TransformedEnv` over one with the observation transforms (`make_demo_env`: what a
            replay buffer records); its objects must all have grasps in `store`.
        expert: `TeacherExpert` or `OpenLoopExpert`.
        store: the hand's `GraspStore`.
        seed: the episode's seed (the env's draw of object and start).
        prefix: a function env -> env action, run first for `prefix_steps` steps (not recorded as expert steps; their
            transitions carry the executed action under both keys).
        on_step: called with the env after the reset and every step.

    Returns:
        (trajectory TensorDict [T], info dict: object, grasp, success, stopped, lost, steps, prefix_steps, q1, phases
        (steps per phase), ended ("stop", "lost", "truncated", or "prefix" when the prefix ended it)).
    """
    base = getattr(env, "base_env", env)
    env.set_seed(int(seed))
    td = env.reset()
    if on_step is not None:
        on_step(env)
    frames, phases = [], {}

    def step(td, env_action, policy_action):
        return record_step(env, td, env_action, policy_action, frames, on_step)

    K = base.spec.num_fingers
    n_prefix = 0
    for _ in range(prefix_steps):
        a = prefix(env)
        dp, dr, _, stop = ActionLayout.split_env(a, base.spec.dof)
        td = step(td, a, ActionLayout.join_policy(np.zeros((K, 2, 3)), dp, dr, stop))  # key points: not labelled
        n_prefix += 1
        if bool(td.get(("next", "done"))):
            break
        td = step_mdp(td)
    name = base.object_name
    index = -1
    if not frames or not bool(frames[-1].get(("next", "done"))):
        index = expert.start(env, store.load(name))
        while True:
            env_action, policy_action, phase = expert.act(env)
            phases[phase] = phases.get(phase, 0) + 1
            td = step(td, env_action, policy_action)
            if bool(td.get(("next", "done"))):
                break
            td = step_mdp(td)
    last = frames[-1].get("next")
    success, stopped, lost = (bool(last.get(k)) for k in (keys.SUCCESS, keys.STOPPED, keys.OBJECT_LOST))
    ended = "stop" if stopped else "lost" if lost else "truncated"
    if index < 0:
        ended = "prefix"
    info = {
        "object": name, "grasp": index, "success": success, "stopped": stopped, "lost": lost, "steps": len(frames),
        "prefix_steps": n_prefix, "q1": float(last.get(keys.Q1)), "phases": phases, "ended": ended, "seed": int(seed),
    }  # fmt: skip
    return torch.stack(frames), info

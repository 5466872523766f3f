"""A closed-loop privileged teacher: from any state of GraspEnv, the step that reaches, closes on and stops at a stored grasp.

The open-loop `DemoPlanner` plans a whole demonstration once, from the start, and plays it back: it never looks at
where the object went. The teacher decides every step from the env's privileged state (`TeacherState`: the object's
pose, the hand's base and joint targets, the measured joints) and one object's stored grasps (`ObjectGrasps`: hand
poses in the object's frame, joints), so it labels any state, its own or another policy's:

1. **re-target**: the chosen grasp is placed on the object where it is now, G = T_object @ hand_in_object, every step;
   its pre-grasp P is G backed off along the approach (the palm normal, the grasp frame's z): `pregrasp_distance`, or,
   given the object's mesh, the least distance from there (up to `max_pregrasp_distance`) at which the open hand
   clears the object by `pregrasp_clearance`. The open hand is the grasp's joints backed off against their closing
   directions by the first of `open_amounts` whose sweep along the approach clears the object;
2. **reach** (off the approach line): the palm centre swings around the object's centre toward P's on a sphere (its
   direction along the great circle, its distance linearly, kept up to `swing_clearance` wider while far from P; a
   palm closer to the object than P first backs away radially), the orientation turns toward G's and the joints open,
   all by the same share of what is left (the largest the per-step bounds allow), so that they arrive together; a
   step that would bring the hand within `reach_clearance` of the object steps away from it instead, and one that
   would take it below the table is raised;
3. **approach** (on the line: lateral offset <= `line_tolerance` (+ `funnel` x the distance back along it), angle <=
   `angle_tolerance`): straight along the approach axis, slowed to `slow_speed` x the bound over the last `slow_distance`, correcting the lateral offset and
   the angle on the way; over the last `preshape_distance` the fingers close toward the grasp's joints in proportion
   (a human's pre-shaping), so that they reach them as the palm arrives. The object moving more than `push_tolerance`
   since the approach began (or, with `retreat_on_touch`, any touch farther out than `contact_distance`) sends the
   hand straight back along its axis and the teacher re-selects, trying the other grasps first (at most
   `max_retries` times);
4. **close** (at the grasp within `arrive_tolerance` / `arrive_angle`, or touching the object within
   `contact_distance` of it): the joints go to the grasp's (within the joint and key point bounds) while the base
   goes on to the grasp's pose of the moment the closing began and holds it there (`close_at` "grasp"; "touch": where
   the hand touched). Following the object during the closing would chase what the closing fingers push; a palm
   knocked more than `hold_distance` off the grasp starts over. Once the joint targets are there and the measured
   joints track them within `track_tolerance` (or after `settle_steps` of waiting), **stop** = 1. With `lookahead`
   (the default) the stop is first simulated (`GraspEnv.lookahead_stop`: the step, the env's contact rule, close,
   squeeze, lift, all undone); where it would drop, the first of `stop_moves` (the same stop one step pressed in,
   squeezed, backed off, moved across or turned about the approach) that would lift is sent instead; failing those,
   the base presses `press_distance` in and the fingers close one squeeze step more and the stop is asked again (up
   to `lookahead_presses` times), and then, where `retry_steps` allow, the grasp is given up (fingers open, back off,
   another grasp). When the env refuses the stop (too few components in contact) the fingers squeeze on along their
   closing directions, stop still 1.

The defaults were chosen on episodes from the env's starts, seeds 0-99 (Shadow) and 0-59 (Shadow, Schunk SVH, Allegro,
MANO, Rutgers) (BENCHMARKS.md, "Teacher"); the reported rates are on seeds 1000 on. A hand may differ from them
(`teacher_config`, `HAND_SETTINGS`; no shipped hand does).

Every step is returned twice: the env's joint-space action [dp, dr, dq, stop] within its bounds, and the policy-side
action the student learns [per-finger key point displacements FK(q + dq) - FK(q) in the hand frame at the measured
joints q, dp, dr, stop]
(`crossgrasp.layout.ActionLayout`). The grasp is chosen among the object's stored grasps as the one reachable soonest
from the current state (estimated steps of the reach; grasps whose hand would go below the table where the object
now lies are skipped), at `reset`, after a retreat, and whenever the current one becomes unreachable.

With `grasps: straight` (the distillation recipes) the grasps are not the store's but made at `reset` from the start
(`straight_grasps`): the start's orientation (rolled by `straight_rolls`), the palm advanced along the line to the
object's centre until it meets the object, the fingers part closed. The stored grasps are few per object and ~1.4 rad
from the start on average, and which one the teacher heads for is not in a student's observation; a straight grasp
is (RESULTS.md "Issue 22, fourth session"). "both" puts the stored grasps behind them.

Example:
    >>> from crossgrasp.hands import load_hand
    >>> teacher = GraspTeacher(load_hand("allegro"))
    >>> teacher.cfg.pregrasp_distance
    0.06
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Callable

import numpy as np
import torch

from crossgrasp.demos.teacher_config import TeacherConfig, teacher_config
from crossgrasp.geometry.rotations import matrix_to_quat, quat_to_matrix, quat_to_rotvec, rotvec_to_matrix
from crossgrasp.hands import HandKinematics, HandSpec
from crossgrasp.layout import ACTION_LAYOUT, ActionLayout

__all__ = ["PHASES", "GraspTeacher", "TeacherAction", "TeacherConfig", "TeacherState"]

PHASES = ("reach", "approach", "retreat", "close", "stop")


@dataclasses.dataclass
class TeacherState:
    """The privileged state the teacher acts on (world frame).

    Attributes:
        object_pose: (4, 4) the object's pose.
        root_target: (4, 4) the hand's root link target (the env's actions move it).
        q_target: (C,) joint targets; q: (C,) measured joints.
        touching: how many of the hand's links touch the object.
        steps_left: the steps the episode has left (None: unbounded).
    """

    object_pose: np.ndarray
    root_target: np.ndarray
    q_target: np.ndarray
    q: np.ndarray
    touching: int = 0
    steps_left: int | None = None

    @classmethod
    def from_env(cls, env) -> TeacherState:
        """The state of a `GraspEnv` (or a `TransformedEnv` over one)."""
        base = getattr(env, "base_env", env)
        world = base.world
        obj_pos, obj_quat = world.object_pose()
        pos, quat = world.base_target
        return cls(_pose(quat_to_matrix(obj_quat), obj_pos), _pose(quat_to_matrix(quat), pos),
                   np.array(world.q_target, dtype=np.float64), np.asarray(world.hand.joint_positions(), np.float64),
                   len(world.touching_links()), base.steps_left)  # fmt: skip


@dataclasses.dataclass
class TeacherAction:
    """One step: the env's action (C + 7,), the policy-side action (6K + 7,), the phase and the grasp's index."""

    env_action: np.ndarray
    policy_action: np.ndarray
    phase: str
    grasp: int


def _pose(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    return T


def _angle(R: np.ndarray) -> float:
    return math.acos(float(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))


def _log(R: np.ndarray) -> np.ndarray:
    return quat_to_rotvec(matrix_to_quat(R))


def _slerp_dir(u0: np.ndarray, u1: np.ndarray, f: float) -> np.ndarray:
    """The unit vector a share f of the way from u0 to u1 along their great circle."""
    arc = math.acos(float(np.clip(u0 @ u1, -1.0, 1.0)))
    if arc < 1e-9:
        return u1.copy()
    axis = np.cross(u0, u1)
    n = np.linalg.norm(axis)
    if n < 1e-9:  # opposite: any perpendicular axis
        axis = np.cross(u0, [1.0, 0.0, 0.0] if abs(u0[0]) < 0.9 else [0.0, 1.0, 0.0])
        n = np.linalg.norm(axis)
    return rotvec_to_matrix(f * arc * axis / n) @ u0


class GraspTeacher:
    """The closed-loop teacher of one hand (see the module docstring).

    Args:
        spec: the hand.
        config: the teacher's settings (default: `teacher_config(spec.name)`, the hand's own).
        layout: the action bounds (the env's and the policy's).
        kin: the hand's kinematics (default: built here, 256 surface points).
        adapter: with `servo: keypoints`, the module that turns the teacher's key point requests into joint changes
            (the interface of `crossgrasp.transforms.AdapterTransform`'s; give it the student's, so that the teacher's
            steps and the student's take the same path); the damped-least-squares `JacobianAdapter` when None.
    """

    def __init__(
        self,
        spec: HandSpec,
        config: TeacherConfig | None = None,
        *,
        layout: ActionLayout = ACTION_LAYOUT,
        kin: HandKinematics | None = None,
        adapter=None,
    ) -> None:
        self.spec, self.cfg, self.layout = spec, config or teacher_config(spec.name), layout
        self.kin = kin or HandKinematics(spec, num_surface_points=256, dtype=torch.float64)
        with torch.no_grad():
            self.closing = self.kin.closing_directions(self.kin.rest_pose()).double().numpy()
        self.lower, self.upper = self.kin.lower.double().numpy(), self.kin.upper.double().numpy()
        self.palm = self.kin.palm_centre.double().numpy()
        self.root_in_hand = self.kin.root_in_hand.double().numpy()
        self.hand_in_root = np.linalg.inv(self.root_in_hand)
        self.grasps, self.query, self.probe = None, None, None
        self.adapter = adapter  # the module `servo: keypoints` turns its requests into joint changes with
        self.index = -1
        self._reset_memory()

    # -- episode memory --------------------------------------------------------------------------------------------
    def _reset_memory(self) -> None:
        self.failed: set[int] = set()  # grasps whose approach touched or moved the object: tried last
        self.retreat_from: np.ndarray | None = None
        self.retries = 0
        self.approach_start: np.ndarray | None = None
        self.waited = 0
        self.stops_sent = 0
        self.last_object: np.ndarray | None = None
        self.closing_started = False
        self.hold: np.ndarray | None = None
        self.releasing = False  # retreating from a closed hand: open the fingers before the base moves
        self.presses = self.pressed = 0  # look-ahead: presses tried on this episode / on the grasp being closed
        self.progress = (-1, np.inf, 0)  # (grasp, the hand's least distance to it, steps since)

    def reset(self, grasps, state: TeacherState, query=None, probe: Callable[[np.ndarray], bool] | None = None) -> int:
        """A new episode on an object with these stored grasps (`ObjectGrasps`, or (hand poses, joints); None with
        `grasps` "straight"); returns the chosen grasp's index. `query`: the object's `MeshQuery` (object frame), for
        pre-grasps that clear it (and needed for straight grasps, `TeacherConfig.grasps`). `probe`: with
        `lookahead`, called with the stop's env action before each stop: whether that stop would lift
        (`GraspEnv.lookahead_stop`)."""
        cfg = self.cfg
        C = self.spec.dof
        if cfg.grasps == "straight" or grasps is None:
            poses, q, rise, robust = np.zeros((0, 4, 4)), np.zeros((0, C)), None, None
        else:
            poses, q = (grasps.hand_pose, grasps.q) if hasattr(grasps, "hand_pose") else grasps
            rise, robust = getattr(grasps, "rise", None), getattr(grasps, "robustness", None)
        poses, q = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4), np.asarray(q, dtype=np.float64)
        q = np.clip(q.reshape(len(poses), C), self.lower, self.upper)
        if len(q) == 0 and cfg.grasps != "straight":
            raise ValueError("GraspTeacher.reset: the object has no stored grasps to reach")
        q_open, self.backoff = self._approach_poses(poses, q, query)
        short = 0.0 if rise is None else np.clip(cfg.rise_reference - np.asarray(rise, np.float64), 0.0, None)
        penalty = cfg.rise_weight * short / 0.01 * np.ones(len(q))  # steps per cm the lift test fell short
        if robust is not None:  # steps per share of the perturbed lift tests failed
            penalty = penalty + cfg.robust_weight * (1.0 - robust)
        if cfg.grasps != "stored":
            s_poses, s_q, s_open, s_penalty = self.straight_grasps(state, query)
            poses, q, q_open = (
                np.concatenate([s_poses, poses]),
                np.concatenate([s_q, q]),
                np.concatenate([s_open, q_open]),
            )
            self.backoff = np.concatenate([np.full(len(s_q), cfg.pregrasp_distance), self.backoff])
            penalty = np.concatenate([s_penalty, penalty + cfg.stored_penalty])
            if len(q) == 0:
                raise ValueError(
                    "GraspTeacher.reset: no straight grasp: the palm advanced from the start toward the object's "
                    "centre never came within straight_touch of it (is the object's mesh the one in the env?)"
                )
        with torch.no_grad():
            points = self.kin.surface_points(torch.as_tensor(q)).numpy()  # (N, P, 3), hand frame
        self.grasps, self.penalty = (poses, q, points, q_open), penalty
        self.probe, self.query = probe, query
        self._reset_memory()
        self.index = -1
        self.index = self.select(state)
        return self.index

    def straight_grasps(self, state: TeacherState, query) -> tuple[np.ndarray, ...]:
        """The straight grasps from `state` (`TeacherConfig.grasps`): hand poses in the object's frame (M, 4, 4),
        their joints and open joints (M, C), and their extra cost in steps (M,); M <= len(straight_rolls) (a roll
        whose palm never reaches the object within 30 cm is left out)."""
        if query is None:
            raise ValueError("GraspTeacher: straight grasps need the object's mesh (reset(..., query=MeshQuery))")
        cfg = self.cfg
        with torch.no_grad():
            rest = np.clip(self.kin.rest_pose().double().numpy(), self.lower, self.upper)
            palm_points = self.kin.surface_points(torch.as_tensor(rest[None])).numpy()[0]
        palm_points = palm_points[self.kin.surface_component.cpu().numpy() == 0]
        q_close = np.clip(rest + cfg.straight_close * self.closing * (self.upper - self.lower), self.lower, self.upper)
        T_obj = state.object_pose
        H0 = self.hand_pose(state)
        p0 = self._palm(H0)
        u = T_obj[:3, 3] - p0
        u /= max(np.linalg.norm(u), 1e-12)
        steps = np.arange(0.0, 0.30, 0.002)
        poses, penalty = [], []
        for k, roll in enumerate(cfg.straight_rolls):
            R = rotvec_to_matrix(H0[:3, 2] * roll) @ H0[:3, :3]
            origin = p0 - R @ self.palm + cfg.straight_shift * R[:, 0]
            world = (palm_points @ R.T + origin)[None] + steps[:, None, None] * u  # (S, P, 3)
            local = (world - T_obj[:3, 3]) @ T_obj[:3, :3]
            d = query.signed_distance(local.reshape(-1, 3)).reshape(len(steps), -1).min(1)
            hit = np.flatnonzero(d <= cfg.straight_touch)
            if len(hit) == 0:
                continue
            G = np.eye(4)
            G[:3, :3], G[:3, 3] = R, origin + steps[hit[0]] * u
            poses.append(np.linalg.inv(T_obj) @ G)
            penalty.append(0.0 if k == 0 else cfg.roll_penalty)
        M = len(poses)
        return (np.asarray(poses).reshape(M, 4, 4), np.repeat(q_close[None], M, 0), np.repeat(rest[None], M, 0),
                np.asarray(penalty, dtype=np.float64))  # fmt: skip

    def _approach_poses(self, poses: np.ndarray, q: np.ndarray, query) -> tuple[np.ndarray, np.ndarray]:
        """Each grasp's open hand for the approach (N, C) and its pre-grasp distance (N,).

        Without the object's mesh: `open_amounts[0]` and `pregrasp_distance`. With it, per grasp, the first of
        `open_amounts` whose open hand, swept along the approach line from the pre-grasp to `contact_distance` short
        of the grasp, stays `sweep_clearance` clear of the object (else the one that comes closest to that), and
        the least pre-grasp distance (from `pregrasp_distance`, 1 cm at a time, at most `max_pregrasp_distance`) at
        which that hand clears the object by `pregrasp_clearance`."""
        cfg = self.cfg
        amounts = np.asarray(cfg.open_amounts, dtype=np.float64)
        opens = np.clip(q[:, None] - amounts[None, :, None] * self.closing, self.lower, self.upper)  # (N, A, C)
        if query is None or len(poses) == 0:
            return opens[:, 0], np.full(len(poses), cfg.pregrasp_distance)
        N, A, C = opens.shape
        with torch.no_grad():
            points = self.kin.surface_points(torch.as_tensor(opens.reshape(-1, C))).numpy().reshape(N, A, -1, 3)
        backs = np.arange(cfg.pregrasp_distance, cfg.max_pregrasp_distance + 1e-9, 0.01)
        sweep = np.arange(cfg.contact_distance, cfg.pregrasp_distance + 1e-9, 0.01)
        q_open, backoff = np.empty((N, C)), np.empty(N)
        for i, G in enumerate(poses):  # object frame

            def clearance(pts, d, G=G):  # (P, 3) hand frame points backed off d along the approach: least distance
                return query.signed_distance(pts @ G[:3, :3].T + (G[:3, 3] - d * G[:3, 2])).min()

            best = (-np.inf, 0)
            for k in range(A):
                worst = min(clearance(points[i, k], d) for d in sweep)
                if worst >= cfg.sweep_clearance:
                    best = (np.inf, k)
                    break
                best = max(best, (worst, k))
            k = best[1]
            q_open[i] = opens[i, k]
            backoff[i] = next((d for d in backs if clearance(points[i, k], d) >= cfg.pregrasp_clearance), backs[-1])
        return q_open, backoff

    # -- geometry ----------------------------------------------------------------------------------------------------
    def grasp_pose(self, state: TeacherState, i: int | None = None) -> np.ndarray:
        """(4, 4) grasp i's hand frame pose where the object is now (default: the chosen grasp)."""
        return state.object_pose @ self.grasps[0][self.index if i is None else i]

    def hand_pose(self, state: TeacherState) -> np.ndarray:
        """(4, 4) the hand frame's target pose."""
        return state.root_target @ self.hand_in_root

    def _palm(self, T: np.ndarray) -> np.ndarray:
        return T[:3, :3] @ self.palm + T[:3, 3]

    def _reachable(self, state: TeacherState) -> np.ndarray:
        poses, _, points, _ = self.grasps
        G = state.object_pose @ poses  # (N, 4, 4)
        z = np.einsum("nj,npj->np", G[:, 2, :3], points) + G[:, 2, 3:4]
        return z.min(1) >= -self.cfg.table_clearance

    def cost(self, state: TeacherState) -> np.ndarray:
        """(N,) estimated steps to reach each grasp's pre-grasp (inf: below the table where the object now lies)."""
        L = self.layout
        H = self.hand_pose(state)
        c = state.object_pose[:3, 3]
        p0 = self._palm(H) - c
        r0 = np.linalg.norm(p0)
        out = np.full(len(self.grasps[0]), np.inf)
        ok = self._reachable(state)
        for i in np.flatnonzero(ok):
            G = self.grasp_pose(state, i)
            P = G.copy()
            P[:3, 3] -= self.backoff[i] * G[:3, 2]
            p1 = self._palm(P) - c
            r1 = np.linalg.norm(p1)
            arc = math.acos(float(np.clip(p0 @ p1 / max(r0 * r1, 1e-12), -1.0, 1.0)))
            path = arc * max(r0, r1) + abs(r1 - r0)
            reach = max(path / L.max_translation, _angle(H[:3, :3].T @ G[:3, :3]) / L.max_rotation)
            out[i] = reach + self.backoff[i] / L.max_translation  # and the approach
        return out

    def select(self, state: TeacherState) -> int:
        """The stored grasp reachable soonest (kept unless another costs under `switch_ratio` x the current one's), a
        grasp whose stored lift test fell short of `rise_reference` counting `rise_weight` more steps per cm, and one
        that failed a share f of its perturbed lift tests (`crossgrasp.demos.robustness`) `robust_weight` x f more."""
        cost = self.cost(state) + self.penalty
        if self.failed and not np.isfinite(np.delete(cost, list(self.failed))).any():
            self.failed.clear()  # every reachable grasp has failed once: try them again
        cost[list(self.failed)] = np.inf
        best = int(np.argmin(cost))
        if self.index >= 0 and np.isfinite(cost[self.index]) and cost[best] >= self.cfg.switch_ratio * cost[self.index]:
            return self.index
        return best

    # -- the step ----------------------------------------------------------------------------------------------------
    def act(self, state: TeacherState) -> TeacherAction:
        """The step from `state` (see the module docstring)."""
        if self.grasps is None:
            raise RuntimeError("GraspTeacher.act: call reset(grasps, state) first")
        cfg = self.cfg
        if self.retreat_from is not None:
            return self._retreat(state)
        if not self.closing_started and (not self._reachable(state)[self.index] or self.approach_start is None):
            new = self.select(state)
            if new != self.index:
                self.index, self.approach_start = new, None
        G = self.grasp_pose(state)
        _, q_grasps, _, q_opens = self.grasps
        q_grasp, q_open = q_grasps[self.index], q_opens[self.index]
        H = self.hand_pose(state)
        e = G[:3, :3].T @ (self._palm(H) - self._palm(G))  # the palm's offset in the grasp frame
        along, lateral = float(e[2]), float(np.linalg.norm(e[:2]))
        angle = _angle(G[:3, :3].T @ H[:3, :3])
        obj = state.object_pose[:3, 3]
        if self.closing_started and np.linalg.norm(e) > cfg.hold_distance:
            # knocked off the grasp: start over (with `knocked_retry`, from another grasp: this one was tried)
            self.closing_started, self.waited, self.stops_sent, self.pressed = False, 0, 0, 0
            if cfg.knocked_retry:
                self.failed.add(self.index)
                self.approach_start = None
                return self.act(state)
        if self.closing_started:
            return self._close(state, self.hold, q_grasp)
        # no closer to the grasp for a while: the reach held off by the table or the object, or the approach pushing
        # the object ahead (tilting it) or swinging between reach and approach as the object rocks
        stuck = self._stalled(H, G)
        on_line = (
            lateral <= cfg.line_tolerance + cfg.funnel * max(0.0, -along)
            and angle <= cfg.angle_tolerance
            and -self.backoff[self.index] - cfg.line_tolerance <= along <= cfg.arrive_tolerance
        )
        at_grasp = np.linalg.norm(e) <= cfg.arrive_tolerance and angle <= cfg.arrive_angle
        touched_near = on_line and state.touching > 0 and along >= -cfg.contact_distance
        if at_grasp or touched_near:
            # hold the base where it is (at the grasp, or where the hand first touched the object near it): the object
            # moving under the closing fingers must not be chased
            self.closing_started, self.hold = True, (G if at_grasp or cfg.close_at == "grasp" else H).copy()
            return self._close(state, self.hold, q_grasp)
        if on_line:
            if self.approach_start is None:
                self.approach_start = obj.copy()
            moved = np.linalg.norm(obj - self.approach_start) > cfg.push_tolerance
            pushed = moved or stuck or (cfg.retreat_on_touch and state.touching > 0)
            may = self._may_retry(state) if cfg.push_deadline else self.retries < cfg.max_retries
            if stuck and not may and state.touching > 0:  # no retry left: close where the hand is
                self.closing_started, self.hold = True, (G if cfg.close_at == "grasp" else H).copy()
                return self._close(state, self.hold, q_grasp)
            if pushed and may:  # touching it early, or moving it: back off and retry
                self.retreat_from, self.retries = self._palm(H), self.retries + 1
                if cfg.push_retry == "other":
                    self.failed.add(self.index)
                return self._retreat(state)
            return self._approach(state, G, along, q_open)
        self.approach_start = None
        if stuck:  # the reach no longer gets closer: another grasp
            self.failed.add(self.index)
            new = self.select(state)
            if new != self.index:
                self.index = new
                return self.act(state)
        return self._reach(state, G, q_open)

    def _stalled(self, H: np.ndarray, G: np.ndarray) -> bool:
        """Whether the hand (pose H) has come less than one translation bound closer to the current grasp G (its
        rotation counted at one rotation bound per translation bound) over the last `stall_steps` steps."""
        cfg, L = self.cfg, self.layout
        if cfg.stall_steps <= 0:
            return False
        turn = _angle(H[:3, :3].T @ G[:3, :3]) * L.max_translation / L.max_rotation
        d = np.linalg.norm(self._palm(H) - self._palm(G)) + turn
        index, best, since = self.progress
        if index != self.index or d < best - L.max_translation:
            self.progress = (self.index, d, 0)
            return False
        self.progress = (index, best, since + 1)
        return since + 1 >= cfg.stall_steps

    def _may_retry(self, state: TeacherState) -> bool:
        """Whether a retreat and another grasp fit: retries left, and `retry_steps` left in the episode."""
        time_left = state.steps_left is None or state.steps_left >= self.cfg.retry_steps
        return self.retries < self.cfg.max_retries and time_left

    def _give_up(self, state: TeacherState) -> TeacherAction:
        """Abandon the closing grasp: open the fingers, then retreat and re-select (the grasp is tried last)."""
        self.failed.add(self.index)
        self.closing_started, self.waited, self.stops_sent, self.hold, self.pressed = False, 0, 0, None, 0
        self.retreat_from, self.retries, self.releasing = self._palm(self.hand_pose(state)), self.retries + 1, True
        return self._retreat(state)

    def _retreat(self, state) -> TeacherAction:
        """Straight back along the hand's own approach axis, opening, by the grasp's pre-grasp distance; then the
        teacher re-selects and reaches again. From a closed hand (`_give_up`) the fingers open first, the base
        holding, so that they do not drag the object along."""
        cfg, L = self.cfg, self.layout
        H = self.hand_pose(state)
        q_open = self.grasps[3][self.index]
        if self.releasing:
            if np.abs(state.q_target - q_open).max() > cfg.release_tolerance:
                self.retreat_from = self._palm(H)
                return self._move(state, H, q_open, "retreat", stop=-1.0)
            self.releasing = False
        back = np.linalg.norm(self._palm(H) - self.retreat_from)
        if back >= self.backoff[self.index] - cfg.arrive_tolerance:
            self.retreat_from, self.approach_start = None, None
            self.index = self.select(state)
            return self.act(state)
        axis = H[:3, 2]
        target = H.copy()
        target[:3, 3] -= (
            min(cfg.margin * L.max_translation / max(np.abs(axis).max(), 1e-9), self.backoff[self.index]) * axis
        )
        return self._move(state, target, self.grasps[3][self.index], "retreat", stop=-1.0)

    def _approach(self, state, G, along, q_open) -> TeacherAction:
        cfg, L = self.cfg, self.layout
        speed = cfg.margin * L.max_translation * (cfg.slow_speed if along > -cfg.slow_distance else 1.0)
        speed /= max(np.abs(G[:3, 2]).max(), 1e-9)  # per-coordinate bounds: a diagonal axis allows a longer step
        s = min(0.0, along + speed)
        target = G.copy()
        target[:3, 3] = G[:3, 3] + s * G[:3, 2]
        q_next = q_open
        if cfg.preshape_distance > 0 and s > -cfg.preshape_distance:  # close part of the way over the last stretch
            q_goal = q_open + cfg.close_fraction * (self.grasps[1][self.index] - q_open)
            q_next = q_open + (1.0 + s / cfg.preshape_distance) * cfg.preshape_share * (q_goal - q_open)
        return self._move(state, target, q_next, "approach", stop=-1.0)

    def _close(self, state, G, q_grasp) -> TeacherAction:
        cfg = self.cfg
        q_open = self.grasps[3][self.index]
        q_grasp = q_open + cfg.close_fraction * (q_grasp - q_open)
        q_grasp = np.clip(q_grasp + self.pressed * cfg.squeeze_step * self.closing, self.lower, self.upper)
        there = np.abs(state.q_target - q_grasp).max() <= cfg.close_tolerance
        if not there and cfg.close_keypoints > 0:
            there = self._key_point_gap(state.q_target, q_grasp) <= cfg.close_keypoints
        if self.stops_sent:  # the env refused the stop: squeeze on
            q_next = np.clip(state.q_target + cfg.squeeze_step * self.closing, self.lower, self.upper)
            self.stops_sent += 1
            return self._move(state, G, q_next, "stop", stop=1.0)
        obj = state.object_pose[:3, 3]
        still = self.last_object is None or np.linalg.norm(obj - self.last_object) <= cfg.still_distance
        self.last_object = obj.copy()
        if there:
            tracked = np.abs(state.q - state.q_target).max() <= cfg.track_tolerance
            settled = self.waited >= cfg.min_settle_steps and tracked and still
            if settled or self.waited >= cfg.settle_steps:
                action = self._move(state, G, q_grasp, "stop", stop=1.0)
                options = bool(cfg.stop_moves) or self.presses < cfg.lookahead_presses or self._may_retry(state)
                if cfg.lookahead and self.probe is not None and options and not self.probe(action.env_action):
                    # the lift would fail from here: a neighbouring stop that would lift is sent instead; else press
                    # in and close on a little and ask again, then try another grasp while steps allow (with none of
                    # these left, it stops without asking)
                    for move in cfg.stop_moves:
                        other = self._stop_move(state, G, q_grasp, move)
                        if self.probe(other.env_action):
                            self.stops_sent = 1
                            return other
                    if self.presses < cfg.lookahead_presses:
                        self.presses, self.pressed, self.waited = self.presses + 1, self.pressed + 1, 0
                        self.hold = self.hold.copy()
                        self.hold[:3, 3] += cfg.press_distance * self.hold[:3, 2]
                        return self._close(state, self.hold, self.grasps[1][self.index])
                    if self._may_retry(state):
                        return self._give_up(state)
                self.stops_sent = 1
                return action
            self.waited += 1
        return self._move(state, G, q_grasp, "close", stop=-1.0)

    def _joint_share(self, q: np.ndarray, goal: np.ndarray) -> float:
        """The share of the way from joints q to `goal` that one step's joint bound covers (in key point space, one
        key point bound, with `close_keypoints`: through an adapter what the key points leave free never converges)."""
        L = self.layout
        if self.cfg.close_keypoints > 0:
            return L.max_keypoint / max(self._key_point_gap(q, goal), 1e-9)
        return L.max_joint / max(np.abs(goal - q).max(), 1e-9)

    def _key_point_gap(self, q0: np.ndarray, q1: np.ndarray) -> float:
        """The largest coordinate difference between the key points of joints q0 and q1 (m)."""
        with torch.no_grad():
            kp = self.kin.key_points(torch.as_tensor(np.stack([q0, q1]))).numpy()
        return float(np.abs(kp[0] - kp[1]).max())

    def _stop_move(self, state, G, q_grasp, move: str) -> TeacherAction:
        """The stop toward (hand pose G, joints q_grasp) varied by one of `STOP_MOVES` (`TeacherConfig.stop_moves`)."""
        L, m = self.layout, self.cfg.margin
        target, q = G.copy(), q_grasp
        if move == "squeeze":
            q = np.clip(q_grasp + self.cfg.squeeze_step * self.closing, self.lower, self.upper)
        elif move.endswith("rz"):
            sign = 1.0 if move[0] == "+" else -1.0
            target[:3, :3] = G[:3, :3] @ rotvec_to_matrix(np.array([0.0, 0.0, sign * m * L.max_rotation]))
            target[:3, 3] = G[:3, 3] + (G[:3, :3] - target[:3, :3]) @ self.palm  # turning about the palm centre
        else:
            axis, sign = (
                (2, 1.0 if move == "press" else -1.0)
                if move in ("press", "back")
                else ("xyz".index(move[1]), 1.0 if move[0] == "+" else -1.0)
            )
            target[:3, 3] = G[:3, 3] + sign * m * L.max_translation * G[:3, axis]
        return self._move(state, target, q, "stop", stop=1.0)

    def _reach(self, state, G, q_open) -> TeacherAction:
        """Toward the pre-grasp around the object (a share f of what is left of every coordinate)."""
        cfg, L = self.cfg, self.layout
        H = self.hand_pose(state)
        P = G.copy()
        P[:3, 3] -= self.backoff[self.index] * G[:3, 2]
        c = state.object_pose[:3, 3]
        pivot = self.palm if cfg.reach_pivot == "palm" else self.root_in_hand[:3, 3]
        p0 = H[:3, :3] @ pivot + H[:3, 3] - c
        p1 = P[:3, :3] @ pivot + P[:3, 3] - c
        r0, r1 = np.linalg.norm(p0), np.linalg.norm(p1)
        u0, u1 = p0 / max(r0, 1e-9), p1 / max(r1, 1e-9)
        rot = _log(H[:3, :3].T @ P[:3, :3])
        if r0 < r1 - cfg.line_tolerance:  # too close to the object off the line: back away first, opening
            target = H.copy()
            target[:3, 3] += (min(r1, r0 + 2 * L.max_translation) - r0) * u0
            return self._move(state, target, q_open, "reach", stop=-1.0)
        arc = math.acos(float(np.clip(u0 @ u1, -1.0, 1.0)))
        # swing wide while far from the pre-grasp (in direction or orientation), so that the open fingers clear the
        # object, and come in to the pre-grasp's distance as both converge
        far = min(1.0, max(arc / cfg.swing_arc, np.linalg.norm(rot) / cfg.swing_arc))
        r_want = r1 + cfg.swing_clearance * far
        path = arc * max(r0, r_want) + abs(r_want - r0)
        m = cfg.margin
        f = min(  # optimistic: the bounds are per coordinate, so a diagonal step may be up to sqrt(3) x longer
            1.0,
            math.sqrt(3) * m * L.max_translation / max(path, 1e-9),
            math.sqrt(3) * m * L.max_rotation / max(np.linalg.norm(rot), 1e-9),
            m * self._joint_share(state.q_target, q_open),
        )
        for _ in range(4):  # shrink f until the step's root translation and rotation fit their per-coordinate bounds
            target = _pose(H[:3, :3] @ rotvec_to_matrix(f * rot), np.zeros(3))
            r = r0 + min(r_want - r0, m * L.max_translation) if r_want > r0 else r0 + f * (r_want - r0)
            target[:3, 3] = c + r * _slerp_dir(u0, u1, f) - target[:3, :3] @ pivot
            root = target @ self.root_in_hand
            over = max(
                np.abs(root[:3, 3] - state.root_target[:3, 3]).max() / (m * L.max_translation),
                np.abs(_log(root[:3, :3] @ state.root_target[:3, :3].T)).max() / (m * L.max_rotation),
            )
            if over <= 1.0 + 1e-6:
                break
            f /= over
        q_next = state.q_target + f * (q_open - state.q_target)
        if self.query is not None and cfg.reach_clearance > 0:
            target = self._clear_step(state, H, target, q_next, u0, pivot)
        return self._move(state, target, q_next, "reach", stop=-1.0)

    def _clear_step(self, state, H, target, q_next, u0, pivot) -> np.ndarray:
        """The reach step kept `reach_clearance` clear of the object and above the table: a step that would bring the
        hand's surface points closer to the object goes away from the object's centre instead (turning on only where
        that stays clear); a step that would take a point below the table is raised to it."""
        cfg, L, m = self.cfg, self.layout, self.cfg.margin
        near, low = self._clearance(state, target, q_next)
        if near < cfg.reach_clearance:
            out = H.copy()
            out[:3, 3] += 2 * m * L.max_translation * u0
            turned = out.copy()
            turned[:3, :3] = target[:3, :3]
            turned[:3, 3] = out[:3, 3] + (H[:3, :3] - target[:3, :3]) @ pivot
            target = turned if self._clearance(state, turned, q_next)[0] >= cfg.reach_clearance else out
            low = self._clearance(state, target, q_next)[1]
        if low < -cfg.table_clearance:
            target = target.copy()
            target[2, 3] += -cfg.table_clearance - low
        return target

    def _clearance(self, state: TeacherState, hand_target: np.ndarray, q: np.ndarray) -> tuple[float, float]:
        """(the least distance (m) of the hand's surface points at (hand frame pose, joints) to the object's mesh where
        it is now, the lowest point's height above the table)."""
        with torch.no_grad():
            pts = self.kin.surface_points(torch.as_tensor(q[None])).numpy()[0]
        world = pts @ hand_target[:3, :3].T + hand_target[:3, 3]
        O = state.object_pose
        local = (world - O[:3, 3]) @ O[:3, :3]
        return float(self.query.unsigned_distance(local).min()), float(world[:, 2].min())

    # -- actions -----------------------------------------------------------------------------------------------------
    def _move(self, state, hand_target, q_next, phase, *, stop: float) -> TeacherAction:
        """The bounded step from the current targets toward (hand frame pose, joints), in both action spaces."""
        L, m = self.layout, self.cfg.margin
        root = hand_target @ self.root_in_hand
        dp = np.clip(root[:3, 3] - state.root_target[:3, 3], -m * L.max_translation, m * L.max_translation)
        dr = np.clip(_log(root[:3, :3] @ state.root_target[:3, :3].T), -m * L.max_rotation, m * L.max_rotation)
        if self.cfg.servo == "keypoints":  # the request is the label; the adapter's joint change the env action
            dq, request = self._key_point_servo(state.q_target, np.asarray(q_next))
            env_action = ActionLayout.join_env(dp, dr, dq, [stop])
            label = request if self.cfg.label_joints == "target" else self._key_point_step(state.q, dq)
            return TeacherAction(env_action, ActionLayout.join_policy(label, dp, dr, [stop]), phase, self.index)
        dq = np.clip(np.asarray(q_next) - state.q_target, -m * L.max_joint, m * L.max_joint)
        dq = np.clip(state.q_target + dq, self.lower, self.upper) - state.q_target
        disp = self._key_point_step(state.q_target, dq)
        for _ in range(5):  # FK is near linear over one step: scale the joint change into the key point bound
            big = np.abs(disp).max()
            if big <= m * L.max_keypoint:
                break
            dq = dq * (0.999 * m * L.max_keypoint / big)
            disp = self._key_point_step(state.q_target, dq)
        # the label: the same joint change as key point displacements where the student's adapter stands (the measured
        # joints, or the targets; in contact the fingers lag their targets by up to ~1 rad, and the displacement of a
        # change depends on where it is taken)
        if self.cfg.label_joints == "target":  # the adapter stands at the targets: the displacement itself
            label = disp
        else:
            label = self._key_point_step(state.q, dq)
            label *= min(1.0, m * L.max_keypoint / max(np.abs(label).max(), 1e-12))
        env_action = ActionLayout.join_env(dp, dr, dq, [stop])
        policy_action = ActionLayout.join_policy(label, dp, dr, [stop])
        return TeacherAction(env_action, policy_action, phase, self.index)

    def _key_point_servo(self, q: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(dq, request): the key points' way from joints q to `goal`'s, scaled into the key point bound (the
        request), and the joint change `adapter` turns it into at q (bounded as the env's `AdapterTransform` bounds
        it, inside the limits)."""
        L, m = self.layout, self.cfg.margin
        goal = np.clip(goal, self.lower, self.upper)
        K = self.spec.num_fingers
        with torch.no_grad():
            kp = self.kin.key_points(torch.as_tensor(np.stack([q, goal])))
        way = (kp[1, 1:] - kp[0, 1:]).numpy().reshape(K, 2, 3)
        way = way * min(1.0, m * L.max_keypoint / max(float(np.abs(way).max()), 1e-12))
        if self.adapter is None:
            from crossgrasp.hands.jacobian import JacobianAdapter

            self.adapter = JacobianAdapter(self.kin)
        tensors = itertools.chain(self.adapter.parameters(), self.adapter.buffers())
        dtype = next((t.dtype for t in tensors if t.is_floating_point()), torch.float64)
        q_in, kp_in, way_in = (torch.as_tensor(a, dtype=dtype)[None] for a in (q, kp[0].numpy(), way))
        with torch.inference_mode():
            dq = self.adapter(q_in, kp_in, way_in)[0].double().numpy()
        dq = np.clip(dq, -L.max_joint, L.max_joint)
        dq = np.clip(q + dq, self.lower, self.upper) - q
        return dq, way

    def _key_point_step(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """(K, 2, 3) per-finger (middle, tip) key point displacements FK(q + dq) - FK(q) in the hand frame."""
        with torch.no_grad():
            kp = self.kin.key_points(torch.as_tensor(np.stack([q, q + dq])))
        kp = kp[:, 1:].numpy().reshape(2, -1, 2, 3)
        return kp[1] - kp[0]

"""One simulated grasping world: a table, one object, a floating hand, deterministic stepping, and the lift test.

Everything PyBullet-specific about the task lives here (layer 4 of DESIGN.md). The world never runs in real time and
never sleeps: `step()` advances a fixed number of fixed-size physics steps. Units are metres, kilograms, seconds.

Example:
    >>> from crossgrasp.hands import load_hand
    >>> world = GraspWorld(load_hand("allegro"))
    >>> world.close(); world.close()  # safe twice
"""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path

import numpy as np

from crossgrasp.config import setting
from crossgrasp.geometry.rotations import rotvec_to_quat
from crossgrasp.hands.spec import HandSpec
from crossgrasp.sim.bullet import BulletClient
from crossgrasp.sim.hand import FloatingHand, make_client

__all__ = ["GraspWorld", "LiftResult", "SimConfig", "WorldState"]

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class SimConfig:
    """Physics and lift-test settings (docs/PAPER_FACTS.md section 6; differences from the predecessor noted).

    Attributes:
        time_step: physics step (s). The predecessor closed the hand at 120 Hz; we use 240 Hz throughout.
        substeps: physics steps per env step (1/60 s of simulated time per step at the defaults).
        gravity: m/s^2, along -z.
        table_half_extents: the table box (m); its top is at z = 0.
        table_friction: lateral friction of the table.
        object_mass: kg, the same for every object.
        object_lateral_friction, object_spinning_friction: object contact parameters.
        drop_height: the object is dropped from this height above the table (m) with identity orientation. The
            predecessor dropped from 8 cm; with PyBullet's hull contacts that tips tall objects (a YCB soup can falls
            over every time), so we drop from 1 cm and objects keep the upright pose of their mesh files.
        settle_time: at most this long (s) for the dropped object to come to rest.
        close_time, squeeze_time: durations (s) of the closing and squeezing phases of the lift test.
        close_speed, thumb_close_speed: joint speeds (rad/s) while closing (the legacy squeeze uses twice these).
        close_force: joint motor force while closing (and in the legacy squeeze) (N m).
        lift_height: how far the hand is lifted (m); lift_time: in how long (s).
        hold_time: how long (s), at most, the lifted object is watched for before the verdict.
        close_until_touch: the closing phase ends as soon as every closing joint has frozen on a touch (the rest of
            `close_time` would only hold the fingers still); False: always close for `close_time`.
        give_up_height: the lift ends early, as a failure, once the hand has risen this much (m) while the object has
            risen less than `left_behind` (m): the fingers have let it go and it lies on the table (None: always lift
            fully). Only failures end early; no verdict changes.
        success_rise: the object's centre of mass must rise at least this much (m).
        lift_force: the base constraint's force during the lift (N).
        lost_speed: an object faster than this (m/s) has blown up; lost_depth: one whose centre is this far below the
            table top (m) has sunk through it; lost_radius: one this far from the table centre (m) has left the scene.
        lift_procedure: how the fingers squeeze and hold, and what a trial inherits. "grip": the touching joints grip
            with a bounded torque from the squeeze to the verdict (`grip_torque`), and the two settings below make a
            trial independent of the trials before it. "legacy": the procedure the project had before, exactly, to
            re-measure old figures: a velocity squeeze of the touching joints at twice the closing speed with
            `close_force` (it drives joints past their limits), then PD targets 0.05 rad past the squeezed angles for
            the lift (the grip force falls to zero within the first centimetres of the lift), PyBullet's default pair
            order and no contact flush; `grip_torque`, `deterministic_pairs` and `flush_contacts` are then ignored.
        grip_torque: the grip's torque (N m): each touching joint's position target is its limit in the closing
            direction and its motor force is capped at this, so while the object blocks the finger the joint presses
            with this torque whatever the contact does, and no joint is driven past a limit. Chosen on the lift test
            benchmark (BENCHMARKS.md, "Lift test"): 0.5 holds the most candidates; at 2 N m and above the squeeze
            pushes and ejects objects of `object_mass`, at 0.25 more of them slip.
        deterministic_pairs: PyBullet solves the overlapping pairs in a sorted order (`deterministicOverlappingPairs`)
            rather than in the order its broadphase found them, which depends on what ran before.
        flush_contacts: `restore_state` first empties PyBullet's contact caches (the bodies far apart, one collision
            pass): the restored world keeps no pairs, contact points or warm-start impulses from the trials since the
            snapshot. With `deterministic_pairs` a trial is then bit-identical to the same trial in a fresh world;
            either alone is not enough.
    """

    time_step: float = 1.0 / 240.0
    substeps: int = 4
    gravity: float = -10.0
    table_half_extents: tuple[float, float, float] = (0.5, 0.5, 0.025)
    table_friction: float = 0.6
    object_mass: float = 0.1
    object_lateral_friction: float = 1.0
    object_spinning_friction: float = 0.003
    drop_height: float = 0.01
    settle_time: float = 1.5
    close_time: float = 0.5
    squeeze_time: float = 0.5
    close_speed: float = 0.8
    thumb_close_speed: float = 1.2
    close_force: float = 500.0
    lift_height: float = 0.6
    lift_time: float = 1.0
    hold_time: float = 2.0
    close_until_touch: bool = True
    give_up_height: float | None = 0.15
    left_behind: float = 0.01
    success_rise: float = 0.2
    lift_force: float = 10000.0
    lost_speed: float = 5.0
    lost_depth: float = 0.05
    lost_radius: float = 1.0
    lift_procedure: str = setting("grip", choices=("grip", "legacy"))
    grip_torque: float = setting(0.5, gt=0, le=100)
    deterministic_pairs: bool = True
    flush_contacts: bool = True

    @property
    def legacy(self) -> bool:
        """`lift_procedure` is "legacy": the old squeeze and lift, PyBullet's pair order, no contact flush."""
        return self.lift_procedure == "legacy"


@dataclasses.dataclass(frozen=True)
class WorldState:
    """A `GraspWorld.save_state` snapshot."""

    state_id: int
    base_target: tuple[np.ndarray, np.ndarray]
    q_target: np.ndarray
    object: int | None


@dataclasses.dataclass(frozen=True)
class LiftResult:
    """The verdict of the lift test: `success`, how far the object rose (m), and the joints that touched it."""

    success: bool
    rise: float
    touching_joints: int
    q_closed: np.ndarray


class GraspWorld:
    """A table, an object and a floating hand in their own DIRECT BulletClient.

    Args:
        spec: the hand.
        config: physics and lift-test settings.

    The hand is driven by targets: `set_targets(base_pos, base_quat, q)` and `step()`. The base target is a world pose of
    the hand's root link, reached through the base constraint; joint targets go to PD controllers.
    """

    def __init__(self, spec: HandSpec, config: SimConfig | None = None) -> None:
        self.spec, self.config = spec, config or SimConfig()
        cfg = self.config
        self.client: BulletClient = make_client(gravity=cfg.gravity, time_step=cfg.time_step)
        c = self.client
        shape = c.createCollisionShape(c.GEOM_BOX, halfExtents=cfg.table_half_extents)
        visual = c.createVisualShape(c.GEOM_BOX, halfExtents=cfg.table_half_extents, rgbaColor=[0.6, 0.5, 0.4, 1])
        self.table = c.createMultiBody(0.0, shape, visual, basePosition=[0, 0, -cfg.table_half_extents[2]])
        c.changeDynamics(self.table, -1, lateralFriction=cfg.table_friction)
        self.hand = FloatingHand(c, spec, base_position=(0.0, 0.0, 2.0))
        self.object: int | None = None
        self.object_rest: tuple[np.ndarray, np.ndarray] | None = None
        self.base_target = (np.array([0.0, 0.0, 2.0]), np.array([0.0, 0.0, 0.0, 1.0]))
        self.q_target = np.asarray(spec.rest_pose, dtype=float)
        self._closed = False
        self._below: list[set[int]] | None = None
        self._grip_command: tuple[np.ndarray, np.ndarray] | None = None  # close_hand's grip, kept through the lift
        self._sorted_pairs = False

    # -- object ----------------------------------------------------------------------------------------------------
    def set_object(self, urdf_path: str | Path) -> tuple[np.ndarray, np.ndarray]:
        """Replace the object: drop it from `drop_height`, let it settle, then re-centre it over the table origin.

        Returns:
            The object's rest pose (position (3,), quaternion x y z w), which defines the episode's world frame origin
            in x, y (the object's centre of mass is at x = y = 0).
        """
        c, cfg = self.client, self.config
        self._sort_pairs(False)
        if self.object is not None:
            c.removeBody(self.object)
        self.hand.reset_base((0.0, 0.0, 2.0), (0, 0, 0, 1))  # out of the way while the object settles
        body = c.loadURDF(str(urdf_path), [0, 0, 0], flags=c.URDF_USE_INERTIA_FROM_FILE)
        c.changeDynamics(
            body, -1, mass=cfg.object_mass, lateralFriction=cfg.object_lateral_friction,
            spinningFriction=cfg.object_spinning_friction,
        )  # fmt: skip
        self._object_link_in_inertial = c.invertTransform(*c.getDynamicsInfo(body, -1)[3:5])
        inertial_pos, inertial_orn = c.getDynamicsInfo(body, -1)[3:5]
        lo, _ = c.getAABB(body)
        # identity orientation for the object's own (mesh) frame, lowest point `drop_height` above the table
        c.resetBasePositionAndOrientation(
            body, [inertial_pos[0], inertial_pos[1], cfg.drop_height - lo[2]], inertial_orn
        )
        self.object = body
        for _ in range(int(cfg.settle_time / cfg.time_step)):
            c.stepSimulation()
            lin, ang = c.getBaseVelocity(body)
            if np.linalg.norm(lin) < 1e-3 and np.linalg.norm(ang) < 1e-2:
                break
        # re-centre: the mesh frame's origin (the centre of mass) over the table origin
        com, orn = c.getBasePositionAndOrientation(body)
        link_pos, _ = self.object_pose()
        c.resetBasePositionAndOrientation(body, [com[0] - link_pos[0], com[1] - link_pos[1], com[2]], orn)
        c.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0])
        self.object_rest = self.object_pose()
        return self.object_rest

    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The pose of the object's URDF link frame (its mesh frame): position (3,) and orientation (x y z w).

        PyBullet reports the inertial frame, which a URDF may rotate (principal axes); this undoes that rotation so the
        pose applies to the object's mesh and point cloud directly.
        """
        c = self.client
        pos, orn = c.getBasePositionAndOrientation(self.object)
        pos, orn = c.multiplyTransforms(pos, orn, *self._object_link_in_inertial)
        return np.array(pos), np.array(orn)

    def object_lost(self) -> str | None:
        """Why the object is no longer a valid scene (blew up, sank through the table, left it), or None."""
        cfg = self.config
        pos, _ = self.object_pose()
        lin, _ = self.client.getBaseVelocity(self.object)
        if not np.all(np.isfinite(pos)) or np.linalg.norm(lin) > cfg.lost_speed:
            return "blew_up"
        if pos[2] < -cfg.lost_depth:
            return "sank"
        if np.linalg.norm(pos[:2]) > cfg.lost_radius:
            return "left_table"
        return None

    # -- hand --------------------------------------------------------------------------------------------------------
    def reset_hand(self, base_pos: np.ndarray, base_quat: np.ndarray, q: np.ndarray) -> None:
        """Teleport the hand (root link pose and actuated joints) and make that the current target."""
        self.hand.reset_base(base_pos, base_quat)
        self.hand.reset_joints(q)
        self.set_targets(base_pos, base_quat, q)

    def set_targets(self, base_pos: np.ndarray, base_quat: np.ndarray, q: np.ndarray) -> None:
        """New base pose target (root link, world) and joint targets (clipped into the limits)."""
        self._grip_command = None
        self.base_target = (np.asarray(base_pos, dtype=float), np.asarray(base_quat, dtype=float))
        self.q_target = np.clip(np.asarray(q, dtype=float), self.spec.lower, self.spec.upper)
        self.hand.set_base_target(self.base_target[0].tolist(), self.base_target[1].tolist())
        self.hand.set_joint_targets(self.q_target)

    def apply_delta(self, d_pos: np.ndarray, d_rotvec: np.ndarray, d_q: np.ndarray) -> None:
        """Move the targets by a base translation (world), a base rotation (rotation vector, world) and joint changes.

        The deltas are applied to the current targets, not to the measured pose, so tracking lag never accumulates.
        """
        c = self.client
        pos, quat = self.base_target
        _, quat_new = c.multiplyTransforms(
            [0, 0, 0], rotvec_to_quat(np.asarray(d_rotvec, dtype=float)), [0, 0, 0], quat
        )
        self.set_targets(pos + np.asarray(d_pos, dtype=float), np.array(quat_new), self.q_target + np.asarray(d_q))

    def step(self, n: int | None = None) -> None:
        """Advance `n` physics steps (default: `config.substeps`)."""
        for _ in range(self.config.substeps if n is None else n):
            self.client.stepSimulation()

    # -- contacts ------------------------------------------------------------------------------------------------------
    def touching_links(self) -> set[int]:
        """PyBullet link indices of the hand that touch the object now."""
        pts = self.client.getContactPoints(bodyA=self.hand.body, bodyB=self.object)
        return {p[3] for p in pts}

    # -- the success test -----------------------------------------------------------------------------------------
    def lift_test(self, closing: np.ndarray) -> LiftResult:
        """Close, squeeze and lift (`close_hand` then `lift`): the success test of the paper."""
        touched = self.close_hand(closing)
        return self.lift(closing, touched)

    def close_hand(self, closing: np.ndarray) -> np.ndarray:
        """Close and squeeze the fingers around the object; returns (C,) bool, the joints whose links touch it.

        Args:
            closing: (C,) per actuated joint, +1 / -1 for the direction that closes the hand, 0 for joints that stay.

        Velocity control of the closing joints (thumb `thumb_close_speed`, others `close_speed`) for `close_time` (or
        until all have frozen, `close_until_touch`), each joint freezing once its link (or a link below it) touches the
        object; then, for `squeeze_time`, the touching joints grip (`_grip`: a bounded torque toward closing that
        `lift` keeps) while the others hold. `lift_procedure` "legacy": the touching joints are squeezed at twice the
        closing speed instead.
        """
        c, cfg, spec = self.client, self.config, self.spec
        self._sort_pairs(True)
        closing = np.asarray(closing, dtype=float)
        thumb = set(spec.fingers[0].joints)
        speed = np.array([cfg.thumb_close_speed if j in thumb else cfg.close_speed for j in spec.joint_names])
        below = self._links_below_joint()
        frozen = np.zeros(spec.dof, dtype=bool)
        moving = closing != 0
        self._z_before_lift = self.object_pose()[0][2]
        sent = None
        for _ in range(int(cfg.close_time / cfg.time_step)):
            touching = self.touching_links()
            frozen |= np.array([bool(below[k] & touching) for k in range(spec.dof)])
            if cfg.close_until_touch and np.all(frozen[moving]):
                break
            velocity = np.where(frozen, 0.0, closing * speed)
            if sent is None or not np.array_equal(velocity, sent):  # a motor command holds until changed
                self._drive_joints(velocity)
                sent = velocity
            c.stepSimulation()
        touched = np.array([bool(below[k] & self.touching_links()) for k in range(spec.dof)]) | frozen
        if cfg.legacy:
            self._drive_joints(np.where(touched, 2.0 * closing * speed, 0.0))
        else:
            self._grip(closing, touched)
        for _ in range(int(cfg.squeeze_time / cfg.time_step)):
            c.stepSimulation()
        return touched

    def _grip(self, closing: np.ndarray, touched: np.ndarray) -> None:
        """The grip: each touching closing joint presses toward its limit with at most `grip_torque`; the others hold.

        A position target at the joint's limit in its closing direction, with the motor's force capped at
        `grip_torque`: while the finger is blocked by the object the motor saturates, so the joint presses with a
        constant torque that does not fade as the contact or the hand moves, and it is never driven past its limit.
        Joints that do not touch, or do not close, hold their current angles (PD at `pd.force`).
        """
        spec = self.spec
        closing = np.asarray(closing, dtype=float)
        press = np.asarray(touched, dtype=bool) & (closing != 0)
        q = self.hand.joint_positions()
        target = np.where(press, np.where(closing > 0, spec.upper, spec.lower), np.clip(q, spec.lower, spec.upper))
        self._grip_command = (target, np.where(press, self.config.grip_torque, spec.pd.force))
        self.hand.set_joint_targets(*self._grip_command)

    def lift(self, closing: np.ndarray, touched: np.ndarray) -> LiftResult:
        """Hold the fingers and lift the hand `lift_height` over `lift_time`; success if the object rose enough.

        The touching joints keep the grip of `close_hand` (or start it, when `lift` is called on its own), the others
        hold their angles; then the object is watched for up to `hold_time` (until it is at rest). `lift_procedure`
        "legacy": every joint holds by PD on its squeezed angle plus 0.05 rad toward closing on the touching joints.
        """
        self._sort_pairs(True)
        try:
            return self._lift(closing, touched)
        finally:
            self._sort_pairs(False)

    def _lift(self, closing: np.ndarray, touched: np.ndarray) -> LiftResult:
        c, cfg, hand, spec = self.client, self.config, self.hand, self.spec
        z0 = getattr(self, "_z_before_lift", self.object_pose()[0][2])
        q_closed = hand.joint_positions()
        if cfg.legacy:
            hand.set_joint_targets(np.clip(q_closed + 0.05 * np.asarray(closing) * touched, spec.lower, spec.upper))
        elif self._grip_command is None:  # no close_hand before: grip now
            self._grip(closing, touched)
        self._grip_command = None
        start, quat = hand.root_pose()
        steps = int(cfg.lift_time / cfg.time_step)
        check_every = max(1, steps // 20)
        for i in range(1, steps + 1):
            target = start + np.array([0.0, 0.0, cfg.lift_height * i / steps])
            c.changeConstraint(
                hand.constraint, jointChildPivot=target.tolist(), jointChildFrameOrientation=quat.tolist(),
                maxForce=cfg.lift_force,
            )  # fmt: skip
            c.stepSimulation()
            if cfg.give_up_height is not None and i % check_every == 0:
                rise = float(self.object_pose()[0][2] - z0)
                if hand.root_pose()[0][2] - start[2] > cfg.give_up_height and rise < cfg.left_behind:
                    return LiftResult(False, rise, int(np.sum(touched)), q_closed)
        for _ in range(int(cfg.hold_time / cfg.time_step)):
            c.stepSimulation()
            lin, _ = c.getBaseVelocity(self.object)
            if np.linalg.norm(lin) < 1e-3:
                break
        rise = float(self.object_pose()[0][2] - z0)
        return LiftResult(bool(rise >= cfg.success_rise), rise, int(np.sum(touched)), q_closed)

    def _sort_pairs(self, on: bool) -> None:
        """PyBullet's sorted pair order (`deterministicOverlappingPairs`) on for the lift test, off elsewhere.

        Only the lift test (close_hand through lift) runs with it, with `deterministic_pairs`: the env's reaching
        steps keep PyBullet's default order, and with it the trajectories they had.
        """
        on = bool(on and self.config.deterministic_pairs and not self.config.legacy)
        if on != self._sorted_pairs:
            self.client.setPhysicsEngineParameter(deterministicOverlappingPairs=int(on))
            self._sorted_pairs = on

    def _drive_joints(self, velocity: np.ndarray) -> None:
        """Velocity control of the actuated joints (coupled joints follow at their ratio)."""
        c, hand, force = self.client, self.hand, self.config.close_force
        for k, ji in enumerate(hand.actuated):
            c.setJointMotorControl2(hand.body, ji, c.VELOCITY_CONTROL, targetVelocity=float(velocity[k]), force=force)
        for ji, d, ratio, _ in hand.coupled:
            c.setJointMotorControl2(
                hand.body, ji, c.VELOCITY_CONTROL, targetVelocity=float(ratio * velocity[d]), force=force
            )

    def _links_below_joint(self) -> list[set[int]]:
        """Per actuated joint, the PyBullet link indices it moves (its child link and everything below)."""
        if self._below is None:
            self._below = self._find_links_below_joint()
        return self._below

    def _find_links_below_joint(self) -> list[set[int]]:
        c, hand = self.client, self.hand
        parent = {i: c.getJointInfo(hand.body, i)[16] for i in range(c.getNumJoints(hand.body))}
        out = []
        for ji in hand.actuated:
            below = {ji}
            changed = True
            while changed:
                new = {i for i, p in parent.items() if p in below and i not in below}
                below |= new
                changed = bool(new)
            out.append(below)
        return out

    # -- state --------------------------------------------------------------------------------------------------------
    def save_state(self) -> WorldState:
        """A snapshot of the whole world: PyBullet's state plus the hand's targets.

        Bodies must not be added or removed between saving and restoring (PyBullet's rule); `set_object` does both.
        """
        return WorldState(self.client.saveState(), self.base_target, self.q_target.copy(), self.object)

    def restore_state(self, state: WorldState) -> None:
        """Go back to a snapshot taken by `save_state` (and re-apply its targets), first emptying PyBullet's contact
        caches with `flush_contacts`, so that what ran since the snapshot leaves nothing behind."""
        if state.object != self.object:
            raise ValueError("this snapshot was taken with another object loaded; restore it before set_object()")
        self._sort_pairs(False)
        if not self.config.legacy and self.config.flush_contacts:
            self._flush_contacts()
        self.client.restoreState(stateId=state.state_id)
        self.set_targets(*state.base_target, state.q_target)

    def discard_state(self, state: WorldState) -> None:
        """Free a snapshot taken by `save_state` (PyBullet keeps every saved state until removed)."""
        self.client.removeState(state.state_id)

    def _flush_contacts(self) -> None:
        """Empty PyBullet's contact caches: the object and the hand far apart (from each other and the table), then
        one collision pass drops their pairs, with the pairs' contact points and warm-start impulses (restoreState
        alone keeps the pairs and contact algorithms of whatever ran last; measured: one pass is enough)."""
        c = self.client
        if self.object is not None:
            c.resetBasePositionAndOrientation(self.object, [0.0, 0.0, 50.0], [0.0, 0.0, 0.0, 1.0])
        self.hand.reset_base((0.0, 0.0, 100.0), (0.0, 0.0, 0.0, 1.0))
        c.performCollisionDetection()

    def close(self) -> None:
        """Disconnect the world's client; safe to call twice."""
        if not self._closed:
            self._closed = True
            try:
                self.client.disconnect()
            except Exception:  # pragma: no cover - already gone with its process
                log.debug("client already disconnected")

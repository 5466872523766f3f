"""A hand in PyBullet as a floating body: 6-DOF base held by a strong fixed constraint, PD-controlled joints.

Joint and link names are resolved to PyBullet indices once, at load time. Physical parameters come from the spec's standard
`PhysicsSpec` (the same for every hand). Poses are reported for URDF link frames (not PyBullet's inertial frames), so they
compare directly with `HandKinematics`.

Example:
    >>> from crossgrasp.hands import load_hand
    >>> client = make_client()
    >>> hand = FloatingHand(client, load_hand("allegro"))
    >>> hand.num_joints
    16
    >>> hand.close(); client.disconnect()
"""

from __future__ import annotations

import functools

import numpy as np

from crossgrasp.hands.spec import HandSpec
from crossgrasp.hands.urdf import read_urdf
from crossgrasp.sim.bullet import BulletClient, connect_direct

__all__ = ["FloatingHand", "make_client"]


def make_client(*, gravity: float = -10.0, time_step: float = 1.0 / 240.0) -> BulletClient:
    """A fresh DIRECT BulletClient (one per world) with fixed time stepping; never real time."""
    client = connect_direct()
    client.setGravity(0, 0, gravity)
    client.setTimeStep(time_step)
    client.setRealTimeSimulation(0)
    return client


def _pose_matrix(client: BulletClient, pos, orn) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.array(client.getMatrixFromQuaternion(orn)).reshape(3, 3)
    T[:3, 3] = pos
    return T


class FloatingHand:
    """A hand body in one BulletClient.

    Args:
        client: the world's BulletClient.
        spec: the hand.
        base_position: (3,) initial world position of the URDF root link frame.
        base_orientation: (4,) initial quaternion (x, y, z, w) of the root link frame.

    Attributes:
        body: the PyBullet body id.
        joint_index: joint name -> PyBullet joint index (every movable joint).
        link_index: link name -> PyBullet link index (-1 for the root).
    """

    def __init__(
        self,
        client: BulletClient,
        spec: HandSpec,
        *,
        base_position=(0.0, 0.0, 0.0),
        base_orientation=(0.0, 0.0, 0.0, 1.0),
    ) -> None:
        self.client, self.spec = client, spec
        flags = client.URDF_USE_INERTIA_FROM_FILE
        if _parents_first(spec.urdf_path):  # the file's order, as the shipped hands were tuned; else PyBullet's own
            flags |= client.URDF_MAINTAIN_LINK_ORDER
        self.body = client.loadURDF(
            str(spec.urdf_path), base_position, base_orientation, useFixedBase=False, flags=flags
        )
        self.link_index = {spec.root_link: -1}
        self.joint_index = {}
        for i in range(client.getNumJoints(self.body)):
            info = client.getJointInfo(self.body, i)
            self.link_index[info[12].decode()] = i
            if info[2] != client.JOINT_FIXED:
                self.joint_index[info[1].decode()] = i
        missing = [j for j in spec.all_joint_limits if j not in self.joint_index]
        if missing:
            raise ValueError(f"PyBullet did not load joints {missing} of {spec.urdf_path}")
        self.actuated = [self.joint_index[n] for n in spec.joint_names]
        self.coupled = [
            (self.joint_index[c.joint], spec.joint_names.index(c.driver), c.ratio, c.offset) for c in spec.coupled
        ]
        self._apply_physics()
        inertial = client.getDynamicsInfo(self.body, -1)[3:5]
        self._root_in_inertial = client.invertTransform(*inertial)
        self.constraint = client.createConstraint(
            self.body, -1, -1, -1, client.JOINT_FIXED, [0, 0, 0],
            parentFramePosition=self._root_in_inertial[0], parentFrameOrientation=self._root_in_inertial[1],
            childFramePosition=base_position, childFrameOrientation=base_orientation,
        )  # fmt: skip
        self.set_base_target(base_position, base_orientation)
        self._closed = False

    @property
    def num_joints(self) -> int:
        """C, the actuated joints."""
        return len(self.actuated)

    def _apply_physics(self) -> None:
        ph, c = self.spec.physics, self.client
        links = list(self.link_index.values())
        masses = np.array([c.getDynamicsInfo(self.body, li)[0] for li in links])
        scale = ph.total_mass / masses.sum() if masses.sum() > 0 else 1.0
        for li, m in zip(links, masses, strict=True):
            inertia = np.array(c.getDynamicsInfo(self.body, li)[2])
            c.changeDynamics(
                self.body, li, mass=float(m * scale), localInertiaDiagonal=(inertia * scale).tolist(),
                lateralFriction=ph.lateral_friction, spinningFriction=ph.spinning_friction,
                rollingFriction=ph.rolling_friction,
            )  # fmt: skip
            if ph.joint_damping > 0 and li >= 0:
                c.changeDynamics(self.body, li, jointDamping=ph.joint_damping)
        for ji in self.joint_index.values():  # disable PyBullet's default velocity motors
            c.setJointMotorControl2(self.body, ji, c.VELOCITY_CONTROL, force=0.0)

    # joints -----------------------------------------------------------------------------------------------------------
    def _full(self, q: np.ndarray) -> list[tuple[int, float]]:
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.shape != (self.num_joints,):
            raise ValueError(f"expected {self.num_joints} joint angles ({self.spec.name}), got {q.shape}")
        out = list(zip(self.actuated, q.tolist(), strict=True))
        out += [(ji, ratio * q[d] + off) for ji, d, ratio, off in self.coupled]
        return out

    def reset_joints(self, q: np.ndarray) -> None:
        """Teleport the actuated joints (and their coupled followers) to `q` (C,), zero velocity."""
        for ji, v in self._full(q):
            self.client.resetJointState(self.body, ji, v, 0.0)

    def set_joint_targets(self, q: np.ndarray, force: np.ndarray | None = None) -> None:
        """PD position targets for the actuated joints; coupled joints target ratio x their driver's target.

        Args:
            q: (C,) targets.
            force: (C,) the most each joint's motor may exert (N m; coupled joints take their driver's), default
                the spec's `pd.force` for every joint.
        """
        pd = self.spec.pd
        limit = [pd.force] * self.num_joints if force is None else np.asarray(force, dtype=float).tolist()
        limit += [limit[d] for _, d, _, _ in self.coupled]
        for (ji, v), f in zip(self._full(q), limit, strict=True):
            self.client.setJointMotorControl2(
                self.body, ji, self.client.POSITION_CONTROL, targetPosition=v,
                positionGain=pd.position_gain, velocityGain=pd.velocity_gain, force=float(f),
            )  # fmt: skip

    def joint_positions(self) -> np.ndarray:
        """(C,) the actuated joint angles."""
        return np.array([s[0] for s in self.client.getJointStates(self.body, self.actuated)])

    # base -------------------------------------------------------------------------------------------------------------
    def set_base_target(self, position, orientation) -> None:
        """Drive the root link frame toward a world pose through the base constraint (force `physics.base_force`)."""
        self.client.changeConstraint(
            self.constraint, jointChildPivot=position, jointChildFrameOrientation=orientation,
            maxForce=self.spec.physics.base_force,
        )  # fmt: skip

    def reset_base(self, position, orientation) -> None:
        """Teleport the root link frame to a world pose (and retarget the constraint there)."""
        com = self.client.multiplyTransforms(
            position, orientation, *self.client.invertTransform(*self._root_in_inertial)
        )
        self.client.resetBasePositionAndOrientation(self.body, *com)
        self.set_base_target(position, orientation)

    def root_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """World pose of the URDF root link frame: position (3,), quaternion (x, y, z, w)."""
        com = self.client.getBasePositionAndOrientation(self.body)
        pos, orn = self.client.multiplyTransforms(*com, *self._root_in_inertial)
        return np.array(pos), np.array(orn)

    def link_poses(self, names: list[str]) -> np.ndarray:
        """(L, 4, 4) world poses of URDF link frames, by name."""
        out = np.empty((len(names), 4, 4))
        for k, n in enumerate(names):
            li = self.link_index[n]
            if li == -1:
                out[k] = _pose_matrix(self.client, *self.root_pose())
            else:
                st = self.client.getLinkState(self.body, li, computeForwardKinematics=True)
                out[k] = _pose_matrix(self.client, st[4], st[5])
        return out

    def close(self) -> None:
        """Remove the hand from its world; safe to call twice."""
        if not getattr(self, "_closed", True):
            self.client.removeConstraint(self.constraint)
            self.client.removeBody(self.body)
            self._closed = True


@functools.lru_cache(maxsize=32)
def _parents_first(urdf_path) -> bool:
    """`UrdfModel.parents_first` of a URDF, parsed once per process."""
    return read_urdf(urdf_path).parents_first

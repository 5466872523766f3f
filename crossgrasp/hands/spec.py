"""`HandSpec` and its parts: a hand's description once validated (see `crossgrasp.hands.config` for the YAML layout).

Example:
    >>> from crossgrasp.hands import load_hand
    >>> spec = load_hand("allegro")
    >>> spec.num_fingers, spec.dof
    (4, 16)
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

__all__ = [
    "CoupledJoint",
    "FingerSpec",
    "HandSpec",
    "HandSpecError",
    "JointSpec",
    "KeyPointSpec",
    "PDGains",
    "PalmSpec",
    "PhysicsSpec",
    "ShadowJointMatch",
]


class HandSpecError(ValueError):
    """A hand YAML (or its URDF) that cannot be used. `errors` lists every problem found, one string each."""

    def __init__(self, source: str, errors: list[str]):
        self.source = source
        self.errors = list(errors)
        lines = "\n".join(f"  - {e}" for e in self.errors)
        super().__init__(f"invalid hand description {source}:\n{lines}")


@dataclasses.dataclass(frozen=True)
class JointSpec:
    """An actuated joint and its limits (radians)."""

    name: str
    lower: float
    upper: float


@dataclasses.dataclass(frozen=True)
class KeyPointSpec:
    """A point rigidly attached to a link: `offset` (3,) in the link frame."""

    link: str
    offset: tuple[float, float, float]


@dataclasses.dataclass(frozen=True)
class FingerSpec:
    """One finger: its joints proximal -> distal and its two key points (middle phalanx, fingertip)."""

    name: str
    joints: tuple[str, ...]
    middle: KeyPointSpec
    tip: KeyPointSpec


@dataclasses.dataclass(frozen=True)
class PalmSpec:
    """The palm link and the hand frame defined on it (all in the palm link frame).

    The hand frame has its origin at `root`, +x along `forward` and +z along `normal` (d_up, orthogonalised against forward).
    """

    link: str
    root: tuple[float, float, float]
    centre: tuple[float, float, float]
    forward: tuple[float, float, float]
    normal: tuple[float, float, float]

    def hand_frame(self) -> np.ndarray:
        """(4, 4) pose of the hand frame in the palm link frame."""
        x = np.asarray(self.forward, dtype=float)
        z = np.asarray(self.normal, dtype=float)
        T = np.eye(4)
        T[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
        T[:3, 3] = self.root
        return T


@dataclasses.dataclass(frozen=True)
class CoupledJoint:
    """`joint` = `ratio` * `driver` + `offset` (e.g. Shadow's distal joints follow the middle ones)."""

    joint: str
    driver: str
    ratio: float
    offset: float = 0.0


@dataclasses.dataclass(frozen=True)
class PDGains:
    """Position-control gains of the finger joints (PyBullet POSITION_CONTROL)."""

    position_gain: float = 0.2
    velocity_gain: float = 1.0
    force: float = 500.0


@dataclasses.dataclass(frozen=True)
class PhysicsSpec:
    """Physical parameters, standardised across hands (docs/PAPER_FACTS.md section 6).

    Link masses are rescaled so that the hand weighs `total_mass` (the URDF's mass distribution is kept).
    """

    total_mass: float = 0.5
    lateral_friction: float = 1.0
    spinning_friction: float = 1.0
    rolling_friction: float = 1e-4
    joint_damping: float = (
        0.0  # PD velocity gain damps the joints; PyBullet's explicit damping destabilises light links
    )
    base_force: float = 10000.0


@dataclasses.dataclass(frozen=True)
class ShadowJointMatch:
    """Joint matching to the Shadow hand: this joint = `scale` * shadow joint + `offset`."""

    shadow: str
    scale: float = 1.0
    offset: float = 0.0


@dataclasses.dataclass(frozen=True)
class HandSpec:
    """A validated hand description. Build it with `crossgrasp.hands.load_hand`.

    Attributes:
        name: the hand's name.
        yaml_path: the YAML it came from.
        urdf_path: the URDF (absolute).
        root_link: the URDF root link: the body the floating base moves.
        palm: the palm link and hand frame.
        fingers: thumb first; K = len(fingers).
        joints: the actuated joints in policy order (fingers in order, each proximal -> distal, then palm joints;
            coupled joints left out).
        coupled: joints that follow a driver.
        rest_pose: (C,) rest angles of the actuated joints.
        link_component: link name -> component id (0 = palm, k = finger k, 1-based).
        contact_per_link: Q1 candidate points per link.
        warnings: what loaded but looks wrong (e.g. a palm normal far from perpendicular to forward);
            `crossgrasp hands check` prints them.
    """

    name: str
    yaml_path: Path
    urdf_path: Path
    root_link: str
    palm: PalmSpec
    fingers: tuple[FingerSpec, ...]
    joints: tuple[JointSpec, ...]
    coupled: tuple[CoupledJoint, ...]
    rest_pose: tuple[float, ...]
    pd: PDGains
    physics: PhysicsSpec
    contact_per_link: int
    shadow_joint_map: dict[str, ShadowJointMatch]
    link_component: dict[str, int]
    all_joint_limits: dict[str, tuple[float, float]]
    description: str = ""
    warnings: tuple[str, ...] = dataclasses.field(default=(), compare=False)

    @property
    def num_fingers(self) -> int:
        """K, the number of fingers."""
        return len(self.fingers)

    @property
    def num_components(self) -> int:
        """K + 1: the palm and the fingers."""
        return len(self.fingers) + 1

    @property
    def dof(self) -> int:
        """C, the number of actuated joints."""
        return len(self.joints)

    @property
    def key_dim(self) -> int:
        """Length of s_key: 6 (K + 1)."""
        return 6 * (self.num_fingers + 1)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def lower(self) -> np.ndarray:
        return np.array([j.lower for j in self.joints])

    @property
    def upper(self) -> np.ndarray:
        return np.array([j.upper for j in self.joints])

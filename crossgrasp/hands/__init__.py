"""Hands: validated descriptions (`HandSpec`), the registry, and differentiable kinematics.

Example:
    >>> from crossgrasp.hands import list_hands, load_hand, HandKinematics
    >>> "shadow" in list_hands()
    True
"""

from __future__ import annotations

from crossgrasp.hands.jacobian import JacobianAdapter, KeyPointJacobian
from crossgrasp.hands.kinematics import HandKinematics
from crossgrasp.hands.registry import CONFIG_DIR, list_hands, load_hand, resolve_hand_path
from crossgrasp.hands.spec import FingerSpec, HandSpec, HandSpecError, JointSpec, PalmSpec
from crossgrasp.hands.urdf import UrdfError

__all__ = [
    "CONFIG_DIR",
    "FingerSpec",
    "HandKinematics",
    "HandSpec",
    "HandSpecError",
    "JacobianAdapter",
    "JointSpec",
    "KeyPointJacobian",
    "PalmSpec",
    "UrdfError",
    "list_hands",
    "load_hand",
    "resolve_hand_path",
]

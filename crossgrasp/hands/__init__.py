"""Hands: validated descriptions (`HandSpec`), the registry, and differentiable kinematics.

Example:
    >>> from crossgrasp.hands import list_hands, load_hand, HandKinematics
    >>> "shadow" in list_hands()
    True
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from crossgrasp.hands.registry import CONFIG_DIR, list_hands, load_hand, resolve_hand_path
from crossgrasp.hands.spec import FingerSpec, HandSpec, HandSpecError, JointSpec, PalmSpec
from crossgrasp.hands.urdf import UrdfError

if TYPE_CHECKING:
    from crossgrasp.hands.jacobian import JacobianAdapter, KeyPointJacobian
    from crossgrasp.hands.kinematics import HandKinematics

# The kinematics import torch and pytorch_kinematics (seconds): loaded when first asked for, so that reading a hand's
# YAML (`crossgrasp hands list`, `load_hand`) stays light.
_LAZY = {
    "HandKinematics": "crossgrasp.hands.kinematics",
    "JacobianAdapter": "crossgrasp.hands.jacobian",
    "KeyPointJacobian": "crossgrasp.hands.jacobian",
}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'crossgrasp.hands' has no attribute {name!r}")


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

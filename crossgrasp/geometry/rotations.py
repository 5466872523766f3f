"""Rotation conversions in numpy, quaternions in PyBullet's order (x, y, z, w). Pure numpy."""

from __future__ import annotations

import numpy as np

__all__ = ["matrix_to_quat", "quat_to_matrix", "quat_to_rotvec", "rotvec_to_matrix", "rotvec_to_quat"]


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """(4,) quaternion x y z w -> (3, 3) rotation matrix."""
    x, y, z, w = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """(3, 3) rotation matrix -> (4,) unit quaternion x y z w (Shepperd's method, stable near every angle)."""
    R = np.asarray(R, dtype=float)
    tr = np.trace(R)
    if tr > 0:
        s = 2 * np.sqrt(tr + 1.0)
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, s / 4]
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2 * np.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        q = [0.0, 0.0, 0.0, (R[k, j] - R[j, k]) / s]
        q[i] = s / 4
        q[j] = (R[j, i] + R[i, j]) / s
        q[k] = (R[k, i] + R[i, k]) / s
    q = np.array(q)
    return q / np.linalg.norm(q)


def rotvec_to_quat(rv: np.ndarray) -> np.ndarray:
    """(3,) rotation vector (axis x angle, rad) -> (4,) quaternion x y z w."""
    rv = np.asarray(rv, dtype=float)
    angle = float(np.linalg.norm(rv))
    if angle < 1e-12:
        return np.array([0.0, 0.0, 0.0, 1.0])
    return np.concatenate([rv / angle * np.sin(angle / 2), [np.cos(angle / 2)]])


def quat_to_rotvec(q: np.ndarray) -> np.ndarray:
    """(4,) quaternion x y z w -> (3,) rotation vector of the shorter rotation (angle in [0, pi]); exact near pi."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q)
    if q[3] < 0:
        q = -q
    s = float(np.linalg.norm(q[:3]))
    if s < 1e-12:
        return 2.0 * q[:3]  # first order: angle ~ 2 s
    return q[:3] / s * (2.0 * np.arctan2(s, q[3]))


def rotvec_to_matrix(rv: np.ndarray) -> np.ndarray:
    """(3,) rotation vector -> (3, 3) rotation matrix."""
    return quat_to_matrix(rotvec_to_quat(rv))

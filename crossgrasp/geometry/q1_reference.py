"""A plain-python reference of `crossgrasp.geometry.q1.contact_supports`: the stated formula, one pair at a time.

Slow on purpose: the tests and benchmarks check the vectorised supports against it.
"""

from __future__ import annotations

import numpy as np

__all__ = ["supports_loop"]


def supports_loop(points, normals, distances, *, mu, torque_weight, alpha, centre, directions) -> np.ndarray:
    """Plain-python reference of `contact_supports` for tests and benchmarks: the stated formula, one pair at a time.

    Takes arrays only (centre and directions given, directions already unit) and does no validation.
    """
    m = np.diag([1.0, 1.0, 1.0, torque_weight, torque_weight, torque_weight])
    out = np.empty((len(directions), len(points)))
    for i, (p, n, d) in enumerate(zip(points, normals, distances, strict=True)):
        n = n / np.linalg.norm(n)
        x, y, z = p - centre
        f2w = np.vstack([np.eye(3), [[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]]])  # [I; [p]x]
        normal_wrench = m @ f2w @ n
        tangential_wrenches = m @ f2w @ (np.eye(3) - np.outer(n, n))
        for k, s in enumerate(directions):
            w_perp = float(s @ normal_wrench)
            w_par = float(np.linalg.norm(s @ tangential_wrenches))
            h = w_perp + w_par**2 / w_perp if mu * w_perp > w_par else max(0.0, w_perp + mu * w_par)
            out[k, i] = h * np.exp(-alpha * abs(d))
    return out

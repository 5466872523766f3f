"""Cross-check a hand's kinematics between PyBullet and `HandKinematics` (`crossgrasp hands check`).

Example:
    >>> report = check_hand("allegro")
    >>> report.ok and report.fk_error < 1e-5
    True
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import torch

from crossgrasp.hands.check import HandReport, check_hand_model
from crossgrasp.hands.kinematics import HandKinematics
from crossgrasp.sim.bullet import pybullet
from crossgrasp.sim.hand import FloatingHand, make_client

__all__ = ["FK_TOLERANCE", "check_hand", "fk_agreement"]

FK_TOLERANCE = 1e-5  # m: PyBullet and pytorch_kinematics agree to float precision on a sound URDF


def fk_agreement(kin: HandKinematics, samples: int = 5, seed: int = 0) -> float:
    """Max distance (m) between link origins from PyBullet and from `kin`, over random joint configurations; inf
    when either side gives a non-finite position (a NaN is a failure, never an agreement: `max(0.0, nan)` is 0.0)."""
    client = make_client()
    try:
        body = FloatingHand(client, kin.spec)
        q = kin.random_pose(samples, generator=torch.Generator().manual_seed(seed))
        with torch.no_grad():
            T_hand = kin.hand_to_world(
                torch.zeros(1, 3, dtype=q.dtype), torch.tensor([[0.0, 0.0, 0.0, 1.0]], dtype=q.dtype)
            )
            ours = (T_hand.unsqueeze(1) @ kin.link_poses(q)).numpy()
        err = 0.0
        for b in range(samples):
            body.reset_joints(q[b].numpy())
            gap = np.abs(body.link_poses(kin.link_names)[:, :3, 3] - ours[b, :, :3, 3])
            if not np.all(np.isfinite(gap)):
                return float("inf")
            err = max(err, float(gap.max()))
        return err
    finally:
        client.disconnect()


def check_hand(name_or_path: str | Path, *, tolerance: float = FK_TOLERANCE) -> HandReport:
    """`crossgrasp.hands.check.check_hand_model`, then PyBullet loads the URDF and its link positions are compared
    with pytorch_kinematics' (`fk_agreement`); a URDF PyBullet cannot load, or a disagreement over `tolerance` (m),
    is an error of the report. Never raises for a bad hand description."""
    report = check_hand_model(name_or_path)
    if not report.ok:
        return report
    assert report.kin is not None
    try:
        err = fk_agreement(report.kin)
    except pybullet.error as exc:  # PyBullet reports load failures as a bare "error" exception
        return dataclasses.replace(report, errors=(f"PyBullet could not load {report.kin.spec.urdf_path}: {exc}",))
    errors = ()
    if not np.isfinite(err):
        errors = (
            "PyBullet or pytorch_kinematics gives non-finite (NaN) link positions: the URDF may list links before "
            "their parents, or a joint's frame is degenerate",
        )
    elif err > tolerance:
        errors = (f"PyBullet and pytorch_kinematics disagree on link positions by {err:.2e} m",)
    return dataclasses.replace(report, fk_error=err, errors=errors)

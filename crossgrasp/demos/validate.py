"""PyBullet validation of synthesised grasps: the env's own lift test and generalized Q1.

A candidate is teleported into its grasp (hand frame pose and joints) beside the settled object, then the same
`close_hand` -> Q1 -> `lift` sequence as `GraspEnv`'s stop runs. It is kept when the lift succeeds and Q1 >= `min_q1`
(the paper's threshold 0.04 by default) in each of `repeats` trials.

Trials are independent: the world is restored to the settled object (PyBullet `saveState` / `restoreState`) before
every trial, and with the default `SimConfig` (`deterministic_pairs`, `flush_contacts`) a trial is bit-identical to the
same trial in a fresh world, whatever ran before it (BENCHMARKS.md, "Lift test"). Repeats (`repeats`) then return the
same verdict; they matter for `lift_procedure` "legacy", whose verdicts depend on the trials run before (the solver's
pair order and contact caches are not part of a snapshot), where a grasp kept only when it holds in every trial is one
the demonstrations can rely on.

Example:
    >>> from crossgrasp.hands import load_hand
    >>> from crossgrasp.objects import load_object_set
    >>> v = GraspValidator(load_hand("allegro"))
    >>> pos, quat = v.set_object(load_object_set("smoke").get("sphere_r30mm"))
    >>> round(float(pos[2]), 3)  # the sphere's centre rests 3 cm above the table
    0.03
    >>> v.close()
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from crossgrasp.envs.grasp_env import EnvConfig
from crossgrasp.geometry.rotations import matrix_to_quat
from crossgrasp.hands import HandKinematics, HandSpec
from crossgrasp.sim.quality import closed_hand_q1
from crossgrasp.sim.world import GraspWorld, SimConfig

__all__ = ["GraspCheck", "GraspValidator"]


@dataclasses.dataclass(frozen=True)
class GraspCheck:
    """The verdict on one grasp.

    Attributes:
        kept: the lift succeeded and Q1 >= the validator's threshold.
        success: the lift test passed; q1: generalized Q1 of the closed hand; rise: how far the object rose (m).
        q_closed: (C,) the joint angles after closing and squeezing.
        lost: why the object was lost during the test ("blew_up", "sank", "left_table") or None.
    """

    kept: bool
    success: bool
    q1: float
    rise: float
    q_closed: np.ndarray
    lost: str | None


class GraspValidator:
    """Runs the lift test and Q1 on grasps of one hand, one object at a time.

    Args:
        spec: the hand.
        sim: physics and lift-test settings (GraspEnv's defaults).
        min_q1: the Q1 threshold for keeping a grasp (paper: 0.04).
        contact_points: the surface sample whose contact candidates Q1 uses; GraspEnv's default, so the numbers match
            the env's.
        repeats: trials per grasp; it is kept only if every one succeeds with Q1 >= `min_q1` (a failure stops early).
            None: 1 with the grip procedure, whose trials are bit-identical (a second trial can only repeat the
            first: 239 of 239 candidates gave the same verdict 3 times, BENCHMARKS.md "Lift test"), 2 with "legacy".
    """

    def __init__(
        self,
        spec: HandSpec,
        sim: SimConfig | None = None,
        *,
        min_q1: float = 0.04,
        contact_points: int = EnvConfig.contact_points,
        repeats: int | None = None,
    ) -> None:
        if repeats is None:
            repeats = 1 if (sim or SimConfig()).lift_procedure == "grip" else 2
        if int(repeats) < 1:
            raise ValueError(f"repeats must be >= 1, got {repeats}")
        self.spec, self.min_q1, self.repeats = spec, float(min_q1), int(repeats)
        self.world = GraspWorld(spec, sim)
        self.kin = HandKinematics(spec, num_surface_points=contact_points, dtype=torch.float64)
        self.closing = self.kin.closing_directions(self.kin.rest_pose()).numpy()
        self._root_in_hand = self.kin.root_in_hand.numpy()
        self._state = None
        self._query = None

    def set_object(self, asset) -> tuple[np.ndarray, np.ndarray]:
        """Load and settle an object (an `ObjectAsset`); returns its rest pose (position, quaternion x y z w)."""
        pose = self.world.set_object(asset.urdf_path())
        self._query = asset.query()
        self._state = self.world.save_state()
        return pose

    def check(self, hand_pose: np.ndarray, q: np.ndarray) -> GraspCheck:
        """Test a grasp ((4, 4) hand frame pose in the world, (C,) joints) `repeats` times; the worst trial is returned."""
        worst = None
        for _ in range(self.repeats):
            trial = self.trial(hand_pose, q)
            if worst is None or (trial.kept, trial.q1) < (worst.kept, worst.q1):
                worst = trial
            if not trial.kept:
                break
        return worst

    def trial(self, hand_pose: np.ndarray, q: np.ndarray) -> GraspCheck:
        """One trial: teleport the hand into the grasp beside the settled object, close, measure Q1, lift."""
        if self._state is None:
            raise RuntimeError("GraspValidator.check: call set_object(asset) first")
        hand_pose, q = np.asarray(hand_pose, dtype=np.float64), np.asarray(q, dtype=np.float64)
        if hand_pose.shape != (4, 4) or q.shape != (self.spec.dof,):
            raise ValueError(
                f"GraspValidator.check: expected a (4, 4) hand pose and ({self.spec.dof},) joints for "
                f"{self.spec.name}, got {hand_pose.shape} and {q.shape}"
            )
        if not (np.all(np.isfinite(hand_pose)) and np.all(np.isfinite(q))):
            raise ValueError("GraspValidator.check: the grasp has non-finite entries")
        w = self.world
        w.restore_state(self._state)
        T_root = hand_pose @ self._root_in_hand
        w.reset_hand(T_root[:3, 3], matrix_to_quat(T_root[:3, :3]), q)
        touched = w.close_hand(self.closing)
        q_closed = w.hand.joint_positions()
        lost = w.object_lost()
        if lost is not None:
            return GraspCheck(False, False, 0.0, 0.0, q_closed, lost)
        q1 = closed_hand_q1(w, self.kin, self._query)
        result = w.lift(self.closing, touched)
        lost = w.object_lost()
        success = bool(result.success and lost is None)
        return GraspCheck(success and q1 >= self.min_q1, success, q1, float(result.rise), q_closed, lost)

    def close(self) -> None:
        """Release the PyBullet world."""
        self.world.close()

"""Scripted hand placements: a side grasp that needs no policy (for tests, demos and sanity checks of a new hand).

The palm is placed beside an object resting at the table origin, facing it, fingers horizontal, thumb up; then the
fingers curl around it under PD control. `GraspWorld.lift_test` then tells whether the grasp holds.
"""

from __future__ import annotations

import numpy as np
import torch

from crossgrasp.geometry.rotations import matrix_to_quat
from crossgrasp.hands.kinematics import HandKinematics
from crossgrasp.sim.world import GraspWorld

__all__ = ["SIDE_GRASP", "place_palm", "scripted_side_grasp"]

#: hand-frame axes in the world for the side grasp: palm normal +x (toward the object), fingers along -y, thumb up
SIDE_GRASP = np.stack([[0, -1, 0], [0, 0, -1], [1, 0, 0]], axis=1).astype(float)


def place_palm(
    world: GraspWorld, kin: HandKinematics, palm_centre_world: np.ndarray, R_world_hand: np.ndarray, q
) -> None:
    """Teleport the hand so that its palm centre is at `palm_centre_world` (3,) with hand-frame axes `R_world_hand`."""
    T_wh = np.eye(4)
    T_wh[:3, :3] = R_world_hand
    T_wh[:3, 3] = palm_centre_world - R_world_hand @ kin.palm_centre.double().numpy()
    T_wr = T_wh @ kin.root_in_hand.double().numpy()
    world.reset_hand(T_wr[:3, 3], matrix_to_quat(T_wr[:3, :3]), np.asarray(q, dtype=float))


def scripted_side_grasp(
    world: GraspWorld,
    kin: HandKinematics,
    *,
    gap: float = 0.005,
    dy: float = 0.02,
    curl: float = 1.5,
    steps: int = 60,
    speeds: list[float] | None = None,
) -> np.ndarray:
    """Place the palm `gap` beside the object, then curl the closing joints by up to `curl` rad over `steps` env steps.

    With `speeds` (a list), the object's linear speed (m/s) after every simulation substep is appended to it: a sound
    hand closing on an object moves it at a few cm/s, a broken one (interpenetrating links, wild gains) flings it.

    Returns:
        (C,) the closing directions, to hand to `world.lift_test`.
    """
    q0 = np.asarray(kin.spec.rest_pose)
    closing = kin.closing_directions(torch.as_tensor(q0, dtype=kin.lower.dtype)).numpy()
    lo, hi = world.client.getAABB(world.object)
    place_palm(world, kin, np.array([lo[0] - gap, dy, 0.5 * hi[2] + 0.01]), SIDE_GRASP, q0)
    base_pos, base_quat = world.base_target
    for i in range(steps):
        world.set_targets(base_pos, base_quat, q0 + closing * curl * (i + 1) / steps)
        if speeds is None:
            world.step(4)
            continue
        for _ in range(4):
            world.step(1)
            speeds.append(float(np.linalg.norm(world.client.getBaseVelocity(world.object)[0])))
    return closing

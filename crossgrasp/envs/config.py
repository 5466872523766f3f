"""`EnvConfig`: GraspEnv's episode, observation and reward settings (a recipe's ``env`` section)."""

from __future__ import annotations

import dataclasses

from crossgrasp.config import setting
from crossgrasp.layout import ACTION_LAYOUT

__all__ = ["EnvConfig"]


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """Episode, observation and reward settings (docs/PAPER_FACTS.md sections 5 and 7, in metres).

    Attributes:
        max_steps: truncation.
        radius, radius_jitter: the palm centre starts `radius` x U[1 - jitter, 1 + jitter] from the object centre.
        elevation_range_deg: training elevations; test poses are fixed (crossgrasp.envs.poses).
        joint_noise: training joint angles start at the rest pose + U[-noise, noise] (rad), clipped into the limits.
        max_translation, max_rotation, max_joint: per-step action bounds (m, rad, rad); `crossgrasp.layout`'s by
            default.
        object_points: the object's share of the scene cloud; table_spacing, table_extent: the table grid (m).
        contact_points: hand surface points used for near-contact counting.
        near_distance: a hand point this close to the object (m) is a near-contact; inside_distance: this deep, inside.
        min_contacts: a component is "in contact" with more than this many near-contacts, and "colliding" with more
            than this many inside points.
        stop_components: the stop rule needs at least this many components in contact.
        step_penalty, reach_weight, reach_cap, collision_penalty, q1_weight, success_bonus, stop_penalty: rewards.
    """

    max_steps: int = setting(200, ge=1)
    radius: float = setting(0.20, gt=0)
    radius_jitter: float = setting(0.05, ge=0, lt=1)
    elevation_range_deg: tuple[float, float] = (20.0, 80.0)
    joint_noise: float = setting(0.05, ge=0)
    max_translation: float = setting(ACTION_LAYOUT.max_translation, gt=0)
    max_rotation: float = setting(ACTION_LAYOUT.max_rotation, gt=0)
    max_joint: float = setting(ACTION_LAYOUT.max_joint, gt=0)
    object_points: int = setting(2048, ge=1)
    table_spacing: float = setting(0.008, gt=0)
    table_extent: float = setting(0.40, gt=0)
    contact_points: int = setting(4096, ge=1)
    near_distance: float = setting(0.005, ge=0)
    inside_distance: float = setting(0.001, ge=0)
    min_contacts: int = setting(3, ge=0)
    stop_components: int = setting(2, ge=1)
    step_penalty: float = -3.0
    reach_weight: float = 0.25
    reach_cap: int = setting(40, ge=0)
    collision_penalty: float = -25.0
    q1_weight: float = 1000.0
    success_bonus: float = 150.0
    stop_penalty: float = -1.0

"""Initial hand poses: on the upper hemisphere around the object, palm facing its centre, thumb up.

Poses are given for the *hand frame* (crossgrasp.hands: origin at the palm root, +x forward, +z the palm normal, the
thumb on -y) by placing the palm centre on the sphere. Pure numpy.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "TEST_AZIMUTHS",
    "TEST_ELEVATIONS_DEG",
    "initial_pose",
    "sample_start_joints",
    "sample_start_pose",
    "test_poses",
]

TEST_ELEVATIONS_DEG = (30.0, 50.0, 70.0)
TEST_AZIMUTHS = 8


def initial_pose(
    centre: np.ndarray, radius: float, elevation: float, azimuth: float, palm_centre: np.ndarray
) -> np.ndarray:
    """(4, 4) world pose of the hand frame whose palm centre sits on the sphere, palm facing `centre`, thumb up.

    Args:
        centre: (3,) the object centre.
        radius: sphere radius (m).
        elevation, azimuth: radians; elevation 0 is level with the centre, pi/2 straight above.
        palm_centre: (3,) the palm centre in the hand frame.
    """
    direction = np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])
    z = -direction  # the palm normal points at the object
    up = np.array([0.0, 0.0, 1.0])
    thumb = up - (up @ z) * z  # the thumb (hand -y) as close to world up as the palm normal allows
    if np.linalg.norm(thumb) < 1e-6:  # straight above: thumb toward +x (any choice is as good)
        thumb = np.array([1.0, 0.0, 0.0]) - z[0] * z
    y = -thumb / np.linalg.norm(thumb)
    x = np.cross(y, z)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z], axis=1)
    T[:3, 3] = centre + radius * direction - T[:3, :3] @ palm_centre
    return T


def test_poses(centre: np.ndarray, radius: float, palm_centre: np.ndarray) -> list[np.ndarray]:
    """The fixed, reproducible 24 test poses per object: 3 elevations x 8 azimuths (docs/PAPER_FACTS.md s.7)."""
    return [
        initial_pose(centre, radius, np.deg2rad(e), 2 * np.pi * a / TEST_AZIMUTHS, palm_centre)
        for e in TEST_ELEVATIONS_DEG
        for a in range(TEST_AZIMUTHS)
    ]


def sample_start_pose(rng: np.random.Generator, centre: np.ndarray, palm_centre: np.ndarray, config) -> np.ndarray:
    """A training start (4, 4): radius `config.radius` x U[1 - jitter, 1 + jitter], elevation uniform in
    `config.elevation_range_deg`, azimuth uniform (drawn in that order); `config` is an `EnvConfig` or alike."""
    lo, hi = np.deg2rad(config.elevation_range_deg)
    radius = config.radius * rng.uniform(1 - config.radius_jitter, 1 + config.radius_jitter)
    elev = rng.uniform(lo, hi)
    azim = rng.uniform(0, 2 * np.pi)
    return initial_pose(centre, radius, elev, azim, palm_centre)


def sample_start_joints(rng: np.random.Generator, rest, lower, upper, config) -> np.ndarray:
    """Training start joints: `rest` + U[-config.joint_noise, config.joint_noise], clipped into [lower, upper]."""
    rest = np.asarray(rest, dtype=np.float64)
    noise = rng.uniform(-config.joint_noise, config.joint_noise, size=len(rest))
    return np.clip(rest + noise, lower, upper)

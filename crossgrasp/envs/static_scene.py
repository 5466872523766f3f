"""A hand posed near an object resting on the table, without physics: the inputs of the IBS and contact-map code.

Tests, benchmarks and pictures need hand-object configurations with exact meshes beside the point clouds; this builds
them from the same pieces as `GraspEnv` (hand kinematics, the object's surface sample, the table grid, the initial
pose construction) without PyBullet. The object sits upright with its lowest point on the table, its centre of mass
over the origin, as `GraspWorld.set_object` leaves it (before settling).

Example:
    >>> from crossgrasp.objects import load_object_set
    >>> scene = make_static_scene("allegro", load_object_set("smoke").get("box_40x60x80mm"), distance=0.10, seed=0)
    >>> scene.hand_points.shape[1], scene.scene_points.shape[1]
    (3, 3)
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch
import trimesh

from crossgrasp.envs.poses import initial_pose
from crossgrasp.hands import HandKinematics, HandSpec, load_hand
from crossgrasp.hands.surface import link_meshes
from crossgrasp.objects import ObjectAsset

__all__ = ["StaticScene", "make_static_scene", "table_grid"]


def table_grid(extent: float = 0.40, spacing: float = 0.008) -> np.ndarray:
    """(N, 3) points of the table top z = 0: a square grid of side `extent` centred on the origin."""
    half = extent / 2
    g = np.arange(-half, half + 1e-9, spacing)
    xx, yy = np.meshgrid(g, g, indexing="ij")
    return np.stack([xx.ravel(), yy.ravel(), np.zeros(xx.size)], axis=1)


@dataclasses.dataclass
class StaticScene:
    """One configuration, world frame. Hand arrays follow `kin`'s surface sample; scene = object points, then table."""

    kin: HandKinematics
    q: np.ndarray  # (C,)
    hand_pose: np.ndarray  # (4, 4) the hand frame in the world
    hand_points: np.ndarray  # (Nh, 3)
    hand_normals: np.ndarray  # (Nh, 3)
    scene_points: np.ndarray  # (Ns, 3)
    scene_normals: np.ndarray  # (Ns, 3)
    scene_is_object: np.ndarray  # (Ns,) bool
    object_pose: np.ndarray  # (4, 4) the object's mesh frame in the world
    asset: ObjectAsset

    @property
    def palm_centre(self) -> np.ndarray:
        """(3,) the palm centre in the world."""
        T = self.hand_pose
        return T[:3, :3] @ self.kin.palm_centre.numpy() + T[:3, 3]

    @property
    def palm_frame(self) -> np.ndarray:
        """(4, 4) the hand frame moved to the palm centre."""
        T = self.hand_pose.copy()
        T[:3, 3] = self.palm_centre
        return T

    def hand_mesh(self) -> trimesh.Trimesh:
        """The posed hand's collision meshes as one mesh (world frame), for exact distances."""
        meshes = link_meshes(str(self.kin.spec.urdf_path))
        T = self.kin.numpy_link_poses(self.q)[0]
        parts = []
        for name, mesh in meshes.items():
            m = mesh.copy()
            m.apply_transform(self.hand_pose @ T[self.kin.link_names.index(name)])
            parts.append(m)
        return trimesh.util.concatenate(parts)

    def exact_scene_distance(self, points: np.ndarray) -> np.ndarray:
        """(N,) distance from world points to the object mesh or the table plane, whichever is closer."""
        T = self.object_pose
        local = (points - T[:3, 3]) @ T[:3, :3]
        d_obj = self.asset.query().unsigned_distance(local)
        return np.minimum(d_obj, np.abs(points[:, 2]))


def make_static_scene(
    hand: str | HandSpec | HandKinematics,
    asset: ObjectAsset,
    *,
    distance: float = 0.10,
    elevation_deg: float = 45.0,
    azimuth_deg: float = 0.0,
    q: np.ndarray | None = None,
    object_points: int = 2048,
    table_spacing: float = 0.008,
    table_extent: float = 0.40,
    hand_points: int = 13000,
    seed: int = 0,
) -> StaticScene:
    """Pose a hand with its palm centre `distance` from the object centre, palm facing it, thumb up.

    Args:
        hand: a hand name, spec, or a `HandKinematics` (reused; float64 recommended).
        asset: the object; it rests upright on the table.
        q: joint angles (C,); the rest pose by default.
        object_points, table_spacing, table_extent: the scene cloud, as `GraspEnv` builds it.
        hand_points: surface points when `hand` is not already a `HandKinematics`.
        seed: picks the object's points.
    """
    if isinstance(hand, HandKinematics):
        kin = hand
    else:
        spec = hand if isinstance(hand, HandSpec) else load_hand(hand)
        kin = HandKinematics(spec, num_surface_points=hand_points, dtype=torch.float64)
    rng = np.random.default_rng(seed)
    T_obj = np.eye(4)
    T_obj[2, 3] = -asset.mesh.bounds[0][2]  # lowest point on the table, centre of mass over the origin
    pts, nrm = asset.surface_points()
    pick = (
        rng.permutation(len(pts))[:object_points]
        if len(pts) >= object_points
        else rng.integers(len(pts), size=object_points)
    )
    obj_pts, obj_nrm = pts[pick] + T_obj[:3, 3], nrm[pick]
    table = table_grid(table_extent, table_spacing)
    scene_points = np.concatenate([obj_pts, table])
    scene_normals = np.concatenate([obj_nrm, np.tile([0.0, 0.0, 1.0], (len(table), 1))])
    is_obj = np.zeros(len(scene_points), dtype=bool)
    is_obj[: len(obj_pts)] = True
    T_hand = initial_pose(
        T_obj[:3, 3], distance, np.deg2rad(elevation_deg), np.deg2rad(azimuth_deg), kin.palm_centre.numpy()
    )
    q = np.asarray(kin.spec.rest_pose if q is None else q, dtype=np.float64)
    with torch.no_grad():
        hp, hn = kin.surface_points(torch.as_tensor(q, dtype=kin.lower.dtype)[None], normals=True)
    R, t = T_hand[:3, :3], T_hand[:3, 3]
    return StaticScene(
        kin=kin,
        q=q,
        hand_pose=T_hand,
        hand_points=hp[0].double().numpy() @ R.T + t,
        hand_normals=hn[0].double().numpy() @ R.T,
        scene_points=scene_points,
        scene_normals=scene_normals,
        scene_is_object=is_obj,
        object_pose=T_obj,
        asset=asset,
    )

"""Poisson-disk surface samples of an object, with the predecessor's point-count rule.

The count follows the predecessor's code (PAPER_FACTS section 2): about 5,000 points per dm^3 of axis-aligned
bounding-box volume, clipped to [50, 50,000]. Samples come from Yuksel's sample elimination (open3d
`sample_points_poisson_disk`) run on a seeded, area-weighted uniform candidate set (5 candidates per output point),
so the result is a deterministic function of (mesh, count, seed). Normals are the outward normals of the triangles
the points lie on.

Example:
    >>> from crossgrasp.objects.procedural import box_mesh
    >>> mesh = box_mesh((0.05, 0.05, 0.05))
    >>> surface_point_count(mesh.extents)
    625
    >>> pts, normals = poisson_surface_points(mesh, 100, seed=0)
    >>> pts.shape, normals.shape
    ((100, 3), (100, 3))
"""

from __future__ import annotations

import numpy as np
import trimesh

from crossgrasp.objects._open3d import o3d

__all__ = ["POINTS_PER_DM3", "POINT_COUNT_RANGE", "poisson_surface_points", "surface_point_count"]

POINTS_PER_DM3 = 5000.0
"""Surface points per dm^3 of bounding-box volume (predecessor's rule)."""
POINT_COUNT_RANGE = (50, 50_000)
"""The count is clipped to this range."""
CANDIDATES_PER_POINT = 5
"""Uniform candidates per output point fed to sample elimination (open3d's default init_factor)."""


def surface_point_count(extents: np.ndarray) -> int:
    """Number of surface points for an object with bounding-box `extents` (3,) in metres."""
    bbox_dm3 = float(np.prod(np.asarray(extents, dtype=np.float64))) * 1e3
    lo, hi = POINT_COUNT_RANGE
    return int(np.clip(round(POINTS_PER_DM3 * bbox_dm3), lo, hi))


def _uniform_candidates(mesh: trimesh.Trimesh, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    area = np.asarray(mesh.area_faces, dtype=np.float64)
    faces = rng.choice(len(area), size=n, p=area / area.sum())
    uv = rng.random((n, 2))
    flip = uv.sum(axis=1) > 1.0
    uv[flip] = 1.0 - uv[flip]
    tri = np.asarray(mesh.triangles)[faces]
    pts = tri[:, 0] + uv[:, :1] * (tri[:, 1] - tri[:, 0]) + uv[:, 1:] * (tri[:, 2] - tri[:, 0])
    return pts, np.asarray(mesh.face_normals)[faces]


def poisson_surface_points(mesh: trimesh.Trimesh, count: int, *, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Poisson-disk sample `count` points on the surface of `mesh`.

    Args:
        mesh: the mesh (metres), faces wound outward.
        count: number of points (>= 1).
        seed: seed of the candidate set.

    Returns:
        (points (count, 3), outward unit normals (count, 3)), float64.
    """
    if count < 1:
        raise ValueError(f"count must be >= 1, got {count}")
    rng = np.random.default_rng(seed)
    cand, cand_normals = _uniform_candidates(mesh, CANDIDATES_PER_POINT * count, rng)
    pcl = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cand))
    pcl.normals = o3d.utility.Vector3dVector(cand_normals)
    o3d_mesh = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(np.asarray(mesh.vertices, dtype=np.float64)),
        o3d.utility.Vector3iVector(np.asarray(mesh.faces, dtype=np.int32)),
    )
    out = o3d_mesh.sample_points_poisson_disk(count, pcl=pcl)
    pts = np.asarray(out.points, dtype=np.float64)
    normals = np.asarray(out.normals, dtype=np.float64)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return pts, normals

"""Exact distance queries on an object mesh (open3d `RaycastingScene`, built once per object, kept in memory only).

Defined behaviour for an open (non-watertight) mesh: distances and closest points are always to the mesh itself;
inside/outside (the sign) is decided against the mesh's convex hull, the same solid that gives an open mesh its volume,
centre of mass and inertia (`crossgrasp.objects.validate.solid_volume`). A watertight mesh decides the sign itself, by
ray parity over 3 rays (majority vote), so a ray that grazes an edge cannot flip it.

Example:
    >>> import numpy as np
    >>> from crossgrasp.objects.procedural import sphere_mesh
    >>> q = MeshQuery(sphere_mesh(0.03))
    >>> d = q.signed_distance(np.array([[0.0, 0.0, 0.05], [0.0, 0.0, 0.0]]))
    >>> np.round(d, 3).tolist()
    [0.02, -0.03]
"""

from __future__ import annotations

import numpy as np
import trimesh

from crossgrasp.objects._open3d import o3d

__all__ = ["MeshQuery"]


class MeshQuery:
    """Signed distance, closest points and outward normals on one mesh.

    Args:
        mesh: the object mesh (metres, object frame). Its faces must be consistently wound outward (as after
            `repair_mesh`); for an open mesh the sign comes from the convex hull.
        nsamples: rays per point for the inside test of a watertight mesh (odd).

    Example:
        >>> import numpy as np
        >>> from crossgrasp.objects.procedural import box_mesh
        >>> q = MeshQuery(box_mesh((0.1, 0.1, 0.1)))
        >>> pts, normals = q.closest(np.array([[0.2, 0.0, 0.0]]))
        >>> np.round(pts, 3).tolist(), np.round(normals, 3).tolist()
        ([[0.05, 0.0, 0.0]], [[1.0, 0.0, 0.0]])
    """

    def __init__(self, mesh: trimesh.Trimesh, *, nsamples: int = 3) -> None:
        if nsamples % 2 != 1:
            raise ValueError(f"nsamples must be odd, got {nsamples}")
        self.watertight = bool(mesh.is_watertight)
        self.nsamples = nsamples
        self._scene = o3d.t.geometry.RaycastingScene()
        self._scene.add_triangles(
            o3d.core.Tensor(np.asarray(mesh.vertices, dtype=np.float32)),
            o3d.core.Tensor(np.asarray(mesh.faces, dtype=np.uint32)),
        )
        # Outward face normals (float64); a zero-area face (a sliver a boolean union can leave) gets the mean normal
        # of its vertices instead, so every normal returned is a unit vector.
        normals = np.array(mesh.face_normals, dtype=np.float64)
        bad = np.linalg.norm(normals, axis=1) < 0.5
        if bad.any():
            fallback = np.asarray(mesh.vertex_normals)[np.asarray(mesh.faces)[bad]].sum(axis=1)
            fallback /= np.maximum(np.linalg.norm(fallback, axis=1, keepdims=True), 1e-300)
            normals[bad] = fallback
        self._face_normals = normals
        self._hull_eq: np.ndarray | None = None
        if not self.watertight:
            hull = mesh.convex_hull
            # Half-spaces n . x <= n . p of the hull faces: (F, 4) rows [n, -n.p].
            normals = np.asarray(hull.face_normals)
            offsets = -(normals * hull.triangles_center).sum(axis=1)
            self._hull_eq = np.concatenate([normals, offsets[:, None]], axis=1)

    @staticmethod
    def _as_query(points: np.ndarray) -> tuple[o3d.core.Tensor, np.ndarray]:
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ValueError(f"points must have shape (N, 3), got {pts.shape}")
        return o3d.core.Tensor(np.ascontiguousarray(pts, dtype=np.float32)), pts

    def inside(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) points -> (N,) bool, True strictly inside the solid (the hull for an open mesh)."""
        q, pts = self._as_query(points)
        if self._hull_eq is not None:
            return (pts @ self._hull_eq[:, :3].T + self._hull_eq[:, 3]).max(axis=1) < 0.0
        return self._scene.compute_occupancy(q, nsamples=self.nsamples).numpy() > 0.5

    def unsigned_distance(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) points -> (N,) distances (m) to the mesh surface, float64."""
        q, _ = self._as_query(points)
        return self._scene.compute_distance(q).numpy().astype(np.float64)

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) points -> (N,) signed distances (m) to the surface: negative inside, float64.

        The magnitude is the distance to the mesh; the sign is the inside test (`inside`).
        """
        q, pts = self._as_query(points)
        if self._hull_eq is None:
            return self._scene.compute_signed_distance(q, nsamples=self.nsamples).numpy().astype(np.float64)
        d = self._scene.compute_distance(q).numpy().astype(np.float64)
        return np.where(self.inside(pts), -d, d)

    def closest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Closest surface points and the outward unit normals of the triangles they lie on.

        Args:
            points: (N, 3) query points (m).

        Returns:
            (closest points (N, 3), outward unit normals (N, 3)), float64.
        """
        q, _ = self._as_query(points)
        ans = self._scene.compute_closest_points(q)
        closest = ans["points"].numpy().astype(np.float64)
        normals = self._face_normals[ans["primitive_ids"].numpy().astype(np.int64)]
        return closest, normals

"""Convex collision parts of an object: one convex hull for a (nearly) convex shape, a capped CoACD decomposition
otherwise; every part simplified to a small vertex count for fast contact.

CoACD (coacd==1.0.14) was chosen over PyBullet's built-in V-HACD after measuring both on YCB objects (see
`PROVENANCE.md`): at the same part cap it keeps the parts much closer to the mesh (a power drill: 95 % of the parts'
volume inside the mesh vs 84 % for V-HACD), in about the same time. ``method="vhacd"`` remains available.

Example:
    >>> from crossgrasp.objects.procedural import box_mesh
    >>> parts = convex_parts(box_mesh((0.05, 0.05, 0.05)), DecompositionParams())
    >>> len(parts), parts[0].is_convex
    (1, True)
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import trimesh

from crossgrasp.objects._open3d import o3d

__all__ = [
    "DecompositionParams",
    "convex_parts",
    "decimate",
    "hull_depth",
    "read_obj_groups",
    "simplify_hull",
    "write_obj",
]

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class DecompositionParams:
    """How collision parts are made. Every field but `memory_limit_gb` and `timeout_s` is part of the cache key.

    Attributes:
        method: "coacd" (default) or "vhacd" (`pybullet.vhacd`, used as a pure mesh function).
        max_parts: the most convex parts an object gets.
        max_part_vertices: the most vertices a part keeps (each part is re-hulled after simplification).
        hull_max_depth_m: a shape whose convex hull strays at most this far from it (99th percentile of the distance
            from hull surface samples to the mesh, m) is given its hull alone: cans, boxes with rounded rims, fruit.
        concavity: CoACD's concavity threshold (relative to the bounding-box diagonal).
        input_faces: the mesh is decimated to at most this many faces before decomposition (speed).
        mcts_iterations: CoACD's tree-search iterations per cut.
        mcts_max_depth: CoACD's tree-search depth.
        resolution: CoACD's surface sampling resolution for the concavity metric.
        vhacd_resolution: V-HACD's voxel count.
        seed: CoACD's seed.
        memory_limit_gb: address-space cap of the CoACD child process (it falls back to V-HACD beyond it).
        timeout_s: wall-clock cap of the CoACD child process (likewise).
    """

    method: str = "coacd"
    max_parts: int = 16
    max_part_vertices: int = 64
    hull_max_depth_m: float = 0.006
    concavity: float = 0.05
    input_faces: int = 3000
    mcts_iterations: int = 20
    mcts_max_depth: int = 3
    resolution: int = 1000
    vhacd_resolution: int = 400_000
    seed: int = 0
    memory_limit_gb: float = 6.0
    timeout_s: float = 600.0

    def __post_init__(self) -> None:
        if self.method not in ("coacd", "vhacd"):
            raise ValueError(f"unknown decomposition method {self.method!r}; valid: 'coacd', 'vhacd'")
        if self.max_parts < 1 or self.max_part_vertices < 4:
            raise ValueError("max_parts must be >= 1 and max_part_vertices >= 4")


def decimate(mesh: trimesh.Trimesh, max_faces: int) -> trimesh.Trimesh:
    """Quadric-decimate `mesh` to at most `max_faces` faces (open3d); returns `mesh` itself when already small."""
    if len(mesh.faces) <= max_faces:
        return mesh
    o3 = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(np.asarray(mesh.vertices, dtype=np.float64)),
        o3d.utility.Vector3iVector(np.asarray(mesh.faces, dtype=np.int32)),
    )
    o3 = o3.simplify_quadric_decimation(int(max_faces))
    o3.remove_degenerate_triangles()
    o3.remove_unreferenced_vertices()
    return trimesh.Trimesh(np.asarray(o3.vertices), np.asarray(o3.triangles), process=False)


def simplify_hull(points: np.ndarray, max_vertices: int) -> trimesh.Trimesh | None:
    """Convex hull of `points` (N, 3) with at most `max_vertices` vertices; None when the points span no volume."""
    try:
        hull = trimesh.convex.convex_hull(np.asarray(points, dtype=np.float64))
    except Exception:  # qhull: flat or too few points
        return None
    target = 2 * max_vertices - 4  # faces of a closed triangulated hull with max_vertices vertices
    while len(hull.vertices) > max_vertices and target >= 4:
        smaller = decimate(hull, target)
        try:
            hull = trimesh.convex.convex_hull(smaller.vertices)
        except Exception:
            return None
        target = int(target * 0.8)
    if len(hull.faces) < 4 or hull.volume <= 0:
        return None
    return hull


def write_obj(path: Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    """Write a minimal OBJ (``v`` and ``f`` lines only, 1-based), with 9 significant digits."""
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in np.asarray(vertices, dtype=np.float64)]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in np.asarray(faces, dtype=np.int64)]
    Path(path).write_text("\n".join(lines) + "\n")


def read_obj_groups(path: Path) -> list[np.ndarray]:
    """The vertices of each ``o`` object of an OBJ file: a list of (n_i, 3) arrays (faces are not needed for hulls)."""
    groups: list[list[list[float]]] = []
    current: list[list[float]] | None = None
    with open(path) as f:
        for line in f:
            if line.startswith("o "):
                current = []
                groups.append(current)
            elif line.startswith("v "):
                if current is None:
                    current = []
                    groups.append(current)
                current.append([float(t) for t in line.split()[1:4]])
    return [np.asarray(g, dtype=np.float64) for g in groups if len(g) >= 4]


@contextlib.contextmanager
def _quiet_stdout():
    """Silence C-level stdout (V-HACD prints its progress with printf)."""
    fd = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            yield
    finally:
        os.dup2(fd, 1)
        os.close(fd)


_WORKER = Path(__file__).with_name("_coacd_worker.py")


def _coacd(mesh: trimesh.Trimesh, p: DecompositionParams) -> list[np.ndarray]:
    """CoACD in a child process (memory-capped, timed out); raises RuntimeError when it fails."""
    kwargs = {
        "threshold": p.concavity,
        "max_convex_hull": p.max_parts,
        "preprocess_mode": "auto",
        "resolution": p.resolution,
        "mcts_iterations": p.mcts_iterations,
        "mcts_max_depth": p.mcts_max_depth,
        "merge": True,
        "decimate": True,
        "max_ch_vertex": p.max_part_vertices,
        "seed": p.seed,
        "memory_limit_bytes": int(p.memory_limit_gb * 2**30),
    }
    with tempfile.TemporaryDirectory(prefix="crossgrasp-coacd-") as tmp:
        src, dst = Path(tmp, "in.npz"), Path(tmp, "out.npz")
        np.savez(
            src,
            vertices=np.asarray(mesh.vertices, dtype=np.float64),
            faces=np.asarray(mesh.faces, dtype=np.int32),
            params=np.array(json.dumps(kwargs)),
        )
        try:
            proc = subprocess.run(
                [sys.executable, str(_WORKER), str(src), str(dst)],
                capture_output=True,
                text=True,
                timeout=p.timeout_s,
                check=False,
            )
        except subprocess.TimeoutExpired as err:
            raise RuntimeError(f"CoACD ran past {p.timeout_s} s") from err
        if proc.returncode != 0 or not dst.is_file():
            tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["no output"]
            raise RuntimeError(f"CoACD failed (exit {proc.returncode}): {tail[0]}")
        with np.load(dst) as z:
            verts, counts = z["vertices"], z["counts"]
    return np.split(verts, np.cumsum(counts)[:-1]) if len(counts) else []


def _vhacd(mesh: trimesh.Trimesh, p: DecompositionParams) -> list[np.ndarray]:
    import pybullet

    depth = max(1, int(np.ceil(np.log2(p.max_parts))))  # V-HACD splits in two per level: <= 2**depth parts
    with tempfile.TemporaryDirectory(prefix="crossgrasp-vhacd-") as tmp:
        src, dst, logf = Path(tmp, "in.obj"), Path(tmp, "out.obj"), Path(tmp, "log.txt")
        write_obj(src, mesh.vertices, mesh.faces)
        with _quiet_stdout():
            pybullet.vhacd(
                str(src),
                str(dst),
                str(logf),
                resolution=p.vhacd_resolution,
                depth=depth,
                maxNumVerticesPerCH=p.max_part_vertices,
            )
        return read_obj_groups(dst)[: p.max_parts]


def hull_depth(mesh: trimesh.Trimesh, hull: trimesh.Trimesh | None = None, samples: int = 2000) -> float:
    """How far the convex hull strays from the mesh (m): the 99th percentile of the distance from points sampled
    evenly on the hull's surface (seeded) to the mesh; 0 for a convex mesh, the depth of the hollow of a cup."""
    hull = mesh.convex_hull if hull is None else hull
    points, _ = trimesh.sample.sample_surface(hull, samples, seed=0)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(np.asarray(mesh.vertices, dtype=np.float32)),
        o3d.core.Tensor(np.asarray(mesh.faces, dtype=np.uint32)),
    )
    d = scene.compute_distance(o3d.core.Tensor(np.asarray(points, dtype=np.float32))).numpy()
    return float(np.percentile(d, 99))


def convex_parts(mesh: trimesh.Trimesh, params: DecompositionParams) -> list[trimesh.Trimesh]:
    """Convex pieces covering `mesh` (object frame), at most `params.max_parts`, each with at most
    `params.max_part_vertices` vertices.

    Args:
        mesh: the object mesh (metres), as made by `validate_mesh`.
        params: the decomposition settings.

    Returns:
        A non-empty list of convex, watertight meshes.
    """
    hull = mesh.convex_hull
    depth = hull_depth(mesh, hull)
    pieces: list[np.ndarray] = []
    if depth > params.hull_max_depth_m and params.max_parts > 1:
        small = decimate(mesh, params.input_faces)
        if params.method == "coacd":
            try:
                pieces = _coacd(small, params)
            except RuntimeError as err:
                log.warning("%s; falling back to V-HACD", err)
                pieces = _vhacd(small, params)
        else:
            pieces = _vhacd(small, params)
    if not pieces:
        pieces = [np.asarray(hull.vertices)]
    parts = [h for h in (simplify_hull(v, params.max_part_vertices) for v in pieces) if h is not None]
    if not parts:  # every piece degenerate: fall back to the hull
        parts = [simplify_hull(np.asarray(hull.vertices), params.max_part_vertices) or hull]
    log.debug("convex parts: %d (hull depth %.1f mm)", len(parts), depth * 1e3)
    return parts

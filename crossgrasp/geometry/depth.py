"""Pinhole depth-camera geometry: intrinsics, look-at poses, back-projection of depth images, and depth normals.

Pure numpy (no simulator). Conventions, used throughout the package:

- Camera frame: OpenCV. +z is the optical axis (into the scene), +x points right in the image, +y points down.
- Poses are (4, 4) homogeneous *camera-to-world* matrices: ``p_world = T[:3, :3] @ p_cam + T[:3, 3]``.
- Pixels: ``depth[v, u]`` is row ``v`` (0 = top of the image), column ``u`` (0 = left). Pixel centres sit at integer
  coordinates, so the centre of a W x H image is at ``((W - 1) / 2, (H - 1) / 2)``.
- Depth is metric (m) along the optical axis (the camera-frame z, not the ray length); ``inf``, ``nan`` or ``<= 0`` mark
  pixels that saw nothing.
- Intrinsics: ``K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` with ``u = fx x / z + cx``, ``v = fy y / z + cy``.

Example:
    >>> import numpy as np
    >>> K = intrinsics_from_fov(4, 4, 90.0)
    >>> T = look_at(eye=(0.0, 0.0, 1.0), target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0))
    >>> points = depth_to_points(np.ones((4, 4)), K, T)
    >>> points.shape, bool(np.allclose(points[:, 2], 0.0))
    ((16, 3), True)
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["depth_normals", "depth_to_points", "intrinsics_from_fov", "look_at", "valid_depth"]

ArrayLike3 = Sequence[float] | np.ndarray


def intrinsics_from_fov(width: int, height: int, fov_y_deg: float) -> np.ndarray:
    """(3, 3) pinhole intrinsics of a W x H image with vertical field of view `fov_y_deg`, square pixels, centred.

    Args:
        width, height: image size in pixels (> 0).
        fov_y_deg: vertical field of view in degrees, in (0, 180).

    Returns:
        K with ``fx = fy = (height / 2) / tan(fov_y / 2)`` and ``(cx, cy) = ((width - 1) / 2, (height - 1) / 2)``
        (pixel centres at integer coordinates). This matches OpenGL's (and PyBullet's
        ``computeProjectionMatrixFOV``) symmetric frustum with aspect ``width / height``.

    Example:
        >>> intrinsics_from_fov(128, 128, 90.0)[0].round(6).tolist()
        [64.0, 0.0, 63.5]
    """
    if int(width) != width or int(height) != height or width <= 0 or height <= 0:
        raise ValueError(f"image size must be positive integers, got width={width!r}, height={height!r}")
    if not 0.0 < float(fov_y_deg) < 180.0:
        raise ValueError(f"fov_y_deg must be in (0, 180) degrees, got {fov_y_deg!r}")
    f = 0.5 * height / np.tan(0.5 * np.deg2rad(float(fov_y_deg)))
    return np.array([[f, 0.0, 0.5 * (width - 1)], [0.0, f, 0.5 * (height - 1)], [0.0, 0.0, 1.0]])


def look_at(eye: ArrayLike3, target: ArrayLike3, up: ArrayLike3 = (0.0, 0.0, 1.0)) -> np.ndarray:
    """(4, 4) camera-to-world pose (OpenCV axes) of a camera at `eye` looking at `target`.

    Args:
        eye: (3,) camera centre, world frame (m).
        target: (3,) a point on the optical axis, world frame; must differ from `eye`.
        up: (3,) world direction that appears "up" in the image (image -y); must not be parallel to the view direction.

    Returns:
        T with columns x (image right), y (image down), z (optical axis, from eye toward target), and T[:3, 3] = eye.
        ``T[:3, :3]`` is a proper rotation (det +1).

    Example:
        >>> T = look_at((1.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        >>> (T[:3, 2] + 0.0).tolist(), (T[:3, 1] + 0.0).tolist()  # looks along -x; image down is world -z
        ([-1.0, 0.0, 0.0], [0.0, 0.0, -1.0])
    """
    eye, target, up = (_vec3(a, name) for a, name in ((eye, "eye"), (target, "target"), (up, "up")))
    forward = target - eye
    n = np.linalg.norm(forward)
    if n < 1e-12:
        raise ValueError(f"eye and target coincide ({eye.tolist()}): no viewing direction")
    z = forward / n
    x = np.cross(z, up)  # image right = forward x up (right-handed with y = down)
    nx = np.linalg.norm(x)
    if nx < 1e-9 * max(1.0, float(np.linalg.norm(up))):
        raise ValueError(f"up {up.tolist()} is parallel to the viewing direction {z.tolist()}; choose another up")
    x /= nx
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z], axis=1)
    T[:3, 3] = eye
    return T


def valid_depth(depth: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """(H, W) bool: finite, positive depth and (if given) inside `mask`."""
    depth = _check_depth(depth)
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(depth) & (depth > 0)
    if mask is not None:
        mask = np.asarray(mask)
        if mask.shape != depth.shape:
            raise ValueError(f"mask shape {mask.shape} does not match depth shape {depth.shape}")
        ok &= mask.astype(bool)
    return ok


def depth_to_points(
    depth: np.ndarray,
    K: np.ndarray,
    camera_to_world: np.ndarray,
    mask: np.ndarray | None = None,
    *,
    return_pixels: bool = False,
) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Back-project the valid pixels of a depth image to world points.

    Args:
        depth: (H, W) metric depth along the optical axis (m); non-finite or non-positive entries are skipped.
        K: (3, 3) intrinsics (`intrinsics_from_fov`).
        camera_to_world: (4, 4) camera pose, OpenCV axes (`look_at`).
        mask: optional (H, W) bool; only pixels where it is True are kept (e.g. ``frame.segmentation == label``).
        return_pixels: also return the pixel indices.

    Returns:
        (N, 3) float64 world points, in row-major pixel order (row by row from the top, left to right within a row,
        i.e. the order of ``np.nonzero``). With `return_pixels`, also (N, 2) int64 ``(row, col)`` indices. An image
        with no valid pixel gives (0, 3) (and (0, 2)).

    Example:
        >>> K = intrinsics_from_fov(2, 2, 90.0)
        >>> pts, pix = depth_to_points(np.array([[1.0, np.inf], [2.0, 0.0]]), K, np.eye(4), return_pixels=True)
        >>> pts.round(6).tolist(), pix.tolist()
        ([[-0.5, -0.5, 1.0], [-1.0, 1.0, 2.0]], [[0, 0], [1, 0]])
    """
    ok = valid_depth(depth, mask)
    fx, fy, cx, cy = _check_K(K)
    T = _check_pose(camera_to_world)
    rows, cols = np.nonzero(ok)
    z = np.asarray(depth, dtype=np.float64)[rows, cols]
    cam = np.stack([(cols - cx) / fx * z, (rows - cy) / fy * z, z], axis=1)
    points = cam @ T[:3, :3].T + T[:3, 3]
    if return_pixels:
        return points, np.stack([rows, cols], axis=1).astype(np.int64)
    return points


def depth_normals(
    depth: np.ndarray, K: np.ndarray, camera_to_world: np.ndarray, *, max_jump: float = 0.05
) -> np.ndarray:
    """(H, W, 3) unit surface normals in the world frame from a depth image, oriented toward the camera.

    Each valid pixel is back-projected; its normal is the cross product of the central differences of its right/left
    and down/up neighbours (a one-sided difference where only one neighbour of a pair is usable). A neighbour is usable
    if its depth is valid and differs from the pixel's depth by at most `max_jump` times the pixel's depth, so normals
    do not bridge depth discontinuities (silhouettes). The test is relative because a pixel's footprint grows with
    depth: at the default 0.05 and a focal length of ~110 px (128 px, 60 degrees), surfaces slanted up to ~80 degrees
    from the view direction keep their normals. Pixels without a usable neighbour in both directions, and invalid pixels, get (0, 0, 0): the result
    never contains NaN.

    Args:
        depth: (H, W) metric depth along the optical axis (m).
        K: (3, 3) intrinsics.
        camera_to_world: (4, 4) camera pose, OpenCV axes.
        max_jump: largest depth difference between neighbours treated as the same surface, relative to the depth.

    Returns:
        (H, W, 3) float64; rows of norm 1 where a normal was found (with ``n . (eye - p) >= 0``), zeros elsewhere.

    Example:
        >>> K = intrinsics_from_fov(8, 8, 60.0)
        >>> T = look_at((0.0, 0.0, 1.0), (0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0))
        >>> n = depth_normals(np.ones((8, 8)), K, T)
        >>> bool(np.allclose(n[..., 2], 1.0))
        True
    """
    ok = valid_depth(depth)
    fx, fy, cx, cy = _check_K(K)
    T = _check_pose(camera_to_world)
    if max_jump <= 0:
        raise ValueError(f"max_jump must be positive, got {max_jump!r}")
    H, W = ok.shape
    z = np.where(ok, np.asarray(depth, dtype=np.float64), 0.0)
    vv, uu = np.mgrid[0:H, 0:W]
    P = np.stack([(uu - cx) / fx * z, (vv - cy) / fy * z, z], axis=-1)  # camera frame, zeros where invalid

    def gradient(axis: int) -> tuple[np.ndarray, np.ndarray]:
        """Difference vector along `axis` (0: rows, 1: cols) and whether it exists, per pixel."""
        pad = [(0, 0), (0, 0)]
        pad[axis] = (1, 1)
        okp = np.pad(ok, pad, constant_values=False)
        zp = np.pad(z, pad)
        Pp = np.pad(P, [*pad, (0, 0)])
        sl = [slice(None), slice(None)]

        def shifted(k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            s = list(sl)
            s[axis] = slice(1 + k, 1 + k + (H, W)[axis])
            return okp[tuple(s)], zp[tuple(s)], Pp[tuple(s)]

        ok_n, z_n, P_n = shifted(1)
        ok_p, z_p, P_p = shifted(-1)
        use_n = ok & ok_n & (np.abs(z_n - z) <= max_jump * z)
        use_p = ok & ok_p & (np.abs(z_p - z) <= max_jump * z)
        fwd = np.where(use_n[..., None], P_n, P)
        bwd = np.where(use_p[..., None], P_p, P)
        return fwd - bwd, use_n | use_p

    du, has_u = gradient(1)
    dv, has_v = gradient(0)
    n = np.cross(du, dv)  # camera frame; u right x v down = into the scene for a fronto-parallel plane
    norm = np.linalg.norm(n, axis=-1)
    good = has_u & has_v & (norm > 1e-12)
    n = np.where(good[..., None], n / np.where(good, norm, 1.0)[..., None], 0.0)
    flip = np.einsum("hwi,hwi->hw", n, P) > 0  # toward the camera: n . (0 - p) >= 0
    n[flip] *= -1.0
    return n @ T[:3, :3].T


# -- checks --------------------------------------------------------------------------------------------------------
def _vec3(a: ArrayLike3, name: str) -> np.ndarray:
    v = np.asarray(a, dtype=np.float64)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be a finite (3,) vector, got {a!r}")
    return v


def _check_depth(depth: np.ndarray) -> np.ndarray:
    depth = np.asarray(depth)
    if depth.ndim != 2 or depth.shape[0] == 0 or depth.shape[1] == 0:
        raise ValueError(f"depth must be a non-empty (H, W) array, got shape {depth.shape}")
    if not np.issubdtype(depth.dtype, np.floating):
        depth = depth.astype(np.float64)
    return depth


def _check_K(K: np.ndarray) -> tuple[float, float, float, float]:
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3):
        raise ValueError(f"K must be (3, 3), got shape {K.shape}")
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    if not (np.isfinite([fx, fy, cx, cy]).all() and fx > 0 and fy > 0):
        raise ValueError(f"K must have finite, positive focal lengths, got fx={fx!r}, fy={fy!r}")
    if K[0, 1] != 0 or K[1, 0] != 0 or not np.allclose(K[2], [0.0, 0.0, 1.0]):
        raise ValueError(f"K must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] (no skew), got {K.tolist()}")
    return float(fx), float(fy), float(cx), float(cy)


def _check_pose(T: np.ndarray) -> np.ndarray:
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ValueError(f"camera_to_world must be a finite (4, 4) matrix, got shape {T.shape}")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise ValueError("camera_to_world[:3, :3] must be a rotation (orthonormal, det +1)")
    return T

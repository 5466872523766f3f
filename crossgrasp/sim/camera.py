"""A fixed depth camera in PyBullet: metric depth, segmentation labels and the camera's geometry (paper Table 4).

The paper's partial-observation experiments watch the scene with "a fixed depth camera, oblique upper view". This
module renders one such view with PyBullet's CPU (TINY) renderer, which works in DIRECT mode without a display or GPU,
and returns everything the geometry layer (`crossgrasp.geometry.depth`) needs to turn it into world points.

Conventions (shared with `crossgrasp.geometry.depth`): camera poses are camera-to-world in OpenCV axes (+z the optical
axis, +x image right, +y image down); depth is metric along the optical axis; ``frame.depth[v, u]`` has row 0 at the
top of the image. PyBullet speaks OpenGL instead (the camera looks down -z with +y up, matrices column-major, a
non-linear depth buffer); `view_matrix`, `projection_matrix` and `render_depth` do the conversions.

Example:
    >>> from crossgrasp.hands import load_hand
    >>> from crossgrasp.sim.world import GraspWorld
    >>> world = GraspWorld(load_hand("allegro"))
    >>> frame = render_depth(world.client, CameraConfig(), {world.table: 1, world.hand.body: 3})
    >>> frame.depth.shape, frame.segmentation.dtype.name, int(frame.segmentation.max())
    ((128, 128), 'int8', 1)
    >>> world.close()
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Mapping
from typing import Literal

import numpy as np

from crossgrasp.geometry.depth import intrinsics_from_fov, look_at
from crossgrasp.sim.bullet import BulletClient

__all__ = ["CameraConfig", "DepthFrame", "fix_init_hand_pose", "projection_matrix", "render_depth", "view_matrix"]

log = logging.getLogger(__name__)

# OpenCV camera axes (x right, y down, z forward) -> OpenGL camera axes (x right, y up, z backward)
_CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])
# The TINY renderer samples output pixel (v, u) at the pixel's lower-left corner in OpenGL terms, i.e. at image point
# (u - 0.5, v + 0.5) of the pixel-centre convention. Rendering with the principal point moved by this shift puts the
# samples back on the pixel centres (measured: table-plane back-projection error 1.6 mm -> 0.1 um at 128 x 128).
_TINY_SAMPLE_SHIFT = np.array([-0.5, 0.5])


@dataclasses.dataclass(frozen=True)
class CameraConfig:
    """A fixed pinhole depth camera.

    The default is an oblique upper view of the table origin, where `GraspWorld.set_object` puts the object: the eye is
    0.50 m from the target (0, 0, 0.05) at 50 degrees elevation, on the -y side of the table (azimuth -90 degrees).
    At 60 degrees vertical field of view the image spans ~0.58 m at the target's distance and one pixel covers
    ~4.5 mm at the object at 128 x 128; an object up to ~0.25 m across and the table around it are always in view.
    The hand usually is only partly: measured over the env's 0.20 m start poses of the allegro hand (elevations 20 to
    80 degrees, 8 azimuths), it always shows but is cut by the image border in most of them. Hands starting on the
    camera's side (azimuths 225 to 270 degrees at elevations >= 50) stand between the camera and the object and hide
    most of it (a 25 mm x 100 mm cylinder: 238 pixels alone, 9 behind the hand at the worst pose). That is the nature
    of a fixed camera; the observation takes the hand from its model, never from the camera (DESIGN.md).

    Render time with PyBullet's TINY renderer (CPU, one thread; `render_depth` with its conversions, median of 50),
    measured on this project's 2-core AMD EPYC development machine with the allegro hand (at a 0.20 m start pose),
    a smoke cylinder and the table in view: ~12.6 ms at 128 x 128 (~9 ms with the hand out of view), ~8 ms at
    64 x 64, ~27 ms at 256 x 256, ~90 ms at 512 x 512. There is a fixed cost per call for the scene's triangles
    (mostly the hand meshes) plus a cost per covered pixel; the numpy conversions take < 1 ms and back-projecting the
    object pixels ~0.3 ms.

    Attributes:
        width, height: image size (pixels).
        fov_y_deg: vertical field of view (degrees); pixels are square.
        near, far: clipping distances along the optical axis (m). Geometry beyond `far` (or nearer than `near`) is
            not seen. Depth resolution is best near `near`, so do not make it smaller than needed.
        eye: camera centre, world frame (m).
        target: the point the optical axis passes through, world frame (m).
        up: the world direction that appears up in the image; must not be parallel to ``target - eye``.
    """

    width: int = 128
    height: int = 128
    fov_y_deg: float = 60.0
    near: float = 0.05
    far: float = 2.0
    eye: tuple[float, float, float] = (0.0, -0.3214, 0.4330)  # 0.5 m at 50 deg elevation from the target
    target: tuple[float, float, float] = (0.0, 0.0, 0.05)
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)

    def __post_init__(self) -> None:
        if not 0.0 < self.near < self.far:
            raise ValueError(f"CameraConfig needs 0 < near < far, got near={self.near!r}, far={self.far!r}")
        self.intrinsics()  # validates width, height, fov
        self.camera_to_world()  # validates eye, target, up

    @classmethod
    def orbit(
        cls, *, distance: float = 0.5, elevation_deg: float = 50.0, azimuth_deg: float = -90.0, **kwargs: object
    ) -> CameraConfig:
        """A camera on a sphere around `target` (default (0, 0, 0.05)), looking at it.

        Args:
            distance: eye-to-target distance (m).
            elevation_deg: 0 is level with the target, 90 straight above (use another `up` there).
            azimuth_deg: angle of the eye around world z from +x (-90: on the -y side, the default camera).
            **kwargs: any other `CameraConfig` field.

        Example:
            >>> CameraConfig.orbit(elevation_deg=60.0, width=64, height=64).width
            64
        """
        target = np.asarray(kwargs.pop("target", cls.target), dtype=float)
        el, az = np.deg2rad(elevation_deg), np.deg2rad(azimuth_deg)
        eye = target + distance * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        return cls(eye=tuple(eye.tolist()), target=tuple(target.tolist()), **kwargs)  # type: ignore[arg-type]

    def intrinsics(self) -> np.ndarray:
        """(3, 3) pinhole intrinsics K (`crossgrasp.geometry.depth.intrinsics_from_fov`)."""
        return intrinsics_from_fov(self.width, self.height, self.fov_y_deg)

    def camera_to_world(self) -> np.ndarray:
        """(4, 4) camera pose, OpenCV axes (`crossgrasp.geometry.depth.look_at`)."""
        return look_at(self.eye, self.target, self.up)


@dataclasses.dataclass(frozen=True)
class DepthFrame:
    """One rendered depth image and the geometry to back-project it.

    Attributes:
        depth: (H, W) float32 metric depth along the optical axis (m); ``np.inf`` where nothing was hit (or beyond
            `far`). Row 0 is the top of the image.
        segmentation: (H, W) int8 label per pixel from the `labels` passed to `render_depth`; 0 for no hit and for
            bodies not in `labels`.
        body: (H, W) int32 PyBullet body id per pixel (-1 for no hit), for callers who need more than the labels.
        intrinsics: (3, 3) K.
        camera_to_world: (4, 4) camera pose, OpenCV axes.

    Example:
        >>> from crossgrasp.geometry.depth import depth_to_points
        >>> # points = depth_to_points(frame.depth, frame.intrinsics, frame.camera_to_world, frame.segmentation == 2)
    """

    depth: np.ndarray
    segmentation: np.ndarray
    body: np.ndarray
    intrinsics: np.ndarray
    camera_to_world: np.ndarray

    def mask(self, label: int) -> np.ndarray:
        """(H, W) bool: the pixels carrying `label`."""
        return self.segmentation == label


def view_matrix(camera_to_world: np.ndarray) -> list[float]:
    """PyBullet's `viewMatrix` (16 floats, column-major world-to-OpenGL-camera) for an OpenCV camera pose (4, 4)."""
    world_to_gl = _CV_TO_GL @ np.linalg.inv(np.asarray(camera_to_world, dtype=np.float64))
    return world_to_gl.flatten(order="F").tolist()


def projection_matrix(K: np.ndarray, width: int, height: int, near: float, far: float) -> list[float]:
    """PyBullet's `projectionMatrix` (16 floats, column-major OpenGL) that images pixel (v, u) exactly as K does.

    For the centred K of `intrinsics_from_fov` this equals ``computeProjectionMatrixFOV(fov, width / height, near,
    far)``; an off-centre principal point becomes an asymmetric frustum. Pixel centres are at integer (u, v); OpenGL's
    NDC y points up while image rows go down, hence the signs.
    """
    K = np.asarray(K, dtype=np.float64)
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    P = np.zeros((4, 4))
    P[0, 0] = 2.0 * fx / width
    P[0, 2] = 1.0 - 2.0 * (cx + 0.5) / width
    P[1, 1] = 2.0 * fy / height
    P[1, 2] = 2.0 * (cy + 0.5) / height - 1.0
    P[2, 2] = -(far + near) / (far - near)
    P[2, 3] = -2.0 * far * near / (far - near)
    P[3, 2] = -1.0
    return P.flatten(order="F").tolist()


def render_depth(client: BulletClient, config: CameraConfig, labels: Mapping[int, int] | None = None) -> DepthFrame:
    """Render the depth and segmentation images of `config`'s view with the TINY (CPU) renderer.

    Args:
        client: the world's BulletClient (DIRECT mode is fine).
        config: the camera.
        labels: body id -> label in [1, 127], e.g. ``{world.table: 1, world.object: 2, world.hand.body: 3}``. Pixels of
            other bodies, and pixels that hit nothing, are labelled 0.

    Returns:
        A `DepthFrame`. Segmentation is per body: PyBullet is asked for plain body ids (no link-index flag), so all
        links of the hand share the hand's label.

    PyBullet's depth buffer holds OpenGL's non-linear values ``d`` in [0, 1]; the metric depth along the axis is
    ``far * near / (far - (far - near) * d)``. Pixels whose segmentation is -1 (no body) become ``np.inf``.

    Example:
        >>> # frame = render_depth(world.client, CameraConfig(), {world.table: 1, world.object: 2})
    """
    labels = dict(labels or {})
    for body, label in labels.items():
        if not isinstance(body, int | np.integer) or isinstance(body, bool):
            raise ValueError(f"labels keys must be PyBullet body ids (int), got {body!r} (is the object loaded?)")
        if not 0 < int(label) <= 127:
            raise ValueError(f"label of body {body} must be in [1, 127] (int8, 0 = unlabelled), got {label!r}")
    W, H = config.width, config.height
    K, T = config.intrinsics(), config.camera_to_world()
    K_render = K.copy()
    K_render[:2, 2] += _TINY_SAMPLE_SHIFT  # so that the TINY renderer samples our pixel centres (module docstring)
    _, _, _, depth_buffer, seg = client.getCameraImage(
        W,
        H,
        viewMatrix=view_matrix(T),
        projectionMatrix=projection_matrix(K_render, W, H, config.near, config.far),
        renderer=client.ER_TINY_RENDERER,  # no flags: the mask holds plain body ids, not link indices
    )
    d = np.asarray(depth_buffer, dtype=np.float64).reshape(H, W)
    body = np.asarray(seg, dtype=np.int64).reshape(H, W)
    near, far = config.near, config.far
    depth = far * near / (far - (far - near) * d)
    hit = body >= 0
    depth = np.where(hit & (d < 1.0), depth, np.inf).astype(np.float32)
    segmentation = np.zeros((H, W), dtype=np.int8)
    for key, label in labels.items():
        segmentation[body == int(key)] = int(label)
    segmentation[~np.isfinite(depth)] = 0
    return DepthFrame(
        depth=depth,
        segmentation=segmentation,
        body=np.where(hit, body, -1).astype(np.int32),
        intrinsics=K,
        camera_to_world=T,
    )


def fix_init_hand_pose(
    config: CameraConfig,
    palm_centre: np.ndarray,
    *,
    palm: Literal["along", "facing"] = "along",
    offset: float = 0.15,
    forward: float = 0.0,
) -> np.ndarray:
    """(4, 4) world pose of the hand frame for the paper's "Fix Init" variant: beside the camera, palm along its axis.

    The paper (Table 4) starts the hand "beside the camera, palm parallel to its optical axis". The palm centre is put
    `offset` (m) to the camera's right (image +x) and `forward` (m) ahead of the eye along the optical axis, with the
    thumb (hand -y) toward the image's up, and one of two readings of "parallel":

    - ``"along"`` (default, the literal reading): the palm plane contains the optical axis direction: the fingers
      (hand +x) point along the optical axis, toward what the camera looks at, and the palm (hand +z) faces the
      optical axis sideways (to the camera's left).
    - ``"facing"``: the palm normal (hand +z) is parallel to the optical axis, so the palm faces what the camera
      sees (as the env's "palm facing the object" starts do); the fingers point to the camera's right.

    The hand frame is that of `crossgrasp.hands` (origin at the palm root, +x forward, +z palm normal, thumb on -y).
    At the defaults (palm centre 0.15 m right of the eye) the allegro hand is just out of the default camera's view in
    both readings, ~0.5 m from its target; with ``forward=0.05`` its fingers enter the image's right edge ("along").

    Args:
        config: the camera.
        palm_centre: (3,) the palm centre in the hand frame (`HandKinematics.palm_centre`).
        palm: which reading of the paper's words (above).
        offset: sideways distance of the palm centre from the optical axis (m).
        forward: distance of the palm centre ahead of the eye along the optical axis (m).

    Returns:
        T_hand (4, 4); the root link pose is ``T_hand @ kin.root_in_hand``, as in `GraspEnv._reset`.

    Example:
        >>> cam = CameraConfig()
        >>> T = fix_init_hand_pose(cam, np.zeros(3))
        >>> bool(np.allclose(T[:3, 0], cam.camera_to_world()[:3, 2]))  # fingers along the optical axis
        True
    """
    C = config.camera_to_world()
    right, down, axis = C[:3, 0], C[:3, 1], C[:3, 2]
    if palm == "along":
        x, y, z = axis, down, -right
    elif palm == "facing":
        x, y, z = right, down, axis
    else:
        raise ValueError(f"palm must be 'along' or 'facing', got {palm!r}")
    R = np.stack([x, y, z], axis=1)  # det +1 in both cases: x = y cross z
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = C[:3, 3] + offset * right + forward * axis - R @ np.asarray(palm_centre, dtype=np.float64)
    return T

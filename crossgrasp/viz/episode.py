"""Colour frames of a PyBullet scene and animated GIFs of episodes (TINY renderer: CPU, no display).

Example:
    >>> from crossgrasp.hands import load_hand
    >>> from crossgrasp.sim.world import GraspWorld
    >>> world = GraspWorld(load_hand("allegro"))
    >>> render_rgb(world.client, CameraConfig(width=32, height=24)).shape
    (24, 32, 3)
    >>> world.close()
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from crossgrasp.io import atomic_write_with
from crossgrasp.sim.camera import CameraConfig, projection_matrix, view_matrix

__all__ = ["CameraConfig", "caption", "ending", "episode_gif", "follow_object", "render_rgb", "save_gif", "save_png"]


def render_rgb(client, config: CameraConfig) -> np.ndarray:
    """(H, W, 3) uint8 colour image of the client's scene from the camera `config`."""
    w, h = config.width, config.height
    view = view_matrix(config.camera_to_world())
    proj = projection_matrix(config.intrinsics(), w, h, config.near, config.far)
    _, _, rgba, _, _ = client.getCameraImage(
        w, h, viewMatrix=view, projectionMatrix=proj, renderer=client.ER_TINY_RENDERER, lightDirection=[1, -1, 2],
        shadow=0,
    )  # fmt: skip
    return np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[..., :3].copy()


def follow_object(world, *, width: int = 320, height: int = 240) -> np.ndarray:
    """A frame of a `GraspWorld` from a camera that follows the object (episodes end with it 0.6 m up, in the hand)."""
    pos, _ = world.object_pose()
    cam = CameraConfig.orbit(
        distance=0.42, elevation_deg=32.0, azimuth_deg=-55.0, width=width, height=height,
        target=(float(pos[0]), float(pos[1]), float(pos[2]) + 0.03),
    )  # fmt: skip
    return render_rgb(world.client, cam)


def save_gif(frames: Sequence[np.ndarray], out: str | Path, *, fps: float = 20.0) -> Path:
    """Write (H, W, 3) uint8 frames as a looping GIF (atomically)."""
    if not len(frames):
        raise ValueError("save_gif: no frames")
    images = [Image.fromarray(np.asarray(f, dtype=np.uint8)) for f in frames]

    def save(path: str) -> None:
        images[0].save(
            path, format="GIF", save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0,
            optimize=True,
        )  # fmt: skip

    return atomic_write_with(out, save)


def caption(frame: np.ndarray, *lines: str) -> np.ndarray:
    """The frame with `lines` written in white on a dark band across its top (PIL's built-in font)."""
    img = Image.fromarray(np.asarray(frame, dtype=np.uint8))
    draw = ImageDraw.Draw(img)
    draw.rectangle((0, 0, img.width, 12 * len(lines) + 4), fill=(25, 25, 25))
    for i, line in enumerate(lines):
        draw.text((4, 2 + 12 * i), line, fill=(255, 255, 255))
    return np.asarray(img)


def ending(record: dict) -> str:
    """How an episode ended, for a GIF's last caption, from a record with ``steps``, ``success``, ``stopped``, ``q1``:
    e.g. "stop at step 87: lifted, Q1 0.335"."""
    if record["success"]:
        return f"stop at step {record['steps']}: lifted, Q1 {record['q1']:.3f}"
    return f"step {record['steps']}: " + ("stopped, dropped" if record["stopped"] else "no stop")


def episode_gif(
    frames: Sequence[np.ndarray],
    out: str | Path,
    *,
    title: str,
    ending: str,
    every: int = 2,
    hold: int = 10,
    fps: float = 15.0,
) -> Path:
    """An episode's frames (one per env step) as a GIF with a caption on every frame: `title` (e.g. the hand and
    the object) and the step, then, on the last frame held `hold` frames, `ending` (the stop, success, Q1)."""
    if not len(frames):
        raise ValueError("episode_gif: no frames")
    n = len(frames)
    shown = [caption(frames[i], title, f"step {i + 1} of {n}") for i in range(0, n, max(1, every))]
    shown += [caption(frames[-1], title, ending)] * max(1, hold)
    return save_gif(shown, out, fps=fps)


def save_png(frame: np.ndarray, out: str | Path) -> Path:
    """Write one (H, W, 3) uint8 frame as a PNG (atomically)."""
    return atomic_write_with(
        out, lambda path: Image.fromarray(np.asarray(frame, dtype=np.uint8)).save(path, format="PNG")
    )

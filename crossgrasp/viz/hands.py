"""Pictures of hands: one hand in its rest pose with its key points, and the gallery of several hands.

Rendered with matplotlib (Agg) from `HandKinematics` surface points in the hand frame, coloured by component (palm, then
each finger), key points marked (p_0 black, middle phalanges as circles, fingertips as stars).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import torch

from crossgrasp.hands.kinematics import HandKinematics
from crossgrasp.hands.spec import HandSpec
from crossgrasp.io import atomic_write_with

__all__ = ["draw_hand", "render_gallery", "render_hand", "render_shipped_gallery", "save_figure"]

COMPONENT_COLOURS = ["#9e9e9e", "#e41a1c", "#377eb8", "#4daf4a", "#984ea3", "#ff7f00", "#a65628", "#f781bf"]


def save_figure(fig, out: str | Path, dpi: int = 110) -> Path:
    """Write a figure as a PNG atomically (`crossgrasp.io.atomic_write_with`), so a half-written PNG is never left
    behind; the figure is closed."""
    try:
        return atomic_write_with(out, lambda tmp: fig.savefig(tmp, format="png", dpi=dpi, bbox_inches="tight"))
    finally:
        plt.close(fig)


def draw_hand(
    ax, spec: HandSpec, q: np.ndarray | None = None, *, num_points: int = 4000, title: str | None = None
) -> None:
    """Draw one hand on a 3-D axis, in the hand frame (x forward, z palm normal)."""
    kin = HandKinematics(spec, num_surface_points=num_points)
    q_t = kin.rest_pose() if q is None else torch.as_tensor(q, dtype=kin.lower.dtype)
    with torch.no_grad():
        T = kin.link_poses(q_t.unsqueeze(0))
        pts = kin.surface_points(None, link_poses=T)[0].numpy()
        kp = kin.key_points(None, link_poses=T)[0].numpy()
    comp = kin.surface_component.numpy()
    colours = [COMPONENT_COLOURS[c % len(COMPONENT_COLOURS)] for c in comp]
    ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], s=0.6, c=colours, alpha=0.35, depthshade=False)
    ax.scatter(*kp[0], s=60, c="black", marker="o", label="p_0")
    ax.scatter(kp[1::2, 0], kp[1::2, 1], kp[1::2, 2], s=40, marker="o", edgecolors="black", facecolors="none")
    ax.scatter(kp[2::2, 0], kp[2::2, 1], kp[2::2, 2], s=80, c="gold", marker="*", edgecolors="black", linewidths=0.5)
    c = kin.palm_centre.numpy()
    ax.scatter(*c, s=50, c="cyan", marker="x")
    ax.quiver(0, 0, 0, 0.05, 0, 0, color="red", linewidth=1.5)
    ax.quiver(0, 0, 0, 0, 0, 0.05, color="blue", linewidth=1.5)
    lo, hi = pts.min(0), pts.max(0)
    mid, half = (lo + hi) / 2, (hi - lo).max() / 2
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_zlim(mid[2] - half, mid[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=55, azim=-120)
    ax.set_title(title or f"{spec.name}: K={spec.num_fingers}, DOF={spec.dof}", fontsize=10)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_zticks([])


def render_hand(spec: HandSpec, out: str | Path, q: np.ndarray | None = None, *, flexed: bool = False) -> Path:
    """PNG of one hand (rest pose unless `q`), key points marked; with `flexed`, the flexed pose
    (`HandKinematics.flexed_pose`) beside it, so that the fingers can be seen to close toward the palm normal."""
    fig = plt.figure(figsize=(10 if flexed else 5, 5))
    head = f"{spec.name}: K={spec.num_fingers}, DOF={spec.dof}"
    draw_hand(
        fig.add_subplot(1, 2 if flexed else 1, 1, projection="3d"), spec, q, title=f"{head}, rest" if flexed else None
    )
    if flexed:
        pose = HandKinematics(spec, num_surface_points=10).flexed_pose().numpy()
        draw_hand(fig.add_subplot(1, 2, 2, projection="3d"), spec, pose, title=f"{head}, flexed (closing)")
    legend = "o middle phalanx  * fingertip  x palm centre  red: forward  blue: palm normal"
    fig.text(0.02, 0.02, legend + ("  (the fingers must close toward blue)" if flexed else ""), fontsize=7)
    return save_figure(fig, out)


def render_gallery(specs: Sequence[HandSpec], out: str | Path) -> Path:
    """One PNG with every hand side by side, in its rest pose."""
    n = len(specs)
    cols = min(n, 5)
    rows = (n + cols - 1) // cols
    fig = plt.figure(figsize=(3.6 * cols, 3.8 * rows))
    for i, spec in enumerate(specs):
        draw_hand(fig.add_subplot(rows, cols, i + 1, projection="3d"), spec, num_points=3000)
    fig.suptitle("crossgrasp hands (rest pose, hand frame; o middle phalanx, * fingertip, x palm centre)", fontsize=11)
    return save_figure(fig, out)


def render_shipped_gallery(out: str | Path) -> Path:
    """`render_gallery` of every shipped hand (`crossgrasp.hands.list_hands`)."""
    from crossgrasp.hands.registry import list_hands, load_hand

    return render_gallery([load_hand(n) for n in list_hands()], out)

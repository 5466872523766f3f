"""A picture of the IBS: a hand, an object on the table, and the IBS between them coloured by hand component.

`render_ibs` draws a given scene; `ibs_picture` poses a hand (by name) before an object of a set (by name) and draws
that (`crossgrasp ibs show`).

Example:
    >>> from crossgrasp.objects import load_object_set
    >>> from crossgrasp.envs.static_scene import make_static_scene
    >>> scene = make_static_scene("allegro", load_object_set("smoke").get("box_40x60x80mm"), distance=0.09, hand_points=3000)
    >>> path = render_ibs(scene, "/tmp/ibs_example.png")
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from crossgrasp.envs.static_scene import StaticScene, make_static_scene
from crossgrasp.geometry.ibs import IBS, IBSConfig, IBSSampler
from crossgrasp.viz.hands import COMPONENT_COLOURS, save_figure

__all__ = ["ibs_picture", "render_ibs"]


def render_ibs(
    scene: StaticScene, out: str | Path, *, ibs: IBS | None = None, config: IBSConfig | None = None, views=None
) -> Path:
    """Write a PNG (two views) of the hand, the object's points, the table near it and the IBS coloured by component.

    Args:
        scene: the configuration (`crossgrasp.envs.static_scene.make_static_scene`).
        ibs: a sampled IBS of that scene; sampled here with `config` (the paper's defaults) when None.
        views: (elevation, azimuth) pairs in degrees for the panels.
    """
    if ibs is None:
        ibs = IBSSampler(config).sample(
            scene.palm_centre, scene.hand_points, scene.scene_points,
            hand_normals=scene.hand_normals, scene_normals=scene.scene_normals,
        )  # fmt: skip
    views = views or [(25, -60), (10, 30)]
    comp = scene.kin.surface_component.numpy()
    names = ["palm"] + [f.name for f in scene.kin.spec.fingers]
    centre = scene.palm_centre
    obj = scene.scene_points[scene.scene_is_object]
    table = scene.scene_points[~scene.scene_is_object]
    table = table[np.linalg.norm(table[:, :2] - centre[:2], axis=1) < 0.15]
    uniq, first = np.unique(ibs.points, axis=0, return_index=True)
    pts, ibs_comp = uniq, comp[ibs.hand_index[first]]
    fig = plt.figure(figsize=(6 * len(views), 6))
    lo = np.minimum(scene.hand_points.min(0), obj.min(0)) - 0.02
    hi = np.maximum(scene.hand_points.max(0), obj.max(0)) + 0.02
    mid, half = (lo + hi) / 2, (hi - lo).max() / 2
    for i, (elev, azim) in enumerate(views):
        ax = fig.add_subplot(1, len(views), i + 1, projection="3d")
        ax.scatter(*table.T, s=0.5, c="#c8b89a", alpha=0.3, depthshade=False)
        ax.scatter(*obj.T, s=1.0, c="#8d6e63", alpha=0.5, depthshade=False, label="object")
        hp = scene.hand_points[:: max(1, len(scene.hand_points) // 4000)]
        ax.scatter(*hp.T, s=0.4, c="#000000", alpha=0.12, depthshade=False, label="hand")
        for k in range(scene.kin.spec.num_components):
            sel = ibs_comp == k
            if sel.any():
                colour = COMPONENT_COLOURS[k % len(COMPONENT_COLOURS)]
                ax.scatter(*pts[sel].T, s=3, c=colour, alpha=0.8, depthshade=False, label=f"IBS -> {names[k]}")
        ax.set_xlim(mid[0] - half, mid[0] + half)
        ax.set_ylim(mid[1] - half, mid[1] + half)
        ax.set_zlim(max(-0.01, mid[2] - half), mid[2] + half)
        ax.view_init(elev=elev, azim=azim)
        ax.set_box_aspect((1, 1, 1))
        ax.set_axis_off()
        if i == 0:
            ax.legend(loc="upper left", fontsize=8, markerscale=4)
    fig.suptitle(
        f"{scene.kin.spec.name} + {scene.asset.name}: {ibs.count} IBS points (resampled to {len(ibs.points)}), "
        "coloured by the nearest hand component",
        fontsize=10,
    )
    return save_figure(fig, out)


def ibs_picture(
    hand: str,
    object_name: str,
    out: str | Path,
    *,
    objects: str = "ycb",
    distance: float = 0.08,
    elevation: float = 40.0,
    azimuth: float = 20.0,
) -> Path:
    """`render_ibs` of `hand` (a name or a YAML path) posed with its palm centre `distance` (m) from the centre of
    `object_name` of the set `objects`, palm facing it from `elevation` and `azimuth` (degrees).

    Raises:
        ValueError: an unknown hand, object set or object (the message lists valid names), or `distance` <= 0.
    """
    from crossgrasp.objects import load_object_set

    if not distance > 0:
        raise ValueError(f"distance must be > 0 (m), got {distance}")
    asset = load_object_set(objects).get(object_name)
    scene = make_static_scene(hand, asset, distance=distance, elevation_deg=elevation, azimuth_deg=azimuth)
    return render_ibs(scene, out)

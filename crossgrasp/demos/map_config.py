"""Key point mapping's settings (the ``map`` section of a synth recipe) and the finger correspondence.

See `crossgrasp.demos.mapping` for the method.
"""

from __future__ import annotations

import dataclasses

from crossgrasp.config import setting
from crossgrasp.hands import HandSpec

__all__ = ["START_KINDS", "MapConfig", "finger_pairs"]

#: the deterministic starts, in the order `MapConfig.starts` takes them (then "jitter")
START_KINDS = ("match_fit", "rest_fit", "match_frame", "closed_fit", "jitter")


@dataclasses.dataclass(frozen=True)
class MapConfig:
    """Key point mapping settings (lengths in metres, angles in radians); the ``map`` section of a synth recipe.

    Attributes:
        source: the hand whose grasps are mapped.
        source_root: the grasp store holding them (None: the run's own store root, e.g. data/grasps).
        source_joints: map the source's grasp joints ("q", before the lift test closes the hand) or its closed ones.
        fingers: the source finger per target finger, in the target's order (None: the first K of the source's).
        starts: IK starts per source grasp (see the module docstring).
        jitter_translation, jitter_rotation: the spread of the jittered starts (m, rad; per axis, normal).
        fit_iterations: Levenberg-Marquardt iterations on the key points alone (the first phase).
        steps: Adam steps on the whole energy (the second phase).
        lr_translation, lr_rotation, lr_joints: initial learning rates of the base translation (m), its rotation
            (rad) and the joints' unconstrained parameters (decayed linearly to a tenth).
        w_key: weight of the key point term (per m^2: 1 cm off at weight 1 costs w_key 1e-4).
        w_root, w_middle, w_tip: relative weights of the palm root, the middle phalanges and the fingertips.
        w_pen, w_table, w_self: penetration, table and self-collision weights (as in synthesis).
        w_close: the closing bias (per joint range travelled toward closed).
        w_contact: synthesis's contact term (per finger, the distance of its nearest contact candidate to the
            surface, m; 0: off).
        self_every: the self-collision term is evaluated every this many steps.
        dedupe: a candidate whose key points all lie within this of an earlier candidate of the same source grasp is
            not validated again (starts that converged to the same solution; 0: off).
    """

    source: str = "shadow"
    source_root: str | None = None
    source_joints: str = setting("q_closed", choices=("q", "q_closed"))
    fingers: tuple[str, ...] | None = None
    starts: int = setting(4, ge=1)
    jitter_translation: float = setting(0.01, ge=0)
    jitter_rotation: float = setting(0.15, ge=0)
    fit_iterations: int = setting(30, ge=0)
    steps: int = setting(100, ge=0)
    lr_translation: float = setting(0.002, gt=0)
    lr_rotation: float = setting(0.02, gt=0)
    lr_joints: float = setting(0.08, gt=0)
    w_key: float = setting(1e4, gt=0)
    w_root: float = setting(1.0, ge=0)
    w_middle: float = setting(1.0, ge=0)
    w_tip: float = setting(2.0, ge=0)
    w_pen: float = setting(300.0, ge=0)
    w_table: float = setting(3000.0, ge=0)
    w_self: float = setting(1000.0, ge=0)
    w_close: float = setting(0.5, ge=0)
    w_contact: float = setting(0.0, ge=0)
    self_every: int = setting(2, ge=1)
    dedupe: float = setting(0.005, ge=0)

    def __post_init__(self) -> None:
        for name in ("starts", "self_every"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"MapConfig.{name} must be >= 1, got {getattr(self, name)}")
        if self.fingers is not None and len(self.fingers) == 0:
            raise ValueError("MapConfig.fingers: give the source finger of every target finger, or null")
        if self.w_root + self.w_middle + self.w_tip <= 0:
            raise ValueError("MapConfig.w_root + w_middle + w_tip must be > 0 (the key point term needs a weight)")


def finger_pairs(source: HandSpec, target: HandSpec, fingers: tuple[str, ...] | None = None) -> tuple[int, ...]:
    """The source finger index for each target finger (target order, thumb first).

    Raises:
        ValueError: `fingers` of the wrong length or naming no finger of the source (the message lists them), or a
            target with more fingers than the source and no `fingers`.
    """
    names = [f.name for f in source.fingers]
    K = target.num_fingers
    if fingers is None:
        if len(names) < K:
            raise ValueError(
                f"{target.name} has {K} fingers, {source.name} only {len(names)}: name the source finger of each "
                f"target finger in map.fingers (of {', '.join(names)})"
            )
        return tuple(range(K))
    if len(fingers) != K:
        raise ValueError(
            f"map.fingers: {target.name} has {K} fingers ({', '.join(f.name for f in target.fingers)}), "
            f"got {len(fingers)} source fingers {list(fingers)}"
        )
    bad = [f for f in fingers if f not in names]
    if bad:
        raise ValueError(f"map.fingers: {bad} are not fingers of {source.name}; valid: {', '.join(names)}")
    return tuple(names.index(f) for f in fingers)

"""The IBS's settings (`IBSConfig`) and a sampled IBS (`IBS`): plain data, numpy only."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = ["BACKENDS", "IBS", "IBSConfig"]

BACKENDS = ("numba", "pykdtree")


@dataclasses.dataclass(frozen=True)
class IBSConfig:
    """IBS sampling parameters (defaults: the paper's, in metres).

    Attributes:
        radius: the sampling sphere around the palm centre (m).
        v: half-cells per side: the grid has 2v + 1 cells per axis, spacing radius / v.
        threshold: a cell centre is a candidate when |d_hand - d_scene| <= threshold x spacing.
        num_points: the output is resampled to this many points.
        refine_steps: closed-form steps toward the bisector (the paper: one; 0 keeps the cell centres).
        max_inside_depth: candidates deeper than this x spacing inside the scene or the hand are dropped (needs normals).
        coarsest_stride: stride (in cells, a power of 2) of the first grid evaluated; 0 picks the largest <= v / 2.
        prune_eps: "pykdtree" backend: cells at strides >= 4 are pruned with (1 + prune_eps)-approximate nearest
            neighbours (interval bounds keep the pruning exact); the candidates are always decided with exact
            distances. 0 makes every query exact.
        prune_slack: "numba" backend: cells at strides >= 2 are pruned with nearest neighbours at most prune_slack x
            spacing too far (interval bounds keep the pruning exact); the candidates are decided with exact distances.
        backend: "numba" (compiled hint-seeded BVH queries, `crossgrasp.geometry.ibs_kernels`; the default) or
            "pykdtree" (the reference path: pykdtree queries and numpy). Both give the same candidate set.
    """

    radius: float = 0.18
    v: int = 20
    threshold: float = 1.0
    num_points: int = 4096
    refine_steps: int = 1
    max_inside_depth: float = 1.0
    coarsest_stride: int = 0
    prune_eps: float = 0.5
    prune_slack: float = 0.25
    backend: str = "numba"

    def __post_init__(self) -> None:
        problems = []
        if not (self.radius > 0 and math.isfinite(self.radius)):
            problems.append(f"radius must be a positive finite length in metres, got {self.radius!r}")
        if self.v < 1:
            problems.append(f"v must be >= 1 half-cells per side, got {self.v!r}")
        if not self.threshold > 0:
            problems.append(f"threshold must be > 0 (in cells), got {self.threshold!r}")
        if self.num_points < 1:
            problems.append(f"num_points must be >= 1, got {self.num_points!r}")
        if self.refine_steps < 0:
            problems.append(f"refine_steps must be >= 0, got {self.refine_steps!r}")
        if not self.prune_eps >= 0:
            problems.append(f"prune_eps must be >= 0, got {self.prune_eps!r}")
        if not (self.prune_slack >= 0 and math.isfinite(self.prune_slack)):
            problems.append(f"prune_slack must be a finite number >= 0 (in cells), got {self.prune_slack!r}")
        if self.backend not in BACKENDS:
            problems.append(f"backend must be one of {BACKENDS}, got {self.backend!r}")
        if self.coarsest_stride < 0 or (self.coarsest_stride & (self.coarsest_stride - 1)):
            problems.append(f"coarsest_stride must be 0 (automatic) or a power of 2, got {self.coarsest_stride!r}")
        if problems:
            raise ValueError("invalid IBSConfig: " + "; ".join(problems))

    @property
    def spacing(self) -> float:
        """Cell spacing h (m)."""
        return self.radius / self.v

    @property
    def stride(self) -> int:
        """The coarsest stride actually used."""
        if self.coarsest_stride:
            return self.coarsest_stride
        s = 1
        while s * 2 <= self.v / 2:
            s *= 2
        return s


@dataclasses.dataclass
class IBS:
    """A sampled IBS (all arrays have `num_points` rows; rows are meaningless when `valid` is False).

    Attributes:
        points: (n, 3) positions.
        d_hand, d_scene: (n,) distances to the nearest hand and scene point.
        hand_index, scene_index: (n,) indices of those nearest points in the input clouds.
        u_hand, u_scene: (n, 3) unit vectors from each point toward its nearest hand / scene point.
        count: distinct IBS points found before resampling (0 when there is none).
        evaluated: cell centres whose distances were computed (the cost measure of the narrow band).
        valid: False when no IBS point exists in the sphere (the hand far from everything, or an empty cloud): every
            array is then zero-filled, which is the documented padding.
    """

    points: np.ndarray
    d_hand: np.ndarray
    d_scene: np.ndarray
    hand_index: np.ndarray
    scene_index: np.ndarray
    u_hand: np.ndarray
    u_scene: np.ndarray
    count: int
    evaluated: int
    valid: bool

    @classmethod
    def empty(cls, n: int, evaluated: int = 0) -> IBS:
        z3, z1 = np.zeros((n, 3)), np.zeros(n)
        zi = np.zeros(n, dtype=np.int64)
        return cls(z3, z1, z1.copy(), zi, zi.copy(), z3.copy(), z3.copy(), 0, evaluated, False)

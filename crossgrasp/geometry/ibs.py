"""The sampled Interaction Bisector Surface (IBS) between a hand and a scene, from two point clouds, in numpy.

The IBS is the set of points equally far from the hand and from the scene (object + table). The paper samples it inside
a sphere of radius 0.18 m around the palm centre: the sphere's bounding box is cut into cells (v = 20 half-cells each
side of the centre, 41^3 cell centres, 9 mm apart), a cell centre x belongs to the IBS when |d_hand(x) - d_scene(x)| is
below a threshold, cells far from the bisector are never evaluated, the kept points are moved onto the exact bisector
of their two nearest sites, and the set is resampled to n = 4096 points (docs/PAPER_FACTS.md section 2).

How "far cells are never evaluated" is done here (our design; the predecessor grew a region from a seed)
    f(x) = d_hand(x) - d_scene(x) is 2-Lipschitz, because the distance to any point set is 1-Lipschitz. A coarse grid
    (stride S cells) is evaluated first; a coarse point p can have a fine cell x with |f(x)| <= tau within its cube
    (half-width S/2 cells, so |x - p| <= sqrt(3) S h / 2) only if |f(p)| <= tau + sqrt(3) S h. Points failing that
    bound are dropped with their whole cube, the others are split into their 27 children at stride S/2, down to stride
    1. The result is *exactly* the candidate set of the dense grid (tested against `ibs_dense_reference`), found with
    a small fraction of the distance queries, and unlike region growing it cannot miss a part of the IBS that is not
    connected to a seed (e.g. between the table and the back of the hand).

Inside points
    Distances to point clouds are unsigned, so the medial axis of a thick object (points deep inside it, equally far
    from two of its faces and from the hand) could pass the test. With normals given, a candidate deeper than
    `max_inside_depth` inside the scene (or the hand) is dropped: (x - b) . n_b < 0 for its nearest scene point b
    marks "inside". Shallow inside points are kept on purpose: they are the bisector of a finger that penetrates the
    object, and the reward's collision test needs them.

Refinement (closed form)
    For a candidate x with nearest hand site a and scene site b (distances d_a, d_b), moving x by t toward the farther
    site, t = (d_far^2 - d_near^2) / (2 (d_far - d_near cos theta)), theta the angle between the two unit vectors,
    puts it on the bisector plane of a and b; the nearest sites are then queried again (`refine_steps` times).

Backends (`IBSConfig.backend`)
    "numba" (default): the narrow band, the refinement and the queries run compiled (`crossgrasp.geometry.ibs_kernels`):
    bounding-volume hierarchies searched from a site known to be near (the parent cell's), slack-approximate queries
    at strides >= 2 (interval bounds keep the pruning exact), exact ones at stride 1, and after a refinement step only
    the nearer cloud is searched again (the farther one's site provably stays a nearest one). The hand tree's topology
    is kept across frames and its boxes refit. "pykdtree": the same algorithm in numpy over pykdtree queries, kept as
    the reference. Both give the same candidate set and, barring ties between sites, the same record.

Shapes: every point array is (N, 3) in one common frame (the world frame in crossgrasp).

Example:
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> hand = rng.normal(size=(2000, 3)) * 0.01 + [0.0, 0.0, 0.06]  # a blob 6 cm above
    >>> g = np.linspace(-0.2, 0.2, 50)
    >>> table = np.stack(np.meshgrid(g, g, [0.0], indexing="ij"), -1).reshape(-1, 3)
    >>> ibs = IBSSampler(IBSConfig(num_points=512)).sample(np.array([0.0, 0.0, 0.06]), hand, table)
    >>> ibs.points.shape, bool(ibs.valid)
    ((512, 3), True)
"""

from __future__ import annotations

import math

import numpy as np
from pykdtree.kdtree import KDTree

from crossgrasp.geometry.ibs_types import BACKENDS, IBS, IBSConfig

__all__ = [
    "BACKENDS",
    "IBS",
    "IBSConfig",
    "IBSSampler",
    "ibs_contacts",
    "ibs_dense_reference",
    "ibs_feature_dim",
    "ibs_features",
]

_OFFSETS = np.stack(np.meshgrid([-1, 0, 1], [-1, 0, 1], [-1, 0, 1], indexing="ij"), -1).reshape(-1, 3)


def _check_cloud(name: str, pts: np.ndarray | None, normals: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None]:
    pts = np.asarray(pts, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"{name} must be an (N, 3) array of points, got shape {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ValueError(f"{name} has non-finite coordinates ({int((~np.isfinite(pts)).any(1).sum())} points)")
    if normals is not None:
        normals = np.asarray(normals, dtype=np.float64)
        if normals.shape != pts.shape:
            raise ValueError(f"{name} normals must have the points' shape {pts.shape}, got {normals.shape}")
    return pts, normals


class _Cloud:
    """A point cloud with its KD-tree (built on the first query) and optional unit normals."""

    def __init__(self, pts: np.ndarray, normals: np.ndarray | None) -> None:
        self.pts, self.normals = pts, normals
        self._tree: KDTree | None = None
        self.bvh = None  # the numba backend's tree (crossgrasp.geometry.ibs_kernels), built by IBSSampler

    @property
    def tree(self) -> KDTree:
        if self._tree is None:
            self._tree = KDTree(self.pts)
        return self._tree

    def query(self, x: np.ndarray, eps: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        if len(x) == 0:
            return np.zeros(0), np.zeros(0, dtype=np.int64)
        d, i = self.tree.query(x, k=1, eps=eps)
        return d.astype(np.float64), i.astype(np.int64)

    def depth_inside(self, x: np.ndarray, idx: np.ndarray, d: np.ndarray) -> np.ndarray:
        """(M,) how deep x lies inside the surface (0 when outside, or when there are no normals)."""
        if self.normals is None:
            return np.zeros(len(x))
        side = np.einsum("ij,ij->i", x - self.pts[idx], self.normals[idx])
        return np.where(side < 0, d, 0.0)


class IBSSampler:
    """Samples the IBS of a hand and a scene; keeps the scene's search structure while the scene cloud is unchanged.

    With the "numba" backend it also keeps the hand tree's topology while the hand cloud has the same number of points
    (a posed hand: the same surface samples, moved) and refits its boxes to each new cloud, which keeps every query
    exact; the tree is built anew when the refit leaves are `rebuild_ratio` times as spread as freshly built ones.

    Args:
        config: sampling parameters.
        seed: seeds the resampling to `num_points`.
        rebuild_ratio: see above (> 1).
    """

    def __init__(self, config: IBSConfig | None = None, *, seed: int = 0, rebuild_ratio: float = 1.5) -> None:
        if not rebuild_ratio > 1:
            raise ValueError(f"rebuild_ratio must be > 1, got {rebuild_ratio!r}")
        self.config = config or IBSConfig()
        self.rng = np.random.default_rng(seed)
        self.rebuild_ratio = rebuild_ratio
        self._scene: _Cloud | None = None
        self._hand_tree = None  # numba backend: (tree, leaf extent when built)
        self._work: np.ndarray | None = None
        self.hand_tree_builds = 0  # how often the hand tree was built (not refit), for tests and benchmarks

    def _scene_cloud(self, pts: np.ndarray, normals: np.ndarray | None) -> _Cloud:
        s = self._scene
        same = (
            s is not None
            and s.pts.shape == pts.shape
            and np.array_equal(s.pts, pts)
            and ((normals is None and s.normals is None) or (normals is not None and s.normals is not None))
            and (normals is None or np.array_equal(s.normals, normals))
        )
        if not same:
            self._scene = _Cloud(pts, normals)
        return self._scene

    def sample(
        self,
        centre: np.ndarray,
        hand_points: np.ndarray,
        scene_points: np.ndarray,
        *,
        hand_normals: np.ndarray | None = None,
        scene_normals: np.ndarray | None = None,
    ) -> IBS:
        """The IBS inside the sphere around `centre` (3,), resampled to `config.num_points` rows."""
        cfg = self.config
        hand_points, hand_normals = _check_cloud("hand_points", hand_points, hand_normals)
        scene_points, scene_normals = _check_cloud("scene_points", scene_points, scene_normals)
        centre = np.asarray(centre, dtype=np.float64).reshape(3)
        if not np.all(np.isfinite(centre)):
            raise ValueError(f"centre must be a finite 3-vector, got {centre}")
        if len(hand_points) == 0 or len(scene_points) == 0:
            return IBS.empty(cfg.num_points)
        hand = _Cloud(hand_points, hand_normals)
        scene = self._scene_cloud(scene_points, scene_normals)
        if cfg.backend == "numba":
            return self._sample_numba(centre, hand, scene)
        cand, evaluated = _narrow_band(centre, hand, scene, cfg)
        cand = _drop_inside(cand, hand, scene, cfg)
        if cand is None:
            return IBS.empty(cfg.num_points, evaluated)
        x, dh, ih, ds, is_ = cand
        for _ in range(cfg.refine_steps):
            x = _bisector_step(x, hand.pts[ih], dh, scene.pts[is_], ds)
            dh, ih = hand.query(x)
            ds, is_ = scene.query(x)
        return _resample(x, dh, ih, ds, is_, hand, scene, cfg, self.rng, evaluated)

    def _hand_bvh(self, pts: np.ndarray):
        from crossgrasp.geometry import ibs_kernels as kern

        if self._hand_tree is not None and self._hand_tree[0][0].shape == pts.shape:
            tree = kern.refit_tree(self._hand_tree[0], pts)
            if kern.leaf_extent(tree) <= self.rebuild_ratio * self._hand_tree[1]:
                return tree
        tree = kern.build_tree(pts)
        self._hand_tree = (tree, kern.leaf_extent(tree))
        self.hand_tree_builds += 1
        return tree

    def _sample_numba(self, centre: np.ndarray, hand: _Cloud, scene: _Cloud) -> IBS:
        from crossgrasp.geometry import ibs_kernels as kern

        cfg, h = self.config, self.config.spacing
        if scene.bvh is None:
            scene.bvh = kern.build_tree(scene.pts)
        H, S = self._hand_bvh(hand.pts), scene.bvh
        top = math.ceil(cfg.v / cfg.stride) * cfg.stride
        if self._work is None or len(self._work) != (2 * top + 1) ** 3:
            self._work = np.zeros((2 * top + 1) ** 3, dtype=np.int32)
        tau = cfg.threshold * h
        cells, dh, ih, ds, is_, evaluated, _ = kern.narrow_band(
            centre, h, cfg.v, tau, cfg.stride, H, S, self._work, cfg.prune_slack * h
        )
        x = centre + cells * h
        ih_orig, is_orig = H[1][ih], S[1][is_]
        limit = cfg.max_inside_depth * h
        keep = (scene.depth_inside(x, is_orig, ds) <= limit) & (hand.depth_inside(x, ih_orig, dh) <= limit)
        if not keep.any():
            return IBS.empty(cfg.num_points, evaluated)
        x, dh, ih, ds, is_ = kern.refine(H, S, x[keep], dh[keep], ih[keep], ds[keep], is_[keep], cfg.refine_steps)
        return _resample(x, dh, H[1][ih], ds, S[1][is_], hand, scene, cfg, self.rng, evaluated)


def _evaluate(centre, idx, h, hand: _Cloud, scene: _Cloud, eps: float = 0.0):
    x = centre + idx * h
    dh, ih = hand.query(x, eps)
    ds, is_ = scene.query(x, eps)
    return x, dh, ih, ds, is_


def _may_be_within(dh: np.ndarray, ds: np.ndarray, eps: float, bound: float) -> np.ndarray:
    """Whether |d_hand - d_scene| <= bound is possible given (1 + eps)-approximate distances (d <= d_approx <= (1+eps) d)."""
    lo = dh / (1 + eps) - ds  # smallest possible f
    hi = dh - ds / (1 + eps)  # largest possible f
    return (lo <= bound) & (hi >= -bound)


def _narrow_band(centre: np.ndarray, hand: _Cloud, scene: _Cloud, cfg: IBSConfig):
    """The candidates (cell centres with |f| <= tau inside the sphere) with their exact queries, and the cells evaluated.

    Returns ((x, d_hand, hand_index, d_scene, scene_index) or None, evaluated).

    A stride-S lattice point p stands for every finest cell that can descend from it, |x - p|_inf <= S - 1, so it
    is kept when |f(p)| <= tau + 2 sqrt(3) (S - 1) h may hold (f is 2-Lipschitz). Its 27 children c at stride S/2 get
    a tighter, one-sided bound from p's nearest sites a, b: d_hand(c) <= |c - a| and d_hand(c) >= d_hand(p) - |c - p|
    (the same for the scene), so f(c) lies in [d_hand(p) - |c - p| - |c - b|, |c - a| - d_scene(p) + |c - p|]. A
    child is evaluated only when every stride-S point whose cube (half-width S/2) contains it was kept and none of their
    bounds rules it out; by induction no ancestor of a candidate is ever skipped, so the result equals the dense grid's.
    Strides >= 4 use (1 + prune_eps)-approximate neighbours (lower bounds divided by 1 + prune_eps); strides 2 and 1
    are exact, since their bounds are tight enough for the approximation to cost more evaluations than it saves.
    """
    h, v, tau = cfg.spacing, cfg.v, cfg.threshold * cfg.spacing
    S = cfg.stride
    top = math.ceil(v / S) * S
    r = np.arange(-top, top + 1, S)
    idx = np.stack(np.meshgrid(r, r, r, indexing="ij"), -1).reshape(-1, 3)
    evaluated = 0
    width = 2 * top + 1
    while True:
        reach = math.sqrt(3) * (S - 1)
        idx = idx[np.linalg.norm(idx, axis=1) <= v + reach]  # no descendant inside the sphere
        if len(idx) == 0:
            return None, evaluated
        e = cfg.prune_eps if S >= 4 else 0.0  # approximate where the bounds are loose anyway
        x, dh, ih, ds, is_ = _evaluate(centre, idx, h, hand, scene, e)
        evaluated += len(idx)
        if S == 1:
            c = np.abs(dh - ds) <= tau
            return (x[c], dh[c], ih[c], ds[c], is_[c]), evaluated
        k = _may_be_within(dh, ds, e, tau + 2 * reach * h)
        idx, x, a, b = idx[k], x[k], hand.pts[ih[k]], scene.pts[is_[k]]
        dh_lo, ds_lo = dh[k] / (1 + e), ds[k] / (1 + e)
        S //= 2
        bound = tau + 2 * math.sqrt(3) * (S - 1) * h
        child = idx[:, None, :] + S * _OFFSETS[None]  # (P, 27, 3)
        xc = centre + child * h
        step = np.linalg.norm(_OFFSETS, axis=1)[None] * S * h  # |c - p|
        hi = np.linalg.norm(xc - a[:, None], axis=-1) - ds_lo[:, None] + step
        lo = dh_lo[:, None] - step - np.linalg.norm(xc - b[:, None], axis=-1)
        ok = ((lo <= bound) & (hi >= -bound)).reshape(-1)
        child = child.reshape(-1, 3)
        inside = np.all(np.abs(child) <= top, axis=1)
        child, ok = child[inside], ok[inside]
        key = ((child[:, 0] + top) * width + child[:, 1] + top) * width + child[:, 2] + top
        n_ok = np.bincount(key[ok], minlength=width**3)  # per cell: how many parents allow it
        cell_keys = np.flatnonzero(n_ok)
        cells = np.stack([cell_keys // (width * width), cell_keys // width % width, cell_keys % width], 1) - top
        n_ok = n_ok[cell_keys]
        parents = 1 << ((cells % (2 * S)) != 0).sum(1)  # lattice points of stride 2S whose cube holds the cell
        idx = cells[n_ok == parents]  # every parent was kept and none rules the cell out


def _drop_inside(cand, hand: _Cloud, scene: _Cloud, cfg: IBSConfig):
    """The candidates less those deeper than `max_inside_depth` cells inside the scene or the hand (None if none)."""
    if cand is None or len(cand[0]) == 0:
        return None
    x, dh, ih, ds, is_ = cand
    limit = cfg.max_inside_depth * cfg.spacing
    keep = (scene.depth_inside(x, is_, ds) <= limit) & (hand.depth_inside(x, ih, dh) <= limit)
    return None if not keep.any() else (x[keep], dh[keep], ih[keep], ds[keep], is_[keep])


def _resample(x, dh, ih, ds, is_, hand: _Cloud, scene: _Cloud, cfg: IBSConfig, rng, evaluated: int) -> IBS:
    """The IBS record of the (refined) points, resampled to `num_points` rows."""
    m, n = len(x), cfg.num_points
    pick = rng.choice(m, n, replace=False) if m >= n else np.concatenate([np.arange(m), rng.integers(m, size=n - m)])
    x, dh, ih, ds, is_ = x[pick], dh[pick], ih[pick], ds[pick], is_[pick]
    u_h = _unit(hand.pts[ih] - x, dh)
    u_s = _unit(scene.pts[is_] - x, ds)
    return IBS(x, dh, ds, ih, is_, u_h, u_s, m, evaluated, True)


def _unit(vec: np.ndarray, norm: np.ndarray) -> np.ndarray:
    return vec / np.maximum(norm, 1e-12)[:, None]


def _bisector_step(x: np.ndarray, a: np.ndarray, da: np.ndarray, b: np.ndarray, db: np.ndarray) -> np.ndarray:
    """Move each x toward its farther site onto the bisector plane of its two sites a (hand) and b (scene)."""
    ua, ub = _unit(a - x, da), _unit(b - x, db)
    a_far = da >= db
    d_far, d_near = np.where(a_far, da, db), np.where(a_far, db, da)
    u_far = np.where(a_far[:, None], ua, ub)
    cos = np.einsum("ij,ij->i", ua, ub)
    denom = d_far - d_near * cos
    t = np.where(denom > 1e-12, (d_far**2 - d_near**2) / (2 * np.maximum(denom, 1e-12)), 0.0)
    return x + t[:, None] * u_far


# the features and the dense reference live in modules of their own; their names stay importable from here
from crossgrasp.geometry.ibs_features import ibs_contacts, ibs_feature_dim, ibs_features  # noqa: E402
from crossgrasp.geometry.ibs_reference import ibs_dense_reference  # noqa: E402

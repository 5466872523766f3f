"""Compiled (numba) kernels of the IBS sampler: a bounding-volume hierarchy over a point cloud, exact nearest-neighbour
queries seeded with a hint, and the hierarchical narrow band of `crossgrasp.geometry.ibs` as one compiled loop.

Why a hint-seeded BVH
    IBS cells lie 1 to 10 cm from the hand, so an exact nearest-neighbour query must rule out every part of the cloud
    closer than the answer; a KD tree that starts from the leaf holding the query has a loose first bound and visits
    many leaves (pykdtree: about 2.6 us a query on the 13,000-point hand). Here every query starts from a site known to
    be close (the nearest site of the parent cell, or of the point before refinement), so its first bound is nearly
    the answer and only the boxes that cut that ball are opened. The tree's boxes are the tight boxes of the points
    below each node, so any partition gives exact answers; the build splits at the median of the widest axis.

Why decisions instead of distances
    Most cells the narrow band evaluates are rejected: |d_hand - d_scene| exceeds the level's bound. The scene
    distance is computed exactly (the scene tree is small and cached), then the hand query only has to decide whether
    d_hand lies in [d_scene - B, d_scene + B]: it searches within d_scene + B only, and stops as soon as it finds a
    hand point closer than d_scene - B. A kept cell always gets exact distances and sites (the child bounds and the
    output need them), so the kept set of every level, and hence the candidate set, is that of exact evaluation.

The trees and their queries are `crossgrasp.geometry.bvh`'s (re-exported here).

"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from crossgrasp.geometry.bvh import (
    _STACK,
    LEAF_SIZE,
    Tree,
    _d2,
    _query,
    build_tree,
    leaf_extent,
    nearest,
    refit_tree,
)

__all__ = ["LEAF_SIZE", "build_tree", "leaf_extent", "narrow_band", "nearest", "refine", "refit_tree"]


@nb.njit(cache=True)
def _decide(t1, t2, x0, x1, x2, h1, h2, bound, slack, sn, sd):  # pragma: no cover - compiled
    """The nearest site of x in t1 (seeded with h1), then whether |d2 - d1| <= bound may hold for t2 (seeded with h2).

    Returns (d1, j1, d2, j2, ok). When ok, d1 and d2 are within `slack` above the true distances (exact for slack 0)
    and j1, j2 are the sites at those distances; otherwise j2 is a site found on the way (a hint for the next query).
    """
    b1, j1 = _query(t1, x0, x1, x2, _d2(t1[0], h1, x0, x1, x2), h1, -1.0, slack, sn, sd)
    d1 = math.sqrt(b1)  # the true d1 is in [d1 - slack, d1]
    lo_r, hi_r = d1 - slack - bound, d1 + bound  # keeping needs the true d2 in [lo_r, hi_r]
    u2 = _d2(t2[0], h2, x0, x1, x2)
    if math.sqrt(u2) < lo_r:
        return d1, j1, 0.0, h2, False  # the hint alone is closer than lo_r
    init, init_i = u2, h2
    reach = hi_r * (1 + 1e-9) + slack
    if u2 > reach * reach:
        init, init_i = reach * reach, -1  # finding nothing below `reach` proves the true d2 > hi_r
    stop = lo_r * lo_r * (1 - 1e-9) if lo_r > 0 else -1.0
    b2, j2 = _query(t2, x0, x1, x2, init, init_i, stop, slack, sn, sd)
    if j2 < 0:
        return d1, j1, 0.0, h2, False  # nothing within hi_r
    if b2 < stop:
        return d1, j1, 0.0, j2, False  # a point closer than lo_r
    d2 = math.sqrt(b2)
    return d1, j1, d2, j2, d2 - slack - d1 <= bound and d2 - d1 + slack >= -bound


@nb.njit(cache=True)
def _narrow_band(centre, h, v, tau, stride, top, hand, scene, n_ok, slack):  # pragma: no cover - compiled
    Ph, Ps = hand[0], scene[0]
    width = 2 * top + 1
    cap = width * width * width
    cur = np.empty((cap, 3), dtype=np.int64)
    cur_h = np.empty(cap, dtype=np.int64)
    cur_s = np.empty(cap, dtype=np.int64)
    nxt = np.empty((cap, 3), dtype=np.int64)
    nxt_h = np.empty(cap, dtype=np.int64)
    nxt_s = np.empty(cap, dtype=np.int64)
    sn = np.empty(_STACK, dtype=np.int64)
    sd = np.empty(_STACK)
    offs = np.empty((27, 3), dtype=np.int64)
    onorm = np.empty(27)
    q = 0
    for a in range(-1, 2):
        for b in range(-1, 2):
            for c in range(-1, 2):
                offs[q, 0], offs[q, 1], offs[q, 2] = a, b, c
                onorm[q] = math.sqrt(a * a + b * b + c * c)
                q += 1
    S = stride
    K = 0
    for i in range(-top, top + 1, S):
        for j in range(-top, top + 1, S):
            for k in range(-top, top + 1, S):
                cur[K, 0], cur[K, 1], cur[K, 2] = i, j, k
                cur_h[K] = -1
                cur_s[K] = -1
                K += 1
    out = np.empty((cap, 3), dtype=np.int64)
    out_dh = np.empty(cap)
    out_ih = np.empty(cap, dtype=np.int64)
    out_ds = np.empty(cap)
    out_is = np.empty(cap, dtype=np.int64)
    n_out = 0
    evaluated = 0
    last_h, last_s = 0, 0
    stats = np.zeros((16, 3), dtype=np.int64)  # per level: stride, cells evaluated, cells kept
    level = 0
    while K > 0:
        reach = math.sqrt(3) * (S - 1)
        keep_bound = tau + 2 * reach * h if S > 1 else tau
        e = slack if S > 1 else 0.0
        S2 = S // 2
        child_bound = tau + 2 * math.sqrt(3) * (S2 - 1) * h
        K2 = 0
        stats[level, 0] = S
        for p in range(K):
            i, j, k = cur[p, 0], cur[p, 1], cur[p, 2]
            if math.sqrt(i * i + j * j + k * k) > v + reach:
                continue  # no descendant inside the sphere
            evaluated += 1
            stats[level, 1] += 1
            x0, x1, x2 = centre[0] + i * h, centre[1] + j * h, centre[2] + k * h
            # exact on the cloud that looks nearer, a decision on the other
            hh = cur_h[p] if cur_h[p] >= 0 else last_h
            hs = cur_s[p] if cur_s[p] >= 0 else last_s
            if _d2(Ph, hh, x0, x1, x2) <= _d2(Ps, hs, x0, x1, x2):
                dh, jh, ds, js, ok = _decide(hand, scene, x0, x1, x2, hh, hs, keep_bound, e, sn, sd)
            else:
                ds, js, dh, jh, ok = _decide(scene, hand, x0, x1, x2, hs, hh, keep_bound, e, sn, sd)
            last_h, last_s = jh, js
            if not ok:
                continue
            stats[level, 2] += 1
            if S == 1:
                out[n_out, 0], out[n_out, 1], out[n_out, 2] = i, j, k
                out_dh[n_out], out_ih[n_out], out_ds[n_out], out_is[n_out] = dh, jh, ds, js
                n_out += 1
                continue
            # children at stride S2: one-sided bounds from this cell's sites (see ibs._narrow_band)
            for o in range(27):
                ci, cj, ck = i + S2 * offs[o, 0], j + S2 * offs[o, 1], k + S2 * offs[o, 2]
                if abs(ci) > top or abs(cj) > top or abs(ck) > top:
                    continue
                y0, y1, y2 = centre[0] + ci * h, centre[1] + cj * h, centre[2] + ck * h
                step = onorm[o] * S2 * h
                hi_f = math.sqrt(_d2(Ph, jh, y0, y1, y2)) - (ds - e) + step
                lo_f = (dh - e) - step - math.sqrt(_d2(Ps, js, y0, y1, y2))
                if not (lo_f <= child_bound and hi_f >= -child_bound):
                    continue
                key = ((ci + top) * width + cj + top) * width + ck + top
                if n_ok[key] == 0:
                    nxt[K2, 0], nxt[K2, 1], nxt[K2, 2] = ci, cj, ck
                    nxt_h[K2], nxt_s[K2] = jh, js
                    K2 += 1
                n_ok[key] += 1
        if S == 1:
            break
        # keep the children that every parent (stride-S lattice point whose cube holds them) allows
        K = 0
        m = 2 * S2 - 1
        for p in range(K2):
            ci, cj, ck = nxt[p, 0], nxt[p, 1], nxt[p, 2]
            key = ((ci + top) * width + cj + top) * width + ck + top
            parents = 1 << (((ci & m) != 0) + ((cj & m) != 0) + ((ck & m) != 0))
            if n_ok[key] == parents:
                cur[K, 0], cur[K, 1], cur[K, 2] = ci, cj, ck
                cur_h[K], cur_s[K] = nxt_h[p], nxt_s[p]
                K += 1
            n_ok[key] = 0
        S = S2
        level += 1
    # lexicographic cell order, as the dense grid's
    keys = np.empty(n_out, dtype=np.int64)
    for p in range(n_out):
        keys[p] = ((out[p, 0] + top) * width + out[p, 1] + top) * width + out[p, 2] + top
    order = np.argsort(keys)
    return out[order], out_dh[order], out_ih[order], out_ds[order], out_is[order], evaluated, stats[: level + 1]


def narrow_band(
    centre: np.ndarray,
    h: float,
    v: int,
    tau: float,
    stride: int,
    hand: Tree,
    scene: Tree,
    work: np.ndarray,
    slack: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int, np.ndarray]:
    """The candidate cells of the hierarchical narrow band (see `crossgrasp.geometry.ibs._narrow_band`).

    Args:
        centre: (3,) the sphere's centre.
        h: cell spacing (m); v: half-cells per side; tau: the candidate threshold (m); stride: the coarsest stride.
        hand, scene: trees from `build_tree`.
        work: int32 array of (2 top + 1)^3 zeros, top = ceil(v / stride) stride; left all zeros on return.

    Returns:
        (C, 3) integer cell indices (lexicographic order), d_hand (C,), hand index (C,, tree order), d_scene (C,),
        scene index (C,, tree order), and the number of cells evaluated.
    """
    top = math.ceil(v / stride) * stride
    if work.shape != ((2 * top + 1) ** 3,) or work.dtype != np.int32:
        raise ValueError(f"work must be an int32 array of {(2 * top + 1) ** 3} zeros, got {work.dtype} {work.shape}")
    centre = np.ascontiguousarray(centre, dtype=np.float64)
    return _narrow_band(centre, float(h), float(v), float(tau), int(stride), top, hand, scene, work, float(slack))


@nb.njit(cache=True)
def _refine(hand, scene, x, dh, ih, ds, js, steps):  # pragma: no cover - compiled
    Ph, Ps = hand[0], scene[0]
    n = x.shape[0]
    x = x.copy()
    dh, ih, ds, js = dh.copy(), ih.copy(), ds.copy(), js.copy()
    sn = np.empty(_STACK, dtype=np.int64)
    sd = np.empty(_STACK)
    for q in range(n):
        for _ in range(steps):
            x0, x1, x2 = x[q, 0], x[q, 1], x[q, 2]
            da, db = dh[q], ds[q]
            ra, rb = max(da, 1e-12), max(db, 1e-12)
            ua0, ua1, ua2 = (Ph[ih[q], 0] - x0) / ra, (Ph[ih[q], 1] - x1) / ra, (Ph[ih[q], 2] - x2) / ra
            ub0, ub1, ub2 = (Ps[js[q], 0] - x0) / rb, (Ps[js[q], 1] - x1) / rb, (Ps[js[q], 2] - x2) / rb
            hand_far = da >= db
            d_far, d_near = (da, db) if hand_far else (db, da)
            cos = ua0 * ub0 + ua1 * ub1 + ua2 * ub2
            denom = d_far - d_near * cos
            t = (d_far * d_far - d_near * d_near) / (2 * max(denom, 1e-12)) if denom > 1e-12 else 0.0
            if hand_far:
                x0, x1, x2 = x0 + t * ua0, x1 + t * ua1, x2 + t * ua2
            else:
                x0, x1, x2 = x0 + t * ub0, x1 + t * ub1, x2 + t * ub2
            x[q, 0], x[q, 1], x[q, 2] = x0, x1, x2
            # the far site is still a nearest one: every other far point was >= d_far away and x moved t toward it
            # (|x' - p| >= d_far - t = |x' - a|); the near side is searched, seeded with its old site
            if hand_far:
                dh[q] = math.sqrt(_d2(Ph, ih[q], x0, x1, x2))
                b, j = _query(scene, x0, x1, x2, _d2(Ps, js[q], x0, x1, x2), js[q], -1.0, 0.0, sn, sd)
                ds[q], js[q] = math.sqrt(b), j
            else:
                ds[q] = math.sqrt(_d2(Ps, js[q], x0, x1, x2))
                b, j = _query(hand, x0, x1, x2, _d2(Ph, ih[q], x0, x1, x2), ih[q], -1.0, 0.0, sn, sd)
                dh[q], ih[q] = math.sqrt(b), j
    return x, dh, ih, ds, js


def refine(
    hand: Tree,
    scene: Tree,
    x: np.ndarray,
    d_hand: np.ndarray,
    hand_index: np.ndarray,
    d_scene: np.ndarray,
    scene_index: np.ndarray,
    steps: int = 1,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Closed-form bisector steps (see `crossgrasp.geometry.ibs._bisector_step`) with exact nearest sites after each.

    Args:
        hand, scene: trees; x: (M, 3) points; d_hand, d_scene: (M,) their exact distances; hand_index,
            scene_index: (M,) their nearest sites (tree order); steps: how many steps.

    Returns:
        The moved points and their exact (d_hand, hand_index, d_scene, scene_index), tree order.
    """
    x = np.ascontiguousarray(x, dtype=np.float64).reshape(-1, 3)
    if steps < 0:
        raise ValueError(f"steps must be >= 0, got {steps}")
    dh, ds = (np.ascontiguousarray(a, dtype=np.float64) for a in (d_hand, d_scene))
    ih, js = (np.ascontiguousarray(a, dtype=np.int64) for a in (hand_index, scene_index))
    return _refine(hand, scene, x, dh, ih, ds, js, int(steps))

"""Compiled (numba) bounding-volume hierarchy over a point cloud: build, refit, and exact nearest-neighbour queries
seeded with a hint (a site known to be near, so the first bound is nearly the answer).

Trees are tuples (points, perm, lo, hi, child, start, end): `points` reordered so that each leaf is a contiguous
range, `perm` maps that order back to the input rows, `lo`/`hi` (M, 3) node boxes, `child` the left child (the right
one is child + 1; -1 at a leaf), `start`/`end` the point range of each node. Indices returned by the kernels are in
the tree's order (`perm` converts them). The IBS kernels (`crossgrasp.geometry.ibs_kernels`) search these trees.

Example:
    >>> import numpy as np
    >>> pts = np.random.default_rng(0).normal(size=(1000, 3))
    >>> tree = build_tree(pts)
    >>> d, i = nearest(tree, np.zeros((1, 3)), np.zeros(1, dtype=np.int64))
    >>> bool(np.isclose(d[0], np.linalg.norm(pts, axis=1).min())), int(tree[1][i[0]]) == int(np.argmin(np.linalg.norm(pts, axis=1)))
    (True, True)
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__ = ["LEAF_SIZE", "Tree", "build_tree", "leaf_extent", "nearest", "refit_tree"]

LEAF_SIZE = 16
_STACK = 96  # traversal stack; a median-split tree of N points is ceil(log2(N / LEAF_SIZE)) + 1 deep

Tree = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


@nb.njit(cache=True)
def _select(P, perm, s, e, k, axis):  # pragma: no cover - compiled
    """Reorder rows s..e-1 of P (and perm) so that row k holds the k-th smallest coordinate `axis` (quickselect)."""
    lo, hi = s, e - 1
    while lo < hi:
        pivot = P[(lo + hi) // 2, axis]
        i, j = lo, hi
        while i <= j:
            while P[i, axis] < pivot:
                i += 1
            while P[j, axis] > pivot:
                j -= 1
            if i <= j:
                for c in range(3):
                    t = P[i, c]
                    P[i, c] = P[j, c]
                    P[j, c] = t
                t2 = perm[i]
                perm[i] = perm[j]
                perm[j] = t2
                i += 1
                j -= 1
        if k <= j:
            hi = j
        elif k >= i:
            lo = i
        else:
            return


@nb.njit(cache=True)
def _build(pts, leaf):  # pragma: no cover - compiled
    n = pts.shape[0]
    P = pts.copy()
    perm = np.arange(n)
    m = 2 * (n // ((leaf + 1) // 2)) + 1  # every leaf holds at least (leaf + 1) // 2 points
    lo = np.empty((m, 3))
    hi = np.empty((m, 3))
    child = np.full(m, -1, dtype=np.int64)
    start = np.zeros(m, dtype=np.int64)
    end = np.zeros(m, dtype=np.int64)
    end[0] = n
    stack = np.empty(_STACK, dtype=np.int64)
    stack[0] = 0
    top, used = 1, 1
    while top > 0:
        top -= 1
        node = stack[top]
        s, e = start[node], end[node]
        l0 = l1 = l2 = np.inf
        u0 = u1 = u2 = -np.inf
        for j in range(s, e):
            l0, u0 = min(l0, P[j, 0]), max(u0, P[j, 0])
            l1, u1 = min(l1, P[j, 1]), max(u1, P[j, 1])
            l2, u2 = min(l2, P[j, 2]), max(u2, P[j, 2])
        lo[node, 0], lo[node, 1], lo[node, 2] = l0, l1, l2
        hi[node, 0], hi[node, 1], hi[node, 2] = u0, u1, u2
        if e - s <= leaf:
            continue
        axis = 0
        for c in range(1, 3):
            if hi[node, c] - lo[node, c] > hi[node, axis] - lo[node, axis]:
                axis = c
        mid = (s + e) // 2
        _select(P, perm, s, e, mid, axis)
        child[node] = used
        start[used], end[used] = s, mid
        start[used + 1], end[used + 1] = mid, e
        stack[top] = used
        stack[top + 1] = used + 1
        top += 2
        used += 2
    return P, perm, lo[:used].copy(), hi[:used].copy(), child[:used].copy(), start[:used].copy(), end[:used].copy()


def build_tree(points: np.ndarray, leaf_size: int = LEAF_SIZE) -> Tree:
    """The tree of an (N, 3) cloud, N >= 1 (see the module docstring for the tuple's fields)."""
    points = np.ascontiguousarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0:
        raise ValueError(f"build_tree needs a non-empty (N, 3) array of points, got shape {points.shape}")
    if leaf_size < 1:
        raise ValueError(f"leaf_size must be >= 1, got {leaf_size}")
    return _build(points, leaf_size)


@nb.njit(cache=True, inline="always")
def _box_d2(lo, hi, node, x0, x1, x2):  # pragma: no cover - compiled
    d = 0.0
    t = max(lo[node, 0] - x0, 0.0, x0 - hi[node, 0])
    d += t * t
    t = max(lo[node, 1] - x1, 0.0, x1 - hi[node, 1])
    d += t * t
    t = max(lo[node, 2] - x2, 0.0, x2 - hi[node, 2])
    return d + t * t


@nb.njit(cache=True, inline="always")
def _limit(best, slack):  # pragma: no cover - compiled
    """Squared radius below which boxes are opened: best, or (sqrt(best) - slack)^2 for a slack-approximate search."""
    if slack == 0.0:
        return best
    r = math.sqrt(best) - slack
    return r * r if r > 0.0 else -1.0


@nb.njit(cache=True)
def _query(tree, x0, x1, x2, best, best_i, stop, slack, sn, sd):  # pragma: no cover - compiled
    """The point nearest (x0, x1, x2) among those with squared distance < `best` (else `best_i` is returned as is).

    Returns (squared distance, index). With `slack` > 0 the answer d is within slack of the true distance
    (d - slack <= true <= d): boxes farther than d - slack are not opened. Stops early once a point with squared
    distance < `stop` is found (the answer is then only an upper bound). `sn`, `sd`: work arrays of length _STACK.
    """
    P, lo, hi, child, start, end = tree[0], tree[2], tree[3], tree[4], tree[5], tree[6]
    lim = _limit(best, slack)
    d = _box_d2(lo, hi, 0, x0, x1, x2)
    if d >= lim:
        return best, best_i
    sn[0] = 0
    sd[0] = d
    top = 1
    while top > 0:
        top -= 1
        if sd[top] >= lim:
            continue
        node = sn[top]
        c = child[node]
        if c < 0:
            improved = False
            for j in range(start[node], end[node]):
                a = P[j, 0] - x0
                b = P[j, 1] - x1
                g = P[j, 2] - x2
                d2 = a * a + b * b + g * g
                if d2 < best:
                    best = d2
                    best_i = j
                    improved = True
            if improved:
                if best < stop:
                    return best, best_i
                lim = _limit(best, slack)
        else:
            dl = _box_d2(lo, hi, c, x0, x1, x2)
            dr = _box_d2(lo, hi, c + 1, x0, x1, x2)
            if dl <= dr:
                if dr < lim:
                    sn[top], sd[top] = c + 1, dr
                    top += 1
                if dl < lim:
                    sn[top], sd[top] = c, dl
                    top += 1
            else:
                if dl < lim:
                    sn[top], sd[top] = c, dl
                    top += 1
                if dr < lim:
                    sn[top], sd[top] = c + 1, dr
                    top += 1
    return best, best_i


@nb.njit(cache=True, inline="always")
def _d2(P, j, x0, x1, x2):  # pragma: no cover - compiled
    a = P[j, 0] - x0
    b = P[j, 1] - x1
    g = P[j, 2] - x2
    return a * a + b * b + g * g


@nb.njit(cache=True)
def _nearest(tree, X, hint):  # pragma: no cover - compiled
    P = tree[0]
    n = X.shape[0]
    d = np.empty(n)
    idx = np.empty(n, dtype=np.int64)
    sn = np.empty(_STACK, dtype=np.int64)
    sd = np.empty(_STACK)
    last = 0
    for q in range(n):
        h = hint[q] if hint[q] >= 0 else last
        b = _d2(P, h, X[q, 0], X[q, 1], X[q, 2])
        b, i = _query(tree, X[q, 0], X[q, 1], X[q, 2], b, h, -1.0, 0.0, sn, sd)
        d[q] = math.sqrt(b)
        idx[q] = i
        last = i
    return d, idx


def nearest(tree: Tree, x: np.ndarray, hint: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Exact nearest neighbours of (M, 3) queries: (M,) distances and (M,) indices in the tree's order.

    Args:
        tree: from `build_tree`.
        x: (M, 3) query points.
        hint: (M,) a tree-order index per query to seed the search (a site known to be near; -1: the previous
            query's answer). Any hint gives the exact answer; a good one makes it fast.
    """
    x = np.ascontiguousarray(x, dtype=np.float64).reshape(-1, 3)
    hint = np.full(len(x), -1, dtype=np.int64) if hint is None else np.ascontiguousarray(hint, dtype=np.int64)
    if hint.shape != (len(x),):
        raise ValueError(f"hint must have one index per query, shape ({len(x)},), got {hint.shape}")
    if len(hint) and (hint.max() >= len(tree[0]) or hint.min() < -1):
        raise ValueError(f"hint indices must be -1 or in [0, {len(tree[0])}), got [{hint.min()}, {hint.max()}]")
    return _nearest(tree, x, hint)


@nb.njit(cache=True)
def _refit(pts, perm, child, start, end):  # pragma: no cover - compiled
    n = perm.shape[0]
    P = np.empty((n, 3))
    for j in range(n):
        for c in range(3):
            P[j, c] = pts[perm[j], c]
    m = child.shape[0]
    lo = np.empty((m, 3))
    hi = np.empty((m, 3))
    for node in range(m - 1, -1, -1):  # children come after their parent
        c = child[node]
        if c < 0:
            l0 = l1 = l2 = np.inf
            u0 = u1 = u2 = -np.inf
            for j in range(start[node], end[node]):
                l0, u0 = min(l0, P[j, 0]), max(u0, P[j, 0])
                l1, u1 = min(l1, P[j, 1]), max(u1, P[j, 1])
                l2, u2 = min(l2, P[j, 2]), max(u2, P[j, 2])
            lo[node, 0], lo[node, 1], lo[node, 2] = l0, l1, l2
            hi[node, 0], hi[node, 1], hi[node, 2] = u0, u1, u2
        else:
            for k in range(3):
                lo[node, k] = min(lo[c, k], lo[c + 1, k])
                hi[node, k] = max(hi[c, k], hi[c + 1, k])
    return P, perm, lo, hi, child, start, end


def refit_tree(tree: Tree, points: np.ndarray) -> Tree:
    """The tree of `points` with the topology of `tree` (the same rows, moved): boxes recomputed, so queries stay exact.

    Cheap (linear) where `build_tree` sorts; the queries slow down if the points moved apart within the leaves (see
    `leaf_extent`, to decide when to build anew).
    """
    points = np.ascontiguousarray(points, dtype=np.float64)
    if points.shape != tree[0].shape:
        raise ValueError(f"refit_tree needs points of the tree's shape {tree[0].shape}, got {points.shape}")
    return _refit(points, tree[1], tree[4], tree[5], tree[6])


def leaf_extent(tree: Tree) -> float:
    """Sum of the leaves' box diagonals (m): a quality measure of a tree, lower is better."""
    leaf = tree[4] < 0
    return float(np.linalg.norm(tree[3][leaf] - tree[2][leaf], axis=1).sum())

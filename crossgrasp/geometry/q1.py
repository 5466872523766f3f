"""The generalized Q1 grasp metric of Liu et al. 2020 ("Deep Differentiable Grasp Planner"), in metres, in numpy.

What it computes
    Each contact i (a candidate point on the hand, position p_i relative to a centre, unit normal n_i pointing INTO the
    object, i.e. the direction the hand pushes) applies a force f from its friction cone; the wrench on the object is
    w = f2w_i f = (f, p_i x f). The metric M = diag(1, 1, 1, t, t, t) weights the torque rows, so torques are compared
    with forces through the length 1/t. For a unit direction s in wrench space the contact's support is

        w_perp = s . (M f2w_i n_i)                      the normal force's wrench, projected on s
        w_par  = || s^T M f2w_i (I - n_i n_i^T) ||      the best a unit tangential force can do along s
        h_i(s) = w_perp + w_par^2 / w_perp              if mu * w_perp > w_par
               = max(0, w_perp + mu * w_par)            otherwise

    times the contact weight exp(-alpha |d_i|) (d_i: signed distance of the point to the object), so that points far
    from the object contribute nothing. Q1 = min over directions s of max over contacts i of the weighted h_i(s).
    Were each h_i the support function of a wrench set W_i, max_i h_i would be the support function of the convex hull
    of the W_i and the origin, and Q1 the radius of the largest origin-centred ball inside that hull (Ferrari and
    Canny's Q1, with one unit force per contact and "max over contacts" instead of a sum): 0 unless the weighted
    contacts are in force closure, otherwise how large a disturbance wrench of the worst direction they resist.

Reading of the support formula (implemented exactly as stated; the analysis is ours)
    Write g = (M f2w_i)^T s (a 3-vector in force space), v = g . n = w_perp and u = |g - v n| = w_par.
    * The second branch, max(0, v + mu u), is the exact support function of the friction cone truncated at unit
      normal force, {f : f . n <= 1, |f - (f . n) n| <= mu f . n}, in every direction.
    * The first branch applies when g lies inside the friction cone (u < mu v, hence v > 0): v + u^2 / v = |g|^2 / v.
      It meets the second branch continuously on the cone's boundary (both give v (1 + mu^2) at u = mu v), but it is
      smaller inside: v + u^2/v - (v + mu u) = u (u/v - mu) < 0, by up to 10 % for mu = 0.7 (at u/v = 0.315).
    * The joined function has a concave kink on the cone boundary (d h / d u jumps from 2 mu down to mu), so it is
      not convex in s and not the support function of any set; for v > 0 the first branch alone is the support
      function of the region under the paraboloid f . n = 1 - |f_tangential|^2 / 4, not of the friction cone (its
      supporting points leave the cone near the cone's boundary). Other readings would give,
      for the cone truncated at unit normal force, max(0, v + mu u) with no case split, or, for the cone cut by the
      unit ball, sqrt(v^2 + u^2) inside and max(0, (v + mu u) / sqrt(1 + mu^2)) outside.
    * Consequences: Q1 as stated is within [0.90, 1] of the Q1 of the truncated cone (it is never larger); all
      structural properties hold (each h_i >= 0 and positively homogeneous of degree 1 in s, Q1 >= 0, adding a
      contact never lowers Q1 at a fixed centre, a uniform weight factors out); and the division is safe, since the
      first branch needs v > u / mu >= 0 (with mu = 0 it never applies and h_i = max(0, v)).

Units: the torque weight in metres
    M enters linearly, s . (M w), so a torque contributes t * tau to a support while a force contributes f: t has
    units 1/length and t * |p| must stay the same number whatever the length unit. The predecessor used decimetres
    with t_dm = 1e-3; the same physical arm is 10x longer in decimetres (p_dm = 10 p_m, so tau_dm = 10 tau_m for the
    same unit force), hence t_m * p_m = t_dm * p_dm gives t_m = 10 t_dm = 1e-2 per metre. In the same way alpha_m = 10
    alpha_dm = 60 per metre. With both converted every support, hence Q1 itself, is the same number in metres as in
    decimetres (forces are unit-normalised and carry no length), so thresholds such as "demos need Q1 >= 0.04" carry
    over unchanged. The test suite checks this scaling law exactly.

Direction grid and its coarseness
    The directions are the points of linspace(-1, 1, res)^6 with at least one coordinate at +-1 (the surface of the
    6-cube), normalised: res^6 - (res - 2)^6 of them, 4032 for res = 4. With an even res no coordinate is ever 0,
    so every direction has a force part of norm >= 0.316 and the pure torques and pure axis forces are 36.7 degrees
    from their nearest direction. The grid minimum is an upper bound of the continuous Q1 and can be > 0 for contact
    sets that are not in force closure: two antipodal point contacts (torsion about their axis is unresisted), or
    frictionless contacts with normals through the centre (no torque at all). An odd res (e.g. 5, 15624 directions)
    contains the axis directions and gives 0 there. The grid is not rotation invariant either: rotating a contact
    set changes the grid Q1 slightly, except for the 24 rotations of the cube, which map the grid onto itself.
    The spread shrinks as contacts are added: over 50 random rotations of random contact sets on a 4 cm sphere
    (normals perturbed, weights from |d| <= 1 cm) the relative change had median 3 % and maximum 22 % with 20
    contacts, median 1.7 % and maximum 11 % with 92; with 6 contacts it can exceed 50 %.

    With t = 1e-2 per metre and hand-sized arms (|p| ~ 0.05 m) a torque counts about 1e-3 as much as a force, and on
    the res-4 grid every direction keeps a force part of norm >= 0.316: the res-4 Q1 is then mostly a measure of
    force closure (on one random set of 10 contacts round a 4 cm sphere: 0.3574 with t = 0, 0.3572 with t = 1e-2;
    the 1e-3 decimetre constant applied to metres would change it by as little), while on
    the res-5 grid the pure-torque directions dominate (0 with t = 0, 2.7e-4 with t = 1e-2). The threshold 0.04 on
    demos is meaningful for the res-4 figure only.

Example:
    >>> import numpy as np
    >>> from crossgrasp.geometry import generalized_q1, wrench_directions
    >>> wrench_directions().shape
    (4032, 6)
    >>> generalized_q1(np.array([[0.0, 0.0, 0.05]]), np.array([[0.0, 0.0, -1.0]]))  # one contact resists nothing
    0.0
"""

from __future__ import annotations

import functools

import numpy as np

__all__ = [  # the loop reference is crossgrasp.geometry.q1_reference.supports_loop (tests and benchmarks)
    "DEFAULT_ALPHA",
    "DEFAULT_MU",
    "DEFAULT_RES",
    "DEFAULT_TORQUE_WEIGHT",
    "contact_supports",
    "generalized_q1",
    "q1_per_direction",
    "wrench_directions",
]

DEFAULT_MU = 0.7
"""Friction coefficient of every contact."""
DEFAULT_TORQUE_WEIGHT = 1e-2
"""Torque weight t of M = diag(1, 1, 1, t, t, t), per metre (1e-3 per decimetre in the predecessor)."""
DEFAULT_ALPHA = 60.0
"""Decay of the contact weight exp(-alpha |d|), per metre (6 per decimetre in the predecessor)."""
DEFAULT_RES = 4
"""Points per axis of the direction grid on the faces of the 6-cube."""

_MIN_NORMAL_LENGTH = 1e-6
_TINY = 1e-300  # stands in for w_perp <= 0 in the branch-free support
_BLOCK_ELEMENTS = 1 << 16  # doubles per block of projections (512 KiB), to stay in cache


def _axis(res: int) -> np.ndarray:
    return np.linspace(-1.0, 1.0, res)  # the end points are exactly -1 and +1


@functools.lru_cache(maxsize=8)
def _half_grid(res: int) -> tuple[np.ndarray, np.ndarray]:
    """The (res^3, 3) grid of one half (force or torque) of a direction, and which of its rows lie on the 3-cube's faces."""
    axis = _axis(res)
    half = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), axis=-1).reshape(-1, 3)
    face = np.any(np.abs(half) == 1.0, axis=1)
    half.setflags(write=False)
    face.setflags(write=False)
    return half, face


@functools.lru_cache(maxsize=8)
def _grid(res: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit directions (D, 6), their pre-normalisation lengths (D,), and the mask (res^6,) of face points in the full grid."""
    half, face = _half_grid(res)
    m = len(half)
    on_face = (face[:, None] | face[None, :]).reshape(-1)  # row-major over (force index, torque index)
    full = np.concatenate([np.repeat(half, m, axis=0), np.tile(half, (m, 1))], axis=1)[on_face]
    length = np.linalg.norm(full, axis=1)
    unit = full / length[:, None]
    for arr in (unit, length, on_face):
        arr.setflags(write=False)
    return unit, length, on_face


def _directions(res: int) -> np.ndarray:
    return _grid(res)[0]


def wrench_directions(res: int = DEFAULT_RES) -> np.ndarray:
    """Unit wrench-space directions on a grid over the faces of the 6-cube, computed once per `res` and cached.

    Args:
        res: points per axis of linspace(-1, 1, res); at least 2.

    Returns:
        (res^6 - (res - 2)^6, 6) float64, unit rows (force part first, then torque), read-only (copy to modify).
        Every row is a distinct direction, since each ray from the origin meets the cube's surface once. The order
        is that of the points in linspace(-1, 1, res)^6, last coordinate fastest.
    """
    return _directions(_check_res(res))


def _check_res(res) -> int:
    if isinstance(res, bool) or not isinstance(res, int | np.integer) or res < 2:
        raise ValueError(f"res must be an integer >= 2, got {res!r}")
    return int(res)


def _as_finite(name: str, value, shape_text: str, ndim: int, last: int | None) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array of shape {shape_text}: {exc}") from None
    if arr.ndim != ndim or (last is not None and arr.shape[-1] != last):
        raise ValueError(f"{name} must have shape {shape_text}, got {arr.shape}")
    finite = np.isfinite(arr)
    if not finite.all():
        bad = np.flatnonzero(~finite.reshape(len(arr), -1).all(axis=1))
        raise ValueError(f"{name} must be finite; rows {bad[:5].tolist()} hold NaN or inf")
    return arr


def _check_scalar(name: str, value) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a non-negative finite number, got {value!r}") from None
    if not np.isfinite(x) or x < 0.0:
        raise ValueError(f"{name} must be a non-negative finite number, got {value!r}")
    return x


def _tangents(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents per unit normal, (N, 3) each, so that (t1, t2, n) is orthonormal."""
    helper = np.zeros_like(n)
    helper[np.arange(len(n)), np.argmin(np.abs(n), axis=1)] = 1.0  # the axis least aligned with n
    t1 = np.cross(n, helper)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    return t1, np.cross(n, t1)


def _contact_columns(points, normals, distances, mu, torque_weight, alpha, centre) -> tuple[np.ndarray, float]:
    """Validate the contacts; return the (6, 3, N) columns w_i M f2w_i (n_i, t1_i, t2_i) and mu.

    Folding the contact weight w_i into the columns is exact: the support is positively homogeneous of degree 1 in
    (w_perp, w_par), so h_i(w_i g) = w_i h_i(g).
    """
    p = _as_finite("points", points, "(N, 3)", 2, 3)
    if len(p) == 0:
        raise ValueError("points must hold at least one contact (N >= 1), got shape (0, 3)")
    n = _as_finite("normals", normals, "(N, 3)", 2, 3)
    if n.shape != p.shape:
        raise ValueError(f"normals must have the shape of points {p.shape}, got {n.shape}")
    length = np.linalg.norm(n, axis=1)
    short = length < _MIN_NORMAL_LENGTH
    if short.any():
        raise ValueError(
            f"normals must be non-zero (length >= {_MIN_NORMAL_LENGTH:g}); rows {np.flatnonzero(short)[:5].tolist()} are not"
        )
    n = n / length[:, None]
    mu = _check_scalar("mu", mu)
    t = _check_scalar("torque_weight", torque_weight)
    alpha = _check_scalar("alpha", alpha)
    if distances is None:
        weight = np.ones(len(p))
    else:
        d = _as_finite("distances", distances, f"({len(p)},)", 1, None)
        if d.shape != (len(p),):
            raise ValueError(f"distances must have shape ({len(p)},) like points, got {d.shape}")
        weight = np.exp(-alpha * np.abs(d))
    c = p.mean(axis=0) if centre is None else _as_finite("centre", centre, "(3,)", 1, 3)

    t1, t2 = _tangents(n)
    basis = np.stack([n, t1, t2], axis=0)  # (3, N, 3): which vector, contact, xyz
    cols = np.empty((6, 3, len(p)))
    cols[:3] = basis.transpose(2, 0, 1)  # force rows of M f2w: the vector itself
    cols[3:] = (t * np.cross((p - c)[None], basis)).transpose(2, 0, 1)  # torque rows: t * (p - c) x vector
    cols *= weight
    return cols, mu


def _supports(proj: np.ndarray, mu: float) -> np.ndarray:
    """Support of each contact for projections (m, 3, N) = (w_perp, g1, g2); (m, N), before the clip at 0.

    One branch-free expression for both cases: h = v + u * min(u / v+, mu), with v+ = max(v, tiny) and u = |(g1, g2)|.
    Inside the cone (mu v > u, so v > 0) it is v + u^2 / v; outside with v > 0 it is v + mu u; with v <= 0, u / v+ is
    huge (or 0 when u = 0) and it is v + mu u again, which the caller clips at 0 (clipping commutes with the max over
    contacts).
    """
    v = proj[:, 0]
    u = np.square(proj[:, 1])
    u += np.square(proj[:, 2])
    np.sqrt(u, out=u)
    h = np.maximum(v, _TINY)
    with np.errstate(over="ignore"):
        np.divide(u, h, out=h)
    np.minimum(h, mu, out=h)
    h *= u
    h += v
    return h


def _blocks(cols: np.ndarray, mu: float, directions):
    """Yield the (m, N) unclipped supports for consecutive blocks of directions, sized to stay in cache.

    For a grid (an int res) the blocks run over all of linspace(-1, 1, res)^6, unnormalised: a point x = (x_f, x_t)
    projects to A[x_f] + B[x_t], so two (res^3, 6) x (6, 3N) products replace one (D, 6) x (6, 3N) product. The caller
    keeps the face points and divides by |x|. For an array the blocks run over its rows.
    """
    n = cols.shape[-1]
    rows = max(1, _BLOCK_ELEMENTS // (3 * n))
    flat = cols.reshape(6, 3 * n)
    if isinstance(directions, int):
        half, _ = _half_grid(directions)
        a, b = half @ flat[:3], half @ flat[3:]
        step = max(1, rows // len(half))
        for i in range(0, len(half), step):
            proj = a[i : i + step, None, :] + b[None, :, :]
            yield _supports(proj.reshape(-1, 3, n), mu)
    else:
        for i in range(0, len(directions), rows):
            yield _supports((directions[i : i + rows] @ flat).reshape(-1, 3, n), mu)


def _resolve_directions(directions):
    """None -> DEFAULT_RES; an int -> that grid's res; an array -> its validated, normalised rows."""
    if directions is None:
        return DEFAULT_RES
    if isinstance(directions, int | np.integer) and not isinstance(directions, bool):
        return _check_res(directions)
    s = _as_finite("directions", directions, "(D, 6)", 2, 6)
    norm = np.linalg.norm(s, axis=1, keepdims=True)
    if len(s) == 0 or np.any(norm == 0.0):
        raise ValueError(f"directions must hold at least one row and no zero rows, got shape {s.shape}")
    return s / norm


def _finish(full: np.ndarray, directions) -> np.ndarray:
    """From the blocks' output to one row per direction: keep the grid's face points, undo |x|, clip at 0."""
    if isinstance(directions, int):
        _, length, on_face = _grid(directions)
        full = full[on_face]
        full /= length if full.ndim == 1 else length[:, None]
    return np.maximum(full, 0.0, out=full)


def contact_supports(
    points,
    normals,
    distances=None,
    *,
    mu: float = DEFAULT_MU,
    torque_weight: float = DEFAULT_TORQUE_WEIGHT,
    alpha: float = DEFAULT_ALPHA,
    centre=None,
    directions=None,
) -> np.ndarray:
    """Weighted support of every contact in every direction: the (D, N) matrix whose row maxima Q1 minimises.

    Args:
        points: (N, 3) contact positions in metres, N >= 1.
        normals: (N, 3) contact normals pointing into the object (the direction the hand pushes); normalised here,
            so they need not be exactly unit, but a normal shorter than 1e-6 is rejected.
        distances: (N,) signed distance of each point to the object in metres (weight exp(-alpha |d|)); None means
            every weight is 1.
        mu: friction coefficient, >= 0.
        torque_weight: t of M = diag(1, 1, 1, t, t, t), per metre, >= 0.
        alpha: decay of the contact weight, per metre, >= 0.
        centre: (3,) point the torques are taken about; None means the mean of `points` (so adding a contact moves
            it: Q1 never decreases as contacts are added only at a fixed centre).
        directions: the wrench directions: None for `wrench_directions(DEFAULT_RES)`, an int res for
            `wrench_directions(res)` (both take a faster path), or a (D, 6) array, force part first, normalised here.

    Returns:
        (D, N) float64, entry [k, i] = exp(-alpha |d_i|) * h_i(s_k) >= 0 (h_i: the support in the module docstring).

    Raises:
        ValueError: a shape, a non-finite value, a degenerate normal or direction, or a negative parameter.
    """
    cols, mu = _contact_columns(points, normals, distances, mu, torque_weight, alpha, centre)
    dirs = _resolve_directions(directions)
    return _finish(np.concatenate(list(_blocks(cols, mu, dirs)), axis=0), dirs)


def q1_per_direction(
    points,
    normals,
    distances=None,
    *,
    mu: float = DEFAULT_MU,
    torque_weight: float = DEFAULT_TORQUE_WEIGHT,
    alpha: float = DEFAULT_ALPHA,
    centre=None,
    directions=None,
) -> np.ndarray:
    """The best weighted support over the contacts, per direction: (D,) float64 >= 0; Q1 is its minimum.

    Takes the arguments of `contact_supports`. Shows which disturbances the grasp resists worst.
    """
    cols, mu = _contact_columns(points, normals, distances, mu, torque_weight, alpha, centre)
    dirs = _resolve_directions(directions)
    return _finish(np.concatenate([h.max(axis=1) for h in _blocks(cols, mu, dirs)]), dirs)


def generalized_q1(
    points,
    normals,
    distances=None,
    *,
    mu: float = DEFAULT_MU,
    torque_weight: float = DEFAULT_TORQUE_WEIGHT,
    alpha: float = DEFAULT_ALPHA,
    centre=None,
    directions=None,
    return_argmin: bool = False,
) -> float | tuple[float, int]:
    """Generalized Q1: min over directions of max over contacts of the weighted support (see the module docstring).

    Args:
        points, normals, distances, mu, torque_weight, alpha, centre, directions: as in `contact_supports`.
        return_argmin: also return the index of the worst direction (the first one if several tie).

    Returns:
        Q1 >= 0 as a float, or (Q1, index into the directions) when `return_argmin`.

    Example:
        >>> import numpy as np
        >>> from crossgrasp.geometry import generalized_q1
        >>> axes = np.vstack([np.eye(3), -np.eye(3)]) * 0.04  # six contacts on a 4 cm sphere, pushing inwards
        >>> round(generalized_q1(axes, -axes), 4)
        0.3633
        >>> generalized_q1(axes, -axes, directions=5) < 1e-3  # res 5 holds the pure torques, resisted by friction only
        True
    """
    per_dir = q1_per_direction(
        points,
        normals,
        distances,
        mu=mu,
        torque_weight=torque_weight,
        alpha=alpha,
        centre=centre,
        directions=directions,
    )
    k = int(np.argmin(per_dir))
    q1 = float(per_dir[k])
    return (q1, k) if return_argmin else q1

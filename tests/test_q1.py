"""Generalized Q1 (crossgrasp.geometry.q1): the stated formula against a plain loop, known answers from the geometry
of force closure, the scaling law behind the metre units, and the invariances (with the direction grid's limits)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation

from crossgrasp.geometry import (
    DEFAULT_ALPHA,
    DEFAULT_MU,
    DEFAULT_TORQUE_WEIGHT,
    contact_supports,
    generalized_q1,
    q1_per_direction,
    wrench_directions,
)
from crossgrasp.geometry.q1_reference import supports_loop

ORIGIN = np.zeros(3)
R_SPHERE = 0.04  # a 4 cm ball, about the size of the objects the hands grasp


def sphere_contacts(rng: np.random.Generator, n: int, radius: float = R_SPHERE) -> tuple[np.ndarray, np.ndarray]:
    """`n` random points on a sphere about the origin, with normals pointing into it (through its centre)."""
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return radius * u, -u


def axis_contacts(radius: float = R_SPHERE) -> tuple[np.ndarray, np.ndarray]:
    """Six contacts at +-x, +-y, +-z on a sphere, pushing towards its centre."""
    u = np.vstack([np.eye(3), -np.eye(3)])
    return radius * u, -u


def blockdiag(r: np.ndarray) -> np.ndarray:
    """The action of a rotation on wrenches: forces and torques both rotate by r."""
    b = np.zeros((6, 6))
    b[:3, :3] = b[3:, 3:] = r
    return b


def cube_rotations() -> list[np.ndarray]:
    """The 24 proper rotations of the cube (signed permutation matrices with det +1); they map the grid onto itself."""
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            m = np.zeros((3, 3))
            m[np.arange(3), perm] = signs
            if np.linalg.det(m) > 0:
                out.append(m)
    return out


# --------------------------------------------------------------------------------------------- direction grid


class TestDirections:
    @pytest.mark.parametrize("res", [2, 3, 4, 5, 6])
    def test_count_unit_unique(self, res):
        s = wrench_directions(res)
        assert s.shape == (res**6 - (res - 2) ** 6, 6)
        np.testing.assert_allclose(np.linalg.norm(s, axis=1), 1.0, atol=1e-15)
        assert len(np.unique(s.round(12), axis=0)) == len(s)

    def test_res4_is_the_papers_grid(self):
        s = wrench_directions()
        assert s.shape == (4032, 6)
        axis = np.linspace(-1.0, 1.0, 4)
        grid = np.stack(np.meshgrid(*[axis] * 6, indexing="ij"), axis=-1).reshape(-1, 6)
        grid = grid[np.abs(grid).max(axis=1) == 1.0]
        np.testing.assert_array_equal(s, grid / np.linalg.norm(grid, axis=1, keepdims=True))

    def test_cached_and_read_only(self):
        assert wrench_directions(4) is wrench_directions(4)
        with pytest.raises(ValueError, match="read-only"):
            wrench_directions()[0, 0] = 2.0

    def test_even_res_has_no_axis_directions(self):
        # No coordinate is 0 at an even res: every pure force or torque axis is 36.7 degrees from the grid (the reason
        # several tests below need res 5, which holds the axes).
        e = np.vstack([np.eye(6), -np.eye(6)])
        np.testing.assert_allclose((wrench_directions(4) @ e.T).max(axis=0), 1.0 / np.sqrt(1.0 + 5.0 / 9.0))
        np.testing.assert_allclose((wrench_directions(5) @ e.T).max(axis=0), 1.0)
        assert np.linalg.norm(wrench_directions(4)[:, :3], axis=1).min() == pytest.approx(np.sqrt(0.1))

    @pytest.mark.parametrize("res", [1, 0, -3, 2.5, True, "4", None])
    def test_bad_res(self, res):
        with pytest.raises(ValueError, match="res must be an integer >= 2"):
            wrench_directions(res)


# ------------------------------------------------------------------------------------- the formula as stated


@pytest.mark.parametrize(
    ("mu", "torque_weight", "alpha", "with_centre", "with_distances"),
    [
        (DEFAULT_MU, DEFAULT_TORQUE_WEIGHT, DEFAULT_ALPHA, False, True),
        (0.0, DEFAULT_TORQUE_WEIGHT, DEFAULT_ALPHA, True, True),
        (2.0, 3.0, 10.0, True, False),
        (0.3, 0.0, 0.0, False, True),
    ],
)
def test_matches_plain_loop(mu, torque_weight, alpha, with_centre, with_distances):
    rng = np.random.default_rng(7)
    n = 11
    points = rng.normal(size=(n, 3)) * 0.05
    normals = rng.normal(size=(n, 3)) * rng.uniform(0.5, 2.0, size=(n, 1))  # not unit: normalised by both
    distances = rng.uniform(-0.02, 0.02, n) if with_distances else None
    centre = rng.normal(size=3) * 0.02 if with_centre else None
    grid = wrench_directions()
    subset = grid[rng.choice(len(grid), 300, replace=False)]
    kwargs = {"mu": mu, "torque_weight": torque_weight, "alpha": alpha, "centre": centre}
    ref = supports_loop(
        points,
        normals,
        np.zeros(n) if distances is None else distances,
        mu=mu,
        torque_weight=torque_weight,
        alpha=alpha,
        centre=points.mean(axis=0) if centre is None else centre,
        directions=subset,
    )
    assert ref.max() > 0.1 and (ref == 0.0).any()  # both branches and the clip are exercised
    np.testing.assert_allclose(
        contact_supports(points, normals, distances, directions=subset, **kwargs), ref, atol=1e-13
    )
    # The grid path (directions=None or an int) and the array path agree on the whole grid.
    fast = contact_supports(points, normals, distances, **kwargs)
    np.testing.assert_allclose(
        fast, contact_supports(points, normals, distances, directions=grid, **kwargs), atol=1e-13
    )
    np.testing.assert_allclose(q1_per_direction(points, normals, distances, **kwargs), fast.max(axis=1), atol=1e-15)


def test_q1_equals_loop_min_max_on_the_full_grid():
    rng = np.random.default_rng(3)
    points, normals = sphere_contacts(rng, 5)
    normals += rng.normal(size=normals.shape) * 0.3
    d = rng.uniform(-0.01, 0.01, 5)
    ref = supports_loop(
        points,
        normals,
        d,
        mu=0.7,
        torque_weight=1e-2,
        alpha=60.0,
        centre=points.mean(0),
        directions=wrench_directions(),
    )
    q1, k = generalized_q1(points, normals, d, return_argmin=True)
    assert q1 > 0.0
    assert q1 == pytest.approx(ref.max(axis=1).min(), rel=1e-12)
    assert k == int(np.argmin(ref.max(axis=1)))


def _single_contact_support(direction, point=ORIGIN, normal=(0.0, 0.0, 1.0), mu=0.7, torque_weight=1e-2):
    return float(
        contact_supports(
            np.array([point]),
            np.array([normal]),
            mu=mu,
            torque_weight=torque_weight,
            centre=ORIGIN,  # not the default (the point itself), which would leave no arm
            directions=np.array([direction]),
        )[0, 0]
    )


@pytest.mark.parametrize(
    ("tan_theta", "sign", "expected"),
    [
        (0.0, 1.0, lambda c, s: 1.0),  # along the normal: the cone's axis
        (0.35, 1.0, lambda c, s: 1.0 / c),  # inside the cone: v + u^2 / v = cos + sin^2 / cos
        (0.7, 1.0, lambda c, s: 1.49 * c),  # on its boundary both branches give v (1 + mu^2)
        (1.0, 1.0, lambda c, s: c + 0.7 * s),  # outside, v > 0: v + mu u
        (np.inf, 1.0, lambda c, s: 0.7),  # tangential: mu u
        (2.0, -1.0, lambda c, s: -c + 0.7 * s),  # v < 0 but v + mu u > 0: friction still helps
        (1.0, -1.0, lambda c, s: 0.0),  # in the polar cone: nothing
        (0.0, -1.0, lambda c, s: 0.0),  # pulling: nothing
    ],
)
def test_support_known_values(tan_theta, sign, expected):
    # A contact at the centre has no arm, so only the force part of the direction matters: g = s_f.
    theta = np.arctan(tan_theta)
    c, s = np.cos(theta), np.sin(theta)
    direction = [s, 0.0, sign * c, 0.3, -0.2, 0.5]  # the torque part is ignored without an arm
    norm = np.linalg.norm(direction[:3]) / np.linalg.norm(direction)  # the support scales with the force part
    assert _single_contact_support(direction) == pytest.approx(norm * expected(c, s), rel=1e-12, abs=1e-15)


def test_support_torque_known_value():
    # Contact at r = (5 cm, 0, 0) pushing along -x; pure torque about y: g = t (s_tau x r) = -0.05 t z, tangential,
    # so h = mu * 0.05 * t.
    h = _single_contact_support([0, 0, 0, 0, 1, 0], point=(0.05, 0, 0), normal=(-1, 0, 0), torque_weight=1e-2)
    assert h == pytest.approx(0.7 * 0.05 * 1e-2, rel=1e-12)
    assert _single_contact_support([0, 0, 0, 1, 0, 0], point=(0.05, 0, 0), normal=(-1, 0, 0)) == 0.0  # torsion


def test_support_is_below_the_truncated_cone_and_not_convex():
    # Our reading (module docstring): the first branch v + u^2/v is at most the friction cone's support v + mu u,
    # by at most 10 % at mu = 0.7 (worst at u/v = (sqrt(1 + mu^2) - 1) / mu), and the joined function has a concave
    # kink on the cone's boundary.
    ratio = np.linspace(0.0, 3.0, 3001)  # u / v with v = 1
    raw = np.stack([ratio, np.zeros_like(ratio), np.ones_like(ratio), *([np.zeros_like(ratio)] * 3)], axis=1)
    h = contact_supports(np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]]), directions=raw)[:, 0]
    h *= np.linalg.norm(raw, axis=1)  # back to the unnormalised g = (u, 0, 1): h is homogeneous of degree 1
    cone = 1.0 + 0.7 * ratio
    assert np.all(h <= cone + 1e-12)
    r_worst = (np.sqrt(1.49) - 1.0) / 0.7
    assert (h / cone).min() == pytest.approx((1 + r_worst**2) / (1 + 0.7 * r_worst), abs=1e-6)
    assert (h / cone).min() == pytest.approx(0.9006, abs=1e-4)
    i, j, mid = np.searchsorted(ratio, [0.6, 0.8, 0.7])
    assert h[mid] > 0.5 * (h[i] + h[j]) + 0.01  # midpoint above the chord: not convex


# ------------------------------------------------------------------------------------ known answers: closure


def test_single_contact_is_zero():
    # One contact pushes in one half-space of force directions only: the opposite disturbance is never resisted.
    rng = np.random.default_rng(0)
    for _ in range(200):
        point = rng.normal(size=(1, 3)) * 0.05
        normal = rng.normal(size=(1, 3))
        centre = None if rng.random() < 0.5 else rng.normal(size=3) * 0.05
        mu = rng.uniform(0.0, 1.0)
        assert generalized_q1(point, normal, mu=mu, centre=centre) == 0.0
        assert generalized_q1(point, normal, mu=mu, centre=centre, directions=5) == 0.0


class TestOpposedContacts:
    """Two antipodal point contacts resist every force but not the torsion about the line through them."""

    def pair(self, offset: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        points = np.array([[0.0, offset, R_SPHERE], [0.0, offset, -R_SPHERE]])
        return points, np.array([[0.0, 0.0, -1.0], [0.0, 0.0, 1.0]])

    def test_torsion_about_the_axis_is_unresisted(self):
        points, normals = self.pair()
        torsion = np.array([[0, 0, 0, 0, 0, 1.0], [0, 0, 0, 0, 0, -1.0]])
        assert np.all(contact_supports(points, normals, centre=ORIGIN, directions=torsion) == 0.0)
        assert generalized_q1(points, normals, centre=ORIGIN, directions=5) == 0.0  # res 5 holds the torsion axes

    def test_res4_grid_misses_the_torsion(self):
        # The grid artefact of the module docstring: every res-4 direction has a force part, which one of the two
        # contacts resists, so the grid Q1 is positive though the pair is not in force closure (an upper bound).
        points, normals = self.pair()
        q4 = generalized_q1(points, normals, centre=ORIGIN)
        assert q4 > 0.01
        assert (
            generalized_q1(points, normals, centre=ORIGIN, directions=np.vstack([wrench_directions(), np.eye(6)])) == 0
        )

    def test_two_offset_pairs_resist_everything(self):
        # Two pairs at y = +-1.5 cm: friction along x at the arm y = +-o now gives a torque about z (the pair axis),
        # so the torsion the single pair left free is resisted, and every direction of res 5 is.
        p1, n1 = self.pair(offset=0.015)
        p2, n2 = self.pair(offset=-0.015)
        points, normals = np.vstack([p1, p2]), np.vstack([n1, n2])
        torsion = np.array([[0, 0, 0, 0, 0, 1.0], [0, 0, 0, 0, 0, -1.0]])
        assert generalized_q1(points, normals, centre=ORIGIN, directions=torsion) == pytest.approx(
            0.7 * DEFAULT_TORQUE_WEIGHT * 0.015, rel=1e-12
        )
        assert generalized_q1(points, normals, centre=ORIGIN, directions=5) > 1e-5
        assert generalized_q1(points, normals, centre=ORIGIN) > 0.1

    def test_six_contacts_with_friction_resist_torques(self):
        # Normals through the centre give no torque; friction alone does, so Q1 on res 5 is small but positive: the
        # worst pure torque is resisted by mu * t * R at best.
        points, normals = axis_contacts()
        q5, k = generalized_q1(points, normals, centre=ORIGIN, directions=5, return_argmin=True)
        assert 0.0 < q5 <= 0.7 * DEFAULT_TORQUE_WEIGHT * R_SPHERE
        assert np.linalg.norm(wrench_directions(5)[k, :3]) == 0.0  # the worst direction is a pure torque
        assert generalized_q1(points, normals, centre=ORIGIN, mu=0.0, directions=5) == 0.0


class TestFrictionless:
    def test_radial_normals_never_resist_torque(self):
        # mu = 0 and normals through the centre: every wrench has zero torque, so any pure torque is unresisted
        # whatever the number of contacts (7 or more is necessary in 6-D, not sufficient).
        rng = np.random.default_rng(1)
        for n in (7, 12, 30):
            points, normals = sphere_contacts(rng, n)
            assert generalized_q1(points, normals, mu=0.0, centre=ORIGIN, directions=5) < 1e-15
            assert generalized_q1(points, normals, mu=0.7, centre=ORIGIN, directions=5) > 0.0  # friction fixes it

    def test_six_contacts_cannot_close(self):
        # Six frictionless wrenches w_i cannot positively span R^6: solve s . w_i = -1 for all i; no contact resists s.
        rng = np.random.default_rng(2)
        points = rng.normal(size=(6, 3)) * 0.05
        normals = rng.normal(size=(6, 3))
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        t = DEFAULT_TORQUE_WEIGHT
        wrenches = np.hstack([normals, t * np.cross(points - points.mean(0), normals)])  # M f2w n, (6, 6)
        s = np.linalg.solve(wrenches, -np.ones(6))
        assert generalized_q1(points, normals, mu=0.0, directions=s[None]) == 0.0
        assert generalized_q1(points, normals, mu=0.7, directions=s[None]) > 0.0  # friction: tangential wrenches

    def test_box_grasp_equals_the_convex_hull_distance(self):
        # Twelve contacts on a 6 cm box, two per face, offset along a rotating tangent: frictionless force closure.
        # With mu = 0 the support is exactly that of {M f2w_i n_i} and 0, so Q1 over the hull's facet normals is the
        # distance from the origin to the hull's boundary, and any direction set gives an upper bound of it.
        points, normals = [], []
        for axis, tangent in ((0, 1), (1, 2), (2, 0)):
            for side, along in itertools.product((1.0, -1.0), (1.0, -1.0)):
                p, n = np.zeros(3), np.zeros(3)
                p[axis], p[tangent], n[axis] = 0.03 * side, 0.015 * along, -side
                points.append(p)
                normals.append(n)
        points, normals = np.array(points), np.array(normals)
        t = DEFAULT_TORQUE_WEIGHT
        wrenches = np.hstack([normals, t * np.cross(points, normals)])
        hull = ConvexHull(np.vstack([wrenches, np.zeros(6)]))
        distance = -hull.equations[:, -1].max()
        assert distance > 1e-5  # the origin is inside: closure
        facets = hull.equations[:, :6]
        assert generalized_q1(points, normals, mu=0.0, centre=ORIGIN, directions=facets) == pytest.approx(
            distance, rel=1e-12
        )
        for directions in (None, 5, np.random.default_rng(0).normal(size=(2000, 6))):
            assert generalized_q1(points, normals, mu=0.0, centre=ORIGIN, directions=directions) >= distance - 1e-15


# ----------------------------------------------------------------------------------- monotone, weights


def test_adding_a_contact_never_lowers_q1():
    # max over a larger set of contacts, at a fixed centre (the default centre, the mean, moves with the set).
    rng = np.random.default_rng(11)
    positive, raised = 0, 0
    for _ in range(300):
        n = rng.integers(1, 8)
        points, normals = sphere_contacts(rng, n + 1)
        normals += rng.normal(size=normals.shape) * 0.3
        d = rng.uniform(-0.02, 0.02, n + 1)
        directions = 4 if rng.random() < 0.7 else 5
        before = generalized_q1(points[:n], normals[:n], d[:n], centre=ORIGIN, directions=directions)
        after = generalized_q1(points, normals, d, centre=ORIGIN, directions=directions)
        assert after >= before - 1e-15
        positive += before > 0
        raised += after > before + 1e-9
    assert positive > 50 and raised > 50  # the property was tested on grasps that matter, not on zeros only


class TestContactWeight:
    def test_far_contact_contributes_nothing(self):
        # Four contacts at the corners of a tetrahedron on the sphere: dropping one lowers Q1 from 0.31 to 0.10, so the
        # fourth one matters when it touches (d = 0); 0.5 m away, on either side, its weight exp(-30) = 9e-14 removes it.
        corners = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]]) / np.sqrt(3.0)
        points, normals = R_SPHERE * corners, -corners
        without = generalized_q1(points[:3], normals[:3], centre=ORIGIN)
        touching = generalized_q1(points, normals, np.zeros(4), centre=ORIGIN)
        assert touching > without + 0.1 and without > 0.05
        for far in (0.5, -0.5):
            q = generalized_q1(points, normals, np.array([0.0, 0.0, 0.0, far]), centre=ORIGIN)
            assert abs(q - without) < 1e-12

    def test_far_contact_leaves_a_closed_grasp_unchanged(self):
        rng = np.random.default_rng(5)
        points, normals = sphere_contacts(rng, 12)
        q = generalized_q1(points, normals, np.zeros(12), centre=ORIGIN)
        extra_p, extra_n = np.vstack([points, [[0.0, 0.0, 0.1]]]), np.vstack([normals, [[0.0, 0.0, -1.0]]])
        q_far = generalized_q1(extra_p, extra_n, np.append(np.zeros(12), 0.6), centre=ORIGIN)
        assert q > 0.1 and abs(q_far - q) < 1e-12

    @pytest.mark.parametrize("delta", [0.01, -0.01, 0.05])
    def test_uniform_distance_factors_out(self, delta):
        rng = np.random.default_rng(6)
        points, normals = sphere_contacts(rng, 9)
        q0 = generalized_q1(points, normals)
        assert q0 > 0.0
        q = generalized_q1(points, normals, np.full(9, delta))
        assert q == pytest.approx(np.exp(-DEFAULT_ALPHA * abs(delta)) * q0, rel=1e-12)


# --------------------------------------------------------------------------------- units and scaling


@pytest.mark.parametrize("lam", [0.1, 10.0, 37.0])
def test_scaling_law(lam):
    # Positions x lam with torque weight / lam and alpha / lam (distances scale too): every support is unchanged.
    rng = np.random.default_rng(8)
    points = rng.normal(size=(14, 3)) * 0.05
    normals = rng.normal(size=(14, 3))
    d = rng.uniform(-0.01, 0.01, 14)
    centre = rng.normal(size=3) * 0.01
    ref = q1_per_direction(points, normals, d, centre=centre)
    scaled = q1_per_direction(
        lam * points,
        normals,
        lam * d,
        centre=lam * centre,
        torque_weight=DEFAULT_TORQUE_WEIGHT / lam,
        alpha=DEFAULT_ALPHA / lam,
    )
    np.testing.assert_allclose(scaled, ref, rtol=1e-9, atol=1e-12 * ref.max())
    assert generalized_q1(points, normals, d, centre=centre) > 0


def test_decimetre_parameters_give_the_same_q1():
    # The predecessor's units: decimetres, t = 1e-3 and alpha = 6. In metres, t = 1e-2 and alpha = 60 (the defaults).
    rng = np.random.default_rng(9)
    points = rng.normal(size=(20, 3)) * 0.05
    normals = rng.normal(size=(20, 3))
    d = rng.uniform(-0.01, 0.01, 20)
    q_m = generalized_q1(points, normals, d)
    q_dm = generalized_q1(10.0 * points, normals, 10.0 * d, torque_weight=1e-3, alpha=6.0)
    assert q_m > 0 and q_dm == pytest.approx(q_m, rel=1e-12)
    # The decimetre constants used on metre inputs would be another metric:
    assert generalized_q1(points, normals, d, torque_weight=1e-3, alpha=6.0) != pytest.approx(q_m, rel=1e-3)


def test_torque_weight_not_rescaled_scales_the_torque_terms():
    # Keep t: the arms grow by lam, so pure-torque supports grow by exactly lam while pure-force ones do not change.
    points, normals = axis_contacts()
    lam = 10.0
    grid5 = wrench_directions(5)
    torque_only = np.linalg.norm(grid5[:, :3], axis=1) == 0.0
    force_only = np.linalg.norm(grid5[:, 3:], axis=1) == 0.0
    ref = q1_per_direction(points, normals, centre=ORIGIN, directions=5)
    big = q1_per_direction(lam * points, normals, centre=ORIGIN, directions=5)
    assert ref[torque_only].min() > 0
    np.testing.assert_allclose(big[torque_only], lam * ref[torque_only], rtol=1e-12)
    np.testing.assert_allclose(big[force_only], ref[force_only], rtol=1e-12)
    # On res 5 a pure torque is the worst direction, so Q1 itself scales by lam; on res 4, where every direction keeps
    # a force part and torques weigh ~1e-3 of forces, it changes, but by little (module docstring).
    q5, q5_big = (generalized_q1(p, normals, centre=ORIGIN, directions=5) for p in (points, lam * points))
    assert q5_big == pytest.approx(lam * q5, rel=1e-12)
    q4, q4_big = (generalized_q1(p, normals, centre=ORIGIN) for p in (points, lam * points))
    assert 1e-6 * q4 < abs(q4_big - q4) < 1e-3 * q4


# --------------------------------------------------------------------------------------- invariances


class TestInvariance:
    def contacts(self, n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        rng = np.random.default_rng(seed)
        points, normals = sphere_contacts(rng, n)
        normals += rng.normal(size=normals.shape) * 0.2
        return points, normals, rng.uniform(-0.01, 0.01, n)

    def test_translation(self):
        points, normals, d = self.contacts(10, 0)
        shift = np.array([0.3, -1.2, 0.7])
        q = generalized_q1(points, normals, d)
        assert q > 0
        assert generalized_q1(points + shift, normals, d) == pytest.approx(q, rel=1e-12)  # the centre follows
        assert generalized_q1(points + shift, normals, d, centre=shift) == pytest.approx(
            generalized_q1(points, normals, d, centre=ORIGIN), rel=1e-12
        )

    def test_normal_length_does_not_matter(self):
        points, normals, d = self.contacts(8, 1)
        scale = np.random.default_rng(1).uniform(0.1, 5.0, size=(8, 1))
        assert generalized_q1(points, scale * normals, d) == pytest.approx(
            generalized_q1(points, normals, d), rel=1e-12
        )

    @pytest.mark.parametrize("res", [4, 5])
    def test_cube_rotations_are_exact(self, res):
        # Rotations of the cube permute the grid's directions (forces and torques alike), so Q1 cannot change.
        points, normals, d = self.contacts(10, 2)
        q = generalized_q1(points, normals, d, centre=ORIGIN, directions=res)
        assert q > 0
        for r in cube_rotations():
            assert generalized_q1(points @ r.T, normals @ r.T, d, centre=ORIGIN, directions=res) == pytest.approx(
                q, rel=1e-12
            )

    def test_any_rotation_with_co_rotated_directions_is_exact(self):
        # The metric itself is rotation invariant (M treats the three torque axes alike); only the grid is not.
        points, normals, d = self.contacts(10, 3)
        q = generalized_q1(points, normals, d, centre=ORIGIN)
        for r in Rotation.random(5, random_state=3).as_matrix():
            rotated_grid = wrench_directions() @ blockdiag(r).T
            q_rot = generalized_q1(points @ r.T, normals @ r.T, d, centre=ORIGIN, directions=rotated_grid)
            assert q_rot == pytest.approx(q, rel=1e-12)

    @pytest.mark.parametrize(("n", "tolerance"), [(20, 0.35), (92, 0.2)])
    def test_random_rotations_change_the_grid_q1_a_little(self, n, tolerance):
        # The grid is fixed in space, so a rotated grasp meets other directions. Over 50 seeds we saw relative changes
        # up to 22 % with 20 contacts and 11 % with 92 (module docstring); the tolerances leave room for other seeds.
        changes = []
        for seed in range(10):
            points, normals, d = self.contacts(n, 100 + seed)
            q = generalized_q1(points, normals, d, centre=ORIGIN)
            r = Rotation.random(random_state=seed).as_matrix()
            changes.append(abs(generalized_q1(points @ r.T, normals @ r.T, d, centre=ORIGIN) - q) / q)
        assert max(changes) < tolerance
        assert max(changes) > 1e-6  # and it is a real effect, not an invariance


# ---------------------------------------------------------------------------------------------- the API


def test_outputs_agree():
    rng = np.random.default_rng(4)
    points, normals = sphere_contacts(rng, 7)
    supports = contact_supports(points, normals)
    per_dir = q1_per_direction(points, normals)
    assert supports.shape == (4032, 7) and per_dir.shape == (4032,)
    assert supports.min() >= 0.0
    np.testing.assert_array_equal(per_dir, supports.max(axis=1))
    q1, k = generalized_q1(points, normals, return_argmin=True)
    assert isinstance(q1, float) and isinstance(k, int)
    assert q1 == per_dir[k] == per_dir.min() == generalized_q1(points, normals)
    assert q1_per_direction(points, normals, directions=5).shape == (len(wrench_directions(5)),)


GOOD_P = np.array([[0.04, 0.0, 0.0], [-0.04, 0.0, 0.0]])
GOOD_N = np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"points": GOOD_P[0]}, r"points must have shape \(N, 3\), got \(3,\)"),
        ({"points": np.zeros((2, 2))}, r"points must have shape \(N, 3\)"),
        ({"points": np.zeros((0, 3)), "normals": np.zeros((0, 3))}, "at least one contact"),
        ({"points": [["a", "b", "c"]] * 2}, "points must be a numeric array"),
        ({"points": np.array([[0.0, np.nan, 0.0], [0.0, 0.0, 0.0]])}, r"points must be finite; rows \[0\]"),
        ({"normals": GOOD_N[:1]}, "normals must have the shape of points"),
        ({"normals": np.array([[np.inf, 0, 0], [1.0, 0, 0]])}, "normals must be finite"),
        ({"normals": np.array([[-1.0, 0, 0], [0.0, 0, 0]])}, r"normals must be non-zero .* rows \[1\]"),
        ({"distances": np.zeros(3)}, r"distances must have shape \(2,\)"),
        ({"distances": np.array([0.0, np.nan])}, "distances must be finite"),
        ({"mu": -0.1}, "mu must be a non-negative finite number"),
        ({"mu": float("nan")}, "mu must be a non-negative finite number"),
        ({"mu": "high"}, "mu must be a non-negative finite number"),
        ({"torque_weight": -1e-2}, "torque_weight must be"),
        ({"alpha": float("inf")}, "alpha must be"),
        ({"centre": np.zeros(2)}, r"centre must have shape \(3,\)"),
        ({"centre": [0.0, 0.0, np.nan]}, "centre must be finite"),
        ({"directions": np.zeros((4, 5))}, r"directions must have shape \(D, 6\)"),
        ({"directions": np.zeros((0, 6))}, "directions must hold at least one row"),
        ({"directions": np.vstack([np.eye(6)[:1], np.zeros((1, 6))])}, "no zero rows"),
        ({"directions": 1}, "res must be an integer >= 2"),
    ],
)
@pytest.mark.parametrize("fn", [generalized_q1, q1_per_direction, contact_supports])
def test_bad_inputs(fn, kwargs, message):
    kwargs = {"points": GOOD_P, "normals": GOOD_N, **kwargs}
    with pytest.raises(ValueError, match=message):
        fn(**kwargs)


def test_rotation_conversions_round_trip():
    from scipy.spatial.transform import Rotation

    from crossgrasp.geometry.rotations import matrix_to_quat, quat_to_matrix, rotvec_to_quat

    rng = np.random.default_rng(0)
    for _ in range(200):
        rv = rng.normal(size=3) * rng.uniform(0, 3)
        ref = Rotation.from_rotvec(rv)
        q = rotvec_to_quat(rv)
        np.testing.assert_allclose(quat_to_matrix(q), ref.as_matrix(), atol=1e-12)
        q2 = matrix_to_quat(ref.as_matrix())
        assert min(np.abs(q2 - ref.as_quat()).max(), np.abs(q2 + ref.as_quat()).max()) < 1e-12

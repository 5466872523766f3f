"""The depth camera: pinhole geometry on synthetic images, then PyBullet renders checked against the exact scene."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial import cKDTree

from crossgrasp.envs.poses import initial_pose
from crossgrasp.geometry.depth import depth_normals, depth_to_points, intrinsics_from_fov, look_at
from crossgrasp.geometry.rotations import matrix_to_quat, quat_to_matrix
from crossgrasp.hands import HandKinematics, load_hand
from crossgrasp.objects import load_object_set
from crossgrasp.sim.camera import (
    CameraConfig,
    fix_init_hand_pose,
    projection_matrix,
    render_depth,
    view_matrix,
)
from crossgrasp.sim.world import GraspWorld

TABLE, OBJECT, HAND = 1, 2, 3


def plane_depth(K: np.ndarray, T: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """The exact depth image of the plane z = 0 (inf where a ray misses it)."""
    H, W = shape
    v, u = np.mgrid[0:H, 0:W]
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones((H, W))], axis=-1)  # z_cam = 1
    dz = rays @ T[2, :3]  # world z component of each ray
    with np.errstate(divide="ignore"):
        depth = -T[2, 3] / dz
    return np.where(depth > 0, depth, np.inf)


# -- pure geometry ------------------------------------------------------------------------------------------------
def test_intrinsics_from_fov():
    K = intrinsics_from_fov(160, 120, 60.0)
    f = 60.0 / np.tan(np.deg2rad(30.0))
    np.testing.assert_allclose(K, [[f, 0, 79.5], [0, f, 59.5], [0, 0, 1]])
    for bad in [(0, 10, 60.0), (10, -1, 60.0), (10, 10, 0.0), (10, 10, 180.0), (10.5, 10, 60.0)]:
        with pytest.raises(ValueError):
            intrinsics_from_fov(*bad)


@pytest.mark.parametrize(
    ("eye", "target", "up"),
    [
        ((0.3, -0.4, 0.5), (0, 0, 0.05), (0, 0, 1)),
        ((1, 2, 3), (-1, 0, 0.5), (0, 0, 1)),
        ((0, 0, 1), (0, 0, 0), (0, 1, 0)),
    ],
)
def test_look_at_is_a_rotation_looking_at_the_target(eye, target, up):
    T = look_at(eye, target, up)
    R = T[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(T[:3, 3], eye)
    np.testing.assert_allclose(T[3], [0, 0, 0, 1])
    forward = np.subtract(target, eye) / np.linalg.norm(np.subtract(target, eye))
    np.testing.assert_allclose(R[:, 2], forward, atol=1e-12)  # optical axis toward the target
    assert R[:, 1] @ np.asarray(up, float) < 0  # image down is away from `up`
    # the target projects to the principal point
    K = intrinsics_from_fov(64, 48, 50.0)
    p = R.T @ (np.asarray(target, float) - T[:3, 3])
    np.testing.assert_allclose(K @ p / p[2], [K[0, 2], K[1, 2], 1.0], atol=1e-9)


def test_look_at_rejects_degenerate_views():
    with pytest.raises(ValueError, match="coincide"):
        look_at((1, 1, 1), (1, 1, 1))
    with pytest.raises(ValueError, match="parallel"):
        look_at((0, 0, 1), (0, 0, 0))  # straight down with up = z
    with pytest.raises(ValueError):
        look_at((0, 0), (0, 0, 0))


def test_straight_down_plane_backprojects_to_the_plane_with_up_normals():
    h = 0.4
    K = intrinsics_from_fov(32, 24, 70.0)
    T = look_at((0.1, -0.2, h), (0.1, -0.2, 0.0), up=(0.0, 1.0, 0.0))
    depth = np.full((24, 32), h)
    pts, pix = depth_to_points(depth, K, T, return_pixels=True)
    assert pts.shape == (24 * 32, 3) and pix.shape == (24 * 32, 2)
    np.testing.assert_allclose(pts[:, 2], 0.0, atol=1e-12)
    # row-major order; row 0 is the top of the image (world +y, the `up`), column 0 the left (world -x)
    np.testing.assert_array_equal(pix[:3], [[0, 0], [0, 1], [0, 2]])
    assert pts[0, 1] > pts[-1, 1] and pts[0, 0] < pts[31, 0]
    n = depth_normals(depth, K, T)
    assert n.shape == (24, 32, 3)
    np.testing.assert_allclose(n.reshape(-1, 3), np.tile([0.0, 0.0, 1.0], (24 * 32, 1)), atol=1e-12)


def test_oblique_plane_backprojects_to_the_plane_with_up_normals():
    K = intrinsics_from_fov(48, 40, 60.0)
    T = look_at((0.2, -0.2, 0.6), (0.0, 0.0, 0.0), up=(0.2, 0.1, 1.0))  # tilted (65 deg elevation) and rolled
    depth = plane_depth(K, T, (40, 48))
    assert np.isinf(depth).sum() == 0
    pts = depth_to_points(depth, K, T)
    np.testing.assert_allclose(pts[:, 2], 0.0, atol=1e-12)
    n = depth_normals(depth, K, T).reshape(-1, 3)
    np.testing.assert_allclose(n, np.tile([0.0, 0.0, 1.0], (len(n), 1)), atol=1e-9)


def test_mask_nan_and_nonpositive_pixels_are_skipped():
    K = intrinsics_from_fov(3, 2, 60.0)
    depth = np.array([[1.0, np.nan, 2.0], [-1.0, 0.0, np.inf]])
    pts, pix = depth_to_points(depth, K, np.eye(4), return_pixels=True)
    np.testing.assert_array_equal(pix, [[0, 0], [0, 2]])
    np.testing.assert_allclose(pts[:, 2], [1.0, 2.0])
    mask = np.array([[False, True, True], [True, True, True]])
    np.testing.assert_array_equal(depth_to_points(depth, K, np.eye(4), mask, return_pixels=True)[1], [[0, 2]])


def test_all_invalid_depth_gives_empty_arrays():
    K = intrinsics_from_fov(8, 6, 60.0)
    depth = np.full((6, 8), np.inf)
    pts, pix = depth_to_points(depth, K, np.eye(4), return_pixels=True)
    assert pts.shape == (0, 3) and pix.shape == (0, 2)
    assert depth_to_points(depth, K, np.eye(4)).shape == (0, 3)
    n = depth_normals(depth, K, np.eye(4))
    assert n.shape == (6, 8, 3) and not np.any(n)


def test_normals_do_not_bridge_depth_jumps_and_are_never_nan():
    K = intrinsics_from_fov(10, 10, 60.0)
    depth = np.full((10, 10), 1.0)
    depth[:, 5:] = 2.0  # a step: two fronto-parallel planes
    depth[0, 0] = np.inf
    depth[9, 9] = np.nan
    depth[4, 2] = 0.0
    n = depth_normals(depth, K, np.eye(4))
    assert np.all(np.isfinite(n))
    norms = np.linalg.norm(n, axis=-1)
    assert np.all((np.abs(norms - 1) < 1e-9) | (norms == 0))
    assert norms[0, 0] == 0 and norms[9, 9] == 0 and norms[4, 2] == 0
    found = norms > 0
    np.testing.assert_allclose(n[found], np.tile([0, 0, -1.0], (found.sum(), 1)), atol=1e-9)  # toward the camera
    lone = np.full((3, 3), np.inf)
    lone[1, 1] = 1.0
    assert not np.any(depth_normals(lone, intrinsics_from_fov(3, 3, 60.0), np.eye(4)))  # no neighbours: zeros


@pytest.mark.parametrize(
    ("depth", "K", "T", "match"),
    [
        (np.ones(5), np.eye(3), np.eye(4), "depth"),
        (np.ones((0, 4)), np.eye(3), np.eye(4), "depth"),
        (np.ones((4, 4)), np.eye(4), np.eye(4), "K"),
        (np.ones((4, 4)), np.diag([0.0, 1.0, 1.0]), np.eye(4), "focal"),
        (np.ones((4, 4)), np.diag([1.0, -2.0, 1.0]), np.eye(4), "focal"),
        (np.ones((4, 4)), np.eye(3), np.eye(3), "camera_to_world"),
        (np.ones((4, 4)), np.eye(3), np.diag([1.0, 1.0, -1.0, 1.0]), "rotation"),
        (np.ones((4, 4)), np.eye(3), np.diag([2.0, 1.0, 1.0, 1.0]), "rotation"),
    ],
)
def test_bad_inputs_raise(depth, K, T, match):
    with pytest.raises(ValueError, match=match):
        depth_to_points(depth, K, T)
    with pytest.raises(ValueError, match=match):
        depth_normals(depth, K, T)


def test_mask_of_the_wrong_shape_raises():
    with pytest.raises(ValueError, match="mask"):
        depth_to_points(np.ones((4, 4)), np.eye(3), np.eye(4), np.ones((4, 5), dtype=bool))


def test_camera_config_validates_and_orbits():
    cam = CameraConfig()
    T = cam.camera_to_world()
    assert np.linalg.norm(T[:3, 3] - np.asarray(cam.target)) == pytest.approx(0.5, abs=1e-3)
    elevation = np.degrees(np.arcsin(-T[2, 2]))  # the optical axis points down at the elevation angle
    assert elevation == pytest.approx(50.0, abs=0.1)
    orbit = CameraConfig.orbit()
    np.testing.assert_allclose(orbit.eye, cam.eye, atol=1e-4)
    with pytest.raises(ValueError):
        CameraConfig(near=0.5, far=0.1)
    with pytest.raises(ValueError):
        CameraConfig(width=0)
    with pytest.raises(ValueError):
        CameraConfig(eye=(0, 0, 1), target=(0, 0, 0))  # up parallel to the view


@pytest.mark.parametrize("palm", ["along", "facing"])
def test_fix_init_pose(palm):
    cam = CameraConfig()
    C = cam.camera_to_world()
    centre = np.array([0.01, 0.0, 0.03])
    T = fix_init_hand_pose(cam, centre, palm=palm)
    R = T[:3, :3]
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert R[:, 1] @ np.array([0.0, 0.0, 1.0]) < 0  # thumb (hand -y) up
    if palm == "along":
        np.testing.assert_allclose(R[:, 0], C[:3, 2], atol=1e-12)  # fingers along the optical axis
        assert abs(R[:, 2] @ C[:3, 2]) < 1e-12  # palm plane parallel to it
    else:
        np.testing.assert_allclose(R[:, 2], C[:3, 2], atol=1e-12)  # palm normal along the optical axis
    palm_world = T[:3, :3] @ centre + T[:3, 3]
    np.testing.assert_allclose((palm_world - C[:3, 3]) @ C[:3, :3], [0.15, 0.0, 0.0], atol=1e-12)
    with pytest.raises(ValueError):
        fix_init_hand_pose(cam, centre, palm="sideways")


# -- rendering (PyBullet) -----------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def scene():
    """A world with a smoke cylinder on the table and the allegro hand in view (50 deg elevation, beside the object)."""
    spec = load_hand("allegro")
    kin = HandKinematics(spec, num_surface_points=64, dtype=torch.float64)
    asset = load_object_set("smoke").get("cylinder_r25mm_h100mm")
    world = GraspWorld(spec)
    pos, _ = world.set_object(asset.urdf_path())
    T_hand = initial_pose(pos, 0.20, np.deg2rad(50.0), np.deg2rad(-60.0), kin.palm_centre.numpy())
    T_root = T_hand @ kin.root_in_hand.numpy()
    world.reset_hand(T_root[:3, 3], matrix_to_quat(T_root[:3, :3]), np.asarray(spec.rest_pose))
    labels = {world.table: TABLE, world.object: OBJECT, world.hand.body: HAND}
    frame = render_depth(world.client, CameraConfig(), labels)
    yield world, asset, kin, labels, frame
    world.close()


def test_matrices_match_pybullets_own_helpers(scene):
    world = scene[0]
    cam = CameraConfig()
    expected = world.client.computeViewMatrix(list(cam.eye), list(cam.target), list(cam.up))
    np.testing.assert_allclose(view_matrix(cam.camera_to_world()), expected, atol=1e-6)
    P = projection_matrix(cam.intrinsics(), cam.width, cam.height, cam.near, cam.far)
    expected = world.client.computeProjectionMatrixFOV(cam.fov_y_deg, cam.width / cam.height, cam.near, cam.far)
    np.testing.assert_allclose(P, expected, atol=1e-6)


def test_frame_shapes_and_labels(scene):
    world, _, _, labels, frame = scene
    cam = CameraConfig()
    assert frame.depth.shape == (cam.height, cam.width) and frame.depth.dtype == np.float32
    assert frame.segmentation.dtype == np.int8 and frame.body.dtype == np.int32
    np.testing.assert_allclose(frame.intrinsics, cam.intrinsics())
    np.testing.assert_allclose(frame.camera_to_world, cam.camera_to_world())
    for body, label in labels.items():
        np.testing.assert_array_equal(frame.mask(label), frame.body == body)
    miss = frame.body < 0
    assert miss.any()  # the top rows look past the table's far edge
    assert np.all(np.isinf(frame.depth[miss])) and np.all(frame.segmentation[miss] == 0)
    assert np.all(np.isfinite(frame.depth[~miss]))
    unlabelled = render_depth(world.client, cam, {world.object: 5})
    assert set(np.unique(unlabelled.segmentation).tolist()) == {0, 5}
    with pytest.raises(ValueError, match="label"):
        render_depth(world.client, cam, {world.object: 200})
    with pytest.raises(ValueError, match="body id"):
        render_depth(world.client, cam, {None: 2})


def test_object_pixels_lie_on_the_exact_mesh(scene):
    world, asset, _, _, frame = scene
    pts = depth_to_points(frame.depth, frame.intrinsics, frame.camera_to_world, frame.mask(OBJECT))
    assert len(pts) > 100
    pos, quat = world.object_pose()
    local = (pts - pos) @ quat_to_matrix(quat)  # into the object (mesh) frame
    d = asset.query().unsigned_distance(local)
    # measured at 128 x 128: 95th percentile ~0.2 um, max ~0.2 um (the smoke primitives' visual mesh is exact and the
    # depth buffer is float32); YCB objects, whose URDF visual mesh is decimated, measured p95 <= 0.14 mm, max <= 0.53 mm
    assert np.percentile(d, 95) < 5e-4 and d.max() < 1e-3


def test_table_pixels_lie_on_the_table_top(scene):
    _, _, _, _, frame = scene
    pts = depth_to_points(frame.depth, frame.intrinsics, frame.camera_to_world, frame.mask(TABLE))
    assert len(pts) > 5000
    assert np.abs(pts[:, 2]).max() < 1e-4  # measured: < 1 um
    n = depth_normals(frame.depth, frame.intrinsics, frame.camera_to_world)[frame.mask(TABLE)]
    found = np.linalg.norm(n, axis=1) > 0
    assert found.mean() > 0.95
    assert np.percentile(n[found] @ [0.0, 0.0, 1.0], 5) > 0.999  # away from silhouettes, straight up


def test_hand_pixels_carry_the_hand_label(scene):
    world, _, _, _, frame = scene
    hand = frame.mask(HAND)
    assert hand.sum() > 500
    pts = depth_to_points(frame.depth, frame.intrinsics, frame.camera_to_world, hand)
    lo, hi = (np.asarray(a) for a in world.client.getAABB(world.hand.body))
    for link in range(world.client.getNumJoints(world.hand.body)):
        a, b = world.client.getAABB(world.hand.body, link)
        lo, hi = np.minimum(lo, a), np.maximum(hi, b)
    assert np.all((pts > lo - 1e-3) & (pts < hi + 1e-3))


def test_only_the_camera_facing_side_of_the_object_is_seen(scene):
    world, asset, _, _, frame = scene
    pts = depth_to_points(frame.depth, frame.intrinsics, frame.camera_to_world, frame.mask(OBJECT))
    pos, quat = world.object_pose()
    R = quat_to_matrix(quat)
    _, normals = asset.query().closest((pts - pos) @ R)
    eye = frame.camera_to_world[:3, 3]
    facing = np.einsum("ij,ij->i", normals @ R.T, eye - pts)
    assert np.mean(facing > 0) > 0.99  # on the side facing the camera (grazing rims aside)
    surface, _ = asset.surface_points()
    surface = surface @ R.T + pos
    seen = cKDTree(pts).query(surface, distance_upper_bound=0.006)[0] < np.inf
    assert 0.1 < seen.mean() < 0.6  # a part of the surface, not all of it


def test_hand_out_of_view_is_not_rendered(scene):
    world, _, kin, labels, _ = scene
    state = world.save_state()
    try:
        cam = CameraConfig()
        T = fix_init_hand_pose(cam, kin.palm_centre.numpy()) @ kin.root_in_hand.numpy()
        world.reset_hand(T[:3, 3], matrix_to_quat(T[:3, :3]), np.asarray(kin.spec.rest_pose))
        frame = render_depth(world.client, cam, labels)
        assert not frame.mask(HAND).any()
        assert frame.mask(OBJECT).sum() > 100
    finally:
        world.restore_state(state)

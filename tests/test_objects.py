"""Tests of crossgrasp.objects: sets, filters, validation, surface points, queries, cache, collision parts, URDF."""

from __future__ import annotations

import hashlib
import os
import pickle
import re
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh

import crossgrasp.objects as objects_pkg
from crossgrasp.io import atomic_write_bytes
from crossgrasp.objects import (
    InvalidMeshError,
    MeshQuery,
    ObjectAsset,
    list_object_sets,
    load_object_set,
    surface_point_count,
    validate_mesh,
)
from crossgrasp.objects import cache as cache_mod
from crossgrasp.objects.filters import (
    RANDOM_URDF_REMOVED,
    YCB_MAX_VOLUME_M3,
    YCB_REMOVED,
    random_urdf_removal_reason,
)
from crossgrasp.objects.procedural import FAMILIES, generate, generate_shape
from crossgrasp.objects.sources import PrimitiveSource, ProceduralSource, ycb_stl_dir

FILTER_MD = Path(objects_pkg.__file__).with_name("YCB_FILTER.md")


@pytest.fixture(autouse=True)
def _private_cache(tmp_path, monkeypatch):
    """Every test gets its own empty cache: the real one is never touched."""
    monkeypatch.setenv("CROSSGRASP_CACHE", str(tmp_path / "cache"))


def _asset(source, name="obj") -> ObjectAsset:
    return ObjectAsset(name, "test", source)


# ------------------------------------------------------------------------------------------------------- the sets
def test_sets_exist_with_sizes():
    assert {"train", "ycb", "smoke"} <= set(list_object_sets())
    train, ycb, smoke = (load_object_set(n) for n in ("train", "ycb", "smoke"))
    assert len(train) >= 300
    assert len(smoke) == 4
    documented = re.search(r"Kept: (\d+) of (\d+)\. Removed: (\d+)\.", FILTER_MD.read_text())
    assert documented, "YCB_FILTER.md must state the kept/removed counts"
    kept, total, removed = map(int, documented.groups())
    assert len(ycb) == kept == total - removed
    assert total == len(list(ycb_stl_dir().glob("*.stl"))) == 78
    assert not set(train.names) & set(ycb.names)


def test_set_loading_is_lazy_and_cheap():
    t0 = time.perf_counter()
    train = load_object_set("train")
    assert time.perf_counter() - t0 < 2.0
    obj = train.get(train.names[0])
    assert obj._mesh is None  # nothing processed until used


def test_deterministic_order_and_limit():
    a, b = load_object_set("train"), load_object_set("train")
    assert a.names == b.names
    assert load_object_set("train", limit=7).names == a.names[:7]
    ycb = load_object_set("ycb")
    assert ycb.names == sorted(ycb.names)
    assert [o.name for o in load_object_set("smoke")] == load_object_set("smoke").names


def test_unknown_set_and_object_list_valid_names():
    with pytest.raises(ValueError, match="valid sets: train, ycb, smoke"):
        load_object_set("kit")
    smoke = load_object_set("smoke")
    with pytest.raises(ValueError, match="cube_50mm"):
        smoke.get("cube_5mm")
    assert smoke.get("cube_50mm") is smoke.get("cube_50mm")


def test_train_set_families():
    train = load_object_set("train")
    blobs = [n for n in train.names if n.startswith("blob_")]
    procs = [n for n in train.names if n.startswith("proc_")]
    assert len(blobs) == 1000 - len(RANDOM_URDF_REMOVED)
    assert {n.split("_")[1] for n in procs} == set(FAMILIES)


def test_smoke_objects_are_exact():
    smoke = load_object_set("smoke")
    np.testing.assert_allclose(smoke.get("cube_50mm").extents, [0.05] * 3, atol=1e-12)
    np.testing.assert_allclose(smoke.get("box_40x60x80mm").extents, [0.04, 0.06, 0.08], atol=1e-12)
    cyl = smoke.get("cylinder_r25mm_h100mm")
    np.testing.assert_allclose(cyl.extents, [0.05, 0.05, 0.10], atol=1e-4)
    sphere = smoke.get("sphere_r30mm")
    assert abs(sphere.volume - 4 / 3 * np.pi * 0.03**3) / sphere.volume < 0.02
    for obj in smoke:
        assert obj.watertight and obj.mass == 0.1
        np.testing.assert_allclose(obj.mesh.center_mass, 0.0, atol=1e-9)  # origin at the centre of mass


def test_procedural_is_seeded_and_graspable():
    for family in FAMILIES:
        a, pa = generate(family, 5)
        b, _ = generate(family, 5)
        c, _ = generate(family, 5, seed=1)
        np.testing.assert_array_equal(a.vertices, b.vertices)
        assert pa["family"] == family
        assert a.is_watertight and a.volume > 0, family
        assert not np.array_equal(a.vertices, c.vertices) or len(a.vertices) != len(c.vertices)
        assert a.extents.min() >= 0.015 and a.extents.max() <= 0.20, family
    assert generate_shape("mug", 0).pieces is not None and generate_shape("box", 0).pieces is None


def test_object_frame_is_source_shifted_by_com():
    obj = _asset(ProceduralSource("mug", 2), "mug")
    raw = generate("mug", 2)[0]
    np.testing.assert_allclose(obj.mesh.bounds, raw.bounds - obj.source_com, atol=1e-12)
    np.testing.assert_allclose(obj.mesh.center_mass, 0.0, atol=1e-9)


# ----------------------------------------------------------------------------------------------------- the filters
def test_ycb_filter_document_lists_every_removed_object():
    text = FILTER_MD.read_text()
    removed_section = text.split("## Removed")[1].split("## Kept")[0]
    for name, reason in YCB_REMOVED.items():
        row = next((line for line in removed_section.splitlines() if line.startswith(f"| {name} |")), None)
        assert row is not None, f"{name} missing from YCB_FILTER.md"
        assert reason in row
    all_names = {p.stem for p in ycb_stl_dir().glob("*.stl")}
    kept = set(load_object_set("ycb").names)
    assert all_names - kept == set(YCB_REMOVED)


@pytest.mark.slow
def test_ycb_volumes_pass_the_filter():
    ycb = load_object_set("ycb")
    for obj in ycb:
        assert obj.volume <= YCB_MAX_VOLUME_M3, obj.name
    for name in YCB_REMOVED:
        mesh = validate_mesh(ycb_stl_dir() / f"{name}.stl", name)
        assert mesh.volume > YCB_MAX_VOLUME_M3, name


@pytest.mark.slow
def test_train_and_ycb_share_no_mesh():
    def raw_digest(obj):
        m = obj.source.load()
        return cache_mod.mesh_digest(m.vertices, m.faces)

    train, ycb = load_object_set("train"), load_object_set("ycb")
    ycb_processed = {o.content_hash for o in ycb}
    ycb_raw = {raw_digest(o) for o in ycb}
    ycb_bytes = {hashlib.sha256(Path(o.source.path).read_bytes()).hexdigest() for o in ycb}
    for obj in train:
        assert obj.content_hash not in ycb_processed, obj.name
        assert raw_digest(obj) not in ycb_raw, obj.name
        path = getattr(obj.source, "urdf", None)
        if path:
            obj_file = Path(path).with_suffix(".obj")
            assert hashlib.sha256(obj_file.read_bytes()).hexdigest() not in ycb_bytes


@pytest.mark.slow
def test_train_objects_are_valid_and_graspable():
    for obj in load_object_set("train"):
        assert random_urdf_removal_reason(obj.extents) is None, obj.name
        assert obj.volume > 0


# ------------------------------------------------------------------------------------------------------ validation
def test_validate_rejects_missing_file(tmp_path):
    with pytest.raises(InvalidMeshError, match="not loadable"):
        validate_mesh(tmp_path / "nope.obj", "ghost")


def test_validate_rejects_unparseable_file(tmp_path):
    bad = tmp_path / "bad.stl"
    bad.write_bytes(b"\x00\x01garbage")
    with pytest.raises(InvalidMeshError, match="bad"):
        validate_mesh(bad, "bad")


def test_validate_rejects_empty_mesh():
    with pytest.raises(InvalidMeshError, match="empty"):
        validate_mesh(trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=int)), "empty")


def test_validate_rejects_nan_vertices():
    m = trimesh.creation.box((0.05, 0.05, 0.05))
    v = m.vertices.copy()
    v[0, 0] = np.nan
    with pytest.raises(InvalidMeshError, match="non-finite"):
        validate_mesh(trimesh.Trimesh(v, m.faces, process=False), "nan")


def test_validate_rejects_flat_sheet():
    sheet = trimesh.Trimesh(
        [[0, 0, 0], [0.1, 0, 0], [0.1, 0.1, 0], [0, 0.1, 0]],
        [[0, 1, 2], [0, 2, 3], [0, 2, 1], [0, 3, 2]],
        process=False,
    )
    with pytest.raises(InvalidMeshError, match=r"degenerate extents.*volume 0"):
        validate_mesh(sheet, "sheet")


def test_validate_rejects_tiny_volume_and_absurd_size():
    with pytest.raises(InvalidMeshError, match="volume"):
        validate_mesh(trimesh.creation.box((0.002, 0.002, 0.002)), "speck")
    with pytest.raises(InvalidMeshError, match="absurd size"):
        validate_mesh(trimesh.creation.box((2.0, 0.1, 0.1)), "beam")


def test_validate_repairs_ycb_debris():
    # 025_mug carries 12 debris faces (coincident pairs) that make it non-manifold; the repair removes them.
    path = ycb_stl_dir() / "025_mug.stl"
    assert not trimesh.load(path, force="mesh").is_watertight
    assert validate_mesh(path, "025_mug").is_watertight


def test_invalid_object_raises_on_use():
    obj = _asset(PrimitiveSource("box", (0.0, 0.05, 0.05)), "flat")
    with pytest.raises(InvalidMeshError, match="degenerate"):
        obj.mesh  # noqa: B018


# -------------------------------------------------------------------------------------------------- surface points
def test_surface_point_count_rule():
    assert surface_point_count([0.05, 0.05, 0.05]) == 625  # 0.125 dm^3 * 5000
    assert surface_point_count([0.01, 0.01, 0.01]) == 50  # clipped below
    assert surface_point_count([0.5, 0.5, 0.5]) == 50_000  # clipped above


@pytest.mark.parametrize("name", ["sphere_r30mm", "box_40x60x80mm", "cylinder_r25mm_h100mm"])
def test_surface_points_on_mesh_with_outward_normals(name):
    obj = load_object_set("smoke").get(name)
    pts, normals = obj.surface_points()
    assert pts.shape == normals.shape == (surface_point_count(obj.extents), 3)
    q = obj.query()
    assert np.abs(q.unsigned_distance(pts)).max() < 1e-4
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-9)
    assert (q.signed_distance(pts + 1e-3 * normals) > 0).all()
    assert (q.signed_distance(pts - 1e-3 * normals) < 0).all()


def test_surface_points_deterministic_and_spread():
    obj = load_object_set("smoke").get("cube_50mm")
    a, _ = obj.surface_points()
    fresh = load_object_set("smoke").get("cube_50mm")
    b, _ = fresh.surface_points()
    np.testing.assert_array_equal(a, b)
    # Poisson-disk: no two points much closer than the typical spacing.
    d = np.linalg.norm(a[:, None] - a[None], axis=-1) + np.eye(len(a))
    spacing = np.sqrt(obj.mesh.area / len(a))
    assert d.min() > 0.3 * spacing


def test_surface_points_on_a_concave_mesh():
    obj = _asset(ProceduralSource("mug", 0), "mug")
    pts, normals = obj.surface_points()
    q = obj.query()
    assert np.abs(q.unsigned_distance(pts)).max() < 1e-4
    assert (q.signed_distance(pts + 5e-4 * normals) > 0).mean() > 0.995  # walls are >= 4 mm thick


# ----------------------------------------------------------------------------------------------------------- query
def test_sphere_signed_distance_is_analytic():
    r = 0.03
    q = load_object_set("smoke").get("sphere_r30mm").query()
    rng = np.random.default_rng(0)
    p = rng.uniform(-0.08, 0.08, size=(4000, 3))
    d = q.signed_distance(p)
    # icosphere (subdivisions 3): facets lie at most r (1 - cos(edge/2r)) ~ 0.12 mm inside the sphere
    np.testing.assert_allclose(d, np.linalg.norm(p, axis=1) - r, atol=3e-4)
    assert ((d < 0) == (np.linalg.norm(p, axis=1) < r - 3e-4))[np.abs(np.linalg.norm(p, axis=1) - r) > 3e-4].all()
    closest, normals = q.closest(p)
    np.testing.assert_allclose(np.linalg.norm(closest, axis=1), r, atol=3e-4)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-9)
    radial = closest / np.linalg.norm(closest, axis=1, keepdims=True)
    assert ((normals * radial).sum(axis=1) > 0.95).all()  # outward


def test_closest_points_on_a_box():
    q = MeshQuery(trimesh.creation.box((0.1, 0.1, 0.1)))
    pts, normals = q.closest(np.array([[0.2, 0.0, 0.01], [0.0, 0.0, -0.01]]))
    np.testing.assert_allclose(pts, [[0.05, 0.0, 0.01], [0.0, 0.0, -0.05]], atol=1e-6)
    np.testing.assert_allclose(normals, [[1, 0, 0], [0, 0, -1]], atol=1e-9)
    np.testing.assert_allclose(
        q.signed_distance(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.1]])), [-0.05, 0.05], atol=1e-6
    )


def test_query_on_open_mesh_uses_hull_for_sign():
    box = trimesh.creation.box((0.1, 0.1, 0.1))
    open_box = trimesh.Trimesh(box.vertices, box.faces[:-2], process=False)  # one side missing
    assert not open_box.is_watertight
    q = MeshQuery(open_box)
    d = q.signed_distance(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.2]]))
    assert d[0] < 0 < d[1]
    np.testing.assert_allclose(np.abs(d), [0.05, 0.15], atol=1e-6)


def test_query_rejects_bad_shapes():
    q = load_object_set("smoke").get("cube_50mm").query()
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        q.signed_distance(np.zeros((4, 2)))


def test_asset_pickles_without_its_query():
    obj = load_object_set("smoke").get("cube_50mm")
    obj.query()
    clone = pickle.loads(pickle.dumps(obj))
    assert clone._query is None
    assert clone.query().signed_distance(np.zeros((1, 3)))[0] < 0


# ----------------------------------------------------------------------------------------------------------- cache
def _cache_files(kind: str) -> list[Path]:
    root = cache_mod.cache_root() / kind
    return sorted(root.iterdir()) if root.is_dir() else []


def test_cache_lives_under_the_env_var(tmp_path):
    assert cache_mod.cache_root() == tmp_path / "cache" / "objects"


def test_cache_second_call_is_a_fast_hit():
    src = ProceduralSource("superquadric", 1)
    t0 = time.perf_counter()
    first = _asset(src).surface_points()[0]
    t_first = time.perf_counter() - t0
    t0 = time.perf_counter()
    second = _asset(src).surface_points()[0]  # a fresh asset: only the disk cache can help
    t_second = time.perf_counter() - t0
    np.testing.assert_array_equal(first, second)
    assert len(_cache_files("points")) == 1
    assert t_second < max(0.5 * t_first, 0.05)


def test_changed_mesh_or_parameter_gives_a_different_key():
    a = _asset(PrimitiveSource("box", (0.05, 0.05, 0.05)))
    b = _asset(PrimitiveSource("box", (0.05, 0.05, 0.051)))
    assert a.content_hash != b.content_hash
    a.surface_points()
    b.surface_points()
    assert len(_cache_files("points")) == 2
    c = _asset(PrimitiveSource("box", (0.05, 0.05, 0.05)))
    c.surface_seed = 1
    c.surface_points()
    assert len(_cache_files("points")) == 3
    k = cache_mod.content_key("parts", {"max_parts": 16}, mesh_digest=a.content_hash)
    assert k != cache_mod.content_key("parts", {"max_parts": 8}, mesh_digest=a.content_hash)


def test_truncated_npz_is_rebuilt(caplog):
    src = PrimitiveSource("box", (0.04, 0.06, 0.08))
    good = _asset(src).surface_points()[0]
    (entry,) = _cache_files("points")
    entry.write_bytes(entry.read_bytes()[: entry.stat().st_size // 2])
    with caplog.at_level("WARNING"):
        again = _asset(src).surface_points()[0]
    assert "corrupt cache entry" in caplog.text
    np.testing.assert_array_equal(good, again)
    with np.load(entry) as z:  # rewritten whole
        assert z["points"].shape == good.shape


def test_corrupt_parts_entry_is_rebuilt(caplog):
    src = ProceduralSource("mallet", 0)
    parts = _asset(src).collision_parts()
    parts[0].write_text("v 0 0 0\n")  # truncated/modified part file
    with caplog.at_level("WARNING"):
        again = _asset(src).collision_parts()
    assert "corrupt cache entry" in caplog.text
    assert trimesh.load(again[0], force="mesh").is_convex


@pytest.mark.parametrize("kind", ["npz", "dir"])
def test_concurrent_misses_build_an_entry_once(kind):
    """Two builders missing the same entry at once: one builds, the other waits on its lock and reads the entry
    (before the lock both built it, e.g. two evaluation workers on a cold cache)."""
    import threading

    calls, key = [], cache_mod.content_key("demo", {"n": 1}, mesh_bytes=kind.encode())

    def build_npz():
        calls.append(1)
        time.sleep(0.3)
        return {"x": np.arange(3)}

    def build_dir(folder):
        calls.append(1)
        time.sleep(0.3)
        (folder / "a.txt").write_text("a")
        return {"n": 1}

    def ask():
        if kind == "npz":
            out.append(cache_mod.load_or_build_npz("demo", "obj", key, build_npz)["x"].tolist())
        else:
            path, meta = cache_mod.load_or_build_dir("demo", "obj", key, build_dir)
            out.append([(path / "a.txt").read_text(), meta])

    out: list = []
    threads = [threading.Thread(target=ask) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(calls) == 1 and len(out) == 2 and out[0] == out[1]


def test_cache_writes_are_atomic(tmp_path):
    obj = _asset(ProceduralSource("ring", 0))
    obj.surface_points()
    obj.urdf_path()
    leftovers = [p for p in (tmp_path / "cache").rglob("*") if p.name.startswith(".tmp-")]
    assert leftovers == []
    # A failing writer leaves nothing behind and the old file intact.
    target = tmp_path / "x" / "f.bin"
    atomic_write_bytes(target, b"old")

    class Boom(Exception):
        pass

    def failing_build(folder):
        (folder / "half.obj").write_text("v 0 0 0\n")
        raise Boom

    with pytest.raises(Boom):
        cache_mod.load_or_build_dir("parts", "boom", "0" * 64, failing_build)
    assert target.read_bytes() == b"old"
    assert not any(p.name.startswith(".tmp-") for p in (tmp_path / "cache").rglob("*"))
    assert not (cache_mod.cache_root() / "parts" / f"boom-{'0' * 24}").exists()


# ------------------------------------------------------------------------------------------------- collision parts
def _is_convex(path: Path) -> bool:
    m = trimesh.load(path, force="mesh")
    return bool(m.is_convex) or abs(m.volume - m.convex_hull.volume) <= 1e-6 * m.convex_hull.volume


def test_convex_shape_gives_one_part():
    for name in ("cube_50mm", "sphere_r30mm"):
        parts = load_object_set("smoke").get(name).collision_parts()
        assert len(parts) == 1 and _is_convex(parts[0])
        assert len(trimesh.load(parts[0], force="mesh").vertices) <= 64


def test_mug_gives_several_convex_parts():
    obj = _asset(ProceduralSource("mug", 1), "mug")
    parts = obj.collision_parts()
    assert 1 < len(parts) <= 16
    assert all(_is_convex(p) for p in parts)
    # together the parts cover the mug and stay close to it
    union = trimesh.util.concatenate([trimesh.load(p, force="mesh") for p in parts])
    assert np.all(union.bounds[0] >= obj.mesh.bounds[0] - 1e-3) and np.all(union.bounds[1] <= obj.mesh.bounds[1] + 1e-3)
    assert np.all(np.abs(union.bounds - obj.mesh.bounds) < 2e-3)


def test_blob_uses_its_own_convex_pieces():
    train = load_object_set("train")
    obj = train.get("blob_000")
    parts = obj.collision_parts()
    assert 1 < len(parts) <= 16 and all(_is_convex(p) for p in parts)
    assert obj.watertight and obj.mesh.body_count == 1


@pytest.mark.parametrize("name", ["blob_296", "blob_086"])
def test_blob_unions_stay_closed(name):
    # 296: merging its coincident pinch-point vertices would open it; 086: zero-area slivers from the union.
    obj = load_object_set("train").get(name)
    assert obj.watertight
    q = obj.query()
    _, normals = q.closest(obj.mesh.vertices[:500] * 1.01)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-9)


def test_query_normals_are_unit_on_degenerate_faces():
    box = trimesh.creation.box((0.05, 0.05, 0.05))
    v = np.vstack([box.vertices, box.vertices[[0]]])  # a duplicate vertex makes a zero-area face
    f = np.vstack([box.faces, [[0, 8, 1]]])
    q = MeshQuery(trimesh.Trimesh(v, f, process=False))
    np.testing.assert_allclose(np.linalg.norm(q._face_normals, axis=1), 1.0, atol=1e-9)


@pytest.mark.slow
def test_decomposition_of_a_ycb_object():
    obj = load_object_set("ycb").get("048_hammer")
    t0 = time.perf_counter()
    parts = obj.collision_parts()
    assert time.perf_counter() - t0 < 120
    assert 1 < len(parts) <= 16 and all(_is_convex(p) for p in parts)


# ------------------------------------------------------------------------------------------------------------ URDF
@pytest.mark.parametrize("source", [PrimitiveSource("box", (0.04, 0.06, 0.08)), ProceduralSource("mug", 0)])
def test_urdf_loads_in_pybullet_and_rests_on_a_plane(source):
    pybullet = pytest.importorskip("pybullet")
    import pybullet_data
    from pybullet_utils.bullet_client import BulletClient

    obj = _asset(source)
    path = obj.urdf_path()
    client = BulletClient(connection_mode=pybullet.DIRECT)
    try:
        client.setGravity(0, 0, -10)
        client.setAdditionalSearchPath(pybullet_data.getDataPath())
        client.loadURDF("plane.urdf")
        body = client.loadURDF(str(path), [0, 0, 0.15], flags=pybullet.URDF_USE_INERTIA_FROM_FILE)
        info = client.getDynamicsInfo(body, -1)
        assert info[0] == pytest.approx(0.1)
        np.testing.assert_allclose(sorted(info[2]), sorted(np.linalg.eigvalsh(obj.inertia)), rtol=1e-4)
        assert client.getNumJoints(body) == 0
        assert len(client.getCollisionShapeData(body, -1)) == len(obj.collision_parts())
        poses = []
        for _ in range(1200):  # 5 s at 240 Hz
            client.stepSimulation()
            poses.append(client.getBasePositionAndOrientation(body))
        # at rest: the pose no longer changes over the last 0.5 s (velocities can read a spurious few mm/s)
        (p0, q0), (p1, q1) = poses[-121], poses[-1]
        assert np.linalg.norm(np.subtract(p1, p0)) < 1e-4
        assert 2 * np.arccos(min(1.0, abs(float(np.dot(q0, q1))))) < 1e-3
        # PyBullet's base frame is the principal inertial frame: object frame = base * inverse(local inertial frame)
        base_pos, base_orn = client.getBasePositionAndOrientation(body)
        local_pos, local_orn = info[3], info[4]
        pos, orn = client.multiplyTransforms(base_pos, base_orn, *client.invertTransform(local_pos, local_orn))
        R = np.array(client.getMatrixFromQuaternion(orn)).reshape(3, 3)
        verts = np.concatenate([trimesh.load(p, force="mesh").vertices for p in obj.collision_parts()]) @ R.T + pos
        assert abs(verts[:, 2].min()) < 3e-3  # rests on the plane, not through it nor above it
        if isinstance(source, PrimitiveSource):
            np.testing.assert_allclose(orn, [0, 0, 0, 1], atol=1e-3)  # the box stays upright
        else:  # the mug stands upright: its object z axis stays vertical
            assert R[2, 2] > 0.999
    finally:
        client.disconnect()


def test_urdf_content():
    obj = load_object_set("smoke").get("box_40x60x80mm")
    text = obj.urdf_path().read_text()
    assert '<mass value="0.1"/>' in text
    assert text.count("<collision") == len(obj.collision_parts()) == 1
    assert 'filename="visual.obj"' in text
    for f in re.findall(r'filename="([^"]+)"', text):
        assert (obj.urdf_path().parent / f).is_file()
    # a box's principal axes are its own: no rotation of the inertial frame
    assert 'rpy="0 0 0"' in text.split("<inertial>")[1]
    m = 0.1
    expected = m / 12 * np.array([0.06**2 + 0.08**2, 0.04**2 + 0.08**2, 0.04**2 + 0.06**2])
    np.testing.assert_allclose(np.diag(obj.inertia), expected, rtol=1e-9)


def test_visual_mesh_is_simplified():
    obj = _asset(ProceduralSource("superquadric", 0))  # 5120 faces
    visual = trimesh.load(obj.urdf_path().parent / "visual.obj", force="mesh")
    assert len(visual.faces) <= 5000


def test_cache_dir_env_default(monkeypatch):
    monkeypatch.delenv("CROSSGRASP_CACHE")
    assert cache_mod.cache_root() == Path(os.path.expanduser("~/.cache/crossgrasp")) / "objects"


# -- a user's own folder of meshes --------------------------------------------------------------------------------------
@pytest.fixture
def mesh_folder(tmp_path):
    """Two good meshes in millimetres (with objects.yaml saying so) beside four that cannot be used."""
    trimesh.creation.box((40, 50, 60)).export(tmp_path / "block.stl")
    trimesh.creation.cylinder(radius=30, height=90).export(tmp_path / "can.obj")
    trimesh.creation.box((200, 150, 100)).export(tmp_path / "crate.ply")  # 3 dm^3: the paper's volume filter
    trimesh.Trimesh([[0, 0, 0], [50, 0, 0], [0, 50, 0]], [[0, 1, 2]]).export(tmp_path / "sheet.stl")
    (tmp_path / "broken.obj").write_text("v 1 2\nf 1 2 9\n")
    trimesh.creation.box((5000, 10, 10)).export(tmp_path / "beam.stl")  # 5 m long
    (tmp_path / "notes.txt").write_text("not a mesh")
    (tmp_path / "objects.yaml").write_text("scale: 0.001  # mm\n")
    return tmp_path


def test_folder_of_meshes_is_an_object_set(mesh_folder):
    s = load_object_set(str(mesh_folder))
    assert s.names == ["block", "can"] and s.name == str(mesh_folder)
    assert s.get("block").extents.round(4).tolist() == [0.04, 0.05, 0.06]  # scaled to metres by objects.yaml
    assert set(s.removed) == {"crate.ply", "sheet.stl", "broken.obj", "beam.stl"}
    assert "volume 3.000 dm^3 > 1.5 dm^3 (paper filter)" in s.removed["crate.ply"]
    assert "degenerate extents" in s.removed["sheet.stl"]
    assert "not loadable" in s.removed["broken.obj"]
    assert "absurd size" in s.removed["beam.stl"]
    assert s.get("can").urdf_path().is_file()  # decomposed and cached like the shipped objects
    assert load_object_set(str(mesh_folder), limit=1).names == ["block"]


def test_folder_removals_are_reported_not_silent(mesh_folder, caplog):
    with caplog.at_level("WARNING", logger="crossgrasp.objects.folder"):
        load_object_set(str(mesh_folder))
    assert sum("left out" in r.message for r in caplog.records) == 4


def test_folder_errors_name_the_problem(tmp_path, mesh_folder):
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="holds no mesh file"):
        load_object_set(str(tmp_path / "empty"))
    (mesh_folder / "objects.yaml").write_text("scale: -1\n")
    with pytest.raises(ValueError, match="scale must be a positive number"):
        load_object_set(str(mesh_folder))
    (mesh_folder / "objects.yaml").write_text("units: mm\n")
    with pytest.raises(ValueError, match=r"unknown keys \['units'\]; valid keys: scale"):
        load_object_set(str(mesh_folder))
    bad = tmp_path / "bad"
    bad.mkdir()
    trimesh.Trimesh([[0, 0, 0], [0.05, 0, 0], [0, 0.05, 0]], [[0, 1, 2]]).export(bad / "sheet.stl")
    with pytest.raises(ValueError, match=r"none of its 1 meshes can be used \(sheet.stl: invalid mesh"):
        load_object_set(str(bad))
    with pytest.raises(ValueError, match="or a folder of OBJ / STL / PLY meshes"):
        load_object_set(str(tmp_path / "missing"))


def test_env_and_env_check_run_on_a_folder(mesh_folder):
    from crossgrasp.envs.check import check_env

    r = check_env("allegro", objects=str(mesh_folder), episodes=1, max_steps=3, progress=False)
    assert r.ok and r.objects == str(mesh_folder) and set(r.closing_speed) == {"block", "can"}


def test_table1_settings_take_a_folder(mesh_folder):
    from crossgrasp.eval.runner import check_settings

    check_settings(hands=["allegro"], objects=2, poses=[0], object_set=str(mesh_folder))
    with pytest.raises(ValueError, match=f"--objects must be in 1..2 \\(the objects of {mesh_folder}\\), got 3"):
        check_settings(hands=["allegro"], objects=3, poses=[0], object_set=str(mesh_folder))

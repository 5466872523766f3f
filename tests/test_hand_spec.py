"""HandSpec loading and validation: every shipped YAML loads; every bad input gives an error naming the problem."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
from conftest import SHIPPED, TOY_YAML

from crossgrasp.cli import main
from crossgrasp.hands import HandSpecError, list_hands, load_hand

EXPECTED = {
    "shadow": (5, 22, 4),
    "schunk_svh": (5, 20, 0),
    "allegro": (4, 16, 0),
    "mano": (5, None, 0),
    "rutgers": (5, None, 0),
}


def test_the_five_hands_are_shipped():
    assert set(EXPECTED) <= set(list_hands())


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_hand_loads(name):
    spec = load_hand(name)
    k, movable, n_coupled = EXPECTED.get(name, (None, None, None))
    if k is not None:
        assert spec.num_fingers == k
        assert spec.key_dim == 6 * (k + 1)
    if movable is not None:
        assert len(spec.all_joint_limits) == movable
    if n_coupled is not None:
        assert len(spec.coupled) == n_coupled
    assert spec.fingers[0].name == "thumb"
    assert spec.dof == len(spec.all_joint_limits) - len(spec.coupled)
    assert all(j.lower < j.upper for j in spec.joints)
    assert spec.urdf_path.is_file()


def test_physics_is_standardised_across_hands():
    physics = {load_hand(n).physics for n in SHIPPED}
    assert len(physics) == 1


@pytest.mark.parametrize("name", [n for n in SHIPPED if n != "shadow"])
def test_shadow_joint_map_names_real_shadow_joints(name):
    shadow = load_hand("shadow")
    spec = load_hand(name)
    assert spec.shadow_joint_map, f"{name} has no joint correspondence to the Shadow hand"
    for joint, match in spec.shadow_joint_map.items():
        assert joint in spec.all_joint_limits
        assert match.shadow in shadow.all_joint_limits


def test_unknown_hand_name_lists_valid_names():
    with pytest.raises(ValueError, match=r"valid hands: .*shadow"):
        load_hand("no_such_hand")


def _expect_error(write_yaml, data, *fragments):
    path = write_yaml(data)
    with pytest.raises(HandSpecError) as info:
        load_hand(path)
    text = str(info.value)
    for frag in fragments:
        assert frag in text, f"{frag!r} not in {text}"
    assert main(["hands", "check", str(path)]) == 2
    return text


def test_missing_urdf(write_yaml, toy_yaml_data):
    toy_yaml_data["urdf"] = "/nonexistent/hand.urdf"
    _expect_error(write_yaml, toy_yaml_data, "urdf:", "does not exist")


def test_malformed_yaml(write_yaml):
    _expect_error(write_yaml, "name: toy\nfingers: [unclosed\n", "malformed YAML")


def test_yaml_that_is_not_a_mapping(write_yaml):
    _expect_error(write_yaml, "- just\n- a list\n", "must hold a mapping")


def test_missing_yaml_file(tmp_path):
    with pytest.raises(HandSpecError, match="file not found"):
        load_hand(tmp_path / "absent.yaml")
    assert main(["hands", "check", str(tmp_path / "absent.yaml")]) == 2


def test_link_that_does_not_exist(write_yaml, toy_yaml_data):
    toy_yaml_data["fingers"][0]["tip"]["link"] = "thumb_nail"
    text = _expect_error(write_yaml, toy_yaml_data, "fingers[0] (thumb).tip.link", "'thumb_nail'", "valid links:")
    assert "thumb_distal" in text  # the valid names are listed


def test_joint_that_does_not_exist(write_yaml, toy_yaml_data):
    toy_yaml_data["fingers"][1]["joints"] = ["index_flex", "index_pip"]
    _expect_error(write_yaml, toy_yaml_data, "fingers[1] (index).joints", "'index_pip' does not exist", "valid joints:")


def test_offset_of_wrong_length(write_yaml, toy_yaml_data):
    toy_yaml_data["fingers"][0]["middle"]["offset"] = [0.01, 0.0]
    _expect_error(write_yaml, toy_yaml_data, "fingers[0] (thumb).middle.offset", "3 numbers")


def test_finger_with_no_joints(write_yaml, toy_yaml_data):
    toy_yaml_data["fingers"][1]["joints"] = []
    _expect_error(write_yaml, toy_yaml_data, "fingers[1] (index).joints", "at least one joint")


def test_limits_reversed(write_yaml, toy_yaml_data):
    toy_yaml_data["joint_limits"] = {"thumb_flex": [1.0, -1.0]}
    _expect_error(write_yaml, toy_yaml_data, "'thumb_flex'", "limits reversed")


def test_limits_reversed_in_the_urdf(write_yaml, toy_yaml_data, tmp_path):
    urdf = Path(toy_yaml_data["urdf"]).read_text().replace('lower="0.0" upper="1.6"', 'lower="1.6" upper="0.0"', 1)
    (tmp_path / "bad.urdf").write_text(urdf)
    toy_yaml_data["urdf"] = str(tmp_path / "bad.urdf")
    _expect_error(write_yaml, toy_yaml_data, "limits reversed")


def test_broken_urdf(write_yaml, toy_yaml_data, tmp_path):
    (tmp_path / "broken.urdf").write_text("<robot name='x'><link name='a'>")
    toy_yaml_data["urdf"] = str(tmp_path / "broken.urdf")
    _expect_error(write_yaml, toy_yaml_data, "not well-formed XML")


def test_every_error_is_reported_at_once(write_yaml, toy_yaml_data):
    data = copy.deepcopy(toy_yaml_data)
    data["fingers"][0]["tip"]["link"] = "nope"
    data["palm"]["centre"] = [0, 0]
    data["bogus"] = 1
    path = write_yaml(data)
    with pytest.raises(HandSpecError) as info:
        load_hand(path)
    assert len(info.value.errors) == 3
    assert "unknown top-level key 'bogus'" in str(info.value)


def test_joint_not_in_any_finger(write_yaml, toy_yaml_data):
    toy_yaml_data["fingers"][0]["joints"] = ["thumb_abd", "thumb_flex"]
    _expect_error(write_yaml, toy_yaml_data, "every movable joint must belong to a finger", "thumb_dip")


def test_palm_normal_parallel_to_forward(write_yaml, toy_yaml_data):
    toy_yaml_data["palm"]["normal"] = [2, 0, 0]
    _expect_error(write_yaml, toy_yaml_data, "palm.normal", "parallel")


def test_key_point_link_outside_its_finger(write_yaml, toy_yaml_data):
    toy_yaml_data["fingers"][0]["tip"]["link"] = "index_distal"
    _expect_error(write_yaml, toy_yaml_data, "fingers[0] (thumb).tip.link", "not moved by the finger's first joint")


def test_coupled_driver_must_exist(write_yaml, toy_yaml_data):
    toy_yaml_data["coupled_joints"] = [{"joint": "index_dip", "driver": "index_mcp", "ratio": 0.8}]
    _expect_error(write_yaml, toy_yaml_data, "coupled_joints[0].driver", "'index_mcp'")


def test_hands_check_accepts_a_valid_hand(capsys):
    assert main(["hands", "check", str(TOY_YAML)]) == 0
    assert "OK: toy" in capsys.readouterr().out


def test_hands_check_prints_the_reason(write_yaml, toy_yaml_data, capsys):
    toy_yaml_data["fingers"][0]["tip"]["link"] = "thumb_nail"
    assert main(["hands", "check", str(write_yaml(toy_yaml_data))]) == 2
    assert "thumb_nail" in capsys.readouterr().err


def _tip_velocities(kin, spec) -> dict:
    """d(fingertip of the joint's finger)/d(joint) in the hand frame, at mid-range, for every movable joint."""
    import torch

    q_full = kin.full_joints(((kin.lower + kin.upper) / 2).unsqueeze(0))[0].detach()
    out = {}
    for j, name in enumerate(kin.full_joint_names):
        owners = [k for k, f in enumerate(spec.fingers) if name in f.joints]
        k = owners[0] if owners else spec.num_fingers - 1  # a palm joint: judge it by the last finger

        def tip(x, j=j, k=k):
            q = q_full.clone()
            q[j] = x
            return kin.key_points(None, link_poses=kin.link_poses_full(q.unsqueeze(0)))[0, 2 + 2 * k]

        out[name] = torch.autograd.functional.jacobian(tip, q_full[j])
    return out


@pytest.mark.parametrize("name", [n for n in SHIPPED if n != "shadow"])
def test_shadow_joint_map_moves_fingertips_the_same_way(name):
    """Joint matching must move each fingertip the way the matched Shadow joint moves Shadow's (same sign)."""
    from crossgrasp.hands import HandKinematics

    shadow = load_hand("shadow")
    v_shadow = _tip_velocities(HandKinematics(shadow, num_surface_points=100), shadow)
    spec = load_hand(name)
    v = _tip_velocities(HandKinematics(spec, num_surface_points=100), spec)
    checked = 0
    for joint, match in spec.shadow_joint_map.items():
        a, b = v[joint], v_shadow[match.shadow] * match.scale
        if a.norm() < 5e-3 or b.norm() < 5e-3:
            continue  # the joint barely moves the tip (< 5 mm/rad): its sign cannot be judged by the tip
        cos = float(a @ b / (a.norm() * b.norm()))
        assert cos > 0.2, f"{name}: {joint} -> {match.shadow} x {match.scale} moves the tips apart (cos {cos:.2f})"
        checked += 1
    assert checked >= len(spec.shadow_joint_map) - 2


@pytest.mark.parametrize(("name", "preset"), [("mano", "mano_like"), ("rutgers", "rutgers_like")])
def test_procedural_yaml_matches_its_generator(name, preset):
    """The shipped YAML of a generated hand names what the generator builds (palm frame, fingers, key points)."""
    from crossgrasp.hands import procedural

    config = procedural.hand_config(getattr(procedural, preset)(), f"{name}.urdf")
    spec = load_hand(name)
    assert [f.name for f in spec.fingers] == [f["name"] for f in config["fingers"]]
    for f, g in zip(spec.fingers, config["fingers"], strict=True):
        assert list(f.joints) == g["joints"]
        assert f.middle.link == g["middle"]["link"]
        assert (f.tip.link, list(f.tip.offset)) == (g["tip"]["link"], pytest.approx(g["tip"]["offset"]))
    assert list(spec.palm.centre) == pytest.approx(config["palm"]["centre"])
    assert list(spec.palm.root) == pytest.approx(config["palm"]["root"])


def test_missing_mesh_is_reported_by_check(write_yaml, toy_yaml_data, tmp_path, capsys):
    urdf = Path(toy_yaml_data["urdf"]).read_text()
    urdf = urdf.replace(
        '<geometry><box size="0.03 0.015 0.015"/></geometry></collision>',
        '<geometry><mesh filename="meshes/gone.obj"/></geometry></collision>',
        1,
    )
    (tmp_path / "m.urdf").write_text(urdf)
    toy_yaml_data["urdf"] = str(tmp_path / "m.urdf")
    assert main(["hands", "check", str(write_yaml(toy_yaml_data))]) == 2
    assert "gone.obj" in capsys.readouterr().err


ODD_HANDS = Path(__file__).parent / "fixtures" / "odd_hands"


@pytest.mark.parametrize("name", ["children_first", "off_centre"])
def test_odd_urdf_loads_and_agrees_with_pybullet(name):
    """Links listed before their parents (PyBullet's URDF_MAINTAIN_LINK_ORDER crashes or poses them with NaN), and
    joint frames off the finger centre line with rotated origins: PyBullet and the kinematics agree to < 1 um."""
    from crossgrasp.sim.check import check_hand

    r = check_hand(ODD_HANDS / f"{name}.yaml")
    assert r.ok, r.errors
    assert r.fk_error < 1e-6


def test_children_first_fixture_really_lists_children_first():
    from crossgrasp.hands.urdf import read_urdf

    assert not read_urdf(ODD_HANDS / "children_first.urdf").parents_first
    assert read_urdf(ODD_HANDS / "off_centre.urdf").parents_first


def test_flipped_palm_normal_is_refused(write_yaml, toy_yaml_data, capsys):
    """A normal out of the back of the hand loads as a spec but the check refuses it: the fingers close away from it."""
    from crossgrasp.hands.check import check_hand_model

    toy_yaml_data["palm"]["normal"] = [0, 0, -1]
    path = write_yaml(toy_yaml_data)
    r = check_hand_model(path)
    assert not r.ok and "points out of the back of the hand" in r.errors[0] and "[0.0, 0.0, 1.0]" in r.errors[0]
    assert all(v < 0 for v in r.flex_lift)
    assert main(["hands", "check", str(path)]) == 2
    assert "out of the back" in capsys.readouterr().err


def test_palm_normal_near_forward_is_warned(write_yaml, toy_yaml_data, capsys):
    toy_yaml_data["palm"]["normal"] = [1, 0, 0.2]  # 79 deg from perpendicular: orthogonalised to +z, but warned
    path = write_yaml(toy_yaml_data)
    spec = load_hand(path)
    assert spec.palm.normal == pytest.approx((0, 0, 1)) and "79 deg from perpendicular" in spec.warnings[0]
    assert main(["hands", "check", str(path)]) == 0
    assert "warning: palm.normal" in capsys.readouterr().out
    toy_yaml_data["palm"]["normal"] = [0.1, 0, 1]  # 6 deg: fine
    assert load_hand(write_yaml(toy_yaml_data, "ok.yaml")).warnings == ()


def test_massless_palm_link_is_refused(write_yaml, toy_yaml_data, tmp_path):
    urdf = Path(toy_yaml_data["urdf"]).read_text()
    urdf = urdf.replace(
        '  <link name="palm">',
        '  <link name="world"/>\n  <joint name="world_palm" type="fixed"><parent link="world"/><child link="palm"/></joint>\n'
        '  <link name="palm">',
        1,
    )
    (tmp_path / "w.urdf").write_text(urdf)
    toy_yaml_data["urdf"] = str(tmp_path / "w.urdf")
    toy_yaml_data["palm"]["link"] = "world"
    _expect_error(
        write_yaml, toy_yaml_data, "palm.link: 'world' has no collision geometry", "links with geometry: palm"
    )
    toy_yaml_data["palm"]["link"] = "palm"
    assert load_hand(write_yaml(toy_yaml_data, "ok.yaml")).palm.link == "palm"


def test_non_finite_kinematics_fail_the_check(monkeypatch):
    """NaN fingertips (a degenerate joint) are a failure named as such, never a pass or a wrong diagnosis."""
    from crossgrasp.hands import check

    monkeypatch.setattr(check, "flex_lift", lambda kin: (float("nan"), 0.07))
    r = check.check_hand_model(TOY_YAML)
    assert not r.ok and "non-finite (NaN) fingertip positions" in r.errors[0]

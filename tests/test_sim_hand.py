"""The floating hand in PyBullet: names resolved once, coupling honoured, base held by its constraint, close twice."""

from __future__ import annotations

import numpy as np
import pytest

from crossgrasp.sim import FloatingHand, make_client


@pytest.fixture
def world():
    client = make_client()
    yield client
    client.disconnect()


def test_names_and_standard_mass(world, toy_spec):
    hand = FloatingHand(world, toy_spec)
    assert set(hand.joint_index) == set(toy_spec.all_joint_limits)
    assert hand.link_index["palm"] == -1
    masses = [world.getDynamicsInfo(hand.body, li)[0] for li in hand.link_index.values()]
    assert sum(masses) == pytest.approx(toy_spec.physics.total_mass, rel=1e-6)
    friction = {world.getDynamicsInfo(hand.body, li)[1] for li in hand.link_index.values()}
    assert friction == {toy_spec.physics.lateral_friction}


def test_pd_control_reaches_targets_and_coupling_follows(world, toy_spec):
    world.setGravity(0, 0, 0)
    hand = FloatingHand(world, toy_spec, base_position=(0, 0, 0.5))
    target = np.array([-0.3, 0.6, 0.4, 0.5])
    hand.set_joint_targets(target)
    for _ in range(480):
        world.stepSimulation()
    np.testing.assert_allclose(hand.joint_positions(), target, atol=2e-2)
    dip = world.getJointState(hand.body, hand.joint_index["index_dip"])[0]
    assert dip == pytest.approx(0.8 * 0.5, abs=2e-2)


def test_base_constraint_holds_and_moves_the_hand(world, toy_spec):
    hand = FloatingHand(world, toy_spec, base_position=(0, 0, 0.5))
    for _ in range(240):  # gravity on: the constraint holds the hand up
        world.stepSimulation()
    pos, _ = hand.root_pose()
    np.testing.assert_allclose(pos, [0, 0, 0.5], atol=5e-3)
    hand.set_base_target((0.05, 0.0, 0.55), (0, 0, 0, 1))
    for _ in range(480):
        world.stepSimulation()
    pos, _ = hand.root_pose()
    np.testing.assert_allclose(pos, [0.05, 0.0, 0.55], atol=5e-3)


def test_wrong_joint_count_is_rejected(world, toy_spec):
    hand = FloatingHand(world, toy_spec)
    with pytest.raises(ValueError, match="expected 4 joint angles"):
        hand.reset_joints(np.zeros(3))


def test_close_twice(world, toy_spec):
    hand = FloatingHand(world, toy_spec)
    hand.close()
    hand.close()
    assert world.getNumBodies() == 0


@pytest.mark.parametrize("name", __import__("conftest").SHIPPED)
def test_every_shipped_hand_is_stable_under_pd_control(world, name):
    """Standard physics, gravity on: PD targets mid-range are approached and no joint runs away."""
    from crossgrasp.hands import load_hand

    spec = load_hand(name)
    hand = FloatingHand(world, spec, base_position=(0, 0, 0.5))
    target = (spec.lower + spec.upper) / 2
    hand.set_joint_targets(target)
    for _ in range(480):
        world.stepSimulation()
    speeds = np.array([s[1] for s in world.getJointStates(hand.body, hand.actuated)])
    assert np.abs(speeds).max() < 0.5
    assert np.abs(hand.joint_positions() - target).max() < 0.1
    np.testing.assert_allclose(hand.root_pose()[0], [0, 0, 0.5], atol=1e-2)


def test_pybullet_prints_no_banner():
    """PyBullet's native build banner and its ``argv[0]=`` line on every connection are silenced
    (`crossgrasp.sim.bullet`): a process that builds a world prints only what it prints itself."""
    import subprocess
    import sys

    code = "from crossgrasp.sim.hand import make_client; make_client(); make_client(); print('done')"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "done" and "argv[0]" not in out.stderr and "build time" not in out.stderr

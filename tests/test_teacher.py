"""The closed-loop privileged teacher: it lifts smoke objects from the env's starts for two hands, also after random
steps; its labels stay within the bounds and speak the policy's action space; from a state off its path it drives
back toward the grasp; bad use is refused.

The grasps are tests/fixtures/smoke_grasps (made by `crossgrasp synth --hand H --objects smoke --out
tests/fixtures/smoke_grasps select.grasps_per_object=4 objects.every=1`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from crossgrasp.demos.rollout import OpenLoopExpert, TeacherExpert, expert_episode, random_prefix
from crossgrasp.demos.store import GraspStore
from crossgrasp.demos.teacher import GraspTeacher, TeacherState
from crossgrasp.demos.teacher_config import TeacherConfig
from crossgrasp.envs import EnvConfig, GraspEnv
from crossgrasp.geometry.rotations import matrix_to_quat
from crossgrasp.hands import load_hand
from crossgrasp.layout import ACTION_LAYOUT, ActionLayout
from crossgrasp.objects import load_object_set

GRASPS = Path(__file__).resolve().parent / "fixtures" / "smoke_grasps"
CASES = [("shadow", "cylinder_r25mm_h100mm"), ("schunk_svh", "box_40x60x80mm")]


def _env(hand: str, obj: str):
    spec = load_hand(hand)
    return spec, GraspEnv(hand=spec, objects=load_object_set("smoke").subset([obj]), seed=0)


def _first_step(teacher: GraspTeacher):
    """(state, action): the teacher's first step of seed 0 of the first case's env."""
    _, env = _env(*CASES[0])
    try:
        env.set_seed(0)
        env.reset()
        teacher.reset(GraspStore(GRASPS, teacher.spec.name).load(env.object_name), TeacherState.from_env(env))
        state = TeacherState.from_env(env)
        return state, teacher.act(state)
    finally:
        env.close()


def _placed_off_line(env, teacher: GraspTeacher, store, back: float, side: float, joints):
    """Reset seed 0, choose the grasp, and put the hand `back` m back along its approach line and `side` m off it
    (turned as the grasp), with the joints `joints(teacher, i)`; returns (state, grasp index, grasp pose)."""
    env.set_seed(0)
    env.reset()
    state = TeacherState.from_env(env)
    i = teacher.reset(store.load(env.object_name), state, env.object_query)
    G = teacher.grasp_pose(state)
    off = G.copy()
    off[:3, 3] += -back * G[:3, 2] + side * G[:3, 0]
    root = off @ teacher.root_in_hand
    env.world.reset_hand(root[:3, 3], matrix_to_quat(root[:3, :3]), joints(teacher, i))
    return TeacherState.from_env(env), i, G


def _follow(env, teacher: GraspTeacher, a, measure, steps: int = 80):
    """Step the env with the teacher's actions from action `a` until it closes or stops (at most `steps`); returns
    (the phases, `measure(state)` after each step, the last state)."""
    phases, seen = [], []
    for _ in range(steps):
        env.step(TensorDict({"action": torch.as_tensor(a.env_action, dtype=torch.float32)}, []))
        state = TeacherState.from_env(env)
        a = teacher.act(state)
        phases.append(a.phase)
        seen.append(measure(state))
        if a.phase in ("close", "stop"):
            break
    return phases, seen, state


@pytest.mark.parametrize(("hand", "obj"), CASES)
def test_the_teacher_lifts_a_smoke_object_from_the_envs_start(hand, obj):
    spec, env = _env(hand, obj)
    try:
        traj, info = expert_episode(env, TeacherExpert(GraspTeacher(spec)), GraspStore(GRASPS, hand), seed=1)
    finally:
        env.close()
    assert info["success"] and info["stopped"] and info["ended"] == "stop"
    assert set(info["phases"]) >= {"reach", "approach", "close", "stop"} and info["steps"] < 200
    # every label within the bounds, in both action spaces
    env_high = ACTION_LAYOUT.env_high(spec.dof, dtype=torch.float64).numpy()
    pol_high = ACTION_LAYOUT.policy_high(spec.num_fingers, dtype=torch.float64).numpy()
    assert np.all(np.abs(traj.get("env_action").double().numpy()) <= env_high + 1e-6)
    assert np.all(np.abs(traj.get("action").double().numpy()) <= pol_high + 1e-6)
    assert float(traj.get("action")[-1, -1]) == 1.0 and float(traj.get("action")[0, -1]) == -1.0


def test_the_teacher_still_lifts_after_random_steps():
    spec, env = _env(*CASES[0])
    try:
        _, info = expert_episode(
            env, TeacherExpert(GraspTeacher(spec)), GraspStore(GRASPS, spec.name), seed=0,
            prefix=random_prefix(np.random.default_rng(0)), prefix_steps=30,
        )  # fmt: skip
    finally:
        env.close()
    assert info["prefix_steps"] == 30 and info["success"]


def test_the_policy_side_label_is_the_key_point_motion_of_the_joint_step():
    spec = load_hand(CASES[0][0])
    teacher = GraspTeacher(spec)
    state, a = _first_step(teacher)
    dp, dr, dq, stop = ActionLayout.split_env(a.env_action, spec.dof)
    kp, dp2, dr2, stop2 = ActionLayout.split_policy(a.policy_action, spec.num_fingers)
    with torch.no_grad():
        k = teacher.kin.key_points(torch.as_tensor(np.stack([state.q_target, state.q_target + dq])))
    want = (k[1, 1:] - k[0, 1:]).numpy().reshape(spec.num_fingers, 2, 3)
    assert np.allclose(kp, want, atol=1e-9) and np.abs(dq).max() > 0
    assert np.array_equal(dp, dp2) and np.array_equal(dr, dr2) and stop[0] == stop2[0] == -1.0


def test_from_a_state_off_its_path_the_teacher_drives_back_toward_the_grasp():
    """The hand teleported 4 cm sideways of the approach line near the object, fingers half closed: the label moves
    the palm toward the pre-grasp and opens the fingers; followed, it gets back on the line and closes."""
    spec, env = _env(*CASES[0])
    teacher = GraspTeacher(spec)
    store = GraspStore(GRASPS, spec.name)
    try:

        def half(t, i):  # the fingers half closed
            return 0.5 * (t.grasps[1][i] + t.grasps[3][i])

        state, i, G = _placed_off_line(env, teacher, store, 0.05, 0.04, half)  # 5 cm back and 4 cm sideways
        P = G.copy()
        P[:3, 3] -= teacher.backoff[i] * G[:3, 2]
        before = np.linalg.norm(teacher._palm(teacher.hand_pose(state)) - teacher._palm(P))
        a = teacher.act(state)
        assert a.phase == "reach"
        _, _, dq, _ = ActionLayout.split_env(a.env_action, spec.dof)
        assert float(dq @ teacher.closing) < 0  # opening

        def to_pregrasp(st):
            return np.linalg.norm(teacher._palm(teacher.hand_pose(st)) - teacher._palm(P))

        phases, to_pre, state = _follow(env, teacher, a, to_pregrasp)
        after = np.linalg.norm(teacher._palm(teacher.hand_pose(state)) - teacher._palm(teacher.grasp_pose(state)))
    finally:
        env.close()
    assert (
        before > 0.03
        and min(to_pre) < 0.01
        and "approach" in phases
        and phases[-1] in ("close", "stop")
        and after < 0.01
    )


@pytest.mark.parametrize("funnel", [0.0, 1.0])
def test_with_a_funnel_a_hand_off_the_line_approaches_instead_of_reaching_back_out(funnel):
    """The open hand 5 cm back along the approach line and 2 cm off it, turned as the grasp: without a funnel the
    teacher reaches (back toward the pre-grasp); with `funnel` 1.0 (6 cm of tolerance there) it approaches, closing in on
    the grasp every few steps and never backing out, and closes."""
    spec, env = _env(*CASES[0])
    teacher = GraspTeacher(spec, TeacherConfig(funnel=funnel))
    store = GraspStore(GRASPS, spec.name)
    try:
        state, _, G = _placed_off_line(env, teacher, store, 0.05, 0.02, lambda t, i: t.grasps[3][i])
        a = teacher.act(state)
        if funnel == 0.0:
            assert a.phase == "reach"
            return
        assert a.phase == "approach"

        def gap(st):
            return np.linalg.norm(teacher._palm(teacher.hand_pose(st)) - teacher._palm(G))

        phases, gaps, _ = _follow(env, teacher, a, gap)
    finally:
        env.close()
    assert "reach" not in phases and phases[-1] in ("close", "stop") and gaps[-1] < 0.01
    assert all(later <= earlier + 1e-3 for earlier, later in zip(gaps, gaps[5:], strict=False))  # no backing out


def test_the_open_loop_expert_plays_the_same_episode_toward_the_same_grasp():
    spec, env = _env(*CASES[0])
    teacher = GraspTeacher(spec)
    store = GraspStore(GRASPS, spec.name)
    try:
        _, closed = expert_episode(env, TeacherExpert(teacher), store, seed=1)
        _, open_ = expert_episode(env, OpenLoopExpert(GraspTeacher(spec)), store, seed=1)
    finally:
        env.close()
    assert closed["object"] == open_["object"] and closed["grasp"] == open_["grasp"]
    assert set(open_["phases"]) <= {"plan", "stop"}


def test_bad_use_is_refused():
    spec, env = _env(*CASES[0])
    teacher = GraspTeacher(spec)
    try:
        env.reset()
        state = TeacherState.from_env(env)
        with pytest.raises(RuntimeError, match="call reset"):
            teacher.act(state)
        with pytest.raises(ValueError, match="no stored grasps"):
            teacher.reset((np.zeros((0, 4, 4)), np.zeros((0, spec.dof))), state)
    finally:
        env.close()


def _step(env, a):
    return env.step(TensorDict({"action": torch.as_tensor(a.env_action, dtype=torch.float32)}, []))["next"]


def test_the_lookahead_leaves_the_episode_where_it_was():
    """`GraspEnv.lookahead_stop` simulates a stop (close, squeeze, lift) and puts the world back: the object, the
    targets and the step count are as before, and the episode goes on from there."""
    spec, env = _env(*CASES[0])
    try:
        env.set_seed(0)
        env.reset()
        obj0, targets0, left0 = env.world.object_pose(), env.world.base_target, env.steps_left
        verdict = env.lookahead_stop(np.zeros(ACTION_LAYOUT.env_dim(spec.dof)))
        obj1, targets1 = env.world.object_pose(), env.world.base_target
        nxt = env.step(TensorDict({"action": torch.zeros(ACTION_LAYOUT.env_dim(spec.dof))}, []))["next"]
    finally:
        env.close()
    assert verdict is False  # a stop from the start, 20 cm away, lifts nothing
    assert np.allclose(obj0[0], obj1[0], atol=1e-9) and np.allclose(targets0[0], targets1[0])
    assert left0 == 200 and not bool(nxt["done"]) and int(nxt["step_count"]) == 1


def test_a_stop_after_a_lookahead_gets_the_lookaheads_verdict():
    """The look-ahead keeps what it simulated: the stop it asked about, sent next, ends as the look-ahead said, with
    the same reward, even after other look-aheads from the same state; a different action takes the physics."""
    spec, env = _env(*CASES[0])
    teacher = GraspTeacher(spec, TeacherConfig(lookahead=False))
    try:
        env.set_seed(1)
        env.reset()
        teacher.reset(GraspStore(GRASPS, spec.name).load(env.object_name), TeacherState.from_env(env), env.object_query)
        for _ in range(200):
            a = teacher.act(TeacherState.from_env(env))
            if a.phase == "stop":
                break
            _step(env, a)
        assert a.phase == "stop"
        other = a.env_action.copy()
        other[:3] = 0.0
        env.lookahead_stop(other)  # another stop first: its memo is replaced
        lifts, lift = [], env.world.lift
        env.world.lift = lambda *args: lifts.append(1) or lift(*args)
        verdict = env.lookahead_stop(a.env_action)
        nxt = _step(env, a)
    finally:
        env.close()
    assert bool(nxt["stopped"]) and bool(nxt["success"]) is verdict
    assert len(lifts) == 1  # the step took the look-ahead's lift, it did not simulate another
    assert bool(nxt["done"]) and float(nxt["reward"]) != 0.0


def test_a_failing_lookahead_gives_the_grasp_up_and_the_teacher_tries_another():
    """With a probe that always says "it would drop", the teacher never stops while it may retry: it opens the
    fingers with the base held, backs off, and re-selects another grasp; with no retry left it stops anyway."""
    spec = load_hand(CASES[0][0])
    objects = load_object_set("smoke").subset([CASES[0][1]])
    env = GraspEnv(hand=spec, objects=objects, seed=0, config=EnvConfig(max_steps=400))
    teacher = GraspTeacher(
        spec, TeacherConfig(lookahead=True, max_retries=1, retry_steps=0, lookahead_presses=0, stop_moves=())
    )
    calls = []
    try:
        env.set_seed(1)
        env.reset()
        first = teacher.reset(
            GraspStore(GRASPS, spec.name).load(env.object_name), TeacherState.from_env(env), env.object_query,
            probe=lambda action: calls.append(action) or False,
        )  # fmt: skip
        phases, actions, grasps = [], [], []
        for _ in range(400):
            a = teacher.act(TeacherState.from_env(env))
            phases.append(a.phase), actions.append(a.env_action), grasps.append(a.grasp)
            if a.phase == "stop" or bool(_step(env, a)["done"]):
                break
    finally:
        env.close()
    assert len(calls) == 1 and calls[0].shape == (ACTION_LAYOUT.env_dim(spec.dof),) and calls[0][-1] == 1.0
    k = phases.index("retreat")
    assert phases[k - 1] == "close" and first in teacher.failed
    dp, dr, dq, _ = ActionLayout.split_env(actions[k], spec.dof)
    assert np.allclose(dp, 0) and np.allclose(dr, 0) and float(dq @ teacher.closing) < 0  # opening first, base held
    assert grasps[-1] != first and phases[-1] == "stop", phases  # another grasp, stopped (no retry left)


def test_the_reach_steps_away_from_an_object_it_would_touch():
    """With `reach_clearance` wider than the hand is from the object, every reach step is judged too close: the
    palm moves away from the object's centre instead of toward the pre-grasp."""
    spec, env = _env(*CASES[0])
    try:
        env.set_seed(0)
        env.reset()
        state = TeacherState.from_env(env)
        moves = {}
        for clearance in (0.0, 1.0):
            teacher = GraspTeacher(spec, TeacherConfig(reach_clearance=clearance))
            teacher.reset(GraspStore(GRASPS, spec.name).load(env.object_name), state, env.object_query)
            a = teacher.act(state)
            palm = teacher._palm(teacher.hand_pose(state))
            out = (palm - state.object_pose[:3, 3]) / np.linalg.norm(palm - state.object_pose[:3, 3])
            moves[clearance] = (a.phase, float(ActionLayout.split_env(a.env_action, spec.dof)[0] @ out))
    finally:
        env.close()
    assert moves[1.0][0] == "reach" and moves[1.0][1] > 0.5 * ACTION_LAYOUT.max_translation
    assert moves[0.0][1] < moves[1.0][1]


def test_a_failing_lookahead_first_presses_in_and_asks_again():
    """`lookahead_presses`: a stop the probe says would drop is not given up at once: the base presses further along
    the approach, the fingers close one squeeze step beyond the grasp, and the stop is asked about again."""
    spec, env = _env(*CASES[0])
    teacher = GraspTeacher(spec, TeacherConfig(lookahead=True, lookahead_presses=1, retry_steps=1000, stop_moves=()))
    verdicts = iter([False, True])
    try:
        env.set_seed(1)
        env.reset()
        first = teacher.reset(
            GraspStore(GRASPS, spec.name).load(env.object_name), TeacherState.from_env(env), env.object_query,
            probe=lambda action: next(verdicts),
        )  # fmt: skip
        phases, holds = [], []
        for _ in range(200):
            a = teacher.act(TeacherState.from_env(env))
            phases.append(a.phase)
            holds.append(None if teacher.hold is None else teacher.hold.copy())
            if a.phase == "stop" or bool(_step(env, a)["done"]):
                break
    finally:
        env.close()
    assert phases[-1] == "stop" and "retreat" not in phases and teacher.index == first and teacher.presses == 1
    closing = [h for h, p in zip(holds, phases, strict=True) if p == "close"]
    pushed = closing[-1][:3, 3] - closing[0][:3, 3]
    assert np.isclose(pushed @ closing[0][:3, 2], teacher.cfg.press_distance)  # pressed in along the approach


def test_a_stop_that_would_drop_is_replaced_by_a_neighbouring_stop_that_would_lift():
    """`stop_moves`: the probe refuses the stop and the first move ("press"), accepts the second ("+x"): the stop
    sent is the grasp's stop moved one translation bound across the approach, with no press or retreat."""
    spec, env = _env(*CASES[0])
    teacher = GraspTeacher(spec, TeacherConfig(stop_moves=("press", "+x", "squeeze")))
    asked = []
    try:
        env.set_seed(1)
        env.reset()
        teacher.reset(
            GraspStore(GRASPS, spec.name).load(env.object_name), TeacherState.from_env(env), env.object_query,
            probe=lambda action: asked.append(action.copy()) or len(asked) == 3,
        )  # fmt: skip
        for _ in range(200):
            state = TeacherState.from_env(env)
            a = teacher.act(state)
            if a.phase == "stop" or bool(_step(env, a)["done"]):
                break
    finally:
        env.close()
    assert a.phase == "stop" and len(asked) == 3 and np.array_equal(a.env_action, asked[2])
    assert teacher.presses == 0 and teacher.stops_sent == 1
    dp = [ActionLayout.split_env(x, spec.dof)[0] for x in asked]
    G = teacher.hold
    assert float((dp[1] - dp[0]) @ G[:3, 2]) > 0.5 * ACTION_LAYOUT.max_translation  # "press": along the approach
    assert float((dp[2] - dp[0]) @ G[:3, 0]) > 0.5 * ACTION_LAYOUT.max_translation  # "+x": across it


def test_a_reach_that_gets_no_closer_gives_its_grasp_up():
    """`stall_steps`: a hand that does not move (the same state asked again and again: its targets held, as by a
    table in the way) gives the grasp up for another after that many steps; with it off the teacher keeps it."""
    spec, env = _env(*CASES[0])
    try:
        env.set_seed(0)
        env.reset()
        state = TeacherState.from_env(env)
        grasps = GraspStore(GRASPS, spec.name).load(env.object_name)
        chosen = {}
        for stall in (0, 3):
            teacher = GraspTeacher(spec, TeacherConfig(stall_steps=stall))
            first = teacher.reset(grasps, state, env.object_query)
            phases = [teacher.act(state).phase for _ in range(6)]
            chosen[stall] = (first, teacher.index, set(teacher.failed), phases)
    finally:
        env.close()
    assert len(grasps.q) > 1 and set(chosen[0][3]) == {"reach"} == set(chosen[3][3])
    assert chosen[0][1] == chosen[0][0] and not chosen[0][2]  # off: the same grasp
    assert chosen[3][1] != chosen[3][0] and chosen[3][0] in chosen[3][2]  # another grasp, the first tried last


def test_stop_moves_are_checked_by_name():
    from crossgrasp.config import ConfigError
    from crossgrasp.demos.teacher_config import teacher_config

    with pytest.raises(ConfigError, match="not among the moves"):
        teacher_config("shadow", ["stop_moves=[presss]"])
    with pytest.raises(ConfigError, match="needs close_keypoints"):
        teacher_config("shadow", ["servo=keypoints"])
    with pytest.raises(ConfigError, match="servo"):
        teacher_config("shadow", ["servo=joint"])


def test_a_grasp_that_slipped_in_its_lift_test_is_chosen_last_with_rise_weight():
    """Two copies of one stored grasp, the first of which raised the object 3 cm less in its lift test: equally far,
    the first is chosen by default (the first of equals), the second with `rise_weight`."""
    from types import SimpleNamespace

    spec, env = _env(*CASES[0])
    try:
        env.set_seed(0)
        env.reset()
        state = TeacherState.from_env(env)
        g = GraspStore(GRASPS, spec.name).load(env.object_name)
        twin = SimpleNamespace(hand_pose=np.stack([g.hand_pose[0]] * 2), q=np.stack([g.q[0]] * 2), rise=[0.57, 0.60])
        chosen = {w: GraspTeacher(spec, TeacherConfig(rise_weight=w)).reset(twin, state) for w in (0.0, 10.0)}
    finally:
        env.close()
    assert chosen == {0.0: 0, 10.0: 1}


def test_a_hand_gets_its_own_teacher_settings_then_the_overrides():
    from crossgrasp.demos.teacher_config import HAND_SETTINGS, TeacherConfig, teacher_config

    assert teacher_config("shadow") == TeacherConfig()  # no entry: the defaults
    HAND_SETTINGS["mano"] = {"lookahead_presses": 1}
    try:
        mano = teacher_config("mano")
        assert mano.lookahead_presses == 1 and mano.lookahead
        assert not teacher_config("mano", ["lookahead=false"]).lookahead  # overrides come last
        assert GraspTeacher(load_hand("mano")).cfg == mano  # the teacher's default is the hand's own
    finally:
        del HAND_SETTINGS["mano"]


def test_a_key_point_servo_teacher_labels_its_request_and_takes_the_adapters_step():
    """`servo: keypoints`: the label is the request (the key points' way to the goal's, within the key point bound)
    and the env action's joint change is what the given adapter makes of it at the joint targets."""
    from crossgrasp.hands import HandKinematics
    from crossgrasp.hands.jacobian import JacobianAdapter

    spec = load_hand(CASES[0][0])
    adapter = JacobianAdapter(HandKinematics(spec, num_surface_points=100, dtype=torch.float32))
    teacher = GraspTeacher(
        spec, TeacherConfig(servo="keypoints", label_joints="target", close_keypoints=0.005), adapter=adapter
    )
    state, a = _first_step(teacher)
    K = spec.num_fingers
    _, _, dq, _ = ActionLayout.split_env(a.env_action, spec.dof)
    request, *_ = ActionLayout.split_policy(a.policy_action, K)
    assert 0 < np.abs(request).max() <= ACTION_LAYOUT.max_keypoint + 1e-12
    q = torch.as_tensor(state.q_target, dtype=torch.float32)[None]
    with torch.no_grad():
        want = adapter(q, adapter.kin.key_points(q), torch.as_tensor(request, dtype=torch.float32)[None])[0]
    want = want.clamp(-ACTION_LAYOUT.max_joint, ACTION_LAYOUT.max_joint).double().numpy()
    assert np.allclose(dq, want, atol=1e-5)
    # the request heads for the open hand of the grasp: key points closer after the step
    q_open = teacher.grasps[3][teacher.index]
    assert teacher._key_point_gap(state.q_target + dq, q_open) < teacher._key_point_gap(state.q_target, q_open)


def test_through_an_adapter_at_the_joint_targets_the_servo_teacher_lifts():
    """The teacher acting in the policy's action space (its requests turned into joint changes by the env's
    `AdapterTransform`, which stands at the joint targets): the path a student that copies it takes."""
    from torchrl.envs import TransformedEnv

    from crossgrasp.transforms import grasp_transforms

    spec, base = _env(*CASES[0])
    chain = grasp_transforms(spec, num_surface_points=500, adapter_joints="target", drop_intermediates=True)
    env = TransformedEnv(base, chain)
    adapter = chain[-2].adapter  # the AdapterTransform's (the DropKeys come last)
    teacher = GraspTeacher(
        spec, TeacherConfig(servo="keypoints", label_joints="target", close_keypoints=0.005), adapter=adapter
    )
    try:
        td, _ = _through_adapter(env, teacher, GraspStore(GRASPS, spec.name))
    finally:
        env.close()
    assert bool(td["next", "stopped"]) and bool(td["next", "success"])


def _through_adapter(env, teacher: GraspTeacher, store, seed: int = 1):
    """Seed `seed` of `env` (the transform chain over a GraspEnv) played by `teacher` on the object's grasps in
    `store` (None: a straight teacher's, made at the start), its policy-side actions through the env's
    AdapterTransform: (the last step's TensorDict, the teacher's actions)."""
    base = env.base_env
    env.set_seed(seed)
    td = env.reset()
    grasps = None if store is None else store.load(base.object_name)
    teacher.reset(grasps, TeacherState.from_env(base), base.object_query, base.lookahead_stop)
    actions = []
    for _ in range(200):
        actions.append(teacher.act(TeacherState.from_env(base)))
        td.set("action", torch.as_tensor(actions[-1].policy_action, dtype=torch.float32))
        td = env.step(td)
        if bool(td["next", "done"]):
            break
        td = td["next"]
    return td, actions


def test_straight_grasps_keep_the_starts_orientation_and_stop_where_the_palm_meets_the_object():
    """`grasps: straight`: per roll, the start's orientation turned about the palm normal by it, the palm centre on the
    line from the start's palm centre to the object's centre (moved `straight_shift` along the hand's x), advanced
    to the first place where the palm's surface is within `straight_touch` of the object."""
    from crossgrasp.demos.teacher import _angle

    spec, env = _env(*CASES[0])
    cfg = TeacherConfig(grasps="straight", straight_rolls=(0.0, 0.4))
    teacher = GraspTeacher(spec, cfg)
    try:
        env.set_seed(0)
        env.reset()
        state = TeacherState.from_env(env)
        i = teacher.reset(None, state, env.object_query)
        query = env.object_query
    finally:
        env.close()
    poses, q, _, q_open = teacher.grasps
    assert i == 0 and len(poses) == 2  # the unrolled grasp first: the roll counts `roll_penalty` more steps
    H0 = teacher.hand_pose(state)
    p0 = teacher._palm(H0)
    u = state.object_pose[:3, 3] - p0
    u /= np.linalg.norm(u)
    palm = teacher.kin.surface_component.numpy() == 0
    rest = teacher.kin.rest_pose().double().numpy()
    for k, roll in enumerate(cfg.straight_rolls):
        G = teacher.grasp_pose(state, k)
        assert _angle(H0[:3, :3].T @ G[:3, :3]) == pytest.approx(abs(roll), abs=1e-6)
        assert np.allclose(G[:3, :3] @ [0, 0, 1], H0[:3, :3] @ [0, 0, 1], atol=1e-9)  # the same palm normal
        way = teacher._palm(G) - cfg.straight_shift * G[:3, 0] - p0
        assert np.linalg.norm(np.cross(way, u)) < 1e-9 and way @ u > 0.05  # advanced along the line toward the object

        def gap(T, k=k):  # least distance of the palm's surface (at rest) to the object, hand pose T
            with torch.no_grad():
                pts = teacher.kin.surface_points(torch.as_tensor(rest[None]))[0].numpy()[palm]
            world = pts @ T[:3, :3].T + T[:3, 3]
            return query.signed_distance((world - state.object_pose[:3, 3]) @ state.object_pose[:3, :3]).min()

        back = G.copy()
        back[:3, 3] -= 0.002 * u
        assert gap(G) <= cfg.straight_touch < gap(back)
        assert np.allclose(q_open[k], np.clip(rest, teacher.lower, teacher.upper))
        closing = (q[k] - q_open[k]) * teacher.closing
        assert (closing >= -1e-12).all() and closing.max() > 0.1  # closed from rest along the closing directions


def test_a_straight_teacher_goes_straight_in_and_lifts_through_the_adapter():
    """The straight teacher from the env's start: its labels carry no turn and head along the palm normal, and through
    the adapter at the joint targets (the student's path) it lifts the smoke cylinder."""
    from torchrl.envs import TransformedEnv

    from crossgrasp.transforms import grasp_transforms

    spec, base = _env(*CASES[0])
    chain = grasp_transforms(spec, num_surface_points=500, adapter_joints="target", drop_intermediates=True)
    env = TransformedEnv(base, chain)
    cfg = TeacherConfig(servo="keypoints", label_joints="target", close_keypoints=0.005, grasps="straight",
                        funnel=1.0, swing_clearance=0.0, switch_ratio=1.0)  # fmt: skip
    teacher = GraspTeacher(spec, cfg, adapter=chain[-2].adapter)
    try:
        env.set_seed(1)
        env.reset()
        normal = teacher.hand_pose(TeacherState.from_env(base))[
            :3, 2
        ]  # the start's palm normal (seed 1's, again below)
        td, actions = _through_adapter(env, teacher, None)
    finally:
        env.close()
    phases = [a.phase for a in actions]
    moves = [ActionLayout.split_policy(a.policy_action, spec.num_fingers)[1:3] for a in actions]
    moves = [m for m, a in zip(moves, actions, strict=True) if a.phase in ("reach", "approach")]
    assert bool(td["next", "stopped"]) and bool(td["next", "success"]), phases
    # hardly turns: corrections of an object that moved, well under the rotation bound
    assert len(moves) > 10 and max(np.abs(dr).max() for _, dr in moves) < 0.05 * ACTION_LAYOUT.max_rotation
    cos = [dp @ normal / np.linalg.norm(dp) for dp, _ in moves if np.linalg.norm(dp) > 1e-6]
    assert np.median(cos) > 0.9


def test_straight_grasps_need_the_objects_mesh_and_a_roll():
    spec, env = _env(*CASES[0])
    try:
        env.set_seed(0)
        env.reset()
        with pytest.raises(ValueError, match="need the object's mesh"):
            GraspTeacher(spec, TeacherConfig(grasps="straight")).reset(None, TeacherState.from_env(env))
    finally:
        env.close()
    with pytest.raises(ValueError, match="straight_rolls"):
        TeacherConfig(grasps="both", straight_rolls=())


def test_with_both_the_stored_grasps_come_after_the_straight_ones():
    spec, env = _env(*CASES[0])
    store = GraspStore(GRASPS, spec.name)
    try:
        env.set_seed(0)
        env.reset()
        state = TeacherState.from_env(env)
        grasps = store.load(env.object_name)
        both = GraspTeacher(spec, TeacherConfig(grasps="both"))
        i = both.reset(grasps, state, env.object_query)
        stored = GraspTeacher(spec, TeacherConfig())
        stored.reset(grasps, state, env.object_query)
    finally:
        env.close()
    M = len(both.grasps[0]) - len(grasps)
    assert 1 <= M <= 3 and i < M  # a straight grasp is chosen first
    assert np.allclose(both.grasps[0][M:], stored.grasps[0]) and np.allclose(both.backoff[M:], stored.backoff)
    assert (both.penalty[M:] >= both.cfg.stored_penalty).all() and (both.penalty[:M] < both.cfg.stored_penalty).all()

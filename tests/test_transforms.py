"""TorchRL's transform contract for every crossgrasp transform, the full chain on GraspEnv, and reuse on other envs.

Contract (STYLE.md): alone on an env, inside SerialEnv and ParallelEnv, over a batched env, in a Compose, before a
model, on a replay buffer, and the inverse for the action side. Most checks run on `ToyGraspEnv` (no physics, fast);
the full chain is checked on `GraspEnv` for every shipped hand.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torch import nn
from torchrl.data import Composite, LazyTensorStorage, ReplayBuffer, Unbounded
from torchrl.envs import Compose, EnvBase, ParallelEnv, SerialEnv, TransformedEnv
from torchrl.envs.utils import check_env_specs

from crossgrasp import keys
from crossgrasp.envs import GraspEnv
from crossgrasp.envs.toy import ToyGraspEnv
from crossgrasp.geometry.ibs import IBSConfig, ibs_feature_dim
from crossgrasp.hands import HandKinematics, load_hand
from crossgrasp.sim.camera import CameraConfig
from crossgrasp.transforms import (
    AdapterTransform,
    ContactMapTransform,
    DepthSceneTransform,
    IBSTransform,
    KeyPointTransform,
    grasp_transforms,
)
from crossgrasp.transforms.chain import ADAPTER_JOINTS
from tests.conftest import SHIPPED

HAND = "allegro"
SMALL_IBS = IBSConfig(num_points=256)
NS = 1500  # hand surface points in these tests


def _kp():
    return KeyPointTransform(HAND, num_surface_points=NS)


def _ibs():
    return IBSTransform(load_hand(HAND), SMALL_IBS)


def _ocm():
    return ContactMapTransform(load_hand(HAND), "object", num_points=256)


def _gcm():
    return ContactMapTransform(load_hand(HAND), "gripper", num_points=256, unit_vectors=True)


def _adapter():
    return AdapterTransform(HAND)


# transform under test -> (the transforms it needs before it, its factory, a key it writes)
CASES = {
    "keypoints": ((), _kp, keys.S_KEY),
    "ibs": ((_kp,), _ibs, keys.IBS),
    "object_contact": ((_kp,), _ocm, keys.CONTACT_MAP),
    "gripper_contact": ((_kp,), _gcm, keys.CONTACT_MAP),
    "adapter": ((), _adapter, None),
}


def _toy():
    return ToyGraspEnv(hand=HAND, max_steps=5)


def _chain(case: str) -> Compose:
    before, make, _ = CASES[case]
    return Compose(*[f() for f in before], make())


def _make_env(case: str):
    return TransformedEnv(_toy(), _chain(case))


def _raw_batch(n: int = 3) -> TensorDict:
    env = _toy()
    return torch.stack([env.reset() for _ in range(n)])


@pytest.mark.parametrize("case", list(CASES))
def test_alone_on_an_env(case):
    env = _make_env(case)
    check_env_specs(env)
    rollout = env.rollout(3)
    out_key = CASES[case][2]
    if out_key is not None:
        assert rollout["next", out_key].shape[0] == 3
    env.close()


@pytest.mark.parametrize("case", list(CASES))
def test_inside_serial_env_and_over_a_batched_env(case):
    inside = SerialEnv(2, lambda: _make_env(case))
    check_env_specs(inside)
    inside.close()
    over = TransformedEnv(SerialEnv(2, _toy), _chain(case))
    check_env_specs(over)
    td = over.rollout(2)
    assert td.batch_size == (2, 2)
    over.close()


def test_full_chain_inside_and_over_parallel_env():
    def make():
        return TransformedEnv(_toy(), grasp_transforms(HAND, ibs=SMALL_IBS, num_surface_points=NS))

    inside = ParallelEnv(2, make)
    check_env_specs(inside)
    inside.close()
    over = TransformedEnv(ParallelEnv(2, _toy), grasp_transforms(HAND, ibs=SMALL_IBS, num_surface_points=NS))
    check_env_specs(over)
    r = over.rollout(2)
    assert r["next", keys.IBS].shape == (2, 2, 256, ibs_feature_dim(5))
    over.close()


@pytest.mark.parametrize("case", [c for c in CASES if CASES[c][2] is not None])
def test_without_env_in_a_compose_and_before_a_model(case):
    before, make, out_key = CASES[case]
    raw = _raw_batch()
    direct = raw.clone()
    for f in before:
        direct = f()(direct)
    direct = make()(direct)
    assert direct[out_key].shape[0] == 3
    composed = _chain(case)(raw.clone())
    torch.testing.assert_close(composed[out_key], direct[out_key])
    model = nn.Sequential(_chain(case), nn.Identity())
    torch.testing.assert_close(model(raw.clone())[out_key], direct[out_key])


@pytest.mark.parametrize("case", [c for c in CASES if CASES[c][2] is not None])
def test_on_a_replay_buffer(case):
    """Raw observations stored; the transform computes its keys at sampling time."""
    out_key = CASES[case][2]
    rb = ReplayBuffer(storage=LazyTensorStorage(8), batch_size=4)
    rb.append_transform(_chain(case))
    rb.extend(_raw_batch(5))
    sample = rb.sample()
    assert sample.batch_size == (4,)
    assert out_key in sample and sample[out_key].shape[0] == 4


def test_adapter_inverse_maps_policy_actions_to_joint_actions():
    env = TransformedEnv(_toy(), AdapterTransform(HAND))
    spec = load_hand(HAND)
    K, C = spec.num_fingers, spec.dof
    assert env.action_spec.shape == (6 * K + 7,)
    assert env.base_env.action_spec.shape == (C + 7,)
    td = env.reset()
    td["action"] = env.action_spec.rand()
    inv = env.transform.inv(td.clone())
    assert inv["action"].shape == (C + 7,)
    torch.testing.assert_close(inv["action"][:6], td["action"][6 * K : 6 * K + 6])  # dp, dr pass through
    assert inv["action"][-1] == td["action"][-1]  # stop passes through
    assert inv["action"][6 : 6 + C].abs().max() <= 0.025 + 1e-6
    out = env.step(td.clone())
    torch.testing.assert_close(out["action"], td["action"])  # the data keeps the policy's action
    # zero key point displacement: no joint motion
    zero = td.clone()
    zero["action"] = torch.zeros(6 * K + 7)
    assert env.transform.inv(zero)["action"].abs().max() < 1e-6


def test_an_experts_joint_action_under_the_override_key_goes_to_the_env_unchanged():
    """DAgger's teacher acts in joint space beside a key point policy: its action under ``expert_env_action`` reaches
    the env instead of the adapter's; a wrong size is refused; without the key the adapter acts."""
    env = TransformedEnv(_toy(), AdapterTransform(HAND))
    C = load_hand(HAND).dof
    td = env.reset()
    td["action"] = env.action_spec.rand()
    expert = torch.linspace(-0.001, 0.001, C + 7)
    td["expert_env_action"] = expert
    torch.testing.assert_close(env.transform.inv(td.clone())["action"], expert)
    adapted = env.transform.inv(td.exclude("expert_env_action"))["action"]
    assert not torch.allclose(adapted, expert)
    td["expert_env_action"] = torch.zeros(C)
    with pytest.raises(ValueError, match="expert_env_action"):
        env.transform.inv(td.clone())


def test_adapter_moves_key_points_toward_the_request():
    """Through the env: asking the index fingertip to move along the palm normal moves it that way."""
    env = TransformedEnv(_toy(), Compose(_kp(), AdapterTransform(HAND)))
    td = env.reset()
    K = load_hand(HAND).num_fingers
    action = torch.zeros(6 * K + 7)
    action[3:6] = torch.tensor([0.0, 0.0, 0.003])  # finger 1 tip: +3 mm along +z of the hand frame
    td["action"] = action
    before = td[keys.KEY_POINTS][2].clone()
    nxt = env.step(td)["next"]
    moved = nxt[keys.KEY_POINTS][2] - before
    assert moved[2] > 0.0015 and moved[2] > 3 * moved[:2].abs().max()


def test_the_chains_adapter_stands_at_the_measured_joints_or_at_the_targets():
    """`adapter_joints`: the AdapterTransform linearises where the chain says; the two give different joint changes
    where the joints lag their targets; anything else is refused with the valid names."""
    chains = {j: grasp_transforms(HAND, ibs=SMALL_IBS, num_surface_points=NS, adapter_joints=j) for j in ADAPTER_JOINTS}
    adapters = {j: next(t for t in c if isinstance(t, AdapterTransform)) for j, c in chains.items()}
    assert adapters["measured"].qpos_key == keys.QPOS and adapters["target"].qpos_key == keys.JOINT_TARGET
    spec = load_hand(HAND)
    K = spec.num_fingers
    q = torch.as_tensor(spec.rest_pose, dtype=torch.float32)
    action = torch.zeros(6 * K + 7)
    action[3:6] = torch.tensor([0.0, 0.0, 0.003])
    td = TensorDict({"action": action, keys.QPOS: q, keys.JOINT_TARGET: q + 0.4}, [])
    dq = {j: a.inv(td.clone())["action"][6:-1] for j, a in adapters.items()}
    assert not torch.allclose(dq["measured"], dq["target"], atol=1e-4)
    with pytest.raises(ValueError, match="adapter_joints must be one of"):
        grasp_transforms(HAND, adapter_joints="commanded")


def test_key_points_at_the_targets_leave_the_surface_at_the_measured_joints():
    """`key_point_qpos_key`: s_key and key_points from the targets; the hand cloud (what the IBS sees) from qpos."""
    spec = load_hand(HAND)
    kin = HandKinematics(spec, num_surface_points=NS)
    q = torch.as_tensor(spec.rest_pose, dtype=torch.float32)
    td = TensorDict({keys.QPOS: q, keys.JOINT_TARGET: q + 0.3, keys.BASE_POS: torch.zeros(3),
                     keys.BASE_QUAT: torch.tensor([0.0, 0.0, 0.0, 1.0])}, [])  # fmt: skip
    at_q = KeyPointTransform(kin)(td.clone())
    at_t = KeyPointTransform(kin, key_point_qpos_key=keys.JOINT_TARGET)(td.clone())
    torch.testing.assert_close(at_t[keys.KEY_POINTS], kin.key_points(q[None] + 0.3)[0])
    torch.testing.assert_close(at_t[keys.HAND_POINTS], at_q[keys.HAND_POINTS])
    assert not torch.allclose(at_t[keys.S_KEY], at_q[keys.S_KEY], atol=1e-3)
    with pytest.raises(ValueError, match="key_points_at must be one of"):
        grasp_transforms(HAND, key_points_at="commanded")


def test_adapter_with_a_distinct_env_key_moves_the_env_spec_to_the_state_spec():
    t = AdapterTransform(HAND, action_key="ga_action", env_action_key="action")
    env = TransformedEnv(_toy(), t)
    assert "ga_action" in env.full_action_spec
    assert "action" in env.full_state_spec
    td = env.reset()
    td["ga_action"] = env.full_action_spec["ga_action"].rand()
    assert env.transform.inv(td.clone())["action"].shape == (load_hand(HAND).dof + 7,)


def test_adapter_errors():
    env = TransformedEnv(_toy(), AdapterTransform(HAND))
    td = env.reset()
    td["action"] = torch.full((31,), float("nan"))
    with pytest.raises(ValueError, match="non-finite"):
        env.transform.inv(td)
    with pytest.raises(ValueError, match="size C\\+7"):  # an adapter for another hand (specs are built lazily)
        _ = TransformedEnv(ToyGraspEnv(hand="shadow"), AdapterTransform(HAND)).action_spec
    with pytest.raises(ValueError, match="max_keypoint"):
        AdapterTransform(HAND, max_keypoint=0.0)


def test_missing_inputs_say_what_to_add():
    raw = _raw_batch(1)
    with pytest.raises(KeyError, match="KeyPointTransform"):
        _ibs()(raw)
    with pytest.raises(ValueError, match="num_components"):
        IBSTransform(3, SMALL_IBS)(_kp()(raw))  # allegro has 5 components
    with pytest.raises(ValueError, match="joint angles"):
        KeyPointTransform("shadow", num_surface_points=200)(raw)
    posed = _kp()(raw.clone())
    empty = posed.exclude(keys.SCENE_POINTS, keys.SCENE_IS_OBJECT)
    empty[keys.SCENE_POINTS] = torch.zeros(1, 0, 3)
    empty[keys.SCENE_IS_OBJECT] = torch.zeros(1, 0, dtype=torch.bool)
    with pytest.raises(ValueError, match=r"scene_points is empty \(shape \(1, 0, 3\)\)"):
        _ibs()(empty)
    short = posed.exclude(keys.SCENE_IS_OBJECT)
    short[keys.SCENE_IS_OBJECT] = posed[keys.SCENE_IS_OBJECT][:, :-1]
    with pytest.raises(ValueError, match=r"scene_is_object has shape .* it must flag each scene point"):
        _ibs()(short)


def test_keypoint_transform_matches_the_kinematics():
    raw = _raw_batch(2)
    out = _kp()(raw.clone())
    kin = HandKinematics(load_hand(HAND), num_surface_points=NS, dtype=torch.float64)
    q = raw[keys.QPOS].double()
    T = kin.hand_to_world(raw[keys.BASE_POS].double(), raw[keys.BASE_QUAT].double())
    torch.testing.assert_close(out[keys.KEY_POINTS].double(), kin.key_points(q), atol=1e-5, rtol=0)
    torch.testing.assert_close(out[keys.S_KEY][:, :3].double(), kin.rotvec(T), atol=1e-5, rtol=0)
    world = kin.surface_points(q) @ T[:, :3, :3].transpose(1, 2) + T[:, None, :3, 3]
    torch.testing.assert_close(out[keys.HAND_POINTS].double(), world, atol=1e-5, rtol=0)
    palm = T[:, :3, :3] @ kin.palm_centre + T[:, :3, 3]
    torch.testing.assert_close(out[keys.PALM_FRAME][:, :3, 3].double(), palm, atol=1e-5, rtol=0)


class _MockEnv(EnvBase):
    """Not GraspEnv, not crossgrasp's: a fixed hand pose over a plane of points, written from scratch."""

    def __init__(self, spec):
        super().__init__(batch_size=torch.Size([]))
        self.hand = spec
        g = torch.linspace(-0.15, 0.15, 31)
        plane = torch.stack(torch.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)
        self.points = torch.cat([plane, torch.zeros(len(plane), 1)], 1)
        self.points[:100, 2] = 0.02  # a raised patch: the "object"
        C, n = spec.dof, len(self.points)
        self.observation_spec = Composite(
            qpos=Unbounded(shape=(C,)), base_pos=Unbounded(shape=(3,)), base_quat=Unbounded(shape=(4,)),
            scene_points=Unbounded(shape=(n, 3)), scene_is_object=Unbounded(shape=(n,), dtype=torch.bool),
        )  # fmt: skip
        self.action_spec = Unbounded(shape=(C + 7,))
        self.reward_spec = Unbounded(shape=(1,))

    def _obs(self):
        is_obj = torch.zeros(len(self.points), dtype=torch.bool)
        is_obj[:100] = True
        # palm facing down (hand +z = world -z), 6 cm up
        quat = torch.tensor([1.0, 0.0, 0.0, 0.0])
        return TensorDict(
            qpos=torch.tensor(self.hand.rest_pose, dtype=torch.float32), base_pos=torch.tensor([0.0, 0.0, 0.06]),
            base_quat=quat, scene_points=self.points.clone(), scene_is_object=is_obj,
        )  # fmt: skip

    def _reset(self, td=None, **kw):
        return self._obs().update({"done": torch.tensor([False]), "terminated": torch.tensor([False])})

    def _step(self, td):
        return self._obs().update(
            {"reward": torch.zeros(1), "done": torch.tensor([False]), "terminated": torch.tensor([False])}
        )

    def _set_seed(self, seed):
        pass


def test_reuse_on_an_env_that_is_not_grasp_env():
    """The README's recipe: any env that emits qpos, base pose and a scene cloud gets key points and the IBS."""
    spec = load_hand("shadow")
    env = TransformedEnv(
        _MockEnv(spec),
        Compose(KeyPointTransform(spec, num_surface_points=2000), IBSTransform(spec, IBSConfig(num_points=512))),
    )
    check_env_specs(env)
    td = env.reset()
    assert td[keys.S_KEY].shape == (36,)
    assert td[keys.IBS_VALID].item()
    feats = td[keys.IBS]
    assert feats.shape == (512, ibs_feature_dim(6))
    assert (feats[:, 5] == 1).any() and (feats[:, 5] == 0).any()  # bisector points toward the patch and the plane


@pytest.mark.parametrize("hand", SHIPPED)
def test_check_env_specs_on_grasp_env_with_the_full_chain(hand):
    env = TransformedEnv(
        GraspEnv(hand=hand, objects="smoke", seed=0), grasp_transforms(hand, ibs=IBSConfig(num_points=1024))
    )
    check_env_specs(env)
    spec = load_hand(hand)
    assert env.action_spec.shape == (6 * spec.num_fingers + 7,)
    td = env.rollout(2)
    assert td["next", keys.IBS].shape == (2, 1024, ibs_feature_dim(spec.num_components))
    env.close()


def test_depth_camera_chain_on_grasp_env():
    """Partial observation: the scene cloud is the camera's object + table points; the rest of the chain unchanged."""
    base = GraspEnv(hand=HAND, objects="smoke", seed=0, camera=CameraConfig(width=64, height=64))
    env = TransformedEnv(
        base, grasp_transforms(HAND, ibs=SMALL_IBS, num_surface_points=NS, depth=True, depth_points=1024)
    )
    check_env_specs(env)
    td = env.reset()
    assert td[keys.SCENE_POINTS].shape == (1024, 3)
    is_obj = td[keys.SCENE_IS_OBJECT]
    assert is_obj.any() and (~is_obj).any()
    table = td[keys.SCENE_POINTS][~is_obj]
    assert table[:, 2].abs().max() < 1e-3
    obj = td[keys.SCENE_POINTS][is_obj].numpy().astype(np.float64)
    # object points lie on the object: its exact mesh, in its current pose
    pos, quat = td[keys.OBJECT_POS].double().numpy(), td[keys.OBJECT_QUAT].double().numpy()
    from crossgrasp.geometry.rotations import quat_to_matrix

    local = (obj - pos) @ quat_to_matrix(quat)
    d = base.objects.get(base.object_name).query().unsigned_distance(local)
    assert np.percentile(d, 95) < 2e-3
    # the camera only sees one side: fewer distinct object points than the full cloud, and a replay buffer works
    rb = ReplayBuffer(storage=LazyTensorStorage(4), batch_size=2)
    rb.append_transform(Compose(DepthSceneTransform(512)))
    rb.extend(torch.stack([base.reset() for _ in range(2)]))
    assert rb.sample()[keys.SCENE_POINTS].shape == (2, 512, 3)
    env.close()


def test_ibs_points_option_matches_the_palm_frame_features():
    raw = _kp()(_raw_batch(1))
    out = IBSTransform(load_hand(HAND), SMALL_IBS, points=True)(raw)
    palm = out[keys.PALM_FRAME][0].double()
    pts = out[keys.IBS_POINTS][0].double()
    local = (pts - palm[:3, 3]) @ palm[:3, :3]
    torch.testing.assert_close(local, out[keys.IBS][0, :, :3].double(), atol=1e-5, rtol=0)


def test_drop_intermediates_keeps_what_the_policy_reads():
    env = TransformedEnv(_toy(), grasp_transforms(HAND, ibs=SMALL_IBS, num_surface_points=NS, drop_intermediates=True))
    check_env_specs(env)
    td = env.rollout(2)
    for key in (keys.HAND_POINTS, keys.SCENE_POINTS, keys.SCENE_NORMALS):
        assert key not in td and ("next", key) not in td.keys(True)
    assert td["next", keys.IBS].shape == (2, 256, ibs_feature_dim(5)) and keys.QPOS in td

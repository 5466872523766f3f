"""Adapters from key point displacements to joint changes: the learned MLP, its training and checkpoints, OB-IK."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from crossgrasp.adaptation import (
    FingerKeyPoints,
    LearnedAdapter,
    OptimisationIK,
    load_adapter,
    sample_requests,
    save_adapter,
    train_adapter,
)
from crossgrasp.adaptation.checkpoint import read_checkpoint
from crossgrasp.adaptation.contacts import COLLISION_THRESHOLD, contact_requests, find_contact_starts
from crossgrasp.adaptation.losses import point_error
from crossgrasp.hands import HandKinematics, load_hand
from crossgrasp.io import TMP_PREFIX, CheckpointError

THR = COLLISION_THRESHOLD
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    """One intra-op thread: these are many small ops, and two threads on a shared 2-core machine stall."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="module")
def kins() -> dict[str, HandKinematics]:
    return {h: HandKinematics(load_hand(h), num_surface_points=500) for h in ("allegro", "shadow", "schunk_svh")}


def _miss(kin: HandKinematics, req, dq: torch.Tensor) -> torch.Tensor:
    """(B,) |FK(j + dq) - p - dp| over the 2K finger key points."""
    with torch.no_grad():
        return point_error(FingerKeyPoints(kin), req, dq).flatten(1).norm(dim=1)


# --------------------------------------------------------------------------------------------------------------------
# requests and the fast key points


def test_finger_key_points_match_kinematics(kins):
    kin = kins["shadow"]
    q = kin.random_pose(8, torch.Generator().manual_seed(0)).requires_grad_(True)
    fast = FingerKeyPoints(kin)(q)
    ref = kin.key_points(q)[:, 1:]
    torch.testing.assert_close(fast, ref, atol=1e-6, rtol=0)
    w = torch.randn_like(ref)
    (g_fast,) = torch.autograd.grad((fast * w).sum(), q)
    (g_ref,) = torch.autograd.grad((ref * w).sum(), q)
    torch.testing.assert_close(g_fast, g_ref, atol=1e-5, rtol=1e-4)


@pytest.mark.parametrize("paired", [True, False])
def test_sample_requests(kins, paired):
    kin = kins["allegro"]
    req = sample_requests(kin, 64, torch.Generator().manual_seed(1), reachable_fraction=0.75, paired=paired)
    assert req.qpos.shape == (64, 16) and req.key_points.shape == (64, 9, 3) and req.displacement.shape == (64, 4, 2, 3)
    assert int(req.reachable.sum()) == 48
    # reachable requests are achieved exactly by their dq_true, which respects the step bound and the limits
    assert _miss(kin, req, req.dq_true)[req.reachable].max() < 1e-6
    assert req.dq_true.abs().max() <= 0.025 + 1e-7
    q1 = req.qpos + req.dq_true
    assert ((q1 >= kin.lower - 1e-6) & (q1 <= kin.upper + 1e-6)).all()
    # policy-like requests stay inside the policy's per-step bound
    assert req.displacement[~req.reachable].abs().max() <= 0.005
    torch.testing.assert_close(req.key_points[:, 1:], kin.key_points(req.qpos)[:, 1:], atol=1e-6, rtol=0)


# --------------------------------------------------------------------------------------------------------------------
# LearnedAdapter


@pytest.mark.parametrize("hand", ["allegro", "shadow", "schunk_svh"])
@pytest.mark.parametrize(
    "kw",
    [{}, {"head": "mlp"}, {"structure": "dense", "head": "mlp", "bound": "sigmoid", "activation": "elu"}],
    ids=["default", "finger-mlp", "dense-paper"],
)
def test_learned_adapter_shapes_and_bounds(kins, hand, kw):
    kin = kins[hand]
    spec = kin.spec
    C, K = spec.dof, spec.num_fingers
    adapter = LearnedAdapter(spec, **kw)
    assert (adapter.hand_name, adapter.dof, adapter.num_fingers) == (spec.name, C, K)
    assert adapter.input_dim == C + 3 * (2 * K + 1) + 6 * K
    g = torch.Generator().manual_seed(2)
    with torch.no_grad():  # large random weights: saturated outputs
        for p in adapter.parameters():
            p.add_(torch.randn(p.shape, generator=g))
    q = kin.random_pose(32, g)
    q[:4] = kin.lower
    q[4:8] = kin.upper
    q[8:10] = kin.upper + 0.1  # outside the limits: pulled back by at most the step bound
    kp = kin.key_points(q)
    d = (2 * torch.rand(32, K, 2, 3, generator=g) - 1) * 0.005
    dq_grad = adapter(q, kp, d)
    with torch.no_grad():
        dq = adapter(q, kp, d)
    assert dq.shape == (32, C) and dq.dtype == torch.float32
    torch.testing.assert_close(dq, dq_grad.detach(), atol=1e-5, rtol=1e-5)  # inference path == training path
    assert dq.abs().max() <= 0.025 + 1e-6
    assert dq.abs().max() > 0.01  # not vacuous
    q1 = q + dq
    inside = slice(0, 8)
    assert ((q1[inside] >= kin.lower - 1e-6) & (q1[inside] <= kin.upper + 1e-6)).all()
    assert (dq[8:10] < 0).all()
    # unbatched, float64 and batch-of-one agree
    one = adapter(q[11], kp[11], d[11])
    assert one.shape == (1, C)
    torch.testing.assert_close(one, dq_grad[11:12])
    torch.testing.assert_close(adapter(q.double(), kp.double(), d.double()), dq_grad.double(), atol=1e-5, rtol=0)
    # a zero request from an interior pose moves little once trained; here only: finite and bounded
    assert torch.isfinite(adapter(q, kp, torch.zeros_like(d))).all()


def test_learned_adapter_errors(kins):
    spec = kins["shadow"].spec
    adapter = LearnedAdapter(spec)
    q, kp, d = torch.zeros(2, 18), torch.zeros(2, 11, 3), torch.zeros(2, 5, 2, 3)
    with pytest.raises(ValueError, match=r"displacement must have shape \(B, 5, 2, 3\)"):
        adapter(q, kp, torch.zeros(2, 4, 2, 3))
    with pytest.raises(ValueError, match=r"qpos must have shape \(B, 18\)"):
        adapter(q[:, :16], kp, d)
    with pytest.raises(ValueError, match=r"key_points must have shape \(B, 11, 3\)"):
        adapter(q, kp[:, 1:], d)
    with pytest.raises(ValueError, match="batch sizes differ"):
        adapter(q, kp, d[:1])
    with pytest.raises(ValueError, match="displacement has non-finite"):
        adapter(q, kp, d.clone().fill_(float("inf")))
    with pytest.raises(ValueError, match="qpos has non-finite"):
        adapter(q.clone().fill_(float("nan")), kp, d)
    for bad in ({"structure": "tree"}, {"head": "x"}, {"bound": "hard"}, {"activation": "gelu"}, {"hidden": ()}):
        with pytest.raises(ValueError, match=next(iter(bad)) if bad != {"hidden": ()} else "hidden"):
            LearnedAdapter(spec, **bad)


def test_learned_adapter_in_the_adapter_transform(kins):
    from crossgrasp.transforms.adapter import AdapterTransform

    kin = kins["allegro"]
    t = AdapterTransform(kin, LearnedAdapter(kin.spec))
    action = torch.zeros(3, t.action_dim)
    action[:, :24] = 0.003
    out = t.joint_action(action, kin.rest_pose().expand(3, -1))
    assert out.shape == (3, 16 + 7) and out[:, 6:22].abs().max() <= 0.025


# --------------------------------------------------------------------------------------------------------------------
# training


def test_adapter_loss_falls_on_a_fixed_batch(kins):
    """A few hundred updates on one fixed batch: L_point falls several-fold, L = L_point + L_self falls too (L_self on
    a few contact requests every 10th update, as in training)."""
    kin = kins["allegro"]
    fk = FingerKeyPoints(kin)
    g = torch.Generator().manual_seed(3)
    req = sample_requests(kin, 64, g, reachable_fraction=1.0, fk=fk)
    starts, steps, _ = find_contact_starts(kin, 4, g)
    contact = contact_requests(kin, fk, starts, steps, 4, g, jitter=0.0, stretch=(1, 1))
    torch.manual_seed(0)
    adapter = LearnedAdapter(kin.spec)
    adapter.set_key_point_stats(kin.key_points(kin.random_pose(256, g)))
    opt = torch.optim.Adam(adapter.parameters(), lr=3e-3)

    def L_point() -> torch.Tensor:
        dq = adapter(req.qpos, req.key_points, req.displacement)
        return 0.5 * point_error(fk, req, dq).square().sum((1, 2)).mean()

    def L_self() -> torch.Tensor:
        return kin.self_collision(contact.qpos + adapter(contact.qpos, contact.key_points, contact.displacement)).mean()

    with torch.no_grad():
        first_point, first_total = float(L_point()), float(L_point() + L_self())
    for step in range(300):
        loss = L_point() + (L_self() if step % 10 == 0 else 0.0)
        opt.zero_grad()
        (loss / 0.005**2).backward()
        opt.step()
    with torch.no_grad():
        last_point, last_total = float(L_point()), float(L_point() + L_self())
    assert last_point < 0.2 * first_point
    assert last_total < 0.5 * first_total


def test_training_history_and_contact_search(kins):
    kin = kins["allegro"]
    adapter, history = train_adapter(
        kin, updates=30, batch=16, self_collision_every=5, contact_bank=4, log_every=10, progress=False
    )
    assert history["step"] == [10, 20, 30]
    assert all(v == v for v in history["loss_point"]) and any(v == v for v in history["loss_self"])  # not NaN
    assert not adapter.training
    starts, steps, tried = find_contact_starts(kin, 4, torch.Generator().manual_seed(5))
    assert len(starts) == 4 and tried >= 4
    with torch.no_grad():
        assert (kin.self_collision(starts) <= THR).all()
        assert (kin.self_collision(starts + steps) > THR).all()
    with pytest.raises(TypeError, match="unknown training settings"):
        train_adapter(kin, updates=1, progress=False, batchsize=3)


def test_interrupted_training_resumes_from_the_saved_step(kins, tmp_path):
    kin = kins["allegro"]
    kw = {"updates": 200, "batch": 16, "self_collision_every": 10, "contact_bank": 4, "progress": False}
    reference, _ = train_adapter(kin, **kw)

    class Killed(Exception):
        pass

    def kill_at_120(step, history):
        if step == 120:
            raise Killed

    ckpt = tmp_path / "train.pt"
    with pytest.raises(Killed):
        train_adapter(kin, checkpoint=ckpt, checkpoint_every_s=0, callback=kill_at_120, **kw)
    assert read_checkpoint(ckpt)["train"]["step"] == 119  # the last checkpoint: the "kill" came before step 120's
    seen = []
    resumed, history = train_adapter(kin, checkpoint=ckpt, callback=lambda s, h: seen.append(s), **kw)
    assert seen[0] == 120 and seen[-1] == 200 and history["step"][-1] == 200
    assert read_checkpoint(ckpt)["train"]["step"] == 200
    # model, optimizer, request pool and RNG state were all restored: the same weights as without the interruption
    for a, b in zip(reference.state_dict().values(), resumed.state_dict().values(), strict=True):
        torch.testing.assert_close(a, b, atol=1e-6, rtol=1e-5)
    # a finished run is returned as loaded
    again, _ = train_adapter(kin, checkpoint=ckpt, callback=lambda s, h: seen.append(-1), **kw)
    assert -1 not in seen
    torch.testing.assert_close(next(iter(again.state_dict().values())), next(iter(resumed.state_dict().values())))


# --------------------------------------------------------------------------------------------------------------------
# checkpoints


def test_save_load_round_trip(kins, tmp_path):
    kin = kins["shadow"]
    adapter = LearnedAdapter(kin.spec)
    adapter.set_key_point_stats(kin.key_points(kin.random_pose(64, torch.Generator().manual_seed(6))))
    with torch.no_grad():
        for p in adapter.parameters():
            p.add_(0.1 * torch.randn_like(p))
    path = tmp_path / "sub" / "shadow.pt"
    save_adapter(path, adapter, {"updates": 7, "note": "round trip"})
    assert not list(path.parent.glob(f"{TMP_PREFIX}*"))  # the temporary file was renamed away
    loaded = load_adapter(path, kin.spec)
    assert loaded.meta == {"updates": 7, "note": "round trip"} and not loaded.training
    req = sample_requests(kin, 16, torch.Generator().manual_seed(7))
    with torch.no_grad():
        torch.testing.assert_close(
            loaded(req.qpos, req.key_points, req.displacement),
            adapter(req.qpos, req.key_points, req.displacement),
            atol=0,
            rtol=0,
        )
    assert path.stat().st_size < 2e6
    with pytest.raises(TypeError, match="JSON"):
        save_adapter(tmp_path / "bad.pt", adapter, {"tensor": torch.zeros(1)})


def test_wrong_hand_and_wrong_shapes_are_refused(kins, tmp_path):
    path = tmp_path / "allegro.pt"
    save_adapter(path, LearnedAdapter(kins["allegro"].spec))
    with pytest.raises(ValueError, match=r"is for hand 'allegro' \(C=16, K=4\).*hand 'shadow' \(C=18, K=5\)"):
        load_adapter(path, kins["shadow"].spec)
    # a checkpoint whose tensors do not fit its architecture
    payload = torch.load(path, weights_only=True)
    payload["state_dict"]["weights.1"] = torch.zeros(4, 3, 3)
    torch.save(payload, path)
    with pytest.raises(CheckpointError, match=r"weights.1: expected shape \(4, 96, 96\), found \(4, 3, 3\)"):
        load_adapter(path, kins["allegro"].spec)
    del payload["state_dict"]["weights.1"]
    torch.save(payload, path)
    with pytest.raises(CheckpointError, match=r"missing weights\.1"):
        load_adapter(path, kins["allegro"].spec)


def test_corrupt_files_give_clear_errors(kins, tmp_path):
    spec = kins["allegro"].spec
    good = tmp_path / "good.pt"
    save_adapter(good, LearnedAdapter(spec))
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a checkpoint at all")
    for path in (truncated, garbage):
        with pytest.raises(CheckpointError, match="unreadable, not an adapter checkpoint"):
            load_adapter(path, spec)
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(3)}, other)
    with pytest.raises(CheckpointError, match="not an adapter checkpoint: expected format"):
        load_adapter(other, spec)
    with pytest.raises(FileNotFoundError, match="expected an adapter checkpoint"):
        load_adapter(tmp_path / "missing.pt", spec)


# --------------------------------------------------------------------------------------------------------------------
# OB-IK


@pytest.mark.parametrize("hand", ["allegro", "shadow"])
def test_obik_reduces_key_point_error(kins, hand):
    kin = kins[hand]
    req = sample_requests(kin, 16, torch.Generator().manual_seed(8), reachable_fraction=1.0, scale="full")
    dq = OptimisationIK(kin)(req.qpos, req.key_points, req.displacement)
    zero, after = _miss(kin, req, torch.zeros_like(dq)), _miss(kin, req, dq)
    assert (after < zero).all()
    assert (after / zero).median() < 0.1  # measured ~0.03 at the defaults
    assert dq.abs().max() <= 0.025 + 1e-7
    q1 = req.qpos + dq
    assert ((q1 >= kin.lower - 1e-6) & (q1 <= kin.upper + 1e-6)).all()
    # batched == one at a time (Adam is per coordinate; samples are independent)
    ik = OptimisationIK(kin, iterations=10)
    batched = ik(req.qpos[:3], req.key_points[:3], req.displacement[:3])
    single = torch.cat([ik(req.qpos[i], req.key_points[i], req.displacement[i]) for i in range(3)])
    torch.testing.assert_close(batched, single, atol=1e-6, rtol=0)


def test_obik_with_self_collision_avoids_penetration(kins):
    """Requests whose exact joint change penetrates (found by search): OB-IK follows them into collision, OB-IK+SC
    stops short; it never ends deeper than OB-IK."""
    kin = kins["allegro"]
    fk = FingerKeyPoints(kin)
    starts, steps, _ = find_contact_starts(kin, 8, torch.Generator().manual_seed(9))
    req = contact_requests(kin, fk, starts, steps, 8, torch.Generator().manual_seed(10), jitter=0.0, stretch=(1, 1))
    plain = OptimisationIK(kin)(req.qpos, req.key_points, req.displacement)
    safe = OptimisationIK(kin, self_collision=True)(req.qpos, req.key_points, req.displacement)
    with torch.no_grad():
        depth_plain = kin.self_collision(req.qpos + plain)
        depth_safe = kin.self_collision(req.qpos + safe)
    assert (depth_plain > THR).float().mean() >= 0.5  # the case is not vacuous
    assert (depth_safe <= depth_plain + 1e-6).all()
    assert depth_safe.mean() < 0.25 * depth_plain.mean()
    ratio = _miss(kin, req, safe) / _miss(kin, req, torch.zeros_like(safe))
    assert ratio.median() < 0.5  # it still moves toward the target (measured ~0.18)


def test_obik_argument_errors(kins):
    kin = kins["allegro"]
    for kw, match in (({"iterations": 0}, "iterations"), ({"lr": 0}, "lr"), ({"max_joint": -1}, "max_joint")):
        with pytest.raises(ValueError, match=match):
            OptimisationIK(kin, **kw)
    with pytest.raises(ValueError, match=r"displacement must have shape \(B, 4, 2, 3\)"):
        OptimisationIK(kin)(torch.zeros(1, 16), torch.zeros(1, 9, 3), torch.zeros(1, 5, 2, 3))
    with pytest.raises(RuntimeError, match=r"outside torch\.inference_mode"), torch.inference_mode():
        OptimisationIK(kin)(torch.zeros(1, 16), torch.zeros(1, 9, 3), torch.zeros(1, 4, 2, 3))


# --------------------------------------------------------------------------------------------------------------------
# in the pipeline: AdapterTransform


class _Spy(torch.nn.Module):
    """Records whether it was called in inference mode; returns a fixed joint change."""

    def __init__(self, inner: torch.nn.Module, needs_autograd: bool = False) -> None:
        super().__init__()
        self.inner, self.needs_autograd, self.modes = inner, needs_autograd, []

    def forward(self, qpos, key_points, displacement):
        self.modes.append((torch.is_inference_mode_enabled(), torch.is_grad_enabled()))
        return self.inner(qpos, key_points, displacement)


def test_adapter_transform_runs_the_learned_adapter_in_inference_mode(kins):
    """The learned adapter runs under inference mode, the env action it yields is an ordinary tensor (it can meet
    autograd later), and the kinematics, the adapter and its training still work afterwards."""
    from crossgrasp.transforms.adapter import AdapterTransform

    kin = kins["allegro"]
    learned = load_adapter(ROOT / "checkpoints/adapters/allegro.pt", kin.spec)
    spy = _Spy(learned)
    t = AdapterTransform(kin, spy)
    action = torch.zeros(2, t.action_dim)
    action[:, :24] = 0.002
    q = kin.rest_pose().expand(2, -1).clone()
    out = t.joint_action(action, q)
    assert spy.modes == [(True, False)]
    assert not out.is_inference() and not out.requires_grad
    with torch.no_grad():  # the same numbers as a direct no_grad call
        kp = kin.key_points(q)
        torch.testing.assert_close(out[:, 6:22], learned(q, kp, action[:, :24].reshape(2, 4, 2, 3)))
    w = torch.ones(2, 16 + 7, requires_grad=True)
    (out * w).sum().backward()  # an inference tensor would refuse to be saved for backward here
    assert w.grad is not None
    qq = q.clone().requires_grad_(True)
    kin.self_collision(qq + learned(qq, kin.key_points(qq), torch.zeros(2, 4, 2, 3))).sum().backward()
    assert qq.grad is not None
    train_adapter(
        kin, updates=2, batch=8, contact_bank=2, self_collision_every=1, self_collision_batch=2, progress=False
    )


def test_adapter_transform_runs_obik_without_inference_mode(kins):
    """OptimisationIK needs autograd inside: AdapterTransform calls it under no_grad, not inference mode."""
    from crossgrasp.transforms.adapter import AdapterTransform

    kin = kins["allegro"]
    ik = OptimisationIK(kin, iterations=5)
    assert ik.needs_autograd
    spy = _Spy(ik, needs_autograd=True)
    t = AdapterTransform(kin, spy)
    action = torch.zeros(1, t.action_dim)
    action[:, :24] = 0.002
    out = t.joint_action(action, kin.rest_pose().unsqueeze(0))
    assert spy.modes == [(False, False)]
    assert out[:, 6:22].abs().max() > 0  # it moved


# --------------------------------------------------------------------------------------------------------------------
# held-out evaluation and the committed adapters

HANDS = ("shadow", "schunk_svh", "allegro", "mano", "rutgers")


@pytest.mark.parametrize("hand", HANDS)
def test_committed_adapter_meets_the_transfer_targets(hand):
    """checkpoints/adapters/<hand>.pt on held-out requests (start and exact target collision-free): median residual
    <= 10 % of the request, self-collision after the step in <= 1 % of samples (measured on 2048 with
    benchmarks/bench_adaptation.py: 2.4-4.2 % and 0-0.3 %)."""
    from crossgrasp.eval.adapter import evaluate_adapter

    spec = load_hand(hand)
    kin = HandKinematics(spec, num_surface_points=500, dtype=torch.float32)
    r = evaluate_adapter(kin, load_adapter(ROOT / f"checkpoints/adapters/{hand}.pt", spec), samples=400, seed=7)
    assert r["median_residual"] <= 0.10
    assert r["self_collision_rate"] <= 0.01


@pytest.mark.parametrize("hand", HANDS)
def test_recipe_states_what_produced_the_committed_adapter(hand):
    """recipes/transfer/<hand>.yaml: the training settings and the network of checkpoints/adapters/<hand>.pt."""
    import yaml

    from crossgrasp.adaptation import TrainSettings

    recipe = yaml.safe_load((ROOT / f"recipes/transfer/{hand}.yaml").read_text())
    payload = read_checkpoint(ROOT / f"checkpoints/adapters/{hand}.pt")
    assert recipe["hand"] == hand == payload["meta"]["hand"]
    settings = payload["meta"]["settings"]
    assert set(recipe["train"]) == set(settings)  # every field stated
    assert TrainSettings(**recipe["train"]) == TrainSettings(**settings)
    config = payload["config"]
    for name, value in recipe["adapter"].items():
        assert config[name] == value, name
    default = yaml.safe_load((ROOT / "recipes/transfer/default.yaml").read_text())
    assert default["train"] == recipe["train"] and default["adapter"] == recipe["adapter"]


def test_requests_select_cat_and_point_loss(kins):
    from crossgrasp.adaptation.losses import point_loss, self_collision_loss
    from crossgrasp.adaptation.requests import Requests

    kin = kins["allegro"]
    fk = FingerKeyPoints(kin)
    req = sample_requests(kin, 8, torch.Generator().manual_seed(12), reachable_fraction=0.5, fk=fk)
    both = Requests.cat([req.select(req.reachable), req.select(~req.reachable)])
    assert both.reachable[:4].all() and not both.reachable[4:].any()
    with pytest.raises(ValueError, match="at least one"):
        Requests.cat([])
    zero = torch.zeros_like(req.qpos)
    per = 0.5 * point_error(fk, req, zero).square().sum((1, 2))
    w = torch.where(req.reachable, 1.0, 0.1)
    torch.testing.assert_close(point_loss(fk, req, zero, policy_weight=0.1), (per * w).mean())
    torch.testing.assert_close(point_loss(fk, req, zero), per.mean())
    assert float(point_loss(fk, req.select(req.reachable), req.dq_true[req.reachable])) < 1e-10
    torch.testing.assert_close(self_collision_loss(kin, req.qpos, zero), kin.self_collision(req.qpos).mean())

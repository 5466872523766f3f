"""KeyPointJacobian against autograd and finite differences; the damped-least-squares JacobianAdapter (every hand)."""

from __future__ import annotations

import itertools

import pytest
import torch
from conftest import SHIPPED, TOY_YAML

from crossgrasp.hands import HandKinematics, load_hand
from crossgrasp.hands.jacobian import JacobianAdapter, KeyPointJacobian


@pytest.fixture(scope="module", params=[*SHIPPED, "toy"])
def kin64(request) -> HandKinematics:
    spec = load_hand(TOY_YAML if request.param == "toy" else request.param)
    return HandKinematics(spec, num_surface_points=500, dtype=torch.float64)


@pytest.fixture(scope="module", params=SHIPPED)
def adapter_kin(request) -> HandKinematics:
    return HandKinematics(load_hand(request.param), num_surface_points=500, dtype=torch.float64)


def _interior_pose(kin: HandKinematics, batch: int, g: torch.Generator) -> torch.Tensor:
    """(B, C) poses at lower + (0.1..0.9) x range: inside the limits, away from them."""
    u = 0.1 + 0.8 * torch.rand(batch, kin.spec.dof, generator=g, dtype=kin.lower.dtype)
    return kin.lower + u * (kin.upper - kin.lower)


def _reachable_request(kin: HandKinematics, q: torch.Tensor, g: torch.Generator, scale: float = 0.03):
    """Displacements (B, K, 2, 3) that a joint change dq_true ~ U[-scale, scale] achieves exactly."""
    dq_true = (2 * torch.rand(q.shape, generator=g, dtype=q.dtype) - 1) * scale
    kp = kin.key_points(q)
    e = (kin.key_points(q + dq_true) - kp)[:, 1:]
    return kp, e.reshape(q.shape[0], kin.spec.num_fingers, 2, 3)


def _error(kin: HandKinematics, q: torch.Tensor, dq: torch.Tensor, e: torch.Tensor) -> torch.Tensor:
    """(B,) |kp(q + dq) - kp(q) - e| over the 2K finger key points."""
    achieved = (kin.key_points(q + dq) - kin.key_points(q))[:, 1:]
    return (achieved - e.reshape(achieved.shape)).flatten(1).norm(dim=1)


# --------------------------------------------------------------------------------------------------------------------
# KeyPointJacobian


@pytest.mark.parametrize("method", KeyPointJacobian.METHODS)
def test_jacobian_matches_autograd(kin64, method):
    """Both methods equal autograd of `key_points` (through the coupling) to 1e-10 in float64, at random poses."""
    g = torch.Generator().manual_seed(1)
    q = kin64.random_pose(6, generator=g)
    J = KeyPointJacobian(kin64, method=method)(q)
    K, C = kin64.spec.num_fingers, kin64.spec.dof
    assert J.shape == (6, 2 * K, 3, C) and J.dtype == torch.float64
    ref = torch.stack(
        [torch.autograd.functional.jacobian(lambda x: kin64.key_points(x.unsqueeze(0))[0, 1:], q[b]) for b in range(6)]
    )
    torch.testing.assert_close(J, ref, atol=1e-10, rtol=0)


def test_jacobian_matches_finite_differences(kin64):
    """Independent of pytorch_kinematics' analytical backward: central differences of FK, to 1e-6 m/rad.

    (The chain is parsed in float32 and cast, so its rotations are orthonormal only to ~3e-8, which puts the geometric
    Jacobian ~3e-9 off the exact derivative of FK; hence not 1e-10 here.)
    """
    g = torch.Generator().manual_seed(2)
    q = kin64.random_pose(4, generator=g)
    J = KeyPointJacobian(kin64)(q)
    eps, eye = 1e-6, torch.eye(kin64.spec.dof, dtype=torch.float64)
    fd = torch.stack(
        [(kin64.key_points(q + eps * d)[:, 1:] - kin64.key_points(q - eps * d)[:, 1:]) / (2 * eps) for d in eye], dim=-1
    )
    torch.testing.assert_close(J, fd, atol=1e-6, rtol=0)


def test_coupled_joints_are_in_the_chain_rule():
    """Shadow's coupled distal joints: the driver's column includes the coupled joint's motion (it is not dropped)."""
    kin = HandKinematics(load_hand("shadow"), num_surface_points=500, dtype=torch.float64)
    coupled = kin.coupling.count_nonzero(dim=0) > 1  # actuated joints that drive more than one full joint
    assert coupled.any()
    q = _interior_pose(kin, 3, torch.Generator().manual_seed(3))
    J = KeyPointJacobian(kin)(q)
    q_full = kin.full_joints(q)
    jac_full = torch.stack(
        [
            torch.autograd.functional.jacobian(lambda x: kin.key_points(None, kin.link_poses_full(x[None]))[0, 1:], qf)
            for qf in q_full
        ]
    )  # (B, 2K, 3, J) with respect to every full joint independently
    torch.testing.assert_close(J, jac_full @ kin.coupling, atol=1e-10, rtol=0)
    # and it differs from ignoring the coupled joints
    follower = torch.tensor([n not in kin.spec.joint_names for n in kin.full_joint_names]).unsqueeze(1)
    drivers_only = jac_full @ (kin.coupling * ~follower)
    assert (J[..., coupled] - drivers_only[..., coupled]).abs().max() > 1e-3


def test_jacobian_and_points(kin64):
    q = kin64.random_pose(3, generator=torch.Generator().manual_seed(4))
    jac = KeyPointJacobian(kin64)
    J, p = jac.jacobian_and_points(q)
    torch.testing.assert_close(J, jac(q))
    torch.testing.assert_close(p, kin64.key_points(q)[:, 1:], atol=1e-12, rtol=0)


def test_jacobian_dtype_unbatched_and_shape_errors():
    spec = load_hand("allegro")
    kin32 = HandKinematics(spec, num_surface_points=500)
    kin64 = HandKinematics(spec, num_surface_points=500, dtype=torch.float64)
    q = kin64.random_pose(2, generator=torch.Generator().manual_seed(5))
    J32 = KeyPointJacobian(kin32)(q)  # float64 input, float32 kinematics: computed (and returned) in float32
    assert J32.dtype == torch.float32
    torch.testing.assert_close(J32.double(), KeyPointJacobian(kin64)(q), atol=1e-5, rtol=0)
    jac = KeyPointJacobian(kin64)
    assert jac(q[0]).shape == (1, 8, 3, 16)
    torch.testing.assert_close(jac(q[0]), jac(q[:1]))
    with pytest.raises(ValueError, match=r"\(B, 16\)"):
        jac(q[:, :15])
    with pytest.raises(ValueError, match="method"):
        KeyPointJacobian(kin64, method="numeric")


# --------------------------------------------------------------------------------------------------------------------
# JacobianAdapter


def test_adapter_shrinks_the_error_on_reachable_targets(adapter_kin):
    kin = adapter_kin
    g = torch.Generator().manual_seed(10)
    q = _interior_pose(kin, 32, g)
    kp, e = _reachable_request(kin, q, g)
    dq = JacobianAdapter(kin)(q, kp, e)
    assert dq.shape == q.shape and dq.dtype == q.dtype
    err, size = _error(kin, q, dq, e), e.flatten(1).norm(dim=1)
    assert err.mean() < 0.25 * size.mean()  # measured 0.03-0.06 x at the default damping
    assert (err < size).float().mean() >= 0.9


def test_adapter_more_iterations_are_not_worse(adapter_kin):
    kin = adapter_kin
    g = torch.Generator().manual_seed(11)
    q = _interior_pose(kin, 32, g)
    kp, e = _reachable_request(kin, q, g)
    errs = [_error(kin, q, JacobianAdapter(kin, iterations=n)(q, kp, e), e) for n in (1, 2, 4)]
    for fewer, more in itertools.pairwise(errs):
        assert more.mean() <= fewer.mean() + 1e-9
        assert (more <= fewer + 1e-9).float().mean() >= 0.9
    assert errs[-1].mean() < 0.5 * errs[0].mean()


def test_adapter_zero_displacement_gives_zero(adapter_kin):
    kin = adapter_kin
    q = _interior_pose(kin, 8, torch.Generator().manual_seed(12))
    zero = torch.zeros(8, kin.spec.num_fingers, 2, 3, dtype=q.dtype)
    for iterations in (1, 3):
        dq = JacobianAdapter(kin, iterations=iterations)(q, kin.key_points(q), zero)
        torch.testing.assert_close(dq, torch.zeros_like(dq), atol=1e-12, rtol=0)


def test_adapter_respects_joint_limits_and_max_step(adapter_kin):
    kin = adapter_kin
    g = torch.Generator().manual_seed(13)
    B, K = 64, kin.spec.num_fingers
    # poses on or near the limits, large requests (3 cm per key point in random directions)
    u = torch.randint(0, 2, (B, kin.spec.dof), generator=g).double() * 0.98 + 0.01 * torch.rand(B, 1, generator=g)
    q = kin.lower + u * (kin.upper - kin.lower)
    d = torch.randn(B, K, 2, 3, generator=g, dtype=q.dtype)
    d = 0.03 * d / d.norm(dim=-1, keepdim=True)
    kp = kin.key_points(q)
    unclipped = JacobianAdapter(kin, clip_to_limits=False)(q, kp, d)
    assert ((q + unclipped < kin.lower) | (q + unclipped > kin.upper)).any()  # the test is not vacuous
    tol = 1e-12  # q + (q_clipped - q) rounds to within an ulp of q_clipped
    for iterations in (1, 3):
        dq = JacobianAdapter(kin, iterations=iterations)(q, kp, d)
        assert ((q + dq >= kin.lower - tol) & (q + dq <= kin.upper + tol)).all()
        dq = JacobianAdapter(kin, iterations=iterations, max_step=0.05)(q, kp, d)
        assert dq.abs().max() <= 0.05 + tol
        assert ((q + dq >= kin.lower - tol) & (q + dq <= kin.upper + tol)).all()


def test_adapter_batch_equals_single_and_unbatched(adapter_kin):
    kin = adapter_kin
    g = torch.Generator().manual_seed(14)
    q = _interior_pose(kin, 4, g)
    kp, e = _reachable_request(kin, q, g)
    adapter = JacobianAdapter(kin, iterations=2)
    batched = adapter(q, kp, e)
    for b in range(4):
        torch.testing.assert_close(adapter(q[b : b + 1], kp[b : b + 1], e[b : b + 1]), batched[b : b + 1])
    single = adapter(q[0], kp[0], e[0])  # unbatched inputs: B = 1
    assert single.shape == (1, kin.spec.dof)
    torch.testing.assert_close(single, batched[:1])


def test_adapter_shape_and_value_errors():
    kin = HandKinematics(load_hand("shadow"), num_surface_points=500)
    adapter = JacobianAdapter(kin)
    q = kin.rest_pose().expand(2, -1).clone()
    kp = kin.key_points(q)
    d = torch.zeros(2, 5, 2, 3)
    with pytest.raises(ValueError, match=r"displacement must have shape \(B, 5, 2, 3\)"):
        adapter(q, kp, torch.zeros(2, 4, 2, 3))  # wrong K
    with pytest.raises(ValueError, match=r"displacement must have shape \(B, 5, 2, 3\)"):
        adapter(q, kp, torch.zeros(2, 30))
    with pytest.raises(ValueError, match=r"qpos must have shape \(B, 18\)"):
        adapter(q[:, :17], kp, d)
    with pytest.raises(ValueError, match=r"key_points must have shape \(B, 11, 3\)"):
        adapter(q, kp[:, 1:], d)
    with pytest.raises(ValueError, match="batch sizes differ"):
        adapter(q, kp, d[:1])
    for name, args in {
        "qpos": (q.clone().fill_(float("nan")), kp, d),
        "key_points": (q, kp.clone().fill_(float("nan")), d),
        "displacement": (q, kp, d.clone().fill_(float("inf"))),
    }.items():
        with pytest.raises(ValueError, match=f"{name} has non-finite values"):
            adapter(*args)
    with pytest.raises(ValueError, match="damping"):
        JacobianAdapter(kin, damping=-0.1)
    with pytest.raises(ValueError, match="iterations"):
        JacobianAdapter(kin, iterations=0)
    with pytest.raises(ValueError, match="max_step"):
        JacobianAdapter(kin, max_step=0.0)


def test_adapter_runs_without_gradients_and_passes_them_when_asked():
    kin = HandKinematics(load_hand("shadow"), num_surface_points=500)
    adapter = JacobianAdapter(kin)
    g = torch.Generator().manual_seed(15)
    q = _interior_pose(kin, 16, g)
    with torch.no_grad():
        kp, e = _reachable_request(kin, q, g)
        dq = adapter(q, kp, e)
    assert not dq.requires_grad and torch.isfinite(dq).all()
    assert dq.abs().max() > 0
    # with grad on, dq is differentiable in the requested displacement (e.g. a policy's output)
    e = e.clone().requires_grad_(True)
    adapter(q, kp, e).square().sum().backward()
    assert e.grad is not None and torch.isfinite(e.grad).all() and e.grad.abs().max() > 0


@pytest.mark.parametrize(("M", "C"), [(30, 18), (6, 18)])
def test_solve_is_damped_least_squares(M, C):
    """Both solve forms equal the textbook dq = J^T (J J^T + lambda^2 I)^-1 e."""
    kin = HandKinematics(load_hand("shadow"), num_surface_points=500, dtype=torch.float64)
    adapter = JacobianAdapter(kin, damping=0.02)
    g = torch.Generator().manual_seed(16)
    J = 0.05 * torch.randn(3, M, C, generator=g, dtype=torch.float64)
    e = 0.01 * torch.randn(3, M, generator=g, dtype=torch.float64)
    ref = J.transpose(-1, -2) @ torch.linalg.solve(
        J @ J.transpose(-1, -2) + 0.02**2 * torch.eye(M, dtype=torch.float64), e.unsqueeze(-1)
    )
    torch.testing.assert_close(adapter.solve(J, e), ref.squeeze(-1), atol=1e-12, rtol=0)

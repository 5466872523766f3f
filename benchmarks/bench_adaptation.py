"""Adapters from key point displacements to joint changes: accuracy, self-collision and time (paper Table 2).

Part 1 (transfer, per hand), on held-out requests at the policy's per-step scale (`held_out_requests`: reachable
requests dp = FK(j + dj_true) - FK(j), dj_true ~ U[-0.025, 0.025] rad per joint, a few mm per key point, whose start j
and exact target j + dj_true are both free of self-collision, L_self <= 1e-4 m), and, separately, policy-like requests
(every key point coordinate U[-5, 5] mm, mostly unreachable) and *contact* requests (free start, the exact change
penetrates: where avoiding self-collision costs accuracy, found by search). For the zero action, the damped
least-squares `JacobianAdapter`, OB-IK, OB-IK+SC and the trained `LearnedAdapter` (`checkpoints/adapters/<hand>.pt`;
OB-IK and OB-IK+SC on the first `--slow-samples` requests of each set):

- median residual |FK(j + dq) - FK(j) - dp| / |dp| over the 2K key points (1 for the zero action by definition);
- self-collision rate: the fraction of samples with L_self(j + dq) > 1e-4 m (0 for the zero action);
- time per call at batch 1 on one thread (median of repeats): the learned adapter under torch.inference_mode (as
  `AdapterTransform` calls it) and torch.no_grad; the ratio OB-IK / learned;
- the training time recorded in the checkpoint (50k updates).

Part 2 (Table 2, `--table2-hand`, Schunk SVH as in the paper), per frame, batch 1, one thread, all in one run: feature
extraction (`KeyPointTransform` + `IBSTransform` at the paper's configuration, on a `GraspEnv` observation, smoke
objects), unified prediction (the policy network of `crossgrasp.models`, `ModelConfig()`, under inference_mode, on that
observation), adaptation (learned adapter / OB-IK / OB-IK+SC, and the whole `AdapterTransform` inverse with the
learned adapter, which adds the FK of the current key points), and the totals.

    python benchmarks/bench_adaptation.py                 # tables, every shipped hand
    python benchmarks/bench_adaptation.py --json          # one JSON object (benchmarks/results/adaptation.json)
    python benchmarks/bench_adaptation.py --hands shadow --samples 256 --no-table2
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
from pathlib import Path

import torch
from common import machine_info, report, timeit

from crossgrasp.adaptation import FingerKeyPoints, OptimisationIK, load_adapter, sample_requests
from crossgrasp.adaptation.contacts import COLLISION_THRESHOLD, contact_requests, find_contact_starts
from crossgrasp.adaptation.losses import point_error
from crossgrasp.eval.adapter import held_out_requests
from crossgrasp.hands import HandKinematics, JacobianAdapter, list_hands, load_hand
from crossgrasp.layout import ACTION_LAYOUT

ROOT = Path(__file__).resolve().parents[1]

# the paper's Table 2 (Schunk hand, ms per frame; /work/shared/PAPER_FACTS.md section 4)
PAPER_TABLE2 = {
    "obik": {"feature": 53.3, "policy": 6.0, "adaptation": 6.0, "total": 65.3},
    "obik_sc": {"feature": 90.3, "policy": 6.6, "adaptation": 182.7, "total": 279.6},
    "learned": {"feature": 53.0, "policy": 6.0, "adaptation": 0.4, "total": 59.4},
}


class ZeroAdapter(torch.nn.Module):
    """dq = 0: the baseline."""

    def forward(self, qpos, key_points, displacement):
        return torch.zeros_like(qpos)


@torch.no_grad()
def measure(kin: HandKinematics, fk: FingerKeyPoints, adapter: torch.nn.Module, req) -> dict:
    """Median residual ratio and self-collision rate of `adapter` on the requests `req`."""
    with torch.enable_grad() if isinstance(adapter, OptimisationIK) else torch.no_grad():
        dq = adapter(req.qpos, req.key_points, req.displacement)
    miss = point_error(fk, req, dq).flatten(1).norm(dim=1)
    size = req.displacement.flatten(1).norm(dim=1).clamp_min(1e-12)
    collide = kin.self_collision(req.qpos + dq) > COLLISION_THRESHOLD
    return {"residual": float((miss / size).median()), "collision": float(collide.float().mean())}


def adapter_call(adapter: torch.nn.Module, q, kp, d, mode=None):
    """A no-argument call of `adapter` at these inputs under `mode` (default: as AdapterTransform calls it)."""
    if mode is None:
        mode = torch.no_grad if getattr(adapter, "needs_autograd", False) else torch.inference_mode

    def run() -> None:
        with mode():
            adapter(q, kp, d)

    return run


def bench_hand(hand: str, args: argparse.Namespace) -> dict:
    torch.set_num_threads(args.threads)
    spec = load_hand(hand)
    kin = HandKinematics(spec, num_surface_points=500)
    fk = FingerKeyPoints(kin)
    gen = torch.Generator().manual_seed(args.seed)
    reach, target_free = held_out_requests(kin, args.samples, gen, fk=fk)
    policy = sample_requests(kin, args.samples, gen, reachable_fraction=0.0, scale="full", fk=fk)
    starts, steps, _ = find_contact_starts(kin, args.contact_samples, gen)
    every_case = torch.arange(len(starts))  # each case once, unaugmented
    contact = contact_requests(kin, fk, starts, steps, len(starts), gen, jitter=0.0, stretch=(1, 1), index=every_case)

    adapters: dict[str, torch.nn.Module] = {
        "zero": ZeroAdapter(),
        "jacobian": JacobianAdapter(kin, max_step=ACTION_LAYOUT.max_joint),
        "obik": OptimisationIK(kin),
        "obik_sc": OptimisationIK(kin, self_collision=True),
    }
    ckpt = ROOT / "checkpoints" / "adapters" / f"{hand}.pt"
    learned = load_adapter(ckpt, spec) if ckpt.exists() else None
    if learned is not None:
        adapters["learned"] = learned
    row: dict = {"hand": hand, "C": spec.dof, "K": spec.num_fingers, "samples": args.samples}
    row["obik_samples"] = min(args.slow_samples, args.samples)
    row["request_mm_median"] = float(reach.displacement.reshape(len(reach), -1, 3).norm(dim=-1).median() * 1e3)
    row["target_free_fraction"] = target_free
    row["contact_samples"] = len(starts)
    for name, adapter in adapters.items():
        n = args.slow_samples if isinstance(adapter, OptimisationIK) else None  # the optimisers on a subset
        r, p, c = (measure(kin, fk, adapter, s if n is None else s.head(n)) for s in (reach, policy, contact))
        row[f"{name}_residual"] = r["residual"]
        row[f"{name}_collision"] = r["collision"]
        row[f"{name}_policy_residual"] = p["residual"]
        row[f"{name}_contact_collision"] = c["collision"]
        row[f"{name}_contact_residual"] = c["residual"]

    # time per call at batch 1, one thread
    torch.set_num_threads(1)
    q1, kp1, d1 = reach.qpos[:1], reach.key_points[:1], reach.displacement[:1]
    for name in ("jacobian", "obik", "obik_sc"):
        reps = args.repeats if name == "jacobian" else max(3, args.repeats // 20)
        row[f"{name}_ms"] = timeit(adapter_call(adapters[name], q1, kp1, d1), reps, warmup=2)
    if learned is not None:
        reps = args.repeats * 5
        row["learned_ms"] = timeit(adapter_call(learned, q1, kp1, d1), reps, warmup=50)
        row["learned_no_grad_ms"] = timeit(adapter_call(learned, q1, kp1, d1, torch.no_grad), reps, warmup=50)
        row["obik_over_learned"] = row["obik_ms"] / row["learned_ms"]
        row["obik_sc_over_learned"] = row["obik_sc_ms"] / row["learned_ms"]
        meta = learned.meta
        row["learned_updates"] = meta.get("updates")
        row["train_seconds"] = meta.get("train_seconds")
        row["contact_search_seconds"] = (meta.get("contact_bank") or {}).get("seconds")
        row["train_total_minutes"] = (row["train_seconds"] + (row["contact_search_seconds"] or 0.0)) / 60
        row["learned_params"] = sum(p.numel() for p in learned.parameters())
        row["checkpoint_bytes"] = ckpt.stat().st_size
    return row


@contextlib.contextmanager
def _stdout_to_stderr():
    """Send what C code writes to file descriptor 1 to 2 (stderr) meanwhile."""
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def bench_table2(hand: str, args: argparse.Namespace) -> dict:
    """Per-frame stages of the pipeline at batch 1, one thread (module docstring, part 2)."""
    from crossgrasp.envs import GraspEnv
    from crossgrasp.models import ModelConfig, make_policy_network
    from crossgrasp.transforms import AdapterTransform, IBSTransform, KeyPointTransform

    torch.set_num_threads(1)
    spec = load_hand(hand)
    with _stdout_to_stderr():  # pybullet prints to file descriptor 1, which would corrupt --json
        env = GraspEnv(hand=hand, objects="smoke", seed=0)
        try:
            td = env.reset()
        finally:
            env.close()
    kp_t = KeyPointTransform(spec)  # 13,000 surface points
    ibs_t = IBSTransform(spec)  # the paper's configuration (r = 0.18 m, v = 20, n = 4096)
    row: dict = {"hand": hand, "repeats": args.table2_repeats}
    row["keypoints_ms"] = timeit(lambda: kp_t(td.clone()), args.table2_repeats)
    with_hand = kp_t(td.clone())
    row["ibs_ms"] = timeit(lambda: ibs_t(with_hand.clone()), args.table2_repeats)
    obs = ibs_t(with_hand.clone())
    row["ibs_points"] = int(obs["ibs"].shape[-2])
    row["feature_ms"] = row["keypoints_ms"] + row["ibs_ms"]

    net = make_policy_network(spec, ModelConfig()).eval()
    s_key, ibs = obs["s_key"].unsqueeze(0).float(), obs["ibs"].unsqueeze(0).float()

    def policy() -> None:
        with torch.inference_mode():
            net(s_key, ibs)

    row["policy_ms"] = timeit(policy, args.repeats, warmup=20)

    kin = HandKinematics(spec, num_surface_points=500)
    q = td["qpos"].reshape(1, -1).to(kin.lower.dtype)
    kp = kin.key_points(q)
    d = torch.full((1, spec.num_fingers, 2, 3), 0.002)
    learned = load_adapter(ROOT / "checkpoints" / "adapters" / f"{hand}.pt", spec)
    row["learned_ms"] = timeit(adapter_call(learned, q, kp, d), args.repeats * 5, warmup=50)
    slow = max(3, args.repeats // 20)
    row["obik_ms"] = timeit(adapter_call(OptimisationIK(kin), q, kp, d), slow)
    row["obik_sc_ms"] = timeit(adapter_call(OptimisationIK(kin, self_collision=True), q, kp, d), slow)
    transform = AdapterTransform(kin, learned)
    act = td.clone()
    act["action"] = torch.full((transform.action_dim,), 0.002)
    row["adapter_transform_learned_ms"] = timeit(lambda: transform.inv(act.clone()), args.repeats, warmup=20)
    for name in ("learned", "obik", "obik_sc"):
        row[f"total_{name}_ms"] = row["feature_ms"] + row["policy_ms"] + row[f"{name}_ms"]
    row["obik_over_learned"] = row["obik_ms"] / row["learned_ms"]
    row["paper"] = PAPER_TABLE2
    return row


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hands", nargs="*", default=list_hands())
    parser.add_argument("--samples", type=int, default=1024, help="held-out requests per set")
    parser.add_argument("--contact-samples", type=int, default=128, help="contact requests (found by search)")
    parser.add_argument("--slow-samples", type=int, default=128, help="requests per set for OB-IK and OB-IK+SC")
    parser.add_argument("--repeats", type=int, default=200, help="timing repeats (fewer for the slow optimisers)")
    parser.add_argument("--threads", type=int, default=1, help="threads for the accuracy part (timing uses 1)")
    parser.add_argument("--seed", type=int, default=2024, help="held-out seed (training uses 0, 1, 2)")
    parser.add_argument("--table2-hand", default="schunk_svh", help="the hand of part 2 (the paper's: Schunk)")
    parser.add_argument("--table2-repeats", type=int, default=20, help="timing repeats of the feature extraction")
    parser.add_argument("--no-table2", action="store_true", help="skip part 2")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of tables")
    args = parser.parse_args(argv)
    load_before = os.getloadavg() if hasattr(os, "getloadavg") else None
    rows = [bench_hand(h, args) for h in args.hands]
    table2 = None if args.no_table2 else bench_table2(args.table2_hand, args)
    meta = machine_info(
        samples=args.samples,
        repeats=args.repeats,
        collision_threshold_m=COLLISION_THRESHOLD,
        load_average_before=load_before,
        load_average_after=os.getloadavg() if hasattr(os, "getloadavg") else None,
        argv=sys.argv[1:],
    )
    if args.json:
        print(json.dumps({"meta": meta, "adaptation": rows, "table2": table2}, indent=2))
        return 0
    cols = [
        ("hand", "hand", "{}"),
        ("jacobian_residual", "Jacobian resid", "{:.3f}"),
        ("obik_residual", "OB-IK resid", "{:.3f}"),
        ("obik_sc_residual", "OB-IK+SC resid", "{:.3f}"),
        ("learned_residual", "learned resid", "{:.3f}"),
        ("jacobian_collision", "Jac coll", "{:.3f}"),
        ("obik_collision", "OB-IK coll", "{:.3f}"),
        ("obik_sc_collision", "OB-IK+SC coll", "{:.3f}"),
        ("learned_collision", "learned coll", "{:.3f}"),
        ("learned_ms", "learned ms", "{:.3f}"),
        ("jacobian_ms", "Jac ms", "{:.2f}"),
        ("obik_ms", "OB-IK ms", "{:.1f}"),
        ("obik_sc_ms", "OB-IK+SC ms", "{:.1f}"),
        ("obik_over_learned", "OB-IK/learned", "{:.0f}x"),
        ("train_seconds", "train s", "{:.0f}"),
    ]
    for r in rows:
        for k, _, _ in cols:
            r.setdefault(k, float("nan"))
    report(meta, "adaptation", rows, cols, False)
    if table2 is not None:
        print()
        stages = [(k, table2[k]) for k in ("keypoints_ms", "ibs_ms", "feature_ms", "policy_ms", "learned_ms",
                                           "obik_ms", "obik_sc_ms", "adapter_transform_learned_ms", "total_learned_ms",
                                           "total_obik_ms", "total_obik_sc_ms")]  # fmt: skip
        report(meta, "table2", [{"stage": k, "ms": v} for k, v in stages], [("stage", "stage", "{}"),
                                                                          ("ms", "ms", "{:.3f}")], False)  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

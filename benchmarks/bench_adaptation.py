"""Adapters from key point displacements to joint changes: accuracy, self-collision and time per call (paper Table 2).

Per hand, on held-out requests at the policy's per-step scale: start poses uniform inside the limits and free of
self-collision (L_self <= 1e-4 m), reachable requests dp = FK(j + dj_true) - FK(j) with dj_true ~ U[-0.025, 0.025]
rad per joint (a few mm per key point), and, separately, policy-like requests (every key point coordinate U[-5, 5] mm,
mostly unreachable). For each adapter, the zero action, the damped least-squares `JacobianAdapter`, OB-IK, OB-IK+SC
and the trained `LearnedAdapter` (from `checkpoints/adapters/<hand>.pt`; OB-IK and OB-IK+SC on the first
`--slow-samples` requests of each set):

- median residual |FK(j + dq) - FK(j) - dp| / |dp| over the 2K key points (1 for the zero action by definition);
- self-collision rate: the fraction of samples with L_self(j + dq) > 1e-4 m (0 for the zero action: the starts are
  free), on the reachable set and on a set of *contact* requests (reachable requests whose exact joint change
  penetrates, found by search: where avoiding self-collision costs accuracy);
- time per call at batch 1 on one thread (torch.set_num_threads(1)), median of repeats; the learned adapter both
  under torch.no_grad (as AdapterTransform calls it) and torch.inference_mode; the ratio OB-IK / learned;
- the training wall time recorded in the checkpoint (50k updates unless stated).

    python benchmarks/bench_adaptation.py                 # a table, every shipped hand
    python benchmarks/bench_adaptation.py --json          # one JSON object (benchmarks/results/adaptation.json)
    python benchmarks/bench_adaptation.py --hands shadow --samples 256
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import torch
from common import machine_info, report, timeit

from crossgrasp.adaptation import FingerKeyPoints, OptimisationIK, load_adapter, sample_requests
from crossgrasp.adaptation.train import COLLISION_THRESHOLD, contact_requests, find_contact_starts, point_error
from crossgrasp.hands import HandKinematics, JacobianAdapter, list_hands, load_hand

ROOT = Path(__file__).resolve().parents[1]


class ZeroAdapter(torch.nn.Module):
    """dq = 0: the baseline."""

    def forward(self, qpos, key_points, displacement):
        return torch.zeros_like(qpos)


@torch.no_grad()
def free_poses(kin: HandKinematics, n: int, gen: torch.Generator) -> torch.Tensor:
    """(n, C) poses uniform inside the limits with L_self <= threshold."""
    kept, total = [], 0
    while total < n:
        q = kin.random_pose(4 * n, gen)
        q = q[kin.self_collision(q) <= COLLISION_THRESHOLD]
        kept.append(q)
        total += len(q)
    return torch.cat(kept)[:n]


@torch.no_grad()
def measure(kin: HandKinematics, fk: FingerKeyPoints, adapter: torch.nn.Module, req) -> dict:
    """Median residual ratio and self-collision rate of `adapter` on the requests `req`."""
    with torch.enable_grad() if isinstance(adapter, OptimisationIK) else torch.no_grad():
        dq = adapter(req.qpos, req.key_points, req.displacement)
    miss = point_error(fk, req, dq).flatten(1).norm(dim=1)
    size = req.displacement.flatten(1).norm(dim=1).clamp_min(1e-12)
    collide = kin.self_collision(req.qpos + dq) > COLLISION_THRESHOLD
    return {"residual": float((miss / size).median()), "collision": float(collide.float().mean())}


def bench_hand(hand: str, args: argparse.Namespace) -> dict:
    torch.set_num_threads(args.threads)
    spec = load_hand(hand)
    kin = HandKinematics(spec, num_surface_points=500)
    fk = FingerKeyPoints(kin)
    gen = torch.Generator().manual_seed(args.seed)
    reach = sample_requests(
        kin, args.samples, gen, reachable_fraction=1.0, scale="full", qpos=free_poses(kin, args.samples, gen), fk=fk
    )
    policy = sample_requests(kin, args.samples, gen, reachable_fraction=0.0, scale="full", fk=fk)
    starts, steps, _ = find_contact_starts(kin, args.contact_samples, gen)
    every_case = torch.arange(len(starts))  # each case once, unaugmented
    contact = contact_requests(kin, fk, starts, steps, len(starts), gen, jitter=0.0, stretch=(1, 1), index=every_case)

    adapters: dict[str, torch.nn.Module] = {
        "zero": ZeroAdapter(),
        "jacobian": JacobianAdapter(kin, max_step=0.025),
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

    def call(adapter, mode=torch.no_grad):
        def run():
            with mode():
                adapter(q1, kp1, d1)

        return run

    timed = {"jacobian": adapters["jacobian"], "obik": adapters["obik"], "obik_sc": adapters["obik_sc"]}
    for name, adapter in timed.items():
        reps = args.repeats if name == "jacobian" else max(3, args.repeats // 20)
        row[f"{name}_ms"] = timeit(call(adapter), reps, warmup=2)
    if learned is not None:
        row["learned_ms"] = timeit(call(learned), args.repeats * 5, warmup=50)
        row["learned_inference_mode_ms"] = timeit(call(learned, torch.inference_mode), args.repeats * 5, warmup=50)
        row["obik_over_learned"] = row["obik_ms"] / row["learned_ms"]
        row["obik_sc_over_learned"] = row["obik_sc_ms"] / row["learned_ms"]
        meta = learned.meta
        row["learned_updates"] = meta.get("updates")
        row["train_seconds"] = meta.get("train_seconds")
        row["contact_search_seconds"] = (meta.get("contact_bank") or {}).get("seconds")
        row["learned_params"] = sum(p.numel() for p in learned.parameters())
        row["checkpoint_bytes"] = ckpt.stat().st_size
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
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    args = parser.parse_args(argv)
    rows = [bench_hand(h, args) for h in args.hands]
    meta = machine_info(
        samples=args.samples,
        repeats=args.repeats,
        collision_threshold_m=COLLISION_THRESHOLD,
        load_average=os.getloadavg() if hasattr(os, "getloadavg") else None,
        argv=sys.argv[1:],
    )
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
    report(meta, "adaptation", rows, cols, args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Policy and critic costs on the CPU: inference latency, training forward+backward, and one whole SAC update.

Rows (each a median of timed repeats after a warm-up, on random IBS inputs of the stated size; the network has no
data-dependent branches, so the values do not change the timings), for the Shadow hand (K = 5):

- `policy_b1_n4096_ms`: the policy network's forward at batch 1 with n = 4096 IBS points (the paper's n), ONE thread,
  under `torch.inference_mode()` (`_nograd`: under `torch.no_grad()`, as a collector runs it). Target <= 3 ms (the
  paper: 6.0 ms per frame for its policy).
- `policy_b1_n512_ms`: the same with n = 512 (the CPU recipes' n).
- `actor_fb_b32_n512_ms`, `critic_fb_b32_n512_ms`: the actor (sample + log-prob) and one critic, forward + backward,
  batch 32, n = 512, one thread: the pieces of one SAC update.
- `sac_update_b32_n512_ms`: one whole update, one thread: `SACLoss` (actor, twin critics, target critics, automatic
  entropy; `deactivate_vmap=True`) + backward + fused Adam + `SoftUpdate`, batch 32, n = 512; `updates_per_s` is its
  inverse. `sac_update_vmap_*` (default config only): the same with SACLoss's default vmap over the twin critics.
- `*_2thr_*`: the training rows with two threads.

Two OpenMP threads on a loaded 2-core machine spin-wait for the busy core and can run 10-100x slower; run with
`OMP_WAIT_POLICY=PASSIVE` (recorded in the meta, with the load average before and after).

Configurations: the default `ModelConfig()` and the alternatives measured to choose it (`--configs`).

`--sac-paths` (issue 22) instead times the training loop's SAC update (`crossgrasp.training.loop.sac_update`'s
steps: `ImmediateReachSACLoss` with the reach head, backward, the two Adams and the temperature's SGD of
`make_optimizers`, `SoftUpdate`; default `ModelConfig()`, batch 32, n = 512, one thread) along four paths, in one
process on the same batch, interleaved (each repeat runs every path once, in turn) so that a load that comes and goes
weighs on all of them alike; the medians and their ratios to "before":

- `before`: today's update until issue 22, `ImmediateReachSACLoss(reuse_critic_embeddings=False)` (SACLoss's own
  actor loss: each critic encodes s a second time for Q(s, a ~ pi));
- `reuse`: the default since, the same losses and gradients, each critic's embeddings of s computed once;
- `shared`: `sac.ibs_encoder: shared` (`SharedEncoderSACLoss`: one IBS encoder, the actor's, for all networks);
- `trunk`: `sac.ibs_encoder: trunk` (the actor's whole trunk, IBS encoder and transformer, shared; the critics are
  `TokenCritic` heads over its tokens with the action).

    OMP_WAIT_POLICY=PASSIVE python benchmarks/bench_models.py          # a table of every configuration
    OMP_WAIT_POLICY=PASSIVE python benchmarks/bench_models.py --json   # one JSON object (benchmarks/results/models.json)
    python benchmarks/bench_models.py --configs default d128 --repeats 30 --threads 1
    python benchmarks/bench_models.py --sac-paths --repeats 40 --json > benchmarks/results/sac_update.json
    python benchmarks/bench_models.py --sac-paths --repeats 20 --points 16   # what does not depend on the IBS size
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import os
import statistics
import time

import torch
from common import machine_info, report, timeit
from tensordict import TensorDict
from torchrl.objectives import SACLoss, SoftUpdate

from crossgrasp.hands import load_hand
from crossgrasp.models import ModelConfig, make_actor, make_critic, make_policy_network, target_entropy

#: name -> the ModelConfig fields that differ from the default
CONFIGS: dict[str, dict] = {
    "default": {},
    "d96": {"d_model": 96, "ff_dim": 192, "key_hidden": 96, "head_hidden": 96},
    "d128": {"d_model": 128, "ff_dim": 256, "key_hidden": 128, "head_hidden": 128},
    "points-16-64": {"point_widths": (16, 64)},
    "points-32-128": {"point_widths": (32, 128)},
    "points-64-128": {"point_widths": (64, 128)},
    "global-own-32-64": {"global_widths": (32, 64)},
    "layers-1": {"num_layers": 1},
    "layers-4": {"num_layers": 4},
    "paper-like": {
        "point_widths": (64, 128, 512), "d_model": 256, "ff_dim": 512, "key_hidden": 256, "head_hidden": 256
    },
    "concat": {"variant": "concat"},
    "single": {"variant": "single"},
}  # fmt: skip

HAND = "shadow"
K, DOF = load_hand(HAND).num_fingers, load_hand(HAND).dof


def random_ibs(batch: int, n: int, num_fingers: int, seed: int = 0) -> torch.Tensor:
    """(batch, n, K + 8) IBS-like features: small xyz/distances, a valid one-hot component, a_g in [-1, 1]."""
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(batch, n, num_fingers + 8, generator=g) * 0.05
    comp = torch.randint(0, num_fingers + 1, (batch, n), generator=g)
    x[..., 6 : 7 + num_fingers] = torch.nn.functional.one_hot(comp, num_fingers + 1).float()
    return x


def observation(batch: int, n: int, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return {
        "s_key": torch.randn(batch, 6 * (K + 1), generator=g) * 0.05,
        "ibs": random_ibs(batch, n, K, seed),
        "qpos": torch.randn(batch, DOF, generator=g) * 0.3,
    }


def _inputs(cfg: ModelConfig, obs: dict[str, torch.Tensor]) -> tuple[torch.Tensor, ...]:
    if cfg.variant == "single":
        return obs["qpos"], obs["s_key"], obs["ibs"]
    return obs["s_key"], obs["ibs"]


def latency(cfg: ModelConfig, n: int, repeats: int, inference: bool) -> float:
    """Policy network forward at batch 1, one thread (ms)."""
    net = make_policy_network(HAND, cfg).eval()
    args = _inputs(cfg, observation(1, n))
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with torch.inference_mode() if inference else torch.no_grad():
            return timeit(lambda: net(*args), repeats, warmup=10)
    finally:
        torch.set_num_threads(threads)


def sac_batch(batch: int, n: int, action_dim: int) -> TensorDict:
    """A replay-buffer batch as the env + transforms would store it."""
    obs, nxt = observation(batch, n, 0), observation(batch, n, 1)
    nxt.update(
        reward=torch.randn(batch, 1),
        done=torch.zeros(batch, 1, dtype=torch.bool),
        terminated=torch.zeros(batch, 1, dtype=torch.bool),
    )
    return TensorDict({**obs, "action": torch.rand(batch, action_dim) * 0.002 - 0.001, "next": nxt}, [batch])


def training(cfg: ModelConfig, batch: int, n: int, repeats: int, threads: int, vmap: bool = False) -> dict[str, float]:
    """Actor fwd+bwd, critic fwd+bwd and one whole SAC update (ms) with `threads` threads (`vmap`: SACLoss's
    vmap over the twin critics; off by default, it is slower on the CPU, see `sac_update_vmap_ms`)."""
    actor, critic = make_actor(HAND, cfg), make_critic(HAND, cfg)
    action_dim = actor.spec["action"].shape[-1]
    td = sac_batch(batch, n, action_dim)

    def actor_fb() -> None:
        out = actor(td.select(*actor.in_keys).clone())
        (out["action"].sum() + out["action_log_prob"].sum()).backward()

    def critic_fb() -> None:
        critic(td.select(*critic.in_keys).clone())["state_action_value"].sum().backward()

    def make_update(deactivate_vmap: bool):
        loss = SACLoss(
            actor, critic, num_qvalue_nets=2, target_entropy=target_entropy(HAND, cfg), deactivate_vmap=deactivate_vmap
        )
        loss.make_value_estimator(gamma=0.99)
        target = SoftUpdate(loss, tau=0.005)
        optim = torch.optim.Adam(loss.parameters(), lr=3e-4, fused=True)

        def update() -> None:
            out = loss(td.clone())
            optim.zero_grad()
            (out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]).backward()
            optim.step()
            target.step()

        return update

    previous = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        sfx = "" if threads == 1 else f"_{threads}thr"
        out = {
            f"actor_fb_b{batch}_n{n}{sfx}_ms": timeit(actor_fb, repeats, warmup=3),
            f"critic_fb_b{batch}_n{n}{sfx}_ms": timeit(critic_fb, repeats, warmup=3),
            f"sac_update_b{batch}_n{n}{sfx}_ms": timeit(make_update(True), repeats, warmup=3),
        }
        if vmap:
            out[f"sac_update_vmap_b{batch}_n{n}{sfx}_ms"] = timeit(make_update(False), repeats, warmup=3)
        out[f"updates_per_s{sfx}"] = 1e3 / out[f"sac_update_b{batch}_n{n}{sfx}_ms"]
        return out
    finally:
        torch.set_num_threads(previous)


SAC_PATHS = ("before", "reuse", "shared", "trunk")


def _sac_update(path: str, batch: TensorDict):
    """One of `SAC_PATHS` as the training loop runs it: a callable doing one update on a copy of `batch`."""
    from crossgrasp.training.builders import make_optimizers, make_sac_loss
    from crossgrasp.training.config import SACSettings, TrainConfig

    torch.manual_seed(0)
    encoder = path if path in ("shared", "trunk") else "own"
    config = TrainConfig(hand=HAND, sac=SACSettings(ibs_encoder=encoder))
    spec = load_hand(HAND)
    actor = make_actor(spec, config.model)
    critic = make_critic(spec, config.model, reach_head=True, ibs_encoder=encoder)
    loss, updater = make_sac_loss(config, spec, actor, critic, reuse_critic_embeddings=path != "before")
    optim = make_optimizers(config, loss, type("BC", (), {"actor": actor})())
    sac_optims = [optim[k] for k in ("actor", "critic", "alpha")]

    def update() -> None:
        out = loss(batch.clone())
        for opt in sac_optims:
            opt.zero_grad(set_to_none=True)
        (out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]).backward()
        for opt in sac_optims:
            opt.step()
        updater.step()

    return update


def sac_paths(repeats: int, batch: int = 32, n: int = 512) -> dict:
    """The update of every `SAC_PATHS` entry, interleaved, one thread: medians (ms), updates/s, ratios to "before"."""
    td = sac_batch(batch, n, 6 * K + 7)
    td["next", "terminated"][: batch // 8] = True  # some terminal steps, as SAC batches have (sac.terminal_share)
    updates = {p: _sac_update(p, td) for p in SAC_PATHS}
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        for fn in updates.values():
            for _ in range(3):
                fn()
        times: dict[str, list[float]] = {p: [] for p in SAC_PATHS}
        for _ in range(repeats):
            for p, fn in updates.items():
                t0 = time.perf_counter()
                fn()
                times[p].append((time.perf_counter() - t0) * 1e3)
    finally:
        torch.set_num_threads(previous)
    ms = {p: statistics.median(t) for p, t in times.items()}
    rows = [
        {"path": p, "update_ms": ms[p], "updates_per_s": 1e3 / ms[p], "speedup": ms["before"] / ms[p],
         "update_ms_quartiles": statistics.quantiles(times[p], n=4)}
        for p in SAC_PATHS
    ]  # fmt: skip
    return {"batch": batch, "n": n, "repeats": repeats, "rows": rows, "times_ms": times}


def bench_config(name: str, repeats: int, threads: list[int]) -> dict:
    cfg = ModelConfig(**CONFIGS[name])
    net = make_policy_network(HAND, cfg)
    critic = make_critic(HAND, cfg)
    row = {"config": name, "fields": {k: v for k, v in dataclasses.asdict(cfg).items() if k in CONFIGS[name]}}
    row["policy_params"] = sum(p.numel() for p in net.parameters())
    row["critic_params"] = sum(p.numel() for p in critic.parameters())
    row["policy_b1_n4096_ms"] = latency(cfg, 4096, repeats * 5, inference=True)
    row["policy_b1_n4096_nograd_ms"] = latency(cfg, 4096, repeats * 5, inference=False)
    row["policy_b1_n512_ms"] = latency(cfg, 512, repeats * 5, inference=True)
    for t in threads:
        row.update(training(cfg, 32, 512, repeats, t, vmap=name == "default"))
    row["meets_3ms"] = row["policy_b1_n4096_ms"] <= 3.0
    logging.info("%s: %s", name, row)
    return row


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configs", nargs="*", default=list(CONFIGS), choices=list(CONFIGS))
    parser.add_argument("--repeats", type=int, default=20, help="timed repeats of the training rows (x4 for latency)")
    parser.add_argument("--threads", nargs="*", type=int, default=[1, 2], help="threads of the training rows")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    parser.add_argument("--sac-paths", action="store_true", help="only the SAC update along each of SAC_PATHS")
    parser.add_argument("--points", type=int, default=512, help="IBS points per observation of --sac-paths")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    load_before = os.getloadavg()
    if args.sac_paths:
        result = sac_paths(args.repeats, n=args.points)
        meta = machine_info(
            hand=HAND, threads=1, loadavg_before=load_before, loadavg_after=os.getloadavg(),
            omp_wait_policy=os.environ.get("OMP_WAIT_POLICY", "unset"), default_config=dataclasses.asdict(ModelConfig()),
            update="ImmediateReachSACLoss (reach head, twin critics, deactivate_vmap=True) + backward + make_optimizers' "
            f"Adam, Adam, SGD + SoftUpdate(tau=0.005), batch 32, n = {args.points}; paths interleaved",
            **{k: v for k, v in result.items() if k != "rows"},
        )  # fmt: skip
        cols = [("path", "path", "{}"), ("update_ms", "SAC update ms (median)", "{:.1f}"),
                ("updates_per_s", "updates/s", "{:.2f}"), ("speedup", "x before", "{:.2f}")]  # fmt: skip
        report(meta, "sac_paths", result["rows"], cols, args.json)
        return 0
    rows = [bench_config(name, args.repeats, args.threads) for name in args.configs]
    meta = machine_info(
        hand=HAND, repeats=args.repeats, training_threads=args.threads, optimizer="Adam(fused=True)",
        omp_wait_policy=os.environ.get("OMP_WAIT_POLICY", "unset"),
        sac_loss="SACLoss(num_qvalue_nets=2, deactivate_vmap=True), TD0, SoftUpdate(tau=0.005)",
        loadavg_before=load_before, loadavg_after=os.getloadavg(), default_config=dataclasses.asdict(ModelConfig()),
    )  # fmt: skip
    cols = [
        ("config", "config", "{}"),
        ("policy_params", "policy params", "{:,}"),
        ("policy_b1_n4096_ms", "B1 n4096 1thr ms", "{:.2f}"),
        ("policy_b1_n4096_nograd_ms", "(no_grad) ms", "{:.2f}"),
        ("policy_b1_n512_ms", "B1 n512 1thr ms", "{:.2f}"),
        ("actor_fb_b32_n512_ms", "actor f+b B32 1thr ms", "{:.1f}"),
        ("critic_fb_b32_n512_ms", "critic f+b B32 1thr ms", "{:.1f}"),
        ("sac_update_b32_n512_ms", "SAC update 1thr ms", "{:.0f}"),
        ("updates_per_s", "updates/s 1thr", "{:.1f}"),
    ]
    cols += [(f"sac_update_b32_n512_{t}thr_ms", f"SAC update {t}thr ms", "{:.0f}") for t in args.threads if t != 1]
    report(meta, "models", rows, cols, args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

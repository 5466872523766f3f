"""A run's progress and its checkpoints: `TrainState` owns the counters, the evaluations and what is on disk.

`save(run)` writes, in this order: the replay buffers into a folder of their own (``replay-<frames>``), the checkpoint
that names that folder with the buffers' sizes (atomically: the loss module's state (actor, critics, target critics,
log alpha), the optimisers, the counters, the evaluations, the RNG states, the co-trained adapter), then removes the
older replay folders, then writes ``policy.pt`` (the actor alone, `crossgrasp.training.policy`) and ``adapter.pt``.
A kill at any point leaves a checkpoint and the replay it names. `load(run)` restores all of it and refuses a
checkpoint that is not this run's (another hand, model, critic layout or adapter kind), naming the setting.

Example:
    >>> # state = TrainState(Path("runs/train/smoke")); state.save(run); state.load(run)
"""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import numpy as np
import torch

from crossgrasp.adaptation.checkpoint import save_adapter
from crossgrasp.io import CheckpointError, atomic_torch_save, atomic_write_json, load_payload
from crossgrasp.provenance import code_version

__all__ = ["FORMAT", "TrainState"]

FORMAT = "crossgrasp-train-2"
COUNTERS = (
    "frames", "updates", "adapter_updates", "bc_updates", "critic_warmup", "episodes", "successes", "demo_transitions",
    "demo_episodes", "demos_done",
)  # fmt: skip


class TrainState:
    """Counters, evaluations and checkpoints of the run writing into `out`.

    Args:
        out: the run folder.
    """

    def __init__(self, out: Path) -> None:
        self.out = Path(out)
        self.counters: dict = {k: 0 for k in COUNTERS} | {"train_seconds": 0.0}
        self.evals: list[dict] = []
        self.demo_blocks: list[dict] = []  # the recording's statistics, a block at a time (pretrain.seed_demos)
        self.code = code_version()  # the code this process runs (HEAD may move on while it trains)

    @property
    def checkpoint(self) -> Path:
        return self.out / "checkpoint.pt"

    def write_json(self, name: str, data) -> None:
        """`out/name` as strict JSON (NaN as null), atomically."""
        atomic_write_json(self.out / name, data)

    # -- writing -------------------------------------------------------------------------------------------------------
    def payload(self, run) -> dict:
        cfg = run.config
        return {
            "format": FORMAT,
            "hand": run.spec.name,
            "config": cfg.as_dict(),
            "code": self.code,
            "loss": run.loss.state_dict(),
            "optim": {k: o.state_dict() for k, o in run.optim.items()},
            "counters": dict(self.counters),
            "adapter": None if run.cotrain is None else run.cotrain.state_dict(),
            "evals": list(self.evals),
            "demo_blocks": list(self.demo_blocks),
            "rng": {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "env": run.env.base_env.rng},
            "replay_sizes": run.replay.sizes(),
        }

    def save(self, run) -> None:
        """Replay, then the checkpoint naming it, then the older replays go, then the policy and adapter files."""
        tag = f"replay-{self.counters['frames']:010d}"  # a new folder: the checkpoint on disk keeps its own until
        run.replay.save(self.out / tag)  # the new checkpoint names the new one (a kill in between loses nothing)
        state = self.payload(run)
        state["replay_dir"] = tag
        atomic_torch_save(state, self.checkpoint)
        for old in self.out.glob("replay-*"):
            if old.name != tag and old.is_dir():
                shutil.rmtree(old, ignore_errors=True)
        self.save_policy(run, self.out, last_eval=self.evals[-1] if self.evals else None)

    def save_policy(self, run, folder: Path, last_eval: dict | None) -> None:
        """`folder/policy.pt` (the actor) and, with a learned adapter, `folder/adapter.pt`, with the run's counters,
        recipe and code."""
        from crossgrasp.training.policy import save_policy

        meta = {
            "hand": run.spec.name,
            "counters": dict(self.counters),
            "recipe": run.config.as_dict(),
            "code": self.code,
        }
        if last_eval is not None:
            meta["last_eval"] = last_eval
        obs = dataclasses.asdict(run.config.observation)
        save_policy(folder / "policy.pt", run.actor, run.config.model, observation=obs, meta=meta)
        if run.cotrain is not None:
            save_adapter(folder / "adapter.pt", run.cotrain.adapter, meta)

    # -- reading -------------------------------------------------------------------------------------------------------
    def load(self, run) -> None:
        """Restore `run` from `out/checkpoint.pt` (refused, naming the setting, when it is not this run's)."""
        path = self.checkpoint
        state = load_payload(path, FORMAT, "a crossgrasp training checkpoint", weights_only=False)
        if state["hand"] != run.spec.name:
            raise CheckpointError(f"{path}: a checkpoint of hand {state['hand']!r}, this run trains {run.spec.name!r}")
        mine, theirs = run.config.as_dict(), state["config"]
        for section, key, why in (
            ("model", None, "its networks have another shape"),
            ("sac", "bootstrap_reach", "its critic has another number of outputs"),
            ("sac", "ibs_encoder", "its critics read another IBS encoder"),
            ("adapter", "kind", "it co-trains another adapter"),
        ):
            defaults = {"ibs_encoder": "own"}  # settings newer than some checkpoints: what those were written with
            a, b = (
                (mine[section], theirs[section])
                if key is None
                else (mine[section][key], theirs[section].get(key, defaults.get(key)))
            )
            if a != b:
                name = section if key is None else f"{section}.{key}"
                raise CheckpointError(
                    f"{path}: written with {name}={b}, this recipe has {a} ({why}); resume with the same {name}"
                )
        try:
            run.loss.load_state_dict(state["loss"])
            for k, o in run.optim.items():
                o.load_state_dict(state["optim"][k])
        except (RuntimeError, KeyError, ValueError) as exc:
            raise CheckpointError(f"{path}: does not fit this run's networks: {exc}") from exc
        replay_dir = self.out / state["replay_dir"]
        if not replay_dir.is_dir():
            raise CheckpointError(
                f"{path}: names the replay folder {replay_dir}, which is missing; the run cannot resume without it "
                "(start a fresh run in another folder)"
            )
        try:
            run.replay.load(replay_dir)
        except (ValueError, FileNotFoundError) as exc:
            raise CheckpointError(f"{path}: {exc}") from exc
        if run.replay.sizes() != state["replay_sizes"]:
            raise CheckpointError(
                f"{path}: the replay on disk holds {run.replay.sizes()}, the checkpoint says {state['replay_sizes']}"
            )
        if run.cotrain is not None:
            run.cotrain.load_state_dict(state["adapter"])
        self.counters.update(state["counters"])  # in place: the loop and the updates hold this dict
        self.evals[:] = state.get("evals", [])
        self.demo_blocks[:] = state.get("demo_blocks", [])
        torch.set_rng_state(state["rng"]["torch"])
        np.random.set_state(state["rng"]["numpy"])
        run.env.base_env.rng = state["rng"]["env"]

"""Training recipes (`recipes/train/*.yaml`): every setting of a SAC run, with dotted command-line overrides.

A recipe is a mapping of sections, each the fields of one dataclass below; unknown sections or fields are refused with
the valid names. Overrides are ``section.field=value`` strings (values parsed as YAML), e.g.
``crossgrasp train recipes/train/smoke.yaml collector.total_frames=200 seed=3``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import yaml

from crossgrasp.models import ModelConfig

__all__ = [
    "AdapterSettings",
    "CheckpointSettings",
    "CollectorSettings",
    "DemoSettings",
    "EvalSettings",
    "LogSettings",
    "ObservationSettings",
    "ReplaySettings",
    "SACSettings",
    "TrainConfig",
    "load_train_config",
]


@dataclasses.dataclass(frozen=True)
class ObservationSettings:
    """The transform chain: IBS sampling and the posed hand cloud."""

    ibs_v: int = 10
    ibs_points: int = 512
    ibs_radius: float = 0.18
    num_surface_points: int = 4000

    def ibs(self):
        """The `IBSConfig` these settings describe."""
        from crossgrasp.geometry.ibs import IBSConfig

        return IBSConfig(radius=self.ibs_radius, v=self.ibs_v, num_points=self.ibs_points)


@dataclasses.dataclass(frozen=True)
class SACSettings:
    """SAC (../shared/PAPER_FACTS.md section 8, the predecessor's values by default)."""

    gamma: float = 0.99
    tau: float = 0.005
    lr_actor: float = 3e-4
    lr_critic: float = 3e-4
    lr_alpha: float = 3e-5
    batch_size: int = 32
    terminal_share: float = 0.0  # > 0: this share of each SAC batch is terminal transitions (stops, losses) of each
    # buffer (DemoSeededReplay.sample; not in the paper): the lift's reward reaches the critic more often
    updates_per_frame: float = 1.0
    init_random_frames: int = 0
    bc_updates: int = 0  # behaviour-cloning steps of the actor on the demo buffer before SAC (0: none, the paper)
    bc_batch_size: int = 64
    bc_stop_weight: float = 1.0  # the stop's squared error counts this much beside the mean over the motion coordinates
    bc_stop_share: float = 0.125  # this share of each cloning batch is drawn from the demo transitions that stop
    bc_weight: float = 0.0  # > 0: cloning beside SAC, the actor's loss normalised by |Q| + bc_weight x cloning (TD3+BC)
    bc_scale_weight: float = 0.0  # > 0: cloning also fits the policy's spread to its own error (maximum likelihood)
    alpha_init: float = 1.0  # SAC's initial temperature (the predecessor's log alpha starts at 0)
    target_entropy_per_dim: float = -1.0  # nats per action coordinate in [-1, 1] units (the predecessor's -dim)
    critic_warmup: int = 0  # critic-only updates on the demo buffer before the first frame (the actor waits)
    bootstrap_reach: bool = False  # False: the predecessor's code, the reaching reward stays out of the TD target
    # (crossgrasp.training.loss); True: plain SACLoss on the summed reward (runs before 2026-12-14 trained so)
    init_policy: str | None = None  # a policy file (crossgrasp.training.policy) to start the actor from, e.g. a clone

    def __post_init__(self) -> None:
        if min(self.bc_weight, self.bc_stop_weight, self.bc_updates, self.bc_scale_weight, self.critic_warmup) < 0:
            raise ValueError(
                f"sac.bc_weight, sac.bc_stop_weight, sac.bc_updates, sac.bc_scale_weight and sac.critic_warmup must "
                f"be >= 0, got {self.bc_weight}, {self.bc_stop_weight}, {self.bc_updates}, {self.bc_scale_weight}, "
                f"{self.critic_warmup}"
            )
        if not self.alpha_init > 0:
            raise ValueError(f"sac.alpha_init must be > 0 (a temperature), got {self.alpha_init}")
        if not 0 <= self.bc_stop_share < 1:
            raise ValueError(f"sac.bc_stop_share must be in [0, 1), got {self.bc_stop_share}")
        if not 0 <= self.terminal_share < 1:
            raise ValueError(f"sac.terminal_share must be in [0, 1), got {self.terminal_share}")


@dataclasses.dataclass(frozen=True)
class ReplaySettings:
    """Buffer sizes (transitions) and where they live (RAM unless `memmap`)."""

    env_capacity: int = 100_000
    demo_capacity: int = 50_000
    memmap: bool = False


@dataclasses.dataclass(frozen=True)
class DemoSettings:
    """Demonstrations seeding the demo buffer: from a grasp store, before training starts.

    `start`: "initial" (the paper: each demonstration starts from the env's own start distribution and reaches the
    pre-grasp first) or "pregrasp" (the predecessor's code: it starts at the pre-grasp); `crossgrasp.demos.episodes`.
    `from_replay`: instead of recording, take the demo buffer of a saved replay (a run's `replay-<frames>` folder or
    `crossgrasp demos record`'s `buffer`), recorded with the same hand and observation settings (checked).
    """

    store: str | None = "data/grasps"
    episodes: int = 0
    per_object: int = 20
    start: str = "initial"
    from_replay: str | None = None

    def __post_init__(self) -> None:
        if self.start not in ("initial", "pregrasp"):
            raise ValueError(f"demos.start must be 'initial' or 'pregrasp', got {self.start!r}")


@dataclasses.dataclass(frozen=True)
class CollectorSettings:
    """Collection: frames per batch, total frames, episode length, and how many env processes.

    `workers` = 1 collects in the training process (TorchRL `Collector`); more runs that many env processes, each
    with its own PyBullet world, behind TorchRL's `MultiSyncCollector` (one batch gathers `frames_per_batch` frames
    from all of them; the policy's weights go to the workers after every batch). `backend: ray` runs the workers as
    Ray actors through TorchRL's `RayCollector` instead (the `ray` extra), on the Ray cluster named by `ray_address`
    or, when it is None, on a local Ray instance started for the run: the way to scale collection out to a cluster.

    `sync: false` collects asynchronously in `workers` env processes (`MultiAsyncCollector`, also with one worker):
    the envs keep stepping while the learner updates, each batch comes from whichever worker is ready, acting with
    the weights of the moment (the policy is read from shared memory). On two cores, one env process beside the
    learner is the fastest layout (benchmarks/bench_training.py).
    """

    frames_per_batch: int = 200
    total_frames: int = 10_000
    max_steps: int = 200
    workers: int = 1
    sync: bool = True
    backend: str = "local"
    ray_address: str | None = None

    def __post_init__(self) -> None:
        if self.backend not in ("local", "ray"):
            raise ValueError(f"collector.backend must be 'local' or 'ray', got {self.backend!r}")
        if self.workers < 1:
            raise ValueError(f"collector.workers must be >= 1, got {self.workers}")
        if self.frames_per_batch % self.workers:
            raise ValueError(
                f"collector.frames_per_batch ({self.frames_per_batch}) must be a multiple of collector.workers "
                f"({self.workers})"
            )


@dataclasses.dataclass(frozen=True)
class AdapterSettings:
    """The action adapter, and its training beside SAC (../shared/PAPER_FACTS.md section 1: simultaneously, its own
    optimiser, no gradient exchange with the policy).

    Attributes:
        kind: "learned" (a `LearnedAdapter`, the paper's) or "jacobian" (the damped least-squares adapter: nothing to
            train, the policy learns alone).
        init: a `LearnedAdapter` checkpoint to start from (e.g. ``checkpoints/adapters/shadow.pt``); None trains one
            from scratch.
        train: train the learned adapter beside SAC (False keeps `init` frozen).
        updates_per_frame: adapter updates per collected env frame (the paper: as many as SAC's).
        replay_fraction: the share of each adapter batch made of the policy's own replayed actions (policy-side key
            point displacements at the states it visited, unreachable in general: weighted as policy-like requests);
            the rest are the self-supervised requests of `crossgrasp.adaptation.train`.
        network: `LearnedAdapter` keyword arguments for a fresh adapter (hidden, structure, ...).
        settings: `crossgrasp.adaptation.TrainSettings` fields (batch, lr, lr_final, self_collision_every,
            contact_bank, ...); its `updates` sets the length of the learning-rate schedule.
    """

    kind: str = "learned"
    init: str | None = None
    train: bool = True
    updates_per_frame: float = 1.0
    replay_fraction: float = 0.25
    network: dict = dataclasses.field(default_factory=dict)
    settings: dict = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.kind not in ("learned", "jacobian"):
            raise ValueError(f"adapter.kind must be 'learned' or 'jacobian', got {self.kind!r}")
        if not 0.0 <= self.replay_fraction <= 1.0:
            raise ValueError(f"adapter.replay_fraction must be in [0, 1], got {self.replay_fraction}")
        if self.updates_per_frame < 0:
            raise ValueError(f"adapter.updates_per_frame must be >= 0, got {self.updates_per_frame}")

    @property
    def trained(self) -> bool:
        return self.kind == "learned" and self.train and self.updates_per_frame > 0


@dataclasses.dataclass(frozen=True)
class EvalSettings:
    """Periodic evaluation on held-out objects: the deterministic policy on fixed test poses.

    Attributes:
        every_frames: evaluate after every this many collected frames (0: never during training).
        objects: the held-out object set (never trained on: the YCB test set by default).
        object_limit: its first N objects (None: all).
        poses: indices into the 24 fixed test poses per object (3 elevations x 8 azimuths); None: all 24.
        max_steps: the evaluation episode cap.
        seed: the eval env's seed (its stop draws).
    """

    every_frames: int = 0
    objects: str = "ycb"
    object_limit: int | None = 4
    poses: tuple[int, ...] | None = (0, 3, 9, 14, 18, 23)
    max_steps: int = 200
    seed: int = 12345


@dataclasses.dataclass(frozen=True)
class LogSettings:
    """Where the scalars go: TorchRL loggers. `csv` always; `wandb` (offline unless `wandb_mode: online`)."""

    wandb: bool = False
    wandb_mode: str = "offline"
    wandb_project: str = "crossgrasp"

    def __post_init__(self) -> None:
        if self.wandb_mode not in ("offline", "online", "disabled"):
            raise ValueError(f"log.wandb_mode must be offline, online or disabled, got {self.wandb_mode!r}")


@dataclasses.dataclass(frozen=True)
class CheckpointSettings:
    """Where the run writes, and how often it checkpoints (wall-clock seconds and at the end)."""

    out: str = "runs/train/run"
    every_seconds: float = 300.0


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """One training run."""

    hand: str = "shadow"
    objects: str = "train"
    objects_from_store: bool = False
    object_limit: int | None = None
    seed: int = 0
    threads: int | None = 1  # torch threads of the learner (None: torch's default); 2 were slower than 1 here
    observation: ObservationSettings = dataclasses.field(default_factory=ObservationSettings)
    model: ModelConfig = dataclasses.field(default_factory=ModelConfig)
    sac: SACSettings = dataclasses.field(default_factory=SACSettings)
    replay: ReplaySettings = dataclasses.field(default_factory=ReplaySettings)
    demos: DemoSettings = dataclasses.field(default_factory=DemoSettings)
    collector: CollectorSettings = dataclasses.field(default_factory=CollectorSettings)
    checkpoint: CheckpointSettings = dataclasses.field(default_factory=CheckpointSettings)
    adapter: AdapterSettings = dataclasses.field(default_factory=AdapterSettings)
    eval: EvalSettings = dataclasses.field(default_factory=EvalSettings)
    log: LogSettings = dataclasses.field(default_factory=LogSettings)

    def __post_init__(self) -> None:
        if self.adapter.trained and self.collector.backend == "ray":
            raise ValueError(
                "collector.backend: ray cannot train the adapter beside SAC (its weights reach local env processes "
                "through shared memory, not Ray actors): set adapter.train: false (a frozen adapter.init) or "
                "collector.backend: local"
            )

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


_SECTIONS = {f.name: f.type for f in dataclasses.fields(TrainConfig)}
_NESTED = {
    "observation": ObservationSettings, "model": ModelConfig, "sac": SACSettings, "replay": ReplaySettings,
    "demos": DemoSettings, "collector": CollectorSettings, "checkpoint": CheckpointSettings,
    "adapter": AdapterSettings, "eval": EvalSettings, "log": LogSettings,
}  # fmt: skip


def _build(cls, data: dict, where: str):
    valid = {f.name: f for f in dataclasses.fields(cls)}
    unknown = set(data) - set(valid)
    if unknown:
        raise ValueError(f"{where}: unknown settings {sorted(unknown)}; valid: {sorted(valid)}")
    kwargs = {}
    for k, v in data.items():
        default = getattr(cls(), k) if k in valid else None
        kwargs[k] = tuple(v) if isinstance(default, tuple) and isinstance(v, list) else v
    return cls(**kwargs)


def _apply(data: dict, override: str) -> None:
    if "=" not in override:
        raise ValueError(f"override {override!r} is not of the form section.field=value")
    key, value = override.split("=", 1)
    parts = key.strip().split(".")
    node = data
    for p in parts[:-1]:
        node = node.setdefault(p, {})
        if not isinstance(node, dict):
            raise ValueError(f"override {override!r}: {p!r} is not a section")
    node[parts[-1]] = yaml.safe_load(value)


def load_train_config(path: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> TrainConfig:
    """Read a recipe and apply ``section.field=value`` overrides."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"recipe {path} not found")
    data: dict[str, Any] = yaml.safe_load(path.read_text()) or {}
    if not isinstance(data, dict):
        raise ValueError(f"{path}: a recipe is a mapping of sections, got {type(data).__name__}")
    for o in overrides:
        _apply(data, o)
    unknown = set(data) - set(_SECTIONS)
    if unknown:
        raise ValueError(f"{path}: unknown sections {sorted(unknown)}; valid: {sorted(_SECTIONS)}")
    kwargs = {}
    for k, v in data.items():
        if k in _NESTED:
            if not isinstance(v, dict):
                raise ValueError(f"{path}: section {k!r} must be a mapping")
            kwargs[k] = _build(_NESTED[k], v, f"{path}: {k}")
        else:
            kwargs[k] = v
    return TrainConfig(**kwargs)

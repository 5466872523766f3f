"""Training recipes (`recipes/train/*.yaml`): every setting of a training run, with dotted command-line overrides.

A recipe is a mapping of sections, each the fields of one dataclass below (`TrainConfig`); it is read by the project's
one configuration system (`crossgrasp.config.load_config`): unknown keys, values of the wrong type and values out of
their declared range are refused before any work starts, naming the key, the value and what is valid. Overrides are
``section.field=value`` strings, e.g. ``crossgrasp train train/smoke collector.total_frames=200 sac.lr_actor=1e-3``.
The env's episode and reward settings (`env`, `crossgrasp.envs.grasp_env.EnvConfig`), the physics and lift test
(`sim`, `crossgrasp.sim.world.SimConfig`) and the observation (`observation.ibs`, `crossgrasp.geometry.ibs.IBSConfig`)
are sections under the names the library uses.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from crossgrasp.config import load_config, recipe_path, setting
from crossgrasp.envs.grasp_env import EnvConfig
from crossgrasp.geometry.ibs import IBSConfig
from crossgrasp.models import IBS_ENCODERS, ModelConfig
from crossgrasp.sim.world import SimConfig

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


def _cpu_ibs() -> IBSConfig:
    return IBSConfig(v=10, num_points=512)


@dataclasses.dataclass(frozen=True)
class ObservationSettings:
    """The transform chain: the IBS sampler's settings and the size of the posed hand cloud.

    Attributes:
        ibs: the IBS (`IBSConfig`: the paper's are v=20 and 4096 points; the CPU default samples v=10 and keeps 512).
        num_surface_points: points of the posed hand cloud the IBS is computed against.
        adapter_joints: where the adapter turns key point displacements into joint changes: at the "measured" joints
            (`keys.QPOS`, the paper's) or at the joint "target"s (`keys.JOINT_TARGET`; the env adds the joint change
            to its targets, which in contact lead the measured joints by up to ~1 rad).
        key_points_at: where the state's key points (`s_key`) are taken: at the "measured" joints (the paper's) or at
            the joint "target"s (where the policy's requests act; the IBS stays against the measured hand).
    """

    ibs: IBSConfig = dataclasses.field(default_factory=_cpu_ibs)
    num_surface_points: int = setting(4000, ge=1)
    adapter_joints: str = setting("measured", choices=("measured", "target"))
    key_points_at: str = setting("measured", choices=("measured", "target"))

    @classmethod
    def from_dict(cls, data: dict) -> ObservationSettings:
        """From a policy file's ``observation`` (also the flat layout of files written before the ``ibs`` section:
        ``ibs_v``, ``ibs_points``, ``ibs_radius``)."""
        data = dict(data)
        if "ibs" not in data:
            flat = {"ibs_v": "v", "ibs_points": "num_points", "ibs_radius": "radius"}
            data["ibs"] = {new: data.pop(old) for old, new in flat.items() if old in data}
        ibs = data.pop("ibs")
        return cls(ibs=dataclasses.replace(_cpu_ibs(), **ibs) if isinstance(ibs, dict) else ibs, **data)


@dataclasses.dataclass(frozen=True)
class SACSettings:
    """SAC (docs/PAPER_FACTS.md section 8, the predecessor's values by default)."""

    gamma: float = setting(0.99, ge=0, le=1)
    tau: float = setting(0.005, gt=0, le=1)
    lr_actor: float = setting(3e-4, ge=0)
    lr_critic: float = setting(3e-4, ge=0)
    lr_alpha: float = setting(3e-5, ge=0)
    batch_size: int = setting(32, ge=1)
    terminal_share: float = setting(
        0.0, ge=0, lt=1
    )  # > 0: this share of each SAC batch is terminal transitions (stops, losses) of each
    # buffer (DemoSeededReplay.sample; not in the paper): the lift's reward reaches the critic more often
    updates_per_frame: float = setting(1.0, ge=0)
    init_random_frames: int = setting(0, ge=0)
    bc_updates: int = setting(
        0, ge=0
    )  # behaviour-cloning steps of the actor on the demo buffer before SAC (0: none, the paper)
    bc_batch_size: int = setting(64, ge=1)
    bc_stop_weight: float = setting(
        1.0, ge=0
    )  # the stop's squared error counts this much beside the mean over the motion coordinates
    bc_stop_share: float = setting(
        0.125, ge=0, lt=1
    )  # this share of each cloning batch is drawn from the demo transitions that stop
    bc_weight: float = setting(
        0.0, ge=0
    )  # > 0: cloning beside SAC, the actor's loss normalised by |Q| + bc_weight x cloning (TD3+BC)
    bc_scale_weight: float = setting(
        0.0, ge=0
    )  # > 0: cloning also fits the policy's spread to its own error (maximum likelihood)
    alpha_init: float = setting(1.0, gt=0)  # SAC's initial temperature (the predecessor's log alpha starts at 0)
    target_entropy_per_dim: float = -1.0  # nats per action coordinate in [-1, 1] units (the predecessor's -dim)
    critic_warmup: int = setting(
        0, ge=0
    )  # critic-only updates on the demo buffer before the first frame (the actor waits)
    bootstrap_reach: bool = False  # False: the predecessor's code, the reaching reward stays out of the TD target
    # (crossgrasp.training.loss); True: plain SACLoss on the summed reward
    ibs_encoder: str = setting(
        "own", choices=IBS_ENCODERS
    )  # "own": each network (actor, twin critics) has its own IBS PointNets, the paper's layout; "shared" (not the
    # paper; SAC-AE / DrQ's): the critics read the actor's IBS encoder, which the critic loss trains and SAC's actor
    # loss reads detached (crossgrasp.training.loss.SharedEncoderSACLoss): ~3 point-encoder passes per update
    # instead of 8; "trunk": the same with the actor's whole trunk (IBS encoder and transformer) shared and small
    # critic heads over its tokens (crossgrasp.models.TokenCritic): 3 trunk passes instead of 8 transformer passes.
    # Needs the transformer variant and bootstrap_reach false; the policy file is unchanged
    init_policy: str | None = None  # a policy file (crossgrasp.training.policy) to start the actor from, e.g. a clone


@dataclasses.dataclass(frozen=True)
class ReplaySettings:
    """Buffer sizes (transitions) and where they live (RAM unless `memmap`)."""

    env_capacity: int = setting(100_000, ge=1)
    demo_capacity: int = setting(50_000, ge=1)
    memmap: bool = False


@dataclasses.dataclass(frozen=True)
class DemoSettings:
    """Demonstrations seeding the demo buffer: from a grasp store, before training starts.

    `start`: "initial" (the paper: each demonstration starts from the env's own start distribution and reaches the
    pre-grasp first) or "pregrasp" (the predecessor's code: it starts at the pre-grasp); `crossgrasp.demos.episodes`.
    `from_replay`: instead of recording, take the demo buffer of a saved replay (a run's `replay-<frames>` folder or
    `crossgrasp demos record`'s `buffer`), recorded with the same hand and observation settings (checked).
    `expert`: "interpolated" (the paper's demonstrations) or "teacher": rollouts of the closed-loop teacher from the
    env's starts (`crossgrasp.demos.teacher`, with the dotted `teacher` overrides: by default it steps in key point
    space through the run's adapter and labels its own requests, as for distillation), e.g. to fine-tune a distilled
    student with SAC.
    """

    store: str | None = "data/grasps"
    expert: str = setting("interpolated", choices=("interpolated", "teacher"))
    teacher: tuple[str, ...] = ("servo=keypoints", "label_joints=target", "close_keypoints=0.005")
    episodes: int = setting(0, ge=0)
    block: int = setting(25, ge=1)  # episodes recorded between two chances to checkpoint (a resumable recording)
    per_object: int = setting(20, ge=1)
    start: str = setting("initial", choices=("initial", "pregrasp"))
    from_replay: str | None = None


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

    frames_per_batch: int = setting(200, ge=1)
    total_frames: int = setting(10_000, ge=0)  # 0: only what comes before the first frame (cloning, warm-up)
    workers: int = setting(1, ge=1)
    sync: bool = True
    backend: str = setting("local", choices=("local", "ray"))
    ray_address: str | None = None

    def __post_init__(self) -> None:
        if self.workers >= 1 and self.frames_per_batch % self.workers:
            raise ValueError(
                f"collector.frames_per_batch ({self.frames_per_batch}) must be a multiple of collector.workers "
                f"({self.workers})"
            )


@dataclasses.dataclass(frozen=True)
class AdapterSettings:
    """The action adapter, and its training beside SAC (docs/PAPER_FACTS.md section 1: simultaneously, its own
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

    kind: str = setting("learned", choices=("learned", "jacobian"))
    init: str | None = None
    train: bool = True
    updates_per_frame: float = setting(1.0, ge=0)
    replay_fraction: float = setting(0.25, ge=0, le=1)
    network: dict = dataclasses.field(default_factory=dict)
    settings: dict = dataclasses.field(default_factory=dict)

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

    every_frames: int = setting(0, ge=0)
    objects: str = "ycb"
    object_limit: int | None = setting(4, ge=1)
    poses: tuple[int, ...] | None = setting((0, 3, 9, 14, 18, 23), ge=0, le=23)
    max_steps: int = setting(200, ge=1)
    seed: int = 12345


@dataclasses.dataclass(frozen=True)
class LogSettings:
    """Where the scalars go: TorchRL loggers. `csv` always; `wandb` (offline unless `wandb_mode: online`)."""

    wandb: bool = False
    wandb_mode: str = setting("offline", choices=("offline", "online", "disabled"))
    wandb_project: str = "crossgrasp"


@dataclasses.dataclass(frozen=True)
class CheckpointSettings:
    """Where the run writes, and how often it checkpoints (wall-clock seconds and at the end)."""

    out: str = "runs/train/run"
    every_seconds: float = setting(300.0, ge=0)


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """One training run."""

    hand: str = "shadow"
    objects: str = "train"
    objects_from_store: bool = False
    object_limit: int | None = setting(None, ge=1)
    seed: int = 0
    threads: int | None = setting(
        1, ge=1
    )  # torch threads of the learner (None: torch's default); 2 were slower than 1 here
    env: EnvConfig = dataclasses.field(default_factory=EnvConfig)
    sim: SimConfig = dataclasses.field(default_factory=SimConfig)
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
        shared = self.sac.ibs_encoder
        if shared != "own" and (self.sac.bootstrap_reach or self.model.variant != "transformer"):
            raise ValueError(
                f"sac.ibs_encoder: {shared} needs model.variant: transformer (the actor whose IBS encoder or trunk "
                f"the critics share) and sac.bootstrap_reach: false (got {self.model.variant!r} and {self.sac.bootstrap_reach}); "
                f"valid sac.ibs_encoder values: {IBS_ENCODERS}"
            )
        if self.adapter.trained and self.collector.backend == "ray":
            raise ValueError(
                "collector.backend: ray cannot train the adapter beside SAC (its weights reach local env processes "
                "through shared memory, not Ray actors): set adapter.train: false (a frozen adapter.init) or "
                "collector.backend: local"
            )
        at_targets = "target" in (self.observation.adapter_joints, self.observation.key_points_at)
        interpolated = self.demos.expert == "interpolated"
        if at_targets and interpolated and self.demos.episodes > 0 and not self.demos.from_replay:
            raise ValueError(
                "demos: the interpolated demonstrations observe and label at the measured joints, but observation."
                "adapter_joints / key_points_at say target: set demos.expert: teacher, demos.episodes: 0, or "
                "observation.*: measured"
            )

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def load_train_config(path: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> TrainConfig:
    """A training recipe (a path, or a shipped one such as ``train/smoke``) with ``section.field=value`` overrides.

    Raises:
        crossgrasp.config.ConfigError: the recipe or an override does not fit `TrainConfig`.
    """
    return load_config(TrainConfig, recipe_path(path, "train"), overrides)

"""DAgger: the closed-loop privileged teacher distilled into the paper's gripper-agnostic student, on several hands.

The student is the paper's policy, unchanged: key points + IBS in (through the same transform chain as SAC), the
policy-side action out (per-finger key point displacements, dp, dr, stop), one network for every hand (its weights do
not depend on K: `Student` holds one `ProbabilisticActor` per hand around the same network). Each round:

1. **collect** `episodes` episodes; each draws a hand (`hands`, uniformly) and a seed, resets that hand's env (its
   training objects with grasps in its store) and acts, step by step, with the teacher's policy-side action with
   probability `teacher_share[round]` and else the student's (deterministic), always through that hand's adapter.
   Every visited state is recorded with the student's observation and the teacher's label at that state
   (`GraspTeacher.act`, in the shared key point space) into that hand's buffer (`LabelBuffer`: TorchRL replay buffers,
   memory-mapped on disk; the IBS kept in float16; the next observation is not needed); the student's agreement with
   the labels of these new states, before it is trained on them, goes into the round's history (`label_agreement`);
2. **clone**: `updates` steps of the cloning loss (`BCLoss`, with its stop term) on batches drawn from all hands' buffers
   in proportion to their sizes (`stop_share` of each hand's part stop labels); a batch with hands of K = 4 and 5 is
   split by hand, each part through its hand's actor, and the losses averaged with the parts' sizes as weights
   (`mixed_loss`: the same loss as the hands' batches taken separately);
3. **validate** the deterministic student on the validation episodes (objects no grasp store and no demonstration
   used, fixed in the recipe), per hand; the round's policy is kept in ``policies/round-NNN/``.

A round is checkpointed after each phase (the buffers through `save_buffers`, the student, its optimiser, the random
states and the counters, each written atomically), so a run stopped anywhere resumes at the phase it was in; an
interrupted collection starts that round's collection again from the saved buffers.

Example:
    >>> # result = distill(load_distill_config("train/distill_smoke"))
"""

from __future__ import annotations

import dataclasses
import json
import logging
import shutil
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

from crossgrasp import keys
from crossgrasp.config import load_config, recipe_path, setting
from crossgrasp.envs.grasp_env import EnvConfig
from crossgrasp.hands import HandSpec, load_hand
from crossgrasp.models import ModelConfig
from crossgrasp.sim.world import SimConfig
from crossgrasp.training.config import ObservationSettings

__all__ = [
    "DistillConfig",
    "LabelBuffer",
    "Student",
    "collect_episode",
    "distill",
    "is_distill_recipe",
    "label_agreement",
    "load_distill_config",
    "load_training_recipe",
    "mixed_loss",
]

log = logging.getLogger(__name__)

SHIPPED_HANDS = ("shadow", "schunk_svh", "allegro", "mano", "rutgers")
OVERRIDE = "expert_env_action"  # the AdapterTransform's joint-space override (its default `override_key`)


@dataclasses.dataclass(frozen=True)
class RoundSettings:
    """What one DAgger round does.

    Attributes:
        rounds: how many rounds the run has.
        episodes: episodes collected per round (over all hands).
        first_episodes: round 0's episodes when given (a larger first round of the teacher alone gives the student
            a broad start: a few dozen episodes are memorised, not generalised from).
        teacher_share: per round, the probability that a step executes the teacher's action (else the student's);
            the last value holds for the rounds after the list (DAgger's beta, decaying to 0).
        updates: cloning updates per round.
        batch_size: labelled states per cloning batch (over all hands).
        lr: the student's Adam learning rate.
        stop_weight: the cloning loss's stop term (`BCLoss`).
        balance_parts: the key point displacements, dp and dr weigh a third each in the cloning loss (`BCLoss`);
            else dp and dr are 6 of its 6K + 6 motion coordinates (a student cloned so reached poorly).
        stop_share: the share of each hand's part of a batch drawn from its stop labels (they are ~1 in 100 states).
        teacher_in: how the teacher's steps reach the env: "adapter" (its policy-side action, through the adapter as
            the student's: with `servo: keypoints` the teacher's own path) or "joints" (its joint-space action, past
            the adapter: a path a student acting through the adapter cannot follow when the teacher steps in joints).
        processes: collect in this many worker processes (spawned once per run, each with every training hand's
            env, teacher and store; the student's weights sent each round); 1: in the run's process.
        clone_threads: torch's threads for the cloning updates (None: as the process has them; the collection
            workers are idle meanwhile, so on a 2-core box 2 uses the core the collection used).
    """

    rounds: int = setting(20, ge=1)
    episodes: int = setting(40, ge=1)
    first_episodes: int | None = setting(None, ge=1)
    teacher_share: tuple[float, ...] = (1.0, 0.5, 0.25, 0.0)
    updates: int = setting(2000, ge=0)
    batch_size: int = setting(64, ge=1)
    lr: float = setting(3e-4, gt=0)
    stop_weight: float = setting(1.0, ge=0)
    balance_parts: bool = False
    stop_share: float = setting(0.125, ge=0, lt=1)
    teacher_in: str = setting("adapter", choices=("adapter", "joints"))
    processes: int = setting(1, ge=1)
    clone_threads: int | None = setting(None, ge=1)

    def __post_init__(self) -> None:
        if not self.teacher_share or any(not 0.0 <= b <= 1.0 for b in self.teacher_share):
            raise ValueError(
                f"rounds.teacher_share: give one or more probabilities in [0, 1], got {self.teacher_share}"
            )

    def episodes_in(self, round_: int) -> int:
        """How many episodes round `round_` (0-based) collects."""
        return self.first_episodes if round_ == 0 and self.first_episodes is not None else self.episodes

    def share(self, round_: int) -> float:
        """The teacher's share of the steps in round `round_` (0-based)."""
        return float(self.teacher_share[min(round_, len(self.teacher_share) - 1)])


@dataclasses.dataclass(frozen=True)
class ValidationSettings:
    """The validation split: training-distribution objects that no grasp store (so no teacher episode and no
    demonstration) used, each at a few of the fixed test poses, for every training hand.

    Attributes:
        objects: the object names (of the run's object set); checked against every training hand's store.
        poses: indices into the 24 fixed test poses.
        max_steps: the episode cap.
        seed: the episodes' seed (each episode reseeded on its own: any subset gives the records it has in the whole).
        every: validate after every this many rounds (and after the last).
        processes: validate this many hands at once, each in its own process (1: in the run's process). Each hand's
            figures are checkpointed as it finishes: a run stopped inside a validation validates only the others.
    """

    objects: tuple[str, ...] = ()
    poses: tuple[int, ...] = (0, 8, 16)
    max_steps: int = setting(200, ge=1)
    seed: int = 4242
    every: int = setting(1, ge=1)
    processes: int = setting(1, ge=1)


@dataclasses.dataclass(frozen=True)
class DistillConfig:
    """A distillation recipe (`recipes/train/distill*.yaml`, ``kind: distill``).

    Attributes:
        kind: "distill" (what tells `crossgrasp train` that this recipe is not a SAC one).
        hands: the training hands (default: the five shipped); each episode draws one.
        held_out: hands never trained on, validated beside them zero-shot through their adapters (leave-one-hand-out).
        objects: the object set (the training objects are those with grasps of the hand in `store`).
        object_limit: only the first this many of each hand's training objects.
        store: the grasp stores' root.
        adapters: the folder of the hands' adapters (``<hand>.pt``); a hand without one drives through the Jacobian
            adapter ("": every hand does).
        observation, model: the student's inputs and network (the SAC recipes' sections).
        rounds: `RoundSettings`.
        validation: `ValidationSettings`.
        buffer_capacity: labelled states each hand's buffer holds (then the oldest are replaced).
        env, sim: the episodes' and the physics' settings.
        teacher: dotted `TeacherConfig` overrides for every hand's teacher (beside its own settings).
        init_policy: start the student from this policy file (checked against `model`).
        seed: seeds the networks, the hands' draws and the episodes.
        threads: torch threads (None: torch's default).
        out: the run folder.
    """

    kind: str = setting("distill", choices=("distill",))
    hands: tuple[str, ...] = SHIPPED_HANDS
    held_out: tuple[str, ...] = ()
    objects: str = "train"
    object_limit: int | None = None
    store: str = "data/grasps"
    adapters: str = "checkpoints/adapters"
    observation: ObservationSettings = dataclasses.field(default_factory=ObservationSettings)
    model: ModelConfig = dataclasses.field(default_factory=ModelConfig)
    rounds: RoundSettings = dataclasses.field(default_factory=RoundSettings)
    validation: ValidationSettings = dataclasses.field(default_factory=ValidationSettings)
    buffer_capacity: int = setting(100_000, ge=1)
    env: EnvConfig = dataclasses.field(default_factory=EnvConfig)
    sim: SimConfig = dataclasses.field(default_factory=SimConfig)
    teacher: tuple[str, ...] = ()
    init_policy: str = ""
    seed: int = 20240
    threads: int | None = None
    out: str = "runs/distill/cpu"

    def __post_init__(self) -> None:
        if not self.hands:
            raise ValueError("hands: name at least one training hand")
        if len(set(self.hands)) != len(self.hands):
            raise ValueError(f"hands: {list(self.hands)} names a hand twice")
        both = sorted(set(self.hands) & set(self.held_out))
        if both:
            raise ValueError(f"held_out: {both} are training hands too; a held-out hand is one the run never trains on")


def load_distill_config(path: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> DistillConfig:
    """A distillation recipe (a path, or a shipped one such as ``train/distill_smoke``) with dotted overrides.

    Raises:
        crossgrasp.config.ConfigError: the recipe or an override does not fit `DistillConfig`.
    """
    return load_config(DistillConfig, recipe_path(path, "train"), overrides)


def load_training_recipe(path: str | Path, overrides: list[str] | tuple[str, ...] = ()):
    """A training recipe as `crossgrasp train` reads it: a `DistillConfig` when it says ``kind: distill``, else the
    SAC recipe's `TrainConfig`."""
    from crossgrasp.training.config import load_train_config

    return (load_distill_config if is_distill_recipe(path) else load_train_config)(path, overrides)


def is_distill_recipe(path: str | Path) -> bool:
    """Whether the recipe file at `path` (or a shipped name) says ``kind: distill``."""
    import yaml

    try:
        data = yaml.safe_load(recipe_path(path, "train").read_text()) or {}
    except Exception:  # the SAC loader reports what is wrong with it
        return False
    return isinstance(data, dict) and data.get("kind") == "distill"


def _recipe(config: DistillConfig) -> dict:
    """The recipe as plain JSON-able data (lists for tuples)."""
    return json.loads(json.dumps(dataclasses.asdict(config)))


# -- the student --------------------------------------------------------------------------------------------------
class Student:
    """The gripper-agnostic policy: one network, one `ProbabilisticActor` per hand around it (its action bounds).

    Args:
        specs: the hands it acts for.
        model: the network.
    """

    def __init__(self, specs: list[HandSpec], model: ModelConfig) -> None:
        from crossgrasp.models import make_actor

        self.model = model
        self.actors: dict[str, torch.nn.Module] = {}
        self.net = None
        for spec in specs:
            actor = make_actor(spec, model)
            if self.net is None:
                self.net = actor.module[0].module
            else:
                actor.module[0].module = self.net  # the same parameters
            self.actors[spec.name] = actor

    def __getitem__(self, hand: str):
        return self.actors[hand]

    def parameters(self):
        return self.net.parameters()

    def state_dict(self) -> dict:
        return next(iter(self.actors.values())).state_dict()

    def load_state_dict(self, state: dict) -> None:
        next(iter(self.actors.values())).load_state_dict(state)

    def act(self, hand: str, td: TensorDictBase) -> np.ndarray:
        """The deterministic action of `hand`'s actor at observation `td`."""
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            out = self.actors[hand](td.select(*self.actors[hand].in_keys).clone())
        return out.get("action").double().numpy()


# -- the labelled states ------------------------------------------------------------------------------------------
class LabelBuffer:
    """Each hand's labelled states (student observation, teacher label under ``"action"``) in its own TorchRL
    `TensorDictReplayBuffer` (memory-mapped under `folder` when given, else in RAM); the IBS is stored in float16.

    Args:
        hands: the hands.
        capacity: states per hand.
        obs_keys: the observation entries kept (the student's inputs).
        stop_share: the share of each hand's part of a batch drawn from its stop labels.
        folder: the memory-mapped storages' folder (None: in RAM).
    """

    def __init__(self, hands, capacity: int, obs_keys, *, stop_share: float = 0.0, folder=None) -> None:
        from crossgrasp.training.replay import StratifiedSampler, is_stop, make_buffer

        self.obs_keys = list(obs_keys)
        where = (lambda h: None) if folder is None else (lambda h: Path(folder) / h)
        self.buffers = {
            h: make_buffer(capacity, memmap_dir=where(h), sampler=StratifiedSampler(is_stop, stop_share)) for h in hands
        }

    def __len__(self) -> int:
        return sum(len(b) for b in self.buffers.values())

    def sizes(self) -> dict[str, int]:
        return {h: len(b) for h, b in self.buffers.items()}

    def extend(self, hand: str, data: TensorDictBase) -> None:
        """Add labelled states of `hand` (a [N] TensorDict with the observation entries and ``"action"``)."""
        td = data.select(*self.obs_keys, "action").clone()
        if keys.IBS in td:
            td.set(keys.IBS, td.get(keys.IBS).to(torch.float16))
        self.buffers[hand].extend(td)

    def sample(self, batch_size: int) -> dict[str, TensorDictBase]:
        """A batch over all hands, each hand's part in proportion to its size (torch's global RNG): hand -> [n]."""
        sizes = self.sizes()
        total = sum(sizes.values())
        if total == 0:
            raise RuntimeError("LabelBuffer.sample: no labelled states yet; collect a round first")
        hands = [h for h in sizes if sizes[h]]
        p = torch.tensor([sizes[h] / total for h in hands], dtype=torch.float64)
        counts = torch.bincount(torch.multinomial(p, batch_size, replacement=True), minlength=len(hands))
        out = {}
        for h, n in zip(hands, counts.tolist(), strict=True):
            if n:
                td = self.buffers[h].sample(n).exclude("index")
                if keys.IBS in td:
                    td.set(keys.IBS, td.get(keys.IBS).float())
                out[h] = td
        return out

    def save(self, path) -> None:
        from crossgrasp.training.replay import save_buffers

        save_buffers(path, self.buffers)

    def load(self, path) -> None:
        from crossgrasp.training.replay import load_buffers

        load_buffers(path, self.buffers)
        for b in self.buffers.values():
            b.sampler.loads(path)  # classify the stop labels again

    def bytes_per_state(self) -> int | None:
        """Bytes one stored labelled state takes (None while every buffer is empty)."""
        from crossgrasp.training.replay import transition_bytes

        for b in self.buffers.values():
            if len(b):
                return transition_bytes(b.storage[:1])
        return None


def label_agreement(loss, data: TensorDictBase, chunk: int = 1024) -> dict:
    """How far a hand's deterministic student agrees with the teacher's labels on `data` ([N] labelled states):
    ``loss`` (the cloning loss, `BCLoss` `loss`'s), and the mean cosine between the student's action and the label
    for the key point displacements (``cos_kp``), dp (``cos_dp``) and dr (``cos_dr``), and ``states``."""
    from crossgrasp.layout import ActionLayout

    out, k = {"loss": 0.0, "cos_kp": 0.0, "cos_dp": 0.0, "cos_dr": 0.0}, len(data)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        for i in range(0, k, chunk):
            part = data[i : i + chunk].clone()
            if keys.IBS in part:
                part.set(keys.IBS, part.get(keys.IBS).float())
            n = len(part)
            out["loss"] += float(loss(part)["loss_bc"]) * n
            pred = loss.actor(part.exclude("action"))["action"]
            label = part.get("action")
            sl = ActionLayout.policy_slices((label.shape[-1] - 7) // 6)
            for name, s in (("cos_kp", sl.keypoints), ("cos_dp", sl.dp), ("cos_dr", sl.dr)):
                out[name] += float(torch.nn.functional.cosine_similarity(pred[:, s], label[:, s], dim=-1).sum())
    return {**{name: v / max(k, 1) for name, v in out.items()}, "states": k}


def mixed_loss(losses: dict, batch: dict[str, TensorDictBase]) -> tuple[torch.Tensor, dict[str, float]]:
    """The cloning loss of a batch over several hands: each hand's part through its own `BCLoss` (its actor, its
    bounds), averaged with the parts' sizes as weights; returns (loss, each hand's loss)."""
    total, n, parts = 0.0, 0, {}
    for hand, td in batch.items():
        value = losses[hand](td)["loss_bc"]
        total = total + value * td.shape[0]
        n += td.shape[0]
        parts[hand] = float(value.detach())
    return total / max(n, 1), parts


# -- collection ---------------------------------------------------------------------------------------------------
def collect_episode(
    env, teacher, student: Student, store, *, seed: int, teacher_share: float, rng, teacher_in: str = "adapter"
) -> tuple:
    """One episode of the teacher / student mixture in `env` (a TransformedEnv with the hand's adapter).

    The student's steps go through the adapter; the teacher's steps too with `teacher_in` "adapter" (its policy-side
    action), or, with "joints", as its own joint-space action (the AdapterTransform's override). A teacher that steps
    in key point space through the same adapter (`servo: keypoints`) takes the same path either way; one that steps in
    joint space lifts far less through an adapter than past it (benchmarks/bench_teacher_paths.py).

    Returns:
        (the visited states [T] with the teacher's label under ``"action"``, info: object, hand, success, stopped,
        steps, the share of steps the teacher acted, ended).
    """
    from crossgrasp.demos.teacher import TeacherState

    base = env.base_env
    hand = base.spec.name
    env.set_seed(int(seed))
    td = env.reset()
    grasps = None if teacher.cfg.grasps == "straight" else store.load(base.object_name)  # straight: made at the start
    teacher.reset(grasps, TeacherState.from_env(env), base.object_query, base.lookahead_stop)
    rows, by_teacher = [], 0
    obs_keys = student[hand].in_keys
    while True:
        step = teacher.act(TeacherState.from_env(env))
        label = step.policy_action
        row = td.select(*obs_keys).clone()
        row.set("action", torch.as_tensor(label, dtype=torch.float32))
        rows.append(row)
        td = td.exclude(OVERRIDE)
        if rng.random() < teacher_share:
            action, by_teacher = label, by_teacher + 1
            if teacher_in == "joints":
                td.set(OVERRIDE, torch.as_tensor(step.env_action, dtype=torch.float32))
        else:
            action = student.act(hand, td)
        td.set("action", torch.as_tensor(action, dtype=torch.float32))
        td = env.step(td)
        nxt = td.get("next")
        if bool(nxt.get("done")):
            break
        td = step_mdp(td)
    stopped, success = bool(nxt.get(keys.STOPPED)), bool(nxt.get(keys.SUCCESS))
    info = {
        "object": base.object_name, "hand": hand, "seed": int(seed), "success": success, "stopped": stopped,
        "steps": len(rows), "teacher_steps": by_teacher / max(len(rows), 1),
        "ended": "stop" if stopped else "lost" if bool(nxt.get(keys.OBJECT_LOST)) else "truncated",
    }  # fmt: skip
    return torch.stack(rows), info


def _hand_adapter(config: DistillConfig, spec: HandSpec):
    """The hand's adapter module from the recipe's `adapters` folder (None: the Jacobian adapter)."""
    if not config.adapters:
        return None
    path = Path(config.adapters) / f"{spec.name}.pt"
    if not path.exists():
        log.warning("no adapter %s: %s drives through the Jacobian adapter", path, spec.name)
        return None
    from crossgrasp.adaptation.checkpoint import load_adapter

    return load_adapter(path, spec)


def _adapter_of(env):
    """The adapter module of a TransformedEnv's `AdapterTransform`."""
    from crossgrasp.transforms import AdapterTransform

    return next(t.adapter for t in env.transform if isinstance(t, AdapterTransform))


# -- the run ------------------------------------------------------------------------------------------------------
@dataclasses.dataclass
class _Hand:
    spec: HandSpec
    store: object
    env: object
    teacher: object
    val_env: object = None


class DistillRun:
    """Everything a distillation run holds (built from the recipe by `DistillRun.build`)."""

    def __init__(self, config: DistillConfig, *, progress: bool = False) -> None:
        from crossgrasp.demos.store import GraspStore
        from crossgrasp.demos.teacher import GraspTeacher
        from crossgrasp.demos.teacher_config import teacher_config
        from crossgrasp.models.factory import action_bounds
        from crossgrasp.objects import load_object_set
        from crossgrasp.training.bc import BCLoss
        from crossgrasp.training.env import make_grasp_env

        self.config, self.progress = config, progress
        torch.manual_seed(config.seed)
        if config.threads is not None:
            torch.set_num_threads(config.threads)
        self.out = Path(config.out)
        full = load_object_set(config.objects)
        val = list(config.validation.objects)
        missing = [n for n in val if n not in full]
        if missing:
            raise ValueError(f"validation.objects: {missing[:5]} are not in object set {config.objects!r}")

        def val_env(spec, adapter):  # the hand's validation episodes (None without validation objects)
            if not val:
                return None
            return make_grasp_env(
                spec, config.observation, full.subset(val), config.validation.seed, adapter=adapter, split="test",
                max_steps=config.validation.max_steps, sim=config.sim,
            )  # fmt: skip

        self.hands: dict[str, _Hand] = {}
        val_set = set(val)
        for name in config.hands:
            spec = load_hand(name)
            store = GraspStore(config.store, spec.name)
            labels_at = f"label_joints={config.observation.adapter_joints}"  # where the student's adapter stands
            have = {n for n, g in store.scan().items() if len(g)}
            leaked = sorted(have & val_set)
            if leaked:
                raise ValueError(
                    f"validation.objects: {leaked[:5]} have grasps of {spec.name} in {store.folder}; the validation "
                    "split must hold objects no teacher episode or demonstration used"
                )
            tcfg = teacher_config(spec.name, [*config.teacher, labels_at])
            if tcfg.grasps == "straight":  # straight grasps need no store: every object but the validation split's
                names = [n for n in full.names if n not in val_set]
            else:
                names = [n for n in full.names if n in have]
            if config.object_limit is not None:
                names = names[: config.object_limit]
            if not names:
                raise ValueError(
                    f"no object of set {config.objects!r} has grasps of {spec.name} in {store.folder} (or, with "
                    "the teacher's straight grasps, none is left outside the validation split)"
                )
            adapter = self._adapter(spec)
            env = make_grasp_env(
                spec, config.observation, full.subset(names), config.seed, adapter=adapter, env=config.env,
                sim=config.sim,
            )  # fmt: skip
            teacher = GraspTeacher(spec, tcfg, adapter=_adapter_of(env))  # `servo: keypoints`: the student's adapter
            self.hands[spec.name] = _Hand(spec, store, env, teacher, val_env(spec, adapter))
        self.held_out: dict[str, _Hand] = {}
        for name in config.held_out:
            spec = load_hand(name)
            self.held_out[spec.name] = _Hand(spec, None, None, None, val_env(spec, self._adapter(spec)))
        specs = [h.spec for h in (*self.hands.values(), *self.held_out.values())]
        self.student = Student(specs, config.model)
        for name, h in self.hands.items():  # materialise lazy shapes
            with torch.no_grad():
                self.student[name](h.env.reset())
        if config.init_policy:
            from crossgrasp.io import CheckpointError
            from crossgrasp.training.policy import load_weights, model_config, read_policy

            payload = read_policy(config.init_policy)
            if model_config(payload) != config.model:
                raise CheckpointError(f"init_policy: {config.init_policy} was trained with model {payload['model']}")
            load_weights(self.student[config.hands[0]], payload, f"init_policy: {config.init_policy} does not fit")
        self.losses = {
            name: BCLoss(
                self.student[name],
                action_bounds(h.spec, config.model),
                stop_weight=config.rounds.stop_weight,
                balance_parts=config.rounds.balance_parts,
            )
            for name, h in self.hands.items()
        }
        self.optim = torch.optim.Adam(self.student.parameters(), lr=config.rounds.lr)
        # the memory-mapped storages are scratch (the checkpoint's copy under buffer/ is what a resume reads): a
        # killed run's are removed
        shutil.rmtree(self.out / "memmap", ignore_errors=True)
        self.buffer = LabelBuffer(
            list(self.hands), config.buffer_capacity, self.student[config.hands[0]].in_keys,
            stop_share=config.rounds.stop_share, folder=self.out / "memmap",
        )  # fmt: skip
        self.rng = np.random.default_rng(config.seed)
        self._pool = None  # the collection workers (`rounds.processes` > 1), started at the first collection
        self.fresh: dict[str, list] = {}  # hand -> the last collection's labelled states, until `agreement` scores them
        self.state = {"round": 0, "phase": "collect", "episodes": 0, "updates": 0, "history": [], "seconds": 0.0}

    def _adapter(self, spec: HandSpec):
        return _hand_adapter(self.config, spec)

    # -- checkpoints ------------------------------------------------------------------------------------------------
    def save(self, *, buffers: bool = True) -> None:
        """The checkpoint: the buffers (after a collection; the other phases leave them as they were), then the
        student, its optimiser, the random states and the counters."""
        from crossgrasp.io import atomic_torch_save, atomic_write_json

        self.out.mkdir(parents=True, exist_ok=True)
        if buffers or not (self.out / "buffer" / "sizes.txt").exists():
            self.buffer.save(self.out / "buffer")
        atomic_torch_save(
            {
                "format": "crossgrasp-distill-1", "student": self.student.state_dict(),
                "optim": self.optim.state_dict(), "torch_rng": torch.get_rng_state(),
                "rng": self.rng.bit_generator.state, "state": self.state, "recipe": _recipe(self.config),
            },
            self.out / "checkpoint.pt",
        )  # fmt: skip
        atomic_write_json(self.out / "state.json", self.state)

    def load(self) -> None:
        from crossgrasp.io import load_payload

        payload = load_payload(self.out / "checkpoint.pt", "crossgrasp-distill-1", "a distillation checkpoint",
                               weights_only=False)  # fmt: skip
        saved, now = payload.get("recipe", {}), _recipe(self.config)
        fixed = ("hands", "held_out", "objects", "observation", "model", "buffer_capacity")
        changed = [k for k in fixed if saved.get(k) != now[k]]
        if changed:
            from crossgrasp.io import CheckpointError

            raise CheckpointError(
                f"{self.out}: the run was started with other settings of {changed} (e.g. {changed[0]} = "
                f"{saved.get(changed[0])!r}, the recipe now says {now[changed[0]]!r}); resume with the run's recipe"
            )
        self.buffer.load(self.out / "buffer")
        self.student.load_state_dict(payload["student"])
        self.optim.load_state_dict(payload["optim"])
        torch.set_rng_state(payload["torch_rng"])
        self.rng.bit_generator.state = payload["rng"]
        self.state = payload["state"]

    def save_policy(self, folder: Path, meta: dict) -> Path:
        from crossgrasp.training.policy import save_policy

        path = folder / "policy.pt"
        save_policy(
            path, self.student[self.config.hands[0]], self.config.model,
            observation=dataclasses.asdict(self.config.observation),
            meta={"hand": self.config.hands[0], "trained_on": list(self.config.hands), "method": "distill",
                  "recipe": _recipe(self.config), **meta},
        )  # fmt: skip
        return path

    # -- phases -----------------------------------------------------------------------------------------------------
    def collect(self) -> list[dict]:
        """This round's episodes into the buffers; returns their records."""
        from tqdm.auto import tqdm

        cfg, st = self.config, self.state
        share = cfg.rounds.share(st["round"])
        names = list(self.hands)
        records = []
        self.fresh.clear()
        if cfg.rounds.processes > 1:
            return self._collect_in_workers(share)
        n = cfg.rounds.episodes_in(st["round"])
        for _ in tqdm(range(n), desc=f"round {st['round']} collect", disable=not self.progress):
            h = self.hands[names[int(self.rng.integers(len(names)))]]
            seed = int(self.rng.integers(2**31))
            rows, info = collect_episode(
                h.env, h.teacher, self.student, h.store, seed=seed, teacher_share=share, rng=self.rng,
                teacher_in=cfg.rounds.teacher_in,
            )  # fmt: skip
            self.buffer.extend(h.spec.name, rows)
            self.fresh.setdefault(h.spec.name, []).append(rows)
            records.append(info)
        return records

    def _collect_in_workers(self, share: float) -> list[dict]:
        """`collect` over `rounds.processes` worker processes: the episodes (hand, seed and a seed for the
        teacher-share draws, all drawn here) go to whichever worker is free, the states to the buffers in draw order."""
        import concurrent.futures as cf
        import multiprocessing as mp

        from tqdm.auto import tqdm

        cfg = self.config.rounds
        names = list(self.hands)
        jobs = [
            (names[int(self.rng.integers(len(names)))], int(self.rng.integers(2**31)), int(self.rng.integers(2**31)))
            for _ in range(cfg.episodes_in(self.state["round"]))
        ]
        if self._pool is None:
            self._pool = cf.ProcessPoolExecutor(
                cfg.processes, mp_context=mp.get_context("spawn"), initializer=_init_collector,
                initargs=(_recipe(self.config),),
            )  # fmt: skip
        state = self.student.state_dict()
        futures = [self._pool.submit(_collect_job, state, job, share, cfg.teacher_in) for job in jobs]
        desc = f"round {self.state['round']} collect"
        for _ in tqdm(cf.as_completed(futures), total=len(futures), desc=desc, disable=not self.progress):
            pass
        records = []
        for fut in futures:  # in draw order
            rows, info = fut.result()
            self.buffer.extend(info["hand"], rows)
            self.fresh.setdefault(info["hand"], []).append(rows)
            records.append(info)
        return records

    def agreement(self) -> dict:
        """The student's agreement with the teacher on the states the last collection visited, before it clones them
        (held out by construction): per hand, `label_agreement`. The states are let go once scored."""
        fresh, self.fresh = self.fresh, {}
        return {h: label_agreement(self.losses[h], torch.cat(rows)) for h, rows in fresh.items()}

    def close(self) -> None:
        """Shut the collection workers down (if any)."""
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
            self._pool = None

    def clone(self) -> dict:
        """This round's cloning updates (with `rounds.clone_threads` torch threads); returns the mean loss per hand."""
        cfg = self.config.rounds
        sums: dict[str, list] = {}
        threads = torch.get_num_threads()
        if cfg.clone_threads is not None:
            torch.set_num_threads(cfg.clone_threads)
        try:
            self._clone_updates(cfg, sums)
        finally:
            torch.set_num_threads(threads)
        return {k: float(np.mean(v)) for k, v in sums.items()}

    def _clone_updates(self, cfg: RoundSettings, sums: dict[str, list]) -> None:
        from tqdm.auto import tqdm

        for _ in tqdm(range(cfg.updates), desc=f"round {self.state['round']} clone", disable=not self.progress):
            loss, parts = mixed_loss(self.losses, self.buffer.sample(cfg.batch_size))
            if not torch.isfinite(loss):
                raise FloatingPointError(f"non-finite cloning loss at update {self.state['updates']}: {parts}")
            self.optim.zero_grad(set_to_none=True)
            loss.backward()
            self.optim.step()
            self.state["updates"] += 1
            for k, v in parts.items():
                sums.setdefault(k, []).append(v)

    def validate(self, done: dict | None = None, on_hand: Callable[[dict], None] | None = None) -> dict:
        """The deterministic student on the validation episodes, per hand (the held-out hands marked ``held_out``).

        Args:
            done: hands already validated this round (their figures are kept, the hands not run again).
            on_hand: called with the figures so far after each hand (the run checkpoints them there).
        """
        v = self.config.validation
        out = dict(done or {})
        todo = [n for n, h in (*self.hands.items(), *self.held_out.items()) if h.val_env is not None and n not in out]

        def finished(name: str, result: dict) -> None:
            out[name] = {**result, "held_out": name in self.held_out}
            if on_hand is not None:
                on_hand(out)

        if v.processes > 1 and len(todo) > 1:
            import concurrent.futures as cf
            import multiprocessing as mp

            job = (_recipe(self.config), self.student.state_dict())
            with cf.ProcessPoolExecutor(min(v.processes, len(todo)), mp_context=mp.get_context("spawn")) as pool:
                futures = {pool.submit(_validate_hand, *job, name): name for name in todo}
                for fut in cf.as_completed(futures):
                    finished(futures[fut], fut.result())
        else:
            for name in todo:
                h = self.hands.get(name) or self.held_out[name]
                finished(name, _validation_figures(self.student[name], h.val_env, v))
        return out


_WORKER: DistillRun | None = None  # a collection worker process's own run (its hands' envs, teachers, stores)


def _init_collector(recipe: dict) -> None:
    """A collection worker: the run's hands built once, without validation envs and with its own scratch folder."""
    import os

    global _WORKER
    config = load_config(DistillConfig, data=recipe)
    out = Path(config.out) / "workers" / str(os.getpid())
    config = dataclasses.replace(
        config, out=str(out), validation=dataclasses.replace(config.validation, objects=()), held_out=()
    )
    if config.threads is None:
        torch.set_num_threads(1)
    _WORKER = DistillRun(config)


def _collect_job(student_state: dict, job: tuple, share: float, teacher_in: str) -> tuple:
    """A worker's episode: (states, info) of its (hand, seed, draw seed) job, with the round's student."""
    run = _WORKER
    run.student.load_state_dict(student_state)
    hand, seed, draws = job
    h = run.hands[hand]
    return collect_episode(
        h.env, h.teacher, run.student, h.store, seed=seed, teacher_share=share, rng=np.random.default_rng(draws),
        teacher_in=teacher_in,
    )  # fmt: skip


def _validation_figures(actor, env, v: ValidationSettings) -> dict:
    from crossgrasp.eval.episodes import evaluate_policy, test_episodes

    result = evaluate_policy(actor, env, test_episodes(len(v.objects), list(v.poses)), episode_seed=v.seed)
    return {k: val for k, val in result.items() if k != "records"}


def _validate_hand(recipe: dict, student_state: dict, hand: str) -> dict:
    """One hand's validation in a worker process: its validation env and the student built from the recipe."""
    from crossgrasp.objects import load_object_set
    from crossgrasp.training.env import make_grasp_env

    config = load_config(DistillConfig, data=recipe)
    if config.threads is not None:
        torch.set_num_threads(config.threads)
    v, spec = config.validation, load_hand(hand)
    env = make_grasp_env(
        spec, config.observation, load_object_set(config.objects).subset(list(v.objects)), v.seed,
        adapter=_hand_adapter(config, spec), split="test", max_steps=v.max_steps, sim=config.sim,
    )  # fmt: skip
    student = Student([spec], config.model)
    with torch.no_grad():
        student[hand](env.reset())  # materialise lazy shapes
    student.load_state_dict(student_state)
    try:
        return _validation_figures(student[hand], env, v)
    finally:
        env.close()


def distill(config: DistillConfig, *, resume: bool = False, progress: bool = False) -> dict:
    """Run (or with `resume` continue) the distillation of `config`; returns the last round's entry and the counters.

    Raises:
        FileExistsError: the run folder already holds a run (and `resume` is not set).
        FileNotFoundError: `resume` without a checkpoint in the run folder.
    """
    run = DistillRun(config, progress=progress)
    try:
        return _distill(run, config, resume)
    finally:
        run.close()


def _distill(run: DistillRun, config: DistillConfig, resume: bool) -> dict:
    from crossgrasp.io import atomic_write_json

    ckpt = run.out / "checkpoint.pt"
    if resume:
        if not ckpt.exists():
            raise FileNotFoundError(f"{ckpt} does not exist: nothing to resume (run without --resume to start)")
        run.load()
    elif ckpt.exists():
        raise FileExistsError(f"{run.out} already holds a distillation run: resume it with --resume, or choose out=")
    st = run.state
    while st["round"] < config.rounds.rounds:
        t0 = time.perf_counter()
        entry = st.setdefault("current", {"round": st["round"], "teacher_share": config.rounds.share(st["round"])})
        if st["phase"] == "collect":
            records = run.collect()
            st["episodes"] += len(records)
            entry["collect"] = {
                "episodes": len(records), "lifted": float(np.mean([r["success"] for r in records])),
                "teacher_steps": float(np.mean([r["teacher_steps"] for r in records])),
                "states": run.buffer.sizes(), "agreement": run.agreement(),
            }  # fmt: skip
            st["phase"] = "clone"
            st["seconds"] += time.perf_counter() - t0
            run.save()
            t0 = time.perf_counter()
        if st["phase"] == "clone":
            entry["loss"] = run.clone()
            st["phase"] = "validate"
            st["seconds"] += time.perf_counter() - t0
            run.save(buffers=False)
            t0 = time.perf_counter()
        last = st["round"] + 1 == config.rounds.rounds
        if last or (st["round"] + 1) % config.validation.every == 0:

            def checkpoint(figures: dict, entry=entry) -> None:  # each hand's figures as it finishes
                entry["validation"] = figures
                run.save(buffers=False)

            entry["validation"] = run.validate(entry.get("validation"), checkpoint)
        folder = run.out / "policies" / f"round-{st['round']:03d}"
        meta = {"round": st["round"], "updates": st["updates"], "episodes": st["episodes"]}
        entry["policy"] = str(run.save_policy(folder, meta))
        st["history"].append(st.pop("current"))
        atomic_write_json(run.out / "history.json", st["history"])
        st["round"] += 1
        st["phase"] = "collect"
        st["seconds"] += time.perf_counter() - t0
        run.save(buffers=False)
    return {"rounds": st["round"], "episodes": st["episodes"], "updates": st["updates"],
            "last": st["history"][-1] if st["history"] else None}  # fmt: skip

"""Replay for training: TorchRL buffers, a stratified `Sampler`, and the demo-seeded pair of buffers.

The predecessor kept demonstrations in their own buffer (50k transitions) beside the env's (100k) and drew each batch
from both in proportion to how full they are. `DemoSeededReplay` does that with two TorchRL
`TensorDictReplayBuffer`s: `extend` writes to the env buffer, `extend_demos` to the demo buffer, and `sample(B)` draws
round(B * n_demo / (n_demo + n_env)) transitions from the demos and the rest from the env buffer.

Rare transitions are drawn more often by `StratifiedSampler`, a TorchRL `Sampler`: a share of every batch comes
uniformly from the transitions in a stratum (those whose next step is terminal, so that a stop's lift reward reaches
the critic; or the demonstrations' stop steps, so that a clone learns to stop), the rest uniformly from all. Each
buffer may be read through several views (`TensorDictReplayBuffer`s over the same storage with their own samplers):
the SAC batches draw terminal transitions, the cloning batches stop steps, from one demo storage.

`save` writes both buffers (TorchRL's `dumps`) into a temporary folder that replaces the target in one rename, with
their sizes and a checksum of every stored tensor; `load` reads them back and refuses a copy whose sizes or checksums
differ (a truncated memmap). `transition_bytes` measures a transition so that a recipe can state its memory budget.

Example:
    >>> import torch
    >>> from tensordict import TensorDict
    >>> rb = DemoSeededReplay(env_capacity=100, demo_capacity=50)
    >>> rb.extend_demos(TensorDict({"x": torch.ones(30, 2)}, [30]))
    >>> rb.extend(TensorDict({"x": torch.zeros(10, 2)}, [10]))
    >>> batch = rb.sample(40)
    >>> int(batch["x"][:, 0].sum())  # 40 x 30 / 40 from the demos
    30
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.data import LazyMemmapStorage, LazyTensorStorage, TensorDictReplayBuffer
from torchrl.data.replay_buffers.samplers import Sampler

__all__ = [
    "DemoSeededReplay",
    "StratifiedSampler",
    "is_stop",
    "is_terminal",
    "load_buffers",
    "make_buffer",
    "save_buffers",
    "transition_bytes",
]


def is_terminal(td: TensorDictBase) -> torch.Tensor:
    """(N,) True where the next step ends the episode by termination (a stop and its lift test, a lost object)."""
    flag = td.get(("next", "terminated"))
    return flag.reshape(flag.shape[0], -1).any(-1)


def is_stop(td: TensorDictBase) -> torch.Tensor:
    """(N,) True where the action asks to stop (its last coordinate, the stop value, is positive)."""
    return td.get("action")[..., -1] > 0


class StratifiedSampler(Sampler):
    """Uniform sampling with `share` of every batch drawn from a stratum (uniformly among its members).

    The stratum is `predicate(rows)` -> (N,) bool, evaluated once per stored row: rows written since the last batch
    (the buffer reports them through `extend` / `add`; rows beyond the last length seen count as written, so a view
    over a storage that another buffer fills sees them too) are read back and classified before sampling. A batch of
    B draws B - k indices uniformly from the whole storage, then k = round(B x share) from the stratum, with torch's
    global RNG (which checkpoints keep), in that order; with an empty stratum, all B uniformly.

    Args:
        predicate: which rows are in the stratum (e.g. `is_terminal`, `is_stop`).
        share: the share of every batch drawn from the stratum, in [0, 1).
    """

    def __init__(self, predicate: Callable[[TensorDictBase], torch.Tensor], share: float) -> None:
        if not 0.0 <= float(share) < 1.0:
            raise ValueError(f"the stratum's share of a batch must be in [0, 1), got {share}")
        self.predicate, self.share = predicate, float(share)
        self._mask = torch.zeros(0, dtype=torch.bool)
        self._seen = 0  # rows [0, _seen) are classified, except those in _dirty
        self._dirty: list[torch.Tensor] = []

    def extend(self, index: torch.Tensor) -> None:
        self._dirty.append(torch.as_tensor(index).reshape(-1))
        if len(self._dirty) > 64:  # bounded: at most one entry per stored row between two batches
            self._dirty = [torch.unique(torch.cat(self._dirty))]

    def add(self, index: int) -> None:
        self.extend(torch.as_tensor([int(index)]))

    def _refresh(self, storage) -> None:
        n = len(storage)
        if n > len(self._mask):
            self._mask = torch.cat([self._mask, torch.zeros(n - len(self._mask), dtype=torch.bool)])
        todo = [torch.arange(self._seen, n)] if n > self._seen else []
        todo += [d[d < n] for d in self._dirty]
        self._dirty, self._seen = [], max(self._seen, n)
        if todo:
            idx = torch.unique(torch.cat(todo))
            for start in range(0, len(idx), 4096):  # a few thousand rows at a time
                part = idx[start : start + 4096]
                self._mask[part] = self.predicate(storage[part]).reshape(-1).to(torch.bool)

    def members(self, storage) -> torch.Tensor:
        """The storage indices in the stratum now."""
        self._refresh(storage)
        return torch.nonzero(self._mask[: len(storage)]).flatten()

    def sample(self, storage, batch_size: int) -> tuple[torch.Tensor, dict]:
        n = len(storage)
        if n == 0:
            raise RuntimeError("cannot sample from an empty replay buffer")
        strata = self.members(storage) if self.share > 0 else torch.zeros(0, dtype=torch.long)
        k = round(batch_size * self.share) if len(strata) else 0
        parts = [torch.randint(0, n, (batch_size - k,))] if batch_size - k else []
        if k:
            parts.append(strata[torch.randint(len(strata), (k,))])
        return torch.cat(parts) if len(parts) > 1 else parts[0], {}

    def _empty(self) -> None:
        self._mask, self._seen, self._dirty = torch.zeros(0, dtype=torch.bool), 0, []

    def state_dict(self) -> dict[str, Any]:
        return {}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        self._empty()

    def dumps(self, path) -> None:
        return None

    def loads(self, path) -> None:
        self._empty()  # the storage is read back beside it: classify again


def make_buffer(
    capacity: int, *, memmap_dir: str | os.PathLike | None = None, sampler: Sampler | None = None
) -> TensorDictReplayBuffer:
    """A TensorDict buffer: in RAM (`LazyTensorStorage`) or memory-mapped under `memmap_dir`; uniform sampling
    unless a `sampler` is given."""
    if int(capacity) < 1:
        raise ValueError(f"buffer capacity must be >= 1, got {capacity}")
    storage = (
        LazyTensorStorage(int(capacity))
        if memmap_dir is None
        else LazyMemmapStorage(int(capacity), scratch_dir=memmap_dir)
    )
    return TensorDictReplayBuffer(storage=storage, sampler=sampler or StratifiedSampler(is_terminal, 0.0))


def transition_bytes(td: TensorDictBase) -> int:
    """Bytes one transition of `td` (a batch or a single transition) takes in a tensor storage.

    The ``index`` entry that sampling adds is not stored, so it is not counted.
    """
    n = td.batch_size.numel() if td.batch_dims else 1
    td = td.exclude("index")
    total = sum(t.numel() * t.element_size() for t in td.values(include_nested=True, leaves_only=True))
    return int(total // max(n, 1))


def _checksum(rb: TensorDictReplayBuffer) -> int:
    """A cheap checksum of a buffer's stored rows (the sum of every stored tensor's bytes, in chunks)."""
    n, total = len(rb), 0
    for start in range(0, n, 4096):
        rows = rb.storage[start : min(start + 4096, n)]
        for t in rows.values(include_nested=True, leaves_only=True):
            total += int(t.contiguous().view(torch.uint8).to(torch.int64).sum())
    return total


class DemoSeededReplay:
    """An env buffer and a demo buffer, sampled together in proportion to their sizes.

    Args:
        env_capacity, demo_capacity: sizes (the predecessor: 100k and 50k).
        terminal_share: the share of each buffer's part of a batch drawn from its terminal transitions.
        stop_share: the share of a cloning batch (`sample_demos`) drawn from the demonstrations' stop steps.
        memmap_dir: when given, both storages are memory-mapped under it instead of held in RAM.
    """

    def __init__(
        self,
        env_capacity: int,
        demo_capacity: int,
        *,
        terminal_share: float = 0.0,
        stop_share: float = 0.0,
        memmap_dir=None,
    ) -> None:
        sub = (lambda name: None) if memmap_dir is None else (lambda name: Path(memmap_dir) / name)
        self.env = make_buffer(
            env_capacity, memmap_dir=sub("env"), sampler=StratifiedSampler(is_terminal, terminal_share)
        )
        self.demo = make_buffer(
            demo_capacity, memmap_dir=sub("demo"), sampler=StratifiedSampler(is_terminal, terminal_share)
        )
        self.demo_stops = TensorDictReplayBuffer(
            storage=self.demo.storage, sampler=StratifiedSampler(is_stop, stop_share)
        )

    def __len__(self) -> int:
        return len(self.env) + len(self.demo)

    def extend(self, data: TensorDictBase) -> None:
        """Add env transitions."""
        self.env.extend(data)

    def extend_demos(self, data: TensorDictBase) -> None:
        """Add demonstration transitions."""
        index = self.demo.extend(data)
        self.demo_stops.sampler.extend(index)  # the view shares the storage, not the writer

    def demo_share(self) -> float:
        """The share of each batch drawn from the demos now: n_demo / (n_demo + n_env)."""
        n = len(self)
        return len(self.demo) / n if n else 0.0

    def sample(self, batch_size: int) -> TensorDictBase:
        """A batch of `batch_size` transitions, round(batch_size x demo_share) of them demonstrations (each part
        stratified by its buffer's sampler)."""
        if len(self) == 0:
            raise RuntimeError("DemoSeededReplay.sample: both buffers are empty; add demos or env transitions first")
        n_demo = round(batch_size * self.demo_share())
        parts = [rb.sample(n) for rb, n in ((self.demo, n_demo), (self.env, batch_size - n_demo)) if n]
        return torch.cat(parts) if len(parts) > 1 else parts[0]

    def sample_demos(self, batch_size: int) -> TensorDictBase:
        """A cloning batch: demonstrations only, `stop_share` of them stop steps."""
        if not len(self.demo):
            raise RuntimeError("DemoSeededReplay.sample_demos: the demo buffer is empty")
        return self.demo_stops.sample(batch_size)

    def sizes(self) -> dict[str, int]:
        return {"env": len(self.env), "demo": len(self.demo)}

    def save(self, path: str | os.PathLike) -> None:
        """Write both buffers under `path` (a folder), replacing an older copy in one rename."""
        save_buffers(path, {"env": self.env, "demo": self.demo})

    def load(self, path: str | os.PathLike, parts: tuple[str, ...] = ("env", "demo")) -> None:
        """Read buffers written by `save` (into buffers of any capacity that holds them); `parts` picks which
        (("demo",): only the demonstrations, e.g. to seed another run with them).

        Raises:
            FileNotFoundError: `path` is not a saved replay.
            ValueError: a buffer does not fit, or what was read back differs from what was saved (sizes, checksum).
        """
        load_buffers(path, {k: rb for k, rb in (("env", self.env), ("demo", self.demo)) if k in parts})
        if "demo" in parts:
            self.demo_stops.sampler.loads(path)


def save_buffers(path: str | os.PathLike, buffers: dict[str, TensorDictReplayBuffer]) -> None:
    """Write named buffers under `path` (a folder, TorchRL's `dumps` for each) with their sizes and checksums, replacing
    an older copy in one rename (`crossgrasp.io.atomic_dir`)."""
    from crossgrasp.io import atomic_dir

    with atomic_dir(path) as tmp:
        lines = []
        for name, rb in buffers.items():
            if len(rb):
                rb.dumps(tmp / name)
            lines.append(f"{name} {len(rb)} {rb.storage.max_size} {_checksum(rb)}")
        (tmp / "sizes.txt").write_text("\n".join(lines) + "\n")


def load_buffers(path: str | os.PathLike, buffers: dict[str, TensorDictReplayBuffer]) -> None:
    """Read the named buffers written by `save_buffers` into `buffers` (of any capacity that holds them; a name not
    saved stays empty).

    Raises:
        FileNotFoundError: `path` is not a saved set of buffers.
        ValueError: a buffer does not fit, or what was read back differs from what was saved (sizes, checksum).
    """
    path = Path(path)
    sizes_file = path / "sizes.txt"
    if not sizes_file.exists():
        from crossgrasp.io import old_dir

        old = old_dir(path)
        hint = f" (an interrupted save left {old}; rename it to {path})" if old.exists() else ""
        raise FileNotFoundError(f"{path} is not a saved replay: {sizes_file} is missing{hint}")
    sizes = {}
    for line in sizes_file.read_text().split("\n"):
        if line.strip():
            name, n, *rest = line.split()
            cap = int(rest[0]) if rest else int(n)
            sizes[name] = (int(n), cap, int(rest[1]) if len(rest) > 1 else None)
    for name, rb in buffers.items():
        n, cap, checksum = sizes.get(name, (0, 0, None))
        if n > rb.storage.max_size:
            raise ValueError(
                f"{path}: the saved {name} buffer holds {n} transitions, more than this buffer's {rb.storage.max_size}"
            )
        if n == 0:
            continue
        try:
            if cap == rb.storage.max_size:
                rb.loads(path / name)
            else:  # TorchRL reads a storage back only at its own size: read it so, then copy its content over
                tmp = make_buffer(cap)
                tmp.loads(path / name)
                rb.extend(tmp.storage[:n])
        except (RuntimeError, OSError, KeyError) as exc:
            raise ValueError(f"{path}: the saved {name} buffer cannot be read back: {exc}") from exc
        if len(rb) != n:
            raise ValueError(f"{path}: the {name} buffer read back {len(rb)} transitions, the file says {n}")
        if checksum is not None and _checksum(rb) != checksum:
            raise ValueError(
                f"{path}: the {name} buffer's content differs from what was saved (checksum); the files are "
                "truncated or damaged: resume from an intact run folder"
            )

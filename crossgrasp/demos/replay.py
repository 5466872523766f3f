"""Demo-seeded replay: a demonstration buffer beside the env buffer, sampled in proportion to their sizes.

The predecessor kept demonstrations in their own buffer (50k transitions) beside the env's (100k) and drew each batch
from both in proportion to how full they are. `DemoSeededReplay` does that with two TorchRL
`TensorDictReplayBuffer`s: `extend` writes to the env buffer, `extend_demos` to the demo buffer, and `sample(B)` draws
round(B * n_demo / (n_demo + n_env)) transitions from the demos and the rest from the env buffer (`sample(B,
terminal_share=f)` draws the share f of each part from that buffer's terminal transitions). `save` writes both
(TorchRL's `dumps`) into a temporary folder that replaces the target (`crossgrasp.io.atomic_dir`); `load` reads
them back.
`transition_bytes` measures a transition so that a recipe can state its memory budget.

Example:
    >>> import torch
    >>> from tensordict import TensorDict
    >>> rb = DemoSeededReplay(env_capacity=100, demo_capacity=50, seed=0)
    >>> rb.extend_demos(TensorDict({"x": torch.ones(30, 2)}, [30]))
    >>> rb.extend(TensorDict({"x": torch.zeros(10, 2)}, [10]))
    >>> batch = rb.sample(40)
    >>> int(batch["x"][:, 0].sum())  # 40 x 30 / 40 from the demos
    30
"""

from __future__ import annotations

import os
from pathlib import Path

import torch
from tensordict import TensorDictBase
from torchrl.data import LazyMemmapStorage, LazyTensorStorage, TensorDictReplayBuffer

from crossgrasp.io import atomic_dir, old_dir

__all__ = ["DemoSeededReplay", "make_buffer", "transition_bytes"]


def make_buffer(capacity: int, *, memmap_dir: str | os.PathLike | None = None) -> TensorDictReplayBuffer:
    """A uniform-sampling TensorDict buffer: in RAM (`LazyTensorStorage`) or memory-mapped under `memmap_dir`."""
    if int(capacity) < 1:
        raise ValueError(f"buffer capacity must be >= 1, got {capacity}")
    storage = (
        LazyTensorStorage(int(capacity))
        if memmap_dir is None
        else LazyMemmapStorage(int(capacity), scratch_dir=memmap_dir)
    )
    return TensorDictReplayBuffer(storage=storage)


def transition_bytes(td: TensorDictBase) -> int:
    """Bytes one transition of `td` (a batch or a single transition) takes in a tensor storage.

    The ``index`` entry that sampling adds is not stored, so it is not counted.
    """
    n = td.batch_size.numel() if td.batch_dims else 1
    td = td.exclude("index")
    total = sum(t.numel() * t.element_size() for t in td.values(include_nested=True, leaves_only=True))
    return int(total // max(n, 1))


class DemoSeededReplay:
    """An env buffer and a demo buffer, sampled together in proportion to their sizes.

    Args:
        env_capacity, demo_capacity: sizes (the predecessor: 100k and 50k).
        seed: seeds the split of each batch between the buffers (the buffers' own sampling uses torch's RNG).
        memmap_dir: when given, both storages are memory-mapped under it instead of held in RAM.
    """

    def __init__(self, env_capacity: int, demo_capacity: int, *, seed: int = 0, memmap_dir=None) -> None:
        sub = (lambda name: None) if memmap_dir is None else (lambda name: Path(memmap_dir) / name)
        self.env = make_buffer(env_capacity, memmap_dir=sub("env"))
        self.demo = make_buffer(demo_capacity, memmap_dir=sub("demo"))
        self.generator = torch.Generator().manual_seed(seed)

    def __len__(self) -> int:
        return len(self.env) + len(self.demo)

    def extend(self, data: TensorDictBase) -> None:
        """Add env transitions."""
        self.env.extend(data)

    def extend_demos(self, data: TensorDictBase) -> None:
        """Add demonstration transitions."""
        self.demo.extend(data)

    def demo_share(self) -> float:
        """The share of each batch drawn from the demos now: n_demo / (n_demo + n_env)."""
        n = len(self)
        return len(self.demo) / n if n else 0.0

    def terminal_indices(self, name: str) -> torch.Tensor:
        """The storage indices of the transitions of buffer `name` ("env" or "demo") whose next step is terminal
        (``("next", "terminated")``: the episode stopped, or lost the object), read off the storage without copying it."""
        rb = {"env": self.env, "demo": self.demo}[name]
        n = len(rb)
        if not n:
            return torch.zeros(0, dtype=torch.long)
        flags = getattr(rb.storage, "_storage", None)  # the TensorDict a tensor or memmap storage writes into
        if flags is not None:
            flags = flags.get(("next", "terminated"), None)
        if flags is None:  # another storage: read the flag in chunks
            flags = torch.cat([rb.storage[i : i + 4096].get(("next", "terminated")) for i in range(0, n, 4096)])
        return torch.nonzero(flags[:n].reshape(n, -1).any(-1)).flatten()

    def sample(self, batch_size: int, terminal_share: float = 0.0) -> TensorDictBase:
        """A batch of `batch_size` transitions, round(batch_size x demo_share) of them demonstrations.

        With `terminal_share` > 0, that share of each buffer's part of the batch is drawn uniformly from the
        buffer's terminal transitions (`terminal_indices`) when it has any (torch's RNG, which a checkpoint keeps),
        the rest uniformly from all: the episode's outcome (a stop's lift reward, ~0.5 % of the transitions) reaches
        the critic ~`terminal_share` / 0.005 times more often (stratified sampling, not in the paper)."""
        if len(self) == 0:
            raise RuntimeError("DemoSeededReplay.sample: both buffers are empty; add demos or env transitions first")
        if not 0.0 <= terminal_share < 1.0:
            raise ValueError(f"terminal_share must be in [0, 1), got {terminal_share}")
        n_demo = round(batch_size * self.demo_share())
        parts = []
        for name, rb, n in (("demo", self.demo, n_demo), ("env", self.env, batch_size - n_demo)):
            if not n:
                continue
            term = self.terminal_indices(name) if terminal_share > 0 else None
            k = round(n * terminal_share) if term is not None and len(term) else 0
            if n - k:
                parts.append(rb.sample(n - k))
            if k:
                pick = term[torch.randint(len(term), (k,))]  # torch's RNG, as the buffers' own sampling
                parts.append(rb.storage[pick].set("index", pick))
        return torch.cat(parts) if len(parts) > 1 else parts[0]

    def save(self, path: str | os.PathLike) -> None:
        """Write both buffers under `path` (a folder), built beside it and swapped in (`crossgrasp.io.atomic_dir`):
        an interrupted save leaves the older copy complete."""
        with atomic_dir(path) as tmp:
            for name, rb in (("env", self.env), ("demo", self.demo)):
                if len(rb):
                    rb.dumps(tmp / name)
            lines = [f"{name} {len(rb)} {rb.storage.max_size}" for name, rb in (("env", self.env), ("demo", self.demo))]
            (tmp / "sizes.txt").write_text("\n".join(lines) + "\n")

    def load(self, path: str | os.PathLike, parts: tuple[str, ...] = ("env", "demo")) -> None:
        """Read buffers written by `save` (into buffers of any capacity that holds them); `parts` picks which
        (("demo",): only the demonstrations, e.g. to seed another run with them)."""
        path = Path(path)
        sizes_file = path / "sizes.txt"
        if not sizes_file.exists():
            old = old_dir(path)
            hint = f" (an interrupted save left {old}; rename it to {path})" if old.exists() else ""
            raise FileNotFoundError(f"{path} is not a saved DemoSeededReplay: {sizes_file} is missing{hint}")
        sizes = {}
        for line in sizes_file.read_text().split("\n"):
            if line.strip():
                name, n, *cap = line.split()
                sizes[name] = (int(n), int(cap[0]) if cap else int(n))
        for name, rb in (("env", self.env), ("demo", self.demo)):
            if name not in parts:
                continue
            n, cap = sizes.get(name, (0, 0))
            if n > rb.storage.max_size:
                raise ValueError(
                    f"{path}: the saved {name} buffer holds {n} transitions, more than this buffer's {rb.storage.max_size}"
                )
            if n == 0:
                continue
            if cap == rb.storage.max_size:
                rb.loads(path / name)
            else:  # TorchRL reads a storage back only at its own size: read it so, then copy its content over
                tmp = make_buffer(cap)
                tmp.loads(path / name)
                rb.extend(tmp.storage[:n])
            if len(rb) != n:
                raise ValueError(f"{path}: the {name} buffer read back {len(rb)} transitions, the file says {n}")

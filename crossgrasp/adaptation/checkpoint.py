"""Adapter checkpoints: save a `LearnedAdapter` atomically, load it back only for the hand it was trained for.

A checkpoint is one `torch.save` file holding plain data only, so it loads with `torch.load(weights_only=True)`:

    {"format": "crossgrasp.learned_adapter", "version": 1,
     "config": JSON string of LearnedAdapter.config() (hand name, C, K, widths, bounds),
     "meta": JSON string of the caller's metadata (training recipe, results, ...),
     "state_dict": {name: tensor},
     "train": {...}}   # only in training checkpoints: optimizer state, step, RNG state, history, settings

`load_adapter` refuses a checkpoint for another hand (name, DOF or finger count), one whose tensors do not have the
shapes the architecture in its config needs, and a file that is not a readable checkpoint (truncated, corrupt, not a
torch file), each with a `crossgrasp.io.CheckpointError` (a `ValueError`) that says what was expected and what was
found. The file is written and read through `crossgrasp.io` (`atomic_torch_save`, `load_payload`).

Example:
    >>> import tempfile, os
    >>> from crossgrasp.hands import load_hand
    >>> from crossgrasp.adaptation import LearnedAdapter
    >>> spec = load_hand("allegro")
    >>> path = os.path.join(tempfile.mkdtemp(), "allegro.pt")
    >>> save_adapter(path, LearnedAdapter(spec), {"updates": 0})
    >>> load_adapter(path, spec).hand_name
    'allegro'
"""

from __future__ import annotations

import json
import os
from typing import Any

import torch

from crossgrasp.adaptation.learned import LearnedAdapter
from crossgrasp.hands.spec import HandSpec
from crossgrasp.io import CheckpointError, atomic_torch_save, load_payload

__all__ = ["FORMAT", "load_adapter", "read_checkpoint", "save_adapter"]

FORMAT = "crossgrasp.learned_adapter"
VERSION = 1


def _json(value: Any, what: str) -> str:
    try:
        return json.dumps(value, sort_keys=True, allow_nan=True)
    except (TypeError, ValueError) as e:
        raise TypeError(f"{what} must be JSON-serialisable (str, numbers, bools, None, lists, dicts): {e}") from None


def checkpoint_payload(adapter: LearnedAdapter, meta: dict | None = None, train: dict | None = None) -> dict:
    """The dict `save_adapter` writes (with `train` for a resumable training checkpoint)."""
    if not isinstance(adapter, LearnedAdapter):
        raise TypeError(f"adapter must be a LearnedAdapter, got {type(adapter).__name__}")
    if meta is not None and not isinstance(meta, dict):
        raise TypeError(f"meta must be a dict, got {type(meta).__name__}")
    payload = {
        "format": FORMAT,
        "version": VERSION,
        "config": _json(adapter.config(), "the adapter config"),
        "meta": _json(meta or {}, "meta"),
        "state_dict": {k: v.detach().cpu().clone() for k, v in adapter.state_dict().items()},
    }
    if train is not None:
        payload["train"] = train
    return payload


def save_adapter(path: str | os.PathLike, adapter: LearnedAdapter, meta: dict | None = None) -> None:
    """Write `adapter` (weights, normalisation, architecture, hand identity) and the JSON-able `meta` to `path`,
    atomically (a temporary file, then `os.replace`)."""
    atomic_torch_save(checkpoint_payload(adapter, meta), path)


def read_checkpoint(path: str | os.PathLike) -> dict:
    """Load and sanity-check a checkpoint file into its payload dict (see the module docstring); raises
    `FileNotFoundError` for a missing file and `CheckpointError` for one that is not a readable adapter checkpoint."""
    payload = load_payload(path, FORMAT, "an adapter checkpoint", weights_only=True)
    if payload.get("version") != VERSION:
        raise CheckpointError(
            f"{path} has checkpoint version {payload.get('version')!r}; this crossgrasp reads version {VERSION}"
        )
    for key, kind in (("config", str), ("meta", str), ("state_dict", dict)):
        if not isinstance(payload.get(key), kind):
            raise CheckpointError(f"{path}: field {key!r} missing or not a {kind.__name__}")
    try:
        payload["config"] = json.loads(payload["config"])
        payload["meta"] = json.loads(payload["meta"])
    except json.JSONDecodeError as e:
        raise CheckpointError(f"{path}: config or meta is not valid JSON ({e})") from None
    return payload


def adapter_from_payload(payload: dict, spec: HandSpec, source: str = "checkpoint") -> LearnedAdapter:
    """Build the `LearnedAdapter` a payload describes, for `spec`; refuses another hand or mismatched tensors."""
    cfg = payload["config"]
    found = (cfg.get("hand_name"), cfg.get("dof"), cfg.get("num_fingers"))
    expected = (spec.name, spec.dof, spec.num_fingers)
    if found != expected:
        raise CheckpointError(
            f"{source} is for hand {found[0]!r} (C={found[1]}, K={found[2]}), but it was loaded for hand "
            f"{expected[0]!r} (C={expected[1]}, K={expected[2]}): train or pick the adapter for this hand"
        )
    try:
        adapter = LearnedAdapter(
            spec,
            hidden=cfg["hidden"],
            max_joint=cfg["max_joint"],
            max_keypoint=cfg["max_keypoint"],
            normalize=cfg["normalize"],
            activation=cfg["activation"],
            structure=cfg["structure"],
            head=cfg["head"],
            bound=cfg["bound"],
            context=cfg["context"],
        )
    except (KeyError, TypeError, ValueError) as e:
        raise CheckpointError(f"{source} has an invalid adapter config {cfg}: {e}") from None
    state = payload["state_dict"]
    want = {k: tuple(v.shape) for k, v in adapter.state_dict().items()}
    have = {k: tuple(v.shape) if torch.is_tensor(v) else type(v).__name__ for k, v in state.items()}
    problems = [f"missing {k} {s}" for k, s in want.items() if k not in have]
    problems += [f"unexpected {k}" for k in have if k not in want]
    problems += [f"{k}: expected shape {want[k]}, found {have[k]}" for k in want if k in have and have[k] != want[k]]
    if problems:
        raise CheckpointError(
            f"{source} does not match the architecture its config describes ({cfg['hidden']} hidden, "
            f"input {adapter.input_dim}, output {adapter.dof}): " + "; ".join(problems)
        )
    adapter.load_state_dict(state)
    return adapter


def load_adapter(path: str | os.PathLike, spec: HandSpec) -> LearnedAdapter:
    """Load a `LearnedAdapter` saved by `save_adapter` (or a training checkpoint) for the hand `spec`, in eval mode.

    Raises:
        FileNotFoundError: no file at `path`.
        CheckpointError: (a ValueError) the file is unreadable or not an adapter checkpoint, is for another hand (name,
            DOF or finger count differ), or its tensors do not fit the architecture.
    """
    payload = read_checkpoint(path)
    adapter = adapter_from_payload(payload, spec, source=f"adapter checkpoint {path}")
    adapter.meta = payload["meta"]
    return adapter.eval()

"""Crash-safe writes and checked loads: the one place that writes crossgrasp's files and folders atomically.

A file is written to a temporary file in its own folder (``.tmp-<name>.<random>``), flushed, fsynced, given the mode
of an ordinary file (0644) and moved onto its name with `os.replace`; the folder is then fsynced. A reader therefore
sees the old file, no file, or the complete new file, never a partial one, and a write that fails (an exception, a
kill) leaves the old file as it was and removes its temporary file (a kill leaves at most a hidden ``.tmp-`` file).
A folder is built in a temporary folder beside its target and swapped into place (`atomic_dir`).

`load_payload` reads a torch file whose dict names its ``"format"``, and `CheckpointError` (a `ValueError`) is what
every reader of crossgrasp's saved files (adapter and SAC checkpoints, policy files) raises for a file it cannot use.
torch is imported only by the two functions that need it.

Example:
    >>> import tempfile
    >>> from pathlib import Path
    >>> path = Path(tempfile.mkdtemp()) / "report.json"
    >>> atomic_write_json(path, {"success_rate": float("nan"), "episodes": 3})
    >>> path.read_text()
    '{\\n "success_rate": null,\\n "episodes": 3\\n}'
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

__all__ = [
    "DIR_MODE",
    "FILE_MODE",
    "TMP_PREFIX",
    "CheckpointError",
    "atomic_dir",
    "atomic_torch_save",
    "atomic_write_bytes",
    "atomic_write_json",
    "atomic_write_text",
    "atomic_write_with",
    "fsync_dir",
    "fsync_tree",
    "json_safe",
    "load_payload",
    "old_dir",
    "remove_leftovers",
    "remove_tree",
    "replace_dir",
    "temp_dir_beside",
]

TMP_PREFIX = ".tmp-"
"""Every temporary file or folder starts with it (hidden, and recognisable as a leftover of a killed write)."""

FILE_MODE = 0o644
"""The mode of every written file (`tempfile.mkstemp` makes its file private, 0600; these are ordinary files)."""

DIR_MODE = 0o755
"""The mode of every folder built by `atomic_dir` (`tempfile.mkdtemp` makes it 0700)."""


class CheckpointError(ValueError):
    """A saved file that cannot be used: unreadable, not the kind of file expected, or for another hand / setup."""


# ---------------------------------------------------------------------------------------------------------- fsync


def fsync_dir(path: str | os.PathLike) -> None:
    """fsync a folder, so that a rename inside it survives a crash (a no-op where folders cannot be opened)."""
    with contextlib.suppress(OSError):  # not every filesystem lets a folder be opened for fsync
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def fsync_tree(path: str | os.PathLike) -> None:
    """fsync every file under the folder `path`, then every folder under it and itself (deepest first)."""
    path = Path(path)
    folders = [path]
    for root, dirs, files in os.walk(path):
        for name in files:
            f = Path(root, name)
            if f.is_symlink():
                continue
            with open(f, "rb") as fh:
                os.fsync(fh.fileno())
        folders += [Path(root, d) for d in dirs]
    for folder in reversed(folders):
        fsync_dir(folder)


# ---------------------------------------------------------------------------------------------------------- files


def _temp_file(path: Path, suffix: str = "") -> tuple[int, str]:
    """Create the parent folder and an empty temporary file beside `path`: (open descriptor, its name)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    return tempfile.mkstemp(dir=path.parent, prefix=f"{TMP_PREFIX}{path.name}.", suffix=suffix)


def _commit(tmp: str, path: Path) -> None:
    """Give the finished temporary file an ordinary file's mode, move it onto `path` and fsync the folder."""
    os.chmod(tmp, FILE_MODE)
    os.replace(tmp, path)
    fsync_dir(path.parent)


@contextlib.contextmanager
def _temp_beside(path: Path, suffix: str = "") -> Iterator[str]:
    """A temporary file name beside `path`: the block writes it whole; then it is fsynced and moved onto `path`
    (`_commit`); when the block raises, it is removed and `path` is left as it was."""
    fd, tmp = _temp_file(path, suffix=suffix)
    os.close(fd)
    try:
        yield tmp
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        _commit(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _atomic_stream(path: str | os.PathLike, write: Callable[[IO[bytes]], object]) -> None:
    """Write `path` atomically through `write(binary file object)` (see the module docstring)."""
    with _temp_beside(Path(path)) as tmp, open(tmp, "wb") as f:
        write(f)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write `data` to `path` atomically: temporary file in the same folder, fsync, `os.replace`, fsync the folder.

    A reader sees either the old file, no file, or the complete new file; never a partial one. The parent folder is
    created when missing.
    """
    _atomic_stream(path, lambda f: f.write(data))


def atomic_write_text(path: str | os.PathLike, text: str, encoding: str = "utf-8") -> None:
    """Write `text` to `path` atomically (as `atomic_write_bytes`), encoded with `encoding`."""
    atomic_write_bytes(path, text.encode(encoding))


def json_safe(x: Any) -> Any:
    """`x` with every non-finite float (NaN, +-inf) inside dicts, lists and tuples replaced by None."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [json_safe(v) for v in x]
    return x


def atomic_write_json(path: str | os.PathLike, obj: Any, *, indent: int | None = 1, sort_keys: bool = False) -> None:
    """Write `obj` as strict JSON to `path` atomically; non-finite floats (strict JSON has none) are written as null.

    Args:
        path: the file.
        obj: dicts, lists, tuples, str, numbers, bools and None.
        indent: `json.dumps`'s indent (None: one line).
        sort_keys: sort every dict's keys.

    Raises:
        TypeError: `obj` holds something JSON cannot represent (the file is then not touched).
    """
    text = json.dumps(json_safe(obj), indent=indent, sort_keys=sort_keys, allow_nan=False)
    atomic_write_bytes(path, text.encode())


def atomic_torch_save(obj: Any, path: str | os.PathLike) -> None:
    """`torch.save(obj)` to `path` atomically (as `atomic_write_bytes`): readers never see half a file."""
    import torch

    _atomic_stream(path, lambda f: torch.save(obj, f))


def atomic_write_with(path: str | os.PathLike, write: Callable[[str], object]) -> Path:
    """Write `path` atomically through a writer that takes a file NAME (an image library, matplotlib, ...).

    `write(tmp)` writes the whole file at `tmp`, a temporary name beside `path` with the same suffix (for writers that
    pick the format from it); it is then fsynced and moved onto `path` as in `atomic_write_bytes`.

    Returns:
        `path`, as a `Path`.
    """
    path = Path(path)
    with _temp_beside(path, suffix=path.suffix) as tmp:
        write(tmp)
    return path


# -------------------------------------------------------------------------------------------------------- folders


def temp_dir_beside(path: str | os.PathLike) -> Path:
    """A new empty temporary folder (mode 0755) in the folder of `path` (created when missing), to build `path` in."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=path.parent, prefix=f"{TMP_PREFIX}{path.name}."))
    os.chmod(tmp, DIR_MODE)
    return tmp


def old_dir(path: str | os.PathLike) -> Path:
    """Where `replace_dir` moves the folder it replaces while it swaps (``.<name>.old`` beside it).

    Only an interrupted swap leaves it: the old folder, complete, to rename back onto `path`.
    """
    path = Path(path)
    return path.with_name(f".{path.name}.old")


def replace_dir(tmp: str | os.PathLike, path: str | os.PathLike) -> None:
    """Move the finished folder `tmp` onto `path`, replacing any folder there, then fsync the parent folder.

    A folder cannot replace a non-empty one in one rename: the old one is first renamed to `old_dir(path)`, the new
    one renamed onto `path`, and the old one removed. A kill between the two renames leaves `path` missing and the
    complete old folder at `old_dir(path)`.
    """
    tmp, path = Path(tmp), Path(path)
    old = None
    if path.exists():
        old = old_dir(path)
        shutil.rmtree(old, ignore_errors=True)
        os.replace(path, old)
    os.replace(tmp, path)
    fsync_dir(path.parent)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


@contextlib.contextmanager
def atomic_dir(path: str | os.PathLike) -> Iterator[Path]:
    """Build the folder `path` atomically: yields an empty temporary folder beside it to fill.

    When the block ends normally, everything in the temporary folder is fsynced (`fsync_tree`) and the folder replaces
    `path` (`replace_dir`); when it raises, the temporary folder is removed and `path` is left as it was.

    Example:
        >>> import tempfile
        >>> from pathlib import Path
        >>> target = Path(tempfile.mkdtemp()) / "buffers"
        >>> with atomic_dir(target) as tmp:
        ...     _ = (tmp / "sizes.txt").write_text("env 0 10\\n")
        >>> sorted(p.name for p in target.iterdir())
        ['sizes.txt']
    """
    tmp = temp_dir_beside(path)
    try:
        yield tmp
        fsync_tree(tmp)
        replace_dir(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def remove_leftovers(folder: str | os.PathLike) -> list[Path]:
    """Remove what killed writes left in `folder` (its ``.tmp-`` files and folders); returns what was removed. Only
    for a folder no other process is writing into at the time (a live write's temporary file would go too)."""
    folder = Path(folder)
    gone = sorted(folder.glob(f"{TMP_PREFIX}*")) if folder.is_dir() else []
    for p in gone:
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p, ignore_errors=True)
        else:
            p.unlink(missing_ok=True)
    return gone


def remove_tree(path: str | os.PathLike, aside_name: str | None = None) -> None:
    """Remove a folder, first renaming it aside (to `aside_name` in the same folder, a ``.tmp-`` name by default) so
    that readers never see it half-deleted; a missing folder is not an error."""
    path = Path(path)
    aside = path.with_name(aside_name or f"{TMP_PREFIX}stale-{path.name}-{os.urandom(4).hex()}")
    try:
        os.replace(path, aside)
    except FileNotFoundError:
        return
    shutil.rmtree(aside, ignore_errors=True)


# ---------------------------------------------------------------------------------------------------------- loads


def load_payload(path: str | os.PathLike, fmt: str, what: str, *, weights_only: bool) -> dict:
    """A torch file's dict whose ``"format"`` is `fmt`, loaded on the CPU.

    Args:
        path: the file.
        fmt: the format name the dict must carry under ``"format"`` ("crossgrasp.learned_adapter", ...).
        what: the kind of file with its article ("an adapter checkpoint"), for the messages.
        weights_only: `torch.load`'s: True for files of plain data (tensors, numbers, strings, containers).

    Raises:
        FileNotFoundError: no file at `path`.
        CheckpointError: the file cannot be read (truncated, corrupt, not a torch file, a disallowed global) or is
            another kind of file (no dict, or another format).
    """
    import torch

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no file at {path} (expected {what})")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=weights_only)
    except Exception as e:  # truncated zip, bad pickle, not a torch file at all, disallowed globals, ...
        first = str(e).splitlines()[0] if str(e) else ""
        raise CheckpointError(
            f"{path}: unreadable, not {what} (truncated, corrupt, or not a torch file): {type(e).__name__}: {first}"
        ) from None
    if not isinstance(payload, dict) or payload.get("format") != fmt:
        found = payload.get("format") if isinstance(payload, dict) else type(payload).__name__
        raise CheckpointError(f"{path} is not {what}: expected format {fmt!r}, found {found!r}")
    return payload

"""Where a result came from: the code version recorded beside checkpoints, datasets and reports."""

from __future__ import annotations

import hashlib
import subprocess
from pathlib import Path

__all__ = ["code_version", "file_sha256"]

_ROOT = Path(__file__).resolve().parent.parent


def code_version() -> str:
    """The git commit of the checkout (with "+dirty" when it has uncommitted changes), or "unknown" outside git."""
    try:
        commit = subprocess.run(
            ["git", "-C", str(_ROOT), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(_ROOT), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True, text=True, timeout=5, check=True,
        ).stdout.strip()  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return commit + ("+dirty" if dirty else "")


def file_sha256(path: str | Path) -> str:
    """sha256 (hex) of a file's bytes, read in 1 MiB blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()

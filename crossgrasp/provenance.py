"""Where a result came from: the code version recorded beside checkpoints, datasets and reports."""

from __future__ import annotations

import hashlib
import subprocess
from pathlib import Path

__all__ = ["code_version", "file_sha256"]

_ROOT = Path(__file__).resolve().parent.parent


# What decides what a run computes. Uncommitted edits elsewhere (documentation, the result files a benchmark is
# writing into) do not make a run "+dirty"; checkpoints and datasets are recorded by their own sha256.
CODE_PATHS = ("crossgrasp", "recipes", "tools", "benchmarks/*.py", "pyproject.toml", "Makefile")


def code_version(root: str | Path = _ROOT) -> str:
    """The git commit of the checkout at ``root``, with "+dirty" when the code in it (``CODE_PATHS``: the package,
    recipes, tools, benchmark scripts, pyproject and Makefile) has uncommitted changes; "unknown" outside git."""
    try:
        commit = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no", "--", *CODE_PATHS],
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

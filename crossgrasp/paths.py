"""Paths: where the shipped data lives, and how result files name paths.

The shipped data: the checkpoints (``checkpoints/``) and the synthesised grasps (``data/grasps``).

These are not package data (they are large, and a policy or a grasp store is the output of a run, not code): they
sit in the repository beside the package. A relative path is looked up in the current directory first, then in the
source checkout the package was imported from (an editable install, or running from a clone), so `crossgrasp demo`
finds them from anywhere inside or outside a clone; a non-editable install outside a clone finds them only in the
current directory. Recipes are package data and are found by `crossgrasp.config.recipe_path` instead.

Result files record paths relative to the checkout they were run in (`in_checkout`): the git working tree that holds
the current directory (`checkout_root`; a worktree counts), so that a chunked run resumes from another clone.

Example:
    >>> shipped_path("checkpoints/adapters/shadow.pt").name
    'shadow.pt'
    >>> find_shipped("checkpoints/nothing_here.pt") is None
    True
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = [
    "GRASP_STORE",
    "SHIPPED_ADAPTERS",
    "SHIPPED_CLONE",
    "SHIPPED_POLICY",
    "checkout_root",
    "find_shipped",
    "in_checkout",
    "shipped_path",
    "source_checkout",
]

SHIPPED_POLICY = "checkpoints/policy/student_cpu/policy.pt"  # the distilled student: `crossgrasp demo`, Table 1
SHIPPED_CLONE = "checkpoints/policy/shadow_cpu/policy.pt"  # the old behaviour clone of open-loop demos (Shadow only)
SHIPPED_ADAPTERS = "checkpoints/adapters"  # one `<hand>.pt` per shipped hand (`crossgrasp transfer`)
GRASP_STORE = "data/grasps"  # the synthesised grasps (`crossgrasp synth`), one folder per hand


def source_checkout() -> Path | None:
    """The source checkout the package was imported from (the folder holding ``pyproject.toml`` beside
    ``crossgrasp/``), or None for an installed copy (site-packages has no ``pyproject.toml`` beside the package)."""
    root = Path(__file__).resolve().parent.parent
    return root if (root / "pyproject.toml").is_file() and (root / "crossgrasp").is_dir() else None


def _candidates(relative: str | os.PathLike) -> list[Path]:
    rel = Path(relative)
    if rel.is_absolute():
        return [rel]
    places = [Path.cwd() / rel]
    root = source_checkout()
    if root is not None and root.resolve() != Path.cwd().resolve():
        places.append(root / rel)
    return places


def find_shipped(relative: str | os.PathLike) -> Path | None:
    """`relative` (e.g. ``checkpoints/adapters/shadow.pt``) in the current directory or the source checkout; None
    when it is in neither. An absolute path is returned as it is when it exists."""
    return next((p for p in _candidates(relative) if p.exists()), None)


def shipped_path(relative: str | os.PathLike) -> Path:
    """Like `find_shipped`, but a missing file is an error.

    Raises:
        FileNotFoundError: the message names every place looked in.
    """
    found = find_shipped(relative)
    if found is None:
        looked = " or ".join(str(p) for p in _candidates(relative))
        raise FileNotFoundError(
            f"shipped file {relative} not found (looked in {looked}); run from a clone of the crossgrasp repository"
        )
    return found


def checkout_root(start: str | Path | None = None) -> Path:
    """The root of the git checkout holding `start` (default: the current directory), or `start` outside git.

    Args:
        start: a directory inside the checkout; None for the current directory.

    Returns:
        The resolved (absolute) root directory.
    """
    here = Path.cwd() if start is None else Path(start)
    here = here.resolve()
    for folder in (here, *here.parents):
        if (folder / ".git").exists():
            return folder
    return here


def in_checkout(path: str | Path, root: str | Path | None = None) -> str:
    """`path` as a result file records it: relative to `root` when inside it, else absolute.

    Args:
        path: any path; a relative one is taken relative to the current directory.
        root: the checkout (default: `checkout_root()`).

    Returns:
        The path relative to `root` (POSIX separators) when it lies inside, else the resolved absolute path.
    """
    root = checkout_root() if root is None else Path(root).resolve()
    path = Path(path).resolve()
    return path.relative_to(root).as_posix() if path.is_relative_to(root) else str(path)

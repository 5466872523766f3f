"""Paths as evaluation results record them: relative to the checkout they were run in.

A result file that names `checkpoints/policy/shadow_cpu/policy.pt` rather than an absolute path still means the same
file in another clone of the repository, so a chunked run can be resumed (and its provenance read) from there. The
checkout is the git working tree that holds the current directory (a worktree counts: its `.git` is a file), or the
current directory itself outside git: the place a user runs the evaluation from, not the place the package happens to
be installed from.

Example:
    >>> root = checkout_root()
    >>> in_checkout(root / "checkpoints" / "policy.pt", root=root)
    'checkpoints/policy.pt'
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["checkout_root", "in_checkout"]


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

"""Execute the notebooks and store them with their outputs and figures (the committed copies carry them).

Each notebook runs top to bottom in a fresh Jupyter kernel (nbclient, the ``notebook`` extra that ``make`` installs)
whose working directory is a new empty folder: the notebooks find the shipped files through `crossgrasp.paths`, not
the current directory, so this proves they run from anywhere. A notebook whose cell fails is left unchanged and the
script exits 1 naming the cell; a finished one is written atomically.

Usage (from any directory): ``python tools/run_notebooks.py [NOTEBOOK ...]`` (default: every notebooks/*.ipynb), or
``make notebooks``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import nbformat
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError

from crossgrasp.io import atomic_write_text

NOTEBOOKS = Path(__file__).resolve().parent.parent / "notebooks"


def run_notebook(path: Path, *, timeout: int = 900) -> float:
    """Execute `path` in place (outputs stored); returns the seconds it took. Raises CellExecutionError."""
    nb = nbformat.read(path, as_version=4)
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="crossgrasp-nb-") as cwd:
        NotebookClient(nb, timeout=timeout, kernel_name="python3", resources={"metadata": {"path": cwd}}).execute()
    atomic_write_text(path, nbformat.writes(nb) + "\n")
    return time.perf_counter() - start


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("notebooks", nargs="*", type=Path, help="notebooks to run (default: notebooks/*.ipynb)")
    parser.add_argument("--timeout", type=int, default=900, help="seconds allowed per cell")
    args = parser.parse_args(argv)
    paths = args.notebooks or sorted(NOTEBOOKS.glob("*.ipynb"))
    for path in paths:
        if not path.is_file():
            print(f"error: {path} is not a notebook file", file=sys.stderr)
            return 2
        try:
            seconds = run_notebook(path, timeout=args.timeout)
        except CellExecutionError as exc:
            print(f"error: {path} failed (left unchanged):\n{exc}", file=sys.stderr)
            return 1
        print(f"{path}: ran in {seconds:.0f} s, outputs stored")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Native libraries imported and connected without their banners.

PyBullet's C code writes a build banner when the module is imported and ``argv[0]=`` on every connection straight to
the process's file descriptors (under Python's `sys.stdout` / `sys.stderr`); Open3D prints "Jupyter environment
detected ..." and WebRTC lines when imported in a notebook. `quiet_native_output` points descriptors 1 and 2 at
/dev/null for the duration of a block (flushing C's buffers on the way in and out) and sends Python's own writes there
too; Python exceptions raised inside still propagate (they are printed later, after the descriptors are restored).
Pure standard library: the geometry and object layers use it without importing a simulator.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator

__all__ = ["quiet_native_output"]


def _flush_c_stdio() -> None:
    """Flush C's stdio buffers (what native code printed but has not written yet)."""
    with contextlib.suppress(OSError, AttributeError):  # no C library to ask: nothing to flush
        ctypes.CDLL(None).fflush(None)


@contextlib.contextmanager
def quiet_native_output() -> Iterator[None]:
    """Silence what native code writes to file descriptors 1 and 2 inside the block, and Python's own writes to
    `sys.stdout` / `sys.stderr` (which in a notebook kernel are not those descriptors)."""
    sys.stdout.flush()
    sys.stderr.flush()
    _flush_c_stdio()
    saved = [os.dup(1), os.dup(2)]
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        with open(os.devnull, "w") as sink, contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
            yield
    finally:
        _flush_c_stdio()  # buffered native output goes to /dev/null too
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (devnull, *saved):
            os.close(fd)

"""PyBullet, imported and connected without its native banner lines.

PyBullet's C code writes a build banner when the module is imported and ``argv[0]=`` on every connection straight to
the process's file descriptors (under Python's `sys.stdout` / `sys.stderr`), so every command and every env process
printed them. `quiet_native_output` points descriptors 1 and 2 at /dev/null for the duration of a block (flushing
C's buffers on the way in and out); Python exceptions raised inside still propagate (they are printed later, after
the descriptors are restored).

Example:
    >>> client = connect_direct()
    >>> bool(client.isConnected())
    True
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator

__all__ = ["BulletClient", "connect_direct", "pybullet", "quiet_native_output"]


def _flush_c_stdio() -> None:
    """Flush C's stdio buffers (what native code printed but has not written yet)."""
    with contextlib.suppress(OSError, AttributeError):  # no C library to ask: nothing to flush
        ctypes.CDLL(None).fflush(None)


@contextlib.contextmanager
def quiet_native_output() -> Iterator[None]:
    """Silence what native code writes to file descriptors 1 and 2 inside the block (Python's own writes too)."""
    sys.stdout.flush()
    sys.stderr.flush()
    _flush_c_stdio()
    saved = [os.dup(1), os.dup(2)]
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        yield
    finally:
        _flush_c_stdio()  # buffered native output goes to /dev/null too
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (devnull, *saved):
            os.close(fd)


with quiet_native_output():
    import pybullet
    from pybullet_utils.bullet_client import BulletClient


def connect_direct() -> BulletClient:
    """A new DIRECT (headless) BulletClient, connected quietly."""
    with quiet_native_output():
        return BulletClient(connection_mode=pybullet.DIRECT)

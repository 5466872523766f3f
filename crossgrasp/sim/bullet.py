"""PyBullet, imported and connected without its native banner lines.

PyBullet's C code writes a build banner when the module is imported and ``argv[0]=`` on every connection straight to
the process's file descriptors (under Python's `sys.stdout` / `sys.stderr`), so every command and every env process
printed them. `crossgrasp.quiet.quiet_native_output` silences them for the duration of the import and of each connect.

Example:
    >>> client = connect_direct()
    >>> bool(client.isConnected())
    True
"""

from __future__ import annotations

from crossgrasp.quiet import quiet_native_output

__all__ = ["BulletClient", "connect_direct", "pybullet", "quiet_native_output"]


with quiet_native_output():
    import pybullet
    from pybullet_utils.bullet_client import BulletClient


def connect_direct() -> BulletClient:
    """A new DIRECT (headless) BulletClient, connected quietly."""
    with quiet_native_output():
        return BulletClient(connection_mode=pybullet.DIRECT)

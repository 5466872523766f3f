"""A content-keyed, crash-safe on-disk cache for processed object data (surface points, convex parts, URDFs).

Every entry is named by a key: the sha256 of the mesh's vertex and face bytes, the processing parameters (as sorted
JSON) and `CACHE_VERSION`. A changed mesh, a changed parameter or a new cache format therefore never reads a stale
entry; it simply misses. Every write is atomic (`crossgrasp.io`): a file is written to a temporary file in the same
directory, flushed, fsynced and moved into place with `os.replace`; a multi-file entry (a folder) is built in a
temporary folder and renamed into place, with a `manifest.json` that records the size and sha256 of each file. A reader that finds a
truncated or otherwise corrupt entry logs a warning, removes it and rebuilds it. Processes that miss the same entry
at once build it once: the first holds an advisory lock (`flock` on `<root>/objects/.locks/<kind>/<entry>.lock`) while it
builds, the others wait on it and then read its entry.

The cache root is ``$CROSSGRASP_CACHE`` (default ``~/.cache/crossgrasp``); object data lives under ``<root>/objects``.

Example:
    >>> import numpy as np
    >>> key = content_key("demo", {"n": 3}, mesh_bytes=b"abc")
    >>> len(key)
    64
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import logging
import os
import shutil
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

try:
    import fcntl
except ImportError:  # not POSIX: entries are still atomic, only a concurrent miss builds twice
    fcntl = None

from crossgrasp.io import atomic_write_bytes, fsync_dir, fsync_tree, remove_tree, temp_dir_beside
from crossgrasp.provenance import file_sha256

__all__ = [
    "CACHE_VERSION",
    "CorruptCacheEntry",
    "cache_root",
    "content_key",
    "load_or_build_dir",
    "load_or_build_npz",
    "mesh_digest",
]

log = logging.getLogger(__name__)

CACHE_VERSION = 1
"""Bumped whenever the layout or meaning of a cache entry changes: old entries are then never read."""

_MANIFEST = "manifest.json"


class CorruptCacheEntry(Exception):
    """Raised by a cache reader when an entry exists but cannot be used (truncated, wrong shape, bad manifest)."""


def cache_root() -> Path:
    """The object cache folder: ``$CROSSGRASP_CACHE/objects`` (default ``~/.cache/crossgrasp/objects``)."""
    base = os.environ.get("CROSSGRASP_CACHE") or "~/.cache/crossgrasp"
    return Path(base).expanduser() / "objects"


def mesh_digest(vertices: np.ndarray, faces: np.ndarray) -> str:
    """sha256 (hex) of a mesh's content: float64 little-endian vertices (V, 3) then int64 faces (F, 3)."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(vertices, dtype="<f8").tobytes())
    h.update(b"|faces|")
    h.update(np.ascontiguousarray(faces, dtype="<i8").tobytes())
    return h.hexdigest()


def content_key(
    kind: str, params: Mapping[str, Any], *, mesh_digest: str | None = None, mesh_bytes: bytes = b""
) -> str:
    """The cache key (sha256 hex) of one product of one mesh.

    Args:
        kind: what is cached ("points", "parts", "urdf", ...).
        params: every processing parameter that changes the product; JSON-serialisable.
        mesh_digest: the mesh's `mesh_digest`, or
        mesh_bytes: raw bytes standing for the content (when there is no mesh).
    """
    h = hashlib.sha256()
    h.update(f"crossgrasp-objects-cache-v{CACHE_VERSION}|{kind}|".encode())
    h.update(json.dumps(dict(params), sort_keys=True, default=str).encode())
    h.update(b"|")
    h.update((mesh_digest or "").encode())
    h.update(mesh_bytes)
    return h.hexdigest()


@contextlib.contextmanager
def _build_lock(path: Path):
    """Hold an exclusive lock for building the entry at `path` (its lock file is kept: removing it would let a third
    process lock a new file while a second still waits on the old one). Released when the builder exits, even
    when it dies."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if fcntl is None:
        yield
        return
    lock = path.parent.parent / ".locks" / path.parent.name / f"{path.name}.lock"
    lock.parent.mkdir(parents=True, exist_ok=True)
    with open(lock, "a+b") as fh:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh.fileno(), fcntl.LOCK_UN)


def _entry_name(label: str, key: str) -> str:
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in label)[:80]
    return f"{safe}-{key[:24]}"


def load_or_build_npz(
    kind: str,
    label: str,
    key: str,
    build: Callable[[], dict[str, np.ndarray]],
    check: Callable[[dict[str, np.ndarray]], None] | None = None,
) -> dict[str, np.ndarray]:
    """Read the npz entry `key`, or build, write (atomically) and return it.

    Args:
        kind: the sub-folder (e.g. "points").
        label: a human-readable prefix for the file name (the object name); not part of the identity.
        key: the `content_key` of the entry.
        build: makes the arrays when the entry is missing or corrupt.
        check: validates loaded arrays; raises `CorruptCacheEntry` (or any exception) when they are unusable.

    Returns:
        dict of arrays, name -> array.
    """
    path = cache_root() / kind / (_entry_name(label, key) + ".npz")
    arrays = _read_npz(path, check)
    if arrays is not None:
        return arrays
    with _build_lock(path):
        arrays = _read_npz(path, check)  # built by another process while this one waited
        if arrays is not None:
            return arrays
        arrays = build()
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        atomic_write_bytes(path, buf.getvalue())
    log.debug("cache write %s", path)
    return arrays


def _read_npz(path: Path, check) -> dict[str, np.ndarray] | None:
    """The arrays of a sound npz entry, or None when it is missing or corrupt (a corrupt one is removed)."""
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        if check is not None:
            check(arrays)
        log.debug("cache hit %s", path)
        return arrays
    except Exception as err:
        log.warning("corrupt cache entry %s (%s: %s); rebuilding it", path, type(err).__name__, err)
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
        return None


def _verify_dir(path: Path) -> dict[str, Any]:
    try:
        manifest = json.loads((path / _MANIFEST).read_text())
    except (OSError, ValueError) as err:
        raise CorruptCacheEntry(f"unreadable manifest: {err}") from err
    files = manifest.get("files")
    if not isinstance(files, dict) or not files:
        raise CorruptCacheEntry("manifest lists no files")
    for name, info in files.items():
        f = path / name
        if not f.is_file():
            raise CorruptCacheEntry(f"missing file {name}")
        if f.stat().st_size != info["size"] or file_sha256(f) != info["sha256"]:
            raise CorruptCacheEntry(f"file {name} does not match its manifest (truncated or modified)")
    return manifest


def load_or_build_dir(
    kind: str,
    label: str,
    key: str,
    build: Callable[[Path], dict[str, Any]],
) -> tuple[Path, dict[str, Any]]:
    """Return the folder entry `key`, building it atomically when missing or corrupt.

    Args:
        kind: the sub-folder (e.g. "parts").
        label: a human-readable prefix for the folder name (the object name).
        key: the entry's `content_key`.
        build: called with an empty temporary folder; writes the entry's files there and returns JSON-serialisable
            metadata, which is stored in the manifest (under "meta").

    Returns:
        (the entry's folder, the metadata `build` returned).
    """
    parent = cache_root() / kind
    path = parent / _entry_name(label, key)
    meta = _read_dir(path)
    if meta is not None:
        return path, meta
    with _build_lock(path):
        meta = _read_dir(path)  # built by another process while this one waited
        if meta is not None:
            return path, meta
        return _build_dir(path, key, build)


def _read_dir(path: Path) -> dict[str, Any] | None:
    """The metadata of a sound folder entry, or None when it is missing or corrupt (a corrupt one is removed)."""
    if not path.is_dir():
        return None
    try:
        manifest = _verify_dir(path)
    except CorruptCacheEntry as err:
        log.warning("corrupt cache entry %s (%s); rebuilding it", path, err)
        remove_tree(path)
        return None
    log.debug("cache hit %s", path)
    return manifest.get("meta", {})


def _build_dir(path: Path, key: str, build: Callable[[Path], dict[str, Any]]) -> tuple[Path, dict[str, Any]]:
    """Build the folder entry in a temporary folder and rename it into place (the caller holds its build lock).

    Unlike `crossgrasp.io.atomic_dir`, a sound entry that another process renamed into place first is kept (the two
    are the same content), and only a corrupt one is replaced."""
    parent = path.parent
    tmp = temp_dir_beside(path)
    try:
        meta = build(tmp)
        files = {f.name: {"size": f.stat().st_size, "sha256": file_sha256(f)} for f in sorted(tmp.iterdir())}
        manifest = {"version": CACHE_VERSION, "key": key, "files": files, "meta": meta}
        (tmp / _MANIFEST).write_bytes(json.dumps(manifest, indent=1, sort_keys=True).encode())
        fsync_tree(tmp)
        try:
            os.replace(tmp, path)
        except OSError:
            # Another process finished the same entry first: keep theirs if it is sound.
            try:
                manifest = _verify_dir(path)
                shutil.rmtree(tmp, ignore_errors=True)
                return path, manifest.get("meta", {})
            except CorruptCacheEntry:
                remove_tree(path)
                os.replace(tmp, path)
        fsync_dir(parent)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    log.debug("cache write %s", path)
    return path, meta

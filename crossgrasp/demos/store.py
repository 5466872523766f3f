"""The grasp store: validated grasps per hand and object, with their provenance, written atomically.

Layout: ``ROOT/<hand>/<object>.npz``, one file per finished object (also when none of its candidates was kept, so a
restarted run does not redo it). Each file holds

- ``hand_pose`` (N, 4, 4): the hand frame pose *in the object's frame* (the settled object's mesh frame), so a grasp
  replays wherever the object rests;
- ``q`` (N, C): the grasp's joint angles (before the lift test closes the hand), ``q_closed`` (N, C) after it;
- ``q1`` (N,), ``rise`` (N,): generalized Q1 of the closed hand and how far the lift raised the object (m);
- ``meta``: a JSON string with the hand, object, object content hash, the object's rest pose in the synthesis world,
  proposed / validated / kept counts, seconds, the recipe (settings), seed and code version.

Every file is written to a temporary name, fsynced and moved into place, so a run killed at any moment leaves only
complete files; an unreadable file (from elsewhere) is reported by `load` with its path and moved aside by `scan`
when `repair=True`, so that the object is redone.

Example:
    >>> import tempfile, numpy as np
    >>> store = GraspStore(tempfile.mkdtemp(), "allegro")
    >>> _ = store.save("cube", ObjectGrasps(np.tile(np.eye(4), (2, 1, 1)), np.zeros((2, 16)), np.zeros((2, 16)),
    ...                np.array([0.1, 0.2]), np.array([0.5, 0.5]), {"object": "cube"}))
    >>> store.done(), len(store.load("cube"))
    (['cube'], 2)
"""

from __future__ import annotations

import dataclasses
import io
import json
import logging
import os
import re
from pathlib import Path

import numpy as np

from crossgrasp.io import atomic_write_bytes

__all__ = ["GraspStore", "GraspStoreError", "ObjectGrasps"]

log = logging.getLogger(__name__)

_NAME = re.compile(r"^[A-Za-z0-9_.-]+$")


class GraspStoreError(ValueError):
    """A store file that cannot be read or does not hold what a grasp file must."""


@dataclasses.dataclass
class ObjectGrasps:
    """The kept grasps of one hand on one object (see the module docstring for the fields)."""

    hand_pose: np.ndarray
    q: np.ndarray
    q_closed: np.ndarray
    q1: np.ndarray
    rise: np.ndarray
    meta: dict

    def __len__(self) -> int:
        return len(self.q)

    @property
    def robustness(self) -> np.ndarray | None:
        """(N,) the share of perturbed lift tests each grasp passed (`crossgrasp.demos.robustness`), or None when
        the file has not been scored."""
        entry = self.meta.get("robustness")
        if not entry or len(entry.get("pass", [])) != len(self):
            return None
        return np.asarray(entry["pass"], dtype=np.float64)

    def __post_init__(self) -> None:
        self.q = np.asarray(self.q, dtype=np.float64)
        if self.q.ndim != 2:
            raise GraspStoreError(f"grasp joints must be (N, C), got shape {self.q.shape}")
        n = len(self.q)
        try:
            self.hand_pose = np.asarray(self.hand_pose, dtype=np.float64).reshape(n, 4, 4)
            self.q_closed = np.asarray(self.q_closed, dtype=np.float64).reshape(self.q.shape)
            self.q1 = np.asarray(self.q1, dtype=np.float64).reshape(n)
            self.rise = np.asarray(self.rise, dtype=np.float64).reshape(n)
        except ValueError as exc:
            raise GraspStoreError(f"grasp arrays disagree with {n} grasps of {self.q.shape[1]} joints: {exc}") from exc


class GraspStore:
    """Grasps of one hand, one file per object, under `root/<hand>/`.

    Args:
        root: the store's folder (created when missing).
        hand: the hand's name.
    """

    def __init__(self, root: str | os.PathLike, hand: str) -> None:
        if not _NAME.match(hand):
            raise ValueError(f"hand name {hand!r} is not a plain name (letters, digits, _ . -)")
        self.root = Path(root)
        self.hand = hand
        self.folder = self.root / hand

    def path(self, obj: str) -> Path:
        """The file of one object."""
        if not _NAME.match(obj):
            raise ValueError(f"object name {obj!r} is not a plain name (letters, digits, _ . -)")
        return self.folder / f"{obj}.npz"

    def save(self, obj: str, grasps: ObjectGrasps) -> Path:
        """Write one object's grasps atomically (replacing an older file)."""
        buf = io.BytesIO()
        np.savez(
            buf,
            hand_pose=grasps.hand_pose,
            q=grasps.q,
            q_closed=grasps.q_closed,
            q1=grasps.q1,
            rise=grasps.rise,
            meta=np.array(json.dumps(grasps.meta, sort_keys=True)),
        )
        path = self.path(obj)
        atomic_write_bytes(path, buf.getvalue())
        return path

    def load(self, obj: str) -> ObjectGrasps:
        """Read one object's grasps; a missing or unreadable file raises `GraspStoreError` naming it."""
        path = self.path(obj)
        if not path.exists():
            raise GraspStoreError(
                f"no grasps of {self.hand} on {obj!r} in {self.folder} (objects done: {len(self.done())})"
            )
        try:
            with np.load(path, allow_pickle=False) as z:
                missing = {"hand_pose", "q", "q_closed", "q1", "rise", "meta"} - set(z.files)
                if missing:
                    raise GraspStoreError(f"{path}: not a grasp file, it lacks {sorted(missing)}")
                out = ObjectGrasps(
                    z["hand_pose"], z["q"], z["q_closed"], z["q1"], z["rise"], json.loads(str(z["meta"]))
                )
        except GraspStoreError:
            raise
        except Exception as exc:
            raise GraspStoreError(
                f"{path}: unreadable grasp file ({type(exc).__name__}: {exc}); delete it to redo the object"
            ) from exc
        return out

    def done(self) -> list[str]:
        """Names of the objects that have a file (finished), sorted."""
        if not self.folder.exists():
            return []
        return sorted(p.stem for p in self.folder.glob("*.npz"))

    def scan(self, *, repair: bool = False) -> dict[str, ObjectGrasps]:
        """Load every object's grasps; with `repair` (a writer resuming: no other process may write here meanwhile),
        unreadable files are moved aside (``.corrupt``) and skipped, and the temporary files of writes a kill cut
        short are removed."""
        if repair:
            from crossgrasp.io import remove_leftovers

            for p in remove_leftovers(self.folder):
                log.warning("removed %s, left by a write that was killed", p)
        out = {}
        for obj in self.done():
            try:
                out[obj] = self.load(obj)
            except GraspStoreError as exc:
                if not repair:
                    raise
                aside = self.path(obj).with_suffix(".npz.corrupt")
                os.replace(self.path(obj), aside)
                log.warning("%s; moved aside to %s, the object will be redone", exc, aside)
        return out

    def summary(self) -> dict:
        """Counts over the store: objects, grasps, grasps per object, Q1 quantiles, proposed / validated / kept."""
        grasps = self.scan()
        per = np.array([len(g) for g in grasps.values()], dtype=np.int64)
        q1 = np.concatenate([g.q1 for g in grasps.values()]) if grasps else np.zeros(0)
        meta = [g.meta for g in grasps.values()]
        total = {k: int(sum(m.get(k, 0) for m in meta)) for k in ("proposed", "validated", "kept")}
        seconds = float(sum(m.get("seconds", 0.0) for m in meta))
        return {
            "hand": self.hand,
            "objects": len(grasps),
            "grasps": int(per.sum()),
            "objects_with_10": int((per >= 10).sum()),
            "grasps_per_object": {
                "min": int(per.min()) if len(per) else 0,
                "median": float(np.median(per)) if len(per) else 0.0,
                "max": int(per.max()) if len(per) else 0,
            },
            "q1": {f"p{p}": float(np.percentile(q1, p)) if len(q1) else 0.0 for p in (5, 25, 50, 75, 95)},
            **total,
            "kept_per_proposed": total["kept"] / max(total["proposed"], 1),
            "kept_per_validated": total["kept"] / max(total["validated"], 1),
            "seconds": seconds,
        }

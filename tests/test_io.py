"""Tests of crossgrasp.io: atomic file and folder writes, and checked torch payload loads."""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path

import pytest
import torch

from crossgrasp import io as cio
from crossgrasp.io import (
    TMP_PREFIX,
    CheckpointError,
    atomic_dir,
    atomic_torch_save,
    atomic_write_bytes,
    atomic_write_json,
    atomic_write_text,
    atomic_write_with,
    load_payload,
    old_dir,
    remove_tree,
)


class Boom(Exception):
    pass


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.rglob("*") if p.name.startswith("."))


# --------------------------------------------------------------------------------------------------- round trips


def test_round_trips(tmp_path):
    atomic_write_bytes(tmp_path / "new" / "deeper" / "a.bin", b"\x00\x01")  # parents are created
    assert (tmp_path / "new" / "deeper" / "a.bin").read_bytes() == b"\x00\x01"
    atomic_write_text(tmp_path / "b.txt", "grüße\n")
    assert (tmp_path / "b.txt").read_text(encoding="utf-8") == "grüße\n"
    obj = {"a": [1, 2.5, None, True], "b": {"c": "d"}, "t": (1, 2)}
    atomic_write_json(tmp_path / "c.json", obj)
    assert json.loads((tmp_path / "c.json").read_text()) == {**obj, "t": [1, 2]}
    assert (tmp_path / "c.json").read_text() == json.dumps(obj, indent=1)  # indent 1 by default
    atomic_write_json(tmp_path / "d.json", {"b": 1, "a": 2}, indent=None, sort_keys=True)
    assert (tmp_path / "d.json").read_text() == '{"a": 2, "b": 1}'
    state = {"format": "demo-1", "w": torch.arange(6.0).reshape(2, 3), "n": 3}
    atomic_torch_save(state, tmp_path / "e.pt")
    back = load_payload(tmp_path / "e.pt", "demo-1", "a demo file", weights_only=True)
    assert back["n"] == 3 and torch.equal(back["w"], state["w"])
    out = atomic_write_with(tmp_path / "f.png", lambda tmp: Path(tmp).write_bytes(b"png:" + tmp[-4:].encode()))
    assert out == tmp_path / "f.png" and out.read_bytes() == b"png:.png"  # the temporary name keeps the suffix
    for name in ("b.txt", "c.json", "e.pt", "f.png"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == 0o644  # ordinary files, not mkstemp's 0600
    assert _leftovers(tmp_path) == []


def test_json_is_strict_with_nan_as_null(tmp_path):
    path = tmp_path / "r.json"
    atomic_write_json(path, {"rate": float("nan"), "x": [float("inf"), -float("inf"), 1.0], "t": (float("nan"),)})
    text = path.read_text()
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text) == {"rate": None, "x": [None, None, 1.0], "t": [None]}
    with pytest.raises(TypeError):  # not JSON: the file is left as it was
        atomic_write_json(path, {"p": Path("x")})
    assert json.loads(path.read_text())["rate"] is None and _leftovers(tmp_path) == []


# ------------------------------------------------------------------------------------------ interrupted writes


@pytest.mark.parametrize("where", ["write", "replace"])
def test_interrupted_file_write_keeps_the_old_file(tmp_path, monkeypatch, where):
    path = tmp_path / "f.json"
    atomic_write_json(path, {"v": "old"})
    if where == "replace":  # everything written and fsynced, the rename fails
        monkeypatch.setattr(cio.os, "replace", lambda *a: (_ for _ in ()).throw(Boom()))
        with pytest.raises(Boom):
            atomic_write_json(path, {"v": "new"})
    else:  # the writer dies half-way through
        with pytest.raises(Boom):
            atomic_torch_save(_Unpicklable(), path)
    assert json.loads(path.read_text()) == {"v": "old"}
    assert _leftovers(tmp_path) == []


class _Unpicklable:
    def __reduce__(self):
        raise Boom


def test_interrupted_write_with_a_file_name_writer(tmp_path):
    path = tmp_path / "pic.gif"
    path.write_bytes(b"old")

    def half(tmp: str) -> None:
        Path(tmp).write_bytes(b"ne")
        raise Boom

    with pytest.raises(Boom):
        atomic_write_with(path, half)
    assert path.read_bytes() == b"old" and _leftovers(tmp_path) == []


def test_temporary_files_live_beside_the_target(tmp_path, monkeypatch):
    seen = []
    real = os.replace

    def spy(src, dst):
        seen.append((Path(src), Path(dst)))
        real(src, dst)

    monkeypatch.setattr(cio.os, "replace", spy)
    atomic_write_bytes(tmp_path / "sub" / "x.bin", b"1")
    ((src, dst),) = seen
    assert src.parent == dst.parent == tmp_path / "sub" and src.name.startswith(f"{TMP_PREFIX}x.bin.")


# ------------------------------------------------------------------------------------------------------- folders


def test_atomic_dir_replaces_and_keeps_the_old_folder_on_failure(tmp_path):
    target = tmp_path / "buffers"
    with atomic_dir(target) as tmp:
        assert tmp.parent == tmp_path and tmp.name.startswith(TMP_PREFIX) and not list(tmp.iterdir())
        (tmp / "a.txt").write_text("one")
        (tmp / "sub").mkdir()
        (tmp / "sub" / "b.txt").write_text("two")
    assert (target / "a.txt").read_text() == "one" and (target / "sub" / "b.txt").read_text() == "two"
    with pytest.raises(Boom), atomic_dir(target) as tmp:
        (tmp / "a.txt").write_text("half")
        raise Boom
    assert (target / "a.txt").read_text() == "one" and _leftovers(tmp_path) == []
    with atomic_dir(target) as tmp:  # a second complete build replaces the first wholly
        (tmp / "c.txt").write_text("three")
    assert sorted(p.name for p in target.iterdir()) == ["c.txt"] and _leftovers(tmp_path) == []
    assert not old_dir(target).exists()


def test_atomic_dir_interrupted_between_the_renames_leaves_the_old_folder_aside(tmp_path, monkeypatch):
    target = tmp_path / "buffers"
    with atomic_dir(target) as tmp:
        (tmp / "a.txt").write_text("one")
    real, calls = os.replace, []

    def second_fails(src, dst):
        calls.append(dst)
        if len(calls) == 2:
            raise Boom
        real(src, dst)

    monkeypatch.setattr(cio.os, "replace", second_fails)
    with pytest.raises(Boom), atomic_dir(target) as tmp:
        (tmp / "a.txt").write_text("two")
    assert (old_dir(target) / "a.txt").read_text() == "one"  # complete, where `old_dir` says
    assert [p.name for p in tmp_path.iterdir()] == [old_dir(target).name]  # the new build is gone


def test_remove_tree(tmp_path):
    folder = tmp_path / "entry"
    (folder / "x").mkdir(parents=True)
    (folder / "x" / "f").write_text("1")
    remove_tree(folder)
    assert not folder.exists() and list(tmp_path.iterdir()) == []
    remove_tree(folder)  # missing: not an error


# --------------------------------------------------------------------------------------------------------- loads


def test_load_payload_refuses_corrupt_and_foreign_files(tmp_path):
    good = tmp_path / "good.pt"
    atomic_torch_save({"format": "crossgrasp-demo-1", "w": torch.zeros(1000)}, good)
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a torch file")
    for path in (truncated, garbage):
        with pytest.raises(CheckpointError, match=rf"{path.name}: unreadable, not a demo file \(truncated, corrupt"):
            load_payload(path, "crossgrasp-demo-1", "a demo file", weights_only=True)
    with pytest.raises(CheckpointError, match=r"is not a policy file: expected format 'crossgrasp-policy-1', found "):
        load_payload(good, "crossgrasp-policy-1", "a policy file", weights_only=True)
    plain = tmp_path / "plain.pt"
    torch.save([1, 2], plain)
    with pytest.raises(CheckpointError, match=r"expected format 'crossgrasp-demo-1', found 'list'"):
        load_payload(plain, "crossgrasp-demo-1", "a demo file", weights_only=True)
    with pytest.raises(FileNotFoundError, match=r"missing\.pt \(expected a demo file\)"):
        load_payload(tmp_path / "missing.pt", "crossgrasp-demo-1", "a demo file", weights_only=True)
    assert issubclass(CheckpointError, ValueError)

"""code_version: the commit a result was computed with, and whether the code in the checkout differed from it."""

import subprocess

import pytest

from crossgrasp.provenance import code_version, file_sha256


def _git(root, *args):
    subprocess.run(["git", "-C", str(root), *args], check=True, capture_output=True)


@pytest.fixture
def checkout(tmp_path):
    (tmp_path / "crossgrasp").mkdir()
    (tmp_path / "benchmarks" / "results").mkdir(parents=True)
    for rel in ("crossgrasp/step.py", "benchmarks/eval.py", "benchmarks/results/table.json", "README.md"):
        (tmp_path / rel).write_text("0\n")
    _git(tmp_path, "init", "-q")
    _git(tmp_path, "add", ".")
    _git(tmp_path, "-c", "user.name=t", "-c", "user.email=t@t.invalid", "commit", "-qm", "c")
    return tmp_path


def test_a_clean_checkout_gives_its_commit(checkout):
    head = subprocess.run(["git", "-C", str(checkout), "rev-parse", "HEAD"], capture_output=True, text=True).stdout
    assert code_version(checkout) == head.strip()


def test_edits_to_docs_and_result_files_are_not_dirty_code(checkout):
    # A benchmark that writes its results into a tracked file must not mark its own later chunks "+dirty".
    (checkout / "benchmarks/results/table.json").write_text("1\n")
    (checkout / "README.md").write_text("1\n")
    assert not code_version(checkout).endswith("+dirty")


@pytest.mark.parametrize("rel", ["crossgrasp/step.py", "benchmarks/eval.py"])
def test_edits_to_code_are_dirty(checkout, rel):
    (checkout / rel).write_text("1\n")
    assert code_version(checkout).endswith("+dirty")


def test_outside_git_is_unknown(tmp_path):
    assert code_version(tmp_path) == "unknown"


def test_file_sha256_is_the_hash_of_the_bytes(tmp_path):
    p = tmp_path / "f.bin"
    p.write_bytes(b"abc")
    assert file_sha256(p) == "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"

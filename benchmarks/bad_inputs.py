"""Bad inputs, tried as a user would: what each one gets (a clear error, a raw traceback, or silent acceptance).

Every case is a command line of the `crossgrasp` CLI (run in its own process with ``--debug``, so that an error's
traceback shows where it was raised) or a call of the library (run here). An outcome is

- ``clear``: refused by crossgrasp's own code (the error is raised in the ``crossgrasp`` package, or argparse
  refuses the command line), the message naming the input;
- ``raw``: an exception from deeper code (numpy, torch, PyBullet, the standard library) reached the user;
- ``accepted``: exit status 0 / no exception: the bad input went through silently;
- ``hung``: the command did not finish within the time allowed.

Run: ``python benchmarks/bad_inputs.py [--only SUBSTRING] [--out benchmarks/results/bad_inputs.json]``; it prints
the markdown table that BENCHMARKS.md ("Bad inputs") carries. The fixtures (broken YAMLs, meshes, checkpoints, a
finished smoke run) are made in a temporary folder. tests/test_bad_inputs.py runs the library cases and a sample of
the command lines.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import traceback
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "crossgrasp"
TOY = ROOT / "tests" / "fixtures" / "toy_hand"


@dataclasses.dataclass(frozen=True)
class Case:
    """One bad input: `argv` of the CLI (str items; ``{tmp}`` is the fixture folder) or a library `call`."""

    what: str
    argv: tuple[str, ...] = ()
    call: Callable[[Path], object] | None = None
    timeout: float = 180.0
    cheap: bool = False  # cheap enough for tests/test_bad_inputs.py


@dataclasses.dataclass
class Outcome:
    what: str
    kind: str  # clear / raw / accepted / hung
    message: str
    where: str
    seconds: float


# -- fixtures -----------------------------------------------------------------------------------------------------------
def make_fixtures(tmp: Path, *, smoke_run: bool = True) -> None:
    """Broken hands, meshes, checkpoints and run folders under `tmp`."""
    import numpy as np
    import trimesh
    import yaml

    toy = yaml.safe_load((TOY / "toy.yaml").read_text())
    toy["urdf"] = str((TOY / toy["urdf"]).resolve())

    def hand(name: str, change: Callable[[dict], None]) -> None:
        data = json.loads(json.dumps(toy))
        change(data)
        (tmp / f"{name}.yaml").write_text(yaml.safe_dump(data))

    hand("missing_link", lambda d: d["fingers"][0]["tip"].update(link="thumb_nail"))
    hand("missing_urdf", lambda d: d.update(urdf=str(tmp / "nowhere.urdf")))
    hand("flipped_normal", lambda d: d["palm"].update(normal=[0, 0, -1]))
    hand("bad_offset", lambda d: d["fingers"][1]["middle"].update(offset=[0.02, 0]))
    hand("nan_vector", lambda d: d["palm"].update(centre=[".nan", 0, 0]))
    hand("missing_joint", lambda d: d["fingers"][0].update(joints=["thumb_abd", "thumb_flex"]))
    hand("unknown_key", lambda d: d.update(colour="blue"))
    (tmp / "bad_syntax.yaml").write_text("name: toy\nurdf: [unclosed\n")
    (tmp / "list.yaml").write_text("- a\n- b\n")
    (tmp / "broken.urdf").write_text("<robot name='x'><link name='palm'>")
    hand("broken_urdf", lambda d: d.update(urdf=str(tmp / "broken.urdf")))
    urdf = (
        (TOY / "toy.urdf")
        .read_text()
        .replace(
            '  <link name="palm">',
            '  <link name="world"/>\n  <joint name="wp" type="fixed"><parent link="world"/><child link="palm"/></joint>\n'
            '  <link name="palm">',
            1,
        )
    )
    (tmp / "world.urdf").write_text(urdf)
    hand("world_palm", lambda d: (d.update(urdf=str(tmp / "world.urdf")), d["palm"].update(link="world")))
    (tmp / "a_file").write_text("x")
    (tmp / "empty").mkdir(exist_ok=True)
    bad = tmp / "bad_meshes"
    bad.mkdir(exist_ok=True)
    trimesh.Trimesh([[0, 0, 0], [0.05, 0, 0], [0, 0.05, 0]], [[0, 1, 2]]).export(bad / "sheet.stl")
    (bad / "garbage.obj").write_text("v 1 2\nf 1 2 9\n")
    v = np.full((4, 3), np.nan)
    trimesh.Trimesh(v, [[0, 1, 2], [0, 2, 3]], process=False).export(bad / "nan.obj")
    (tmp / "corrupt.pt").write_bytes(b"not a checkpoint at all")
    (tmp / "truncated.pt").write_bytes((ROOT / "checkpoints" / "adapters" / "allegro.pt").read_bytes()[:5000])
    (tmp / "objects_bad_scale").mkdir(exist_ok=True)
    trimesh.creation.box((0.04, 0.05, 0.06)).export(tmp / "objects_bad_scale" / "block.stl")
    (tmp / "objects_bad_scale" / "objects.yaml").write_text("scale: -1\n")
    (tmp / "no_metrics").mkdir(exist_ok=True)
    (tmp / "recipe_bad.yaml").write_text("hand: shadow\nsac: {batch_size: abc}\n")
    if smoke_run:
        run = tmp / "run"
        if not (run / "checkpoint.pt").exists():
            subprocess.run(
                [sys.executable, "-m", "crossgrasp.cli", "train", "recipes/train/smoke.yaml", f"checkpoint.out={run}",
                 "--no-progress"],
                cwd=ROOT, check=True, capture_output=True, env=_env(),
            )  # fmt: skip
        for name in ("run_no_replay", "run_bad_ckpt", "run_short_replay"):
            if not (tmp / name).exists():
                shutil.copytree(run, tmp / name)
        for replay in (tmp / "run_no_replay").glob("replay-*"):
            shutil.rmtree(replay)  # the replay folder deleted
        ckpt = tmp / "run_bad_ckpt" / "checkpoint.pt"
        ckpt.write_bytes(ckpt.read_bytes()[:2000])  # a checkpoint cut short
        for memmap in sorted((tmp / "run_short_replay").glob("replay-*/env/storage/ibs.memmap")):
            memmap.write_bytes(memmap.read_bytes()[: len(memmap.read_bytes()) // 2])  # a replay memmap cut short


def _env() -> dict:
    return {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONWARNINGS": "ignore"}


# -- the cases ----------------------------------------------------------------------------------------------------------
def _cli(what: str, *argv: str, cheap: bool = False, timeout: float = 180.0) -> Case:
    return Case(what, argv=tuple(argv), cheap=cheap, timeout=timeout)


def _shipped_policy(what: str, hand: str, *argv: str, cheap: bool = False) -> Case:
    """`crossgrasp evaluate` of the shipped policy on `hand` with more arguments."""
    return _cli(
        what, "evaluate", "--policy", "checkpoints/policy/shadow_cpu/policy.pt", "--hand", hand, *argv, cheap=cheap
    )


def _lib(what: str, call: Callable[[Path], object]) -> Case:
    return Case(what, call=call, cheap=True)


def _env_call(action: Callable[[object], object], *, reset: bool = True) -> Callable[[Path], object]:
    def run(_tmp: Path) -> object:
        from crossgrasp.envs import GraspEnv

        env = GraspEnv(hand="allegro", objects="smoke", seed=0)
        try:
            if reset:
                env.reset()
            return action(env)
        finally:
            env.close()

    return run


def _action(env, value):
    td = env.reset()
    td["action"] = value(env)
    return env.step(td)


def _ibs_call(change: Callable[[object], None]) -> Callable[[Path], object]:
    def run(_tmp: Path) -> object:
        from crossgrasp.envs import GraspEnv
        from crossgrasp.geometry.ibs import IBSConfig
        from crossgrasp.hands import HandKinematics
        from crossgrasp.transforms import IBSTransform, KeyPointTransform

        env = GraspEnv(hand="allegro", objects="smoke", seed=0)
        try:
            td = env.reset()
            KeyPointTransform(HandKinematics(env.spec, num_surface_points=200))._call(td)
            change(td)
            return IBSTransform(env.spec.num_components, IBSConfig(v=4, num_points=32))._call(td)
        finally:
            env.close()

    return run


def cases() -> list[Case]:
    t = "{tmp}"
    # fmt: off
    out = [
        # hands
        _cli("hands show: an unknown hand", "hands", "show", "no_such_hand", cheap=True),
        _cli("hands check: a YAML that does not exist", "hands", "check", f"{t}/absent.yaml", cheap=True),
        _cli("hands check: a YAML with a syntax error", "hands", "check", f"{t}/bad_syntax.yaml", cheap=True),
        _cli("hands check: a YAML that is a list", "hands", "check", f"{t}/list.yaml", cheap=True),
        _cli("hands check: a key point on a missing link", "hands", "check", f"{t}/missing_link.yaml", cheap=True),
        _cli("hands check: the URDF it names is missing", "hands", "check", f"{t}/missing_urdf.yaml", cheap=True),
        _cli("hands check: a malformed URDF", "hands", "check", f"{t}/broken_urdf.yaml", cheap=True),
        _cli("hands check: a palm normal out of the back", "hands", "check", f"{t}/flipped_normal.yaml"),
        _cli("hands check: a massless palm link (world)", "hands", "check", f"{t}/world_palm.yaml", cheap=True),
        _cli("hands check: an offset of 2 numbers", "hands", "check", f"{t}/bad_offset.yaml", cheap=True),
        _cli("hands check: a NaN in the palm centre", "hands", "check", f"{t}/nan_vector.yaml", cheap=True),
        _cli("hands check: a joint in no finger", "hands", "check", f"{t}/missing_joint.yaml", cheap=True),
        _cli("hands check: an unknown top-level key", "hands", "check", f"{t}/unknown_key.yaml", cheap=True),
        _cli("hands generate: --out onto a file", "hands", "generate", "mano_like", "--out", f"{t}/a_file", cheap=True),
        _cli("hands generate: an unknown preset", "hands", "generate", "robot_like", "--out", f"{t}/g", cheap=True),
        _cli("hands: an unknown action", "hands", "explode", cheap=True),
        # env / ibs
        _cli("env check: --episodes -3", "env", "check", "--episodes", "-3", cheap=True),
        _cli("env check: --max-steps 0", "env", "check", "--max-steps", "0", cheap=True),
        _cli("env check: an unknown object set", "env", "check", "--objects", "nowhere", cheap=True),
        _cli("env check: an unknown hand", "env", "check", "--hand", "nohand", cheap=True),
        _cli("env check: an empty object folder", "env", "check", "--objects", f"{t}/empty", cheap=True),
        _cli("env check: a folder of unusable meshes", "env", "check", "--objects", f"{t}/bad_meshes", cheap=True),
        _cli("env check: a folder with scale -1", "env", "check", "--objects", f"{t}/objects_bad_scale", cheap=True),
        _cli("env check: --split val", "env", "check", "--split", "val", cheap=True),
        _cli("ibs show: --distance -1", "ibs", "show", "--distance", "-1", cheap=True),
        _cli("ibs show: an unknown object", "ibs", "show", "--object", "nosuch", "--out", f"{t}/i.png"),
        # transfer / synth / demos
        _cli("transfer: an unknown hand", "transfer", "--hand", "nohand", cheap=True),
        _cli("transfer: --updates -5", "transfer", "--hand", "allegro", "--updates", "-5", cheap=True),
        _cli("transfer: --threads 0", "transfer", "--hand", "allegro", "--threads", "0", cheap=True),
        _cli("transfer: a recipe that does not exist", "transfer", "--hand", "allegro", "--recipe", f"{t}/r.yaml"),
        _cli("transfer: a broken hand YAML", "transfer", "--hand", f"{t}/missing_link.yaml", cheap=True),
        _cli("synth: --limit -1", "synth", "--hand", "allegro", "--limit", "-1", cheap=True),
        _cli("synth: --workers 0", "synth", "--hand", "allegro", "--workers", "0", cheap=True),
        _cli("synth: an unknown hand", "synth", "--hand", "nohand", cheap=True),
        _cli("synth: an unknown object set", "synth", "--hand", "allegro", "--objects", "nowhere"),
        _cli("synth: an unknown override key", "synth", "--hand", "allegro", "select.bogus=1"),
        _cli("synth: --robustness 0", "synth", "--hand", "allegro", "--robustness", "0", cheap=True),
        _cli("demos record: --episodes 0", "demos", "record", "--hand", "allegro", "--episodes", "0", cheap=True),
        _cli(
            "demos record: an empty grasp store",
            "demos",
            "record",
            "--hand",
            "allegro",
            "--store",
            f"{t}/empty",
            "--out",
            f"{t}/d",
        ),
        _cli(
            "demos gif: an object without grasps",
            "demos",
            "gif",
            "--hand",
            "allegro",
            "--object",
            "nosuch",
            "--out",
            f"{t}/d.gif",
        ),
        # train
        _cli("train: a recipe that does not exist", "train", f"{t}/absent.yaml", cheap=True),
        _cli("train: an unknown override key", "train", "recipes/train/smoke.yaml", "sac.bogus=1", cheap=True),
        _cli("train: a wrong type in the recipe", "train", f"{t}/recipe_bad.yaml", cheap=True),
        _cli("train: a negative batch size", "train", "recipes/train/smoke.yaml", "sac.batch_size=-8", cheap=True),
        _cli(
            "train: into a run folder without --resume", "train", "recipes/train/smoke.yaml", f"checkpoint.out={t}/run"
        ),
        _cli(
            "train: --resume with the replay folder deleted",
            "train",
            "recipes/train/smoke.yaml",
            f"checkpoint.out={t}/run_no_replay",
            "--resume",
        ),
        _cli(
            "train: --resume from a truncated checkpoint",
            "train",
            "recipes/train/smoke.yaml",
            f"checkpoint.out={t}/run_bad_ckpt",
            "--resume",
        ),
        _cli("train: --resume with a replay memmap cut short", "train", "recipes/train/smoke.yaml",
             f"checkpoint.out={t}/run_short_replay", "--resume"),
        _cli(
            "train: --resume with no run there",
            "train",
            "recipes/train/smoke.yaml",
            f"checkpoint.out={t}/none",
            "--resume",
        ),
        _cli("plot-run: a folder that does not exist", "plot-run", f"{t}/absent_run", cheap=True),
        _cli("plot-run: a folder without metrics", "plot-run", f"{t}/no_metrics", cheap=True),
        # evaluate / table1
        _cli(
            "evaluate: a policy file that does not exist",
            "evaluate",
            "--policy",
            f"{t}/absent.pt",
            "--hand",
            "shadow",
            cheap=True,
        ),
        _cli(
            "evaluate: a corrupt policy file", "evaluate", "--policy", f"{t}/corrupt.pt", "--hand", "shadow", cheap=True
        ),
        _shipped_policy("evaluate: --poses 24", "shadow", "--poses", "24", cheap=True),
        _shipped_policy("evaluate: a truncated adapter file", "allegro", "--adapter", f"{t}/truncated.pt", "--poses", "0"),
        _shipped_policy("evaluate: another hand's adapter", "allegro", "--adapter", "checkpoints/adapters/schunk_svh.pt",
                        "--poses", "0"),
        _cli("table1: --objects 0", "table1", "--objects", "0", cheap=True),
        _cli("table1: --poses 24", "table1", "--poses", "24", cheap=True),
        _cli("table1: --resume without --out", "table1", "--resume", cheap=True),
        _cli("table1: --chunk without a seed", "table1", "--chunk", "1", cheap=True),
        _cli("table1: an unknown hand", "table1", "--hands", "nohand", cheap=True),
        _cli(
            "table1: --report of a file that does not exist",
            "table1",
            "--report",
            "--out",
            f"{t}/absent.json",
            cheap=True,
        ),
        _cli("an unknown verb", "fly", cheap=True),
        # the library
        _lib("GraspEnv.step before reset", _env_call(lambda env: env.step(env.full_action_spec.rand()), reset=False)),
        _lib(
            "GraspEnv.step: an action of the wrong shape",
            _env_call(lambda env: _action(env, lambda e: __import__("torch").zeros(3))),
        ),
        _lib(
            "GraspEnv.step: a NaN action",
            _env_call(lambda env: _action(env, lambda e: __import__("torch").full(e.action_spec.shape, float("nan")))),
        ),
        _lib("GraspEnv: an unknown object set", lambda tmp: __import__("crossgrasp.envs").envs.GraspEnv(objects="no")),
        _lib("GraspEnv: split='val'", lambda tmp: __import__("crossgrasp.envs").envs.GraspEnv(split="val")),
        _lib("IBSTransform: an empty scene cloud", _ibs_call(_empty_scene)),
        _lib("IBSTransform: scene_is_object of another length", _ibs_call(_short_mask)),
        _lib("load_hand: a YAML naming a missing link", lambda tmp: _load_hand(tmp / "missing_link.yaml")),
        _lib("load_adapter: a corrupt file", lambda tmp: _load_adapter(tmp / "corrupt.pt", "allegro")),
        _lib(
            "load_adapter: another hand's adapter",
            lambda tmp: _load_adapter(ROOT / "checkpoints/adapters/schunk_svh.pt", "allegro"),
        ),
        _lib("load_policy: a corrupt file", lambda tmp: _read_policy(tmp / "corrupt.pt")),
        _lib("validate_mesh: NaN vertices", lambda tmp: _validate(tmp / "bad_meshes" / "nan.obj")),
        _lib(
            "load_object_set: limit -1",
            lambda tmp: __import__("crossgrasp.objects").objects.load_object_set("smoke", limit=-1),
        ),
        _lib("generalized_q1: points and normals of different lengths", _q1_mismatch),
        _lib("IBSConfig: v = 0", lambda tmp: __import__("crossgrasp.geometry.ibs").geometry.ibs.IBSConfig(v=0)),
        _lib("GraspStore: a corrupt grasp file", _corrupt_store),
    ]
    # fmt: on
    return out


def _empty_scene(td) -> None:
    from crossgrasp import keys

    td[keys.SCENE_POINTS] = td[keys.SCENE_POINTS][:0]
    td[keys.SCENE_IS_OBJECT] = td[keys.SCENE_IS_OBJECT][:0]


def _short_mask(td) -> None:
    from crossgrasp import keys

    td[keys.SCENE_IS_OBJECT] = td[keys.SCENE_IS_OBJECT][:10]


def _load_hand(path: Path):
    from crossgrasp.hands import load_hand

    return load_hand(path)


def _load_adapter(path: Path, hand: str):
    from crossgrasp.adaptation import load_adapter
    from crossgrasp.hands import load_hand

    return load_adapter(path, load_hand(hand))


def _read_policy(path: Path):
    from crossgrasp.training.policy import read_policy

    return read_policy(path)


def _validate(path: Path):
    from crossgrasp.objects.validate import validate_mesh

    return validate_mesh(path, "nan")


def _q1_mismatch(_tmp: Path):
    import numpy as np

    from crossgrasp.geometry import generalized_q1

    return generalized_q1(np.zeros((5, 3)), np.zeros((4, 3)))


def _corrupt_store(tmp: Path):
    from crossgrasp.demos.store import GraspStore

    folder = tmp / "store" / "allegro"
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "cube_50mm.npz").write_bytes(b"PK\x03\x04 broken zip")
    return GraspStore(tmp / "store", "allegro").load("cube_50mm")


# -- running ------------------------------------------------------------------------------------------------------------
def _raised_in_package(tb) -> tuple[bool, str]:
    """Whether the innermost frame of a traceback is crossgrasp's own code, and that frame as 'file:line'."""
    frames = traceback.extract_tb(tb)
    last = frames[-1] if frames else None
    if last is None:
        return False, "?"
    ours = Path(last.filename).resolve().is_relative_to(PACKAGE)
    return ours, f"{Path(last.filename).name}:{last.lineno}"


def run_library(case: Case, tmp: Path) -> Outcome:
    t0 = time.perf_counter()
    try:
        case.call(tmp)
    except Exception as exc:  # classifying every exception is the point
        ours, where = _raised_in_package(exc.__traceback__)
        message = " ".join(str(exc).split()) or type(exc).__name__
        kind = "clear" if ours else "raw"
        return Outcome(case.what, kind, f"{type(exc).__name__}: {message}", where, time.perf_counter() - t0)
    return Outcome(case.what, "accepted", "no error", "", time.perf_counter() - t0)


_FRAME = re.compile(r'^\s*File "([^"]+)", line (\d+)')


def run_cli(case: Case, tmp: Path) -> Outcome:
    argv = [a.replace("{tmp}", str(tmp)) for a in case.argv]
    t0 = time.perf_counter()
    try:
        p = subprocess.run(
            [sys.executable, "-m", "crossgrasp.cli", "--debug", *argv], cwd=ROOT, capture_output=True, text=True,
            timeout=case.timeout, env=_env(),
        )  # fmt: skip
    except subprocess.TimeoutExpired:
        return Outcome(case.what, "hung", f"no answer in {case.timeout:.0f} s", "", time.perf_counter() - t0)
    seconds = time.perf_counter() - t0
    err = [line for line in p.stderr.strip().splitlines() if line.strip()]
    at = [i for i, line in enumerate(err) if _FRAME.match(line)]
    frames = [_FRAME.match(err[i]).groups() for i in at]
    if at:  # the exception's text: the lines after the innermost frame and its source line
        tail = [line for line in err[at[-1] + 1 :] if not line.startswith("    ")]
        message = " ".join(line.strip() for line in tail)
    else:  # a handled error (or argparse): everything it printed
        message = " ".join(line.strip() for line in err if not line.startswith("usage:")) or " ".join(
            p.stdout.split()[-30:]
        )
    if p.returncode == 0:
        return Outcome(case.what, "accepted", message or "exit 0", "", seconds)
    if frames:
        file, line = frames[-1]
        ours = Path(file).resolve().is_relative_to(PACKAGE)
        return Outcome(case.what, "clear" if ours else "raw", message, f"{Path(file).name}:{line}", seconds)
    return Outcome(case.what, "clear", message, f"exit {p.returncode}", seconds)  # argparse, or a handled error


def run_cli_here(case: Case, tmp: Path) -> Outcome:
    """`run_cli` in this process (the tests): the verb's handler called directly, its exception classified."""
    import contextlib
    import io

    from crossgrasp.cli import build_parser

    argv = [a.replace("{tmp}", str(tmp)) for a in case.argv]
    t0 = time.perf_counter()
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            args = build_parser().parse_args(argv)
            code = args.handler(args)
        except SystemExit as exc:  # argparse
            code = exc.code
        except Exception as exc:
            ours, where = _raised_in_package(exc.__traceback__)
            kind = "clear" if ours else "raw"
            return Outcome(case.what, kind, f"{type(exc).__name__}: {exc}", where, time.perf_counter() - t0)
    seconds = time.perf_counter() - t0
    if code == 0:
        return Outcome(case.what, "accepted", "exit 0", "", seconds)
    return Outcome(case.what, "clear", " ".join(err.getvalue().split()), f"exit {code}", seconds)


def run_cases(selected: list[Case], tmp: Path) -> list[Outcome]:
    """Each case's outcome, the fixture folder written as <tmp> in the messages."""
    out = [run_library(c, tmp) if c.call is not None else run_cli(c, tmp) for c in selected]
    return [dataclasses.replace(o, message=o.message.replace(str(tmp), "<tmp>")) for o in out]


def markdown(outcomes: list[Outcome]) -> list[str]:
    lines = ["| # | input | outcome | what the user is told (first line) |", "|---|---|---|---|"]
    for i, o in enumerate(outcomes, 1):
        text = o.message.replace("|", "\\|")
        text = text if len(text) <= 150 else text[:147] + "..."
        lines.append(f"| {i} | {o.what} | {o.kind} | {text} |")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", default=None, help="run the cases whose description holds this text")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "bad_inputs.json")
    args = parser.parse_args(argv)
    selected = [c for c in cases() if args.only is None or args.only in c.what]
    from crossgrasp.io import atomic_write_json
    from crossgrasp.provenance import code_version

    with tempfile.TemporaryDirectory(prefix="crossgrasp-bad-") as d:
        tmp = Path(d)
        make_fixtures(tmp, smoke_run=any("train: " in c.what and "--resume" in " ".join(c.argv) for c in selected))
        outcomes = []
        for case in selected:
            outcomes.append(run_cases([case], tmp)[0])
            o = outcomes[-1]
            print(f"{o.kind:9s} {o.seconds:5.1f} s  {o.what}: {o.message[:160]}", flush=True)
    counts = {k: sum(o.kind == k for o in outcomes) for k in ("clear", "raw", "accepted", "hung")}
    print("\n".join(markdown(outcomes)))
    print(f"\n{len(outcomes)} inputs: " + ", ".join(f"{v} {k}" for k, v in counts.items()))
    if args.only is None:
        atomic_write_json(args.out, {"code": code_version(), "counts": counts,
                                     "cases": [dataclasses.asdict(o) for o in outcomes]})  # fmt: skip
    return 0 if counts["clear"] == len(outcomes) else 1


if __name__ == "__main__":
    sys.exit(main())

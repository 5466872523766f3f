"""Evaluation (crossgrasp.eval): episode summaries and seeding, paths relative to the checkout, the chunked Table 1
runner (resume, report, refusals, the benchmarks wrapper), the shipped policy reproducing the committed Table 1
records, and the held-out evaluation of adapters."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from crossgrasp.eval import episodes, success_interval, summarize_episodes
from crossgrasp.paths import checkout_root, in_checkout

ROOT = Path(__file__).resolve().parent.parent
POLICY = ROOT / "checkpoints" / "policy" / "shadow_cpu" / "policy.pt"
ADAPTERS = ROOT / "checkpoints" / "adapters"
TABLE1 = ROOT / "benchmarks" / "results" / "table1_full.json"


@pytest.fixture(autouse=True)
def in_the_checkout(monkeypatch):
    """Paths in result files are relative to the checkout holding the current directory: run from this one."""
    monkeypatch.chdir(ROOT)


# --------------------------------------------------------------------------------------------------------------------
# episodes, summaries, paths


def test_success_interval_is_wilsons():
    """Wilson's 95 % interval: the textbook values for 0 / 10 and 5 / 10, narrower with more episodes, clipped to
    [0, 1], bad counts refused."""
    assert success_interval(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert success_interval(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    lo, hi = success_interval(50, 100)
    assert 0.2366 < lo < 0.5 < hi < 0.7634
    assert success_interval(10, 10)[1] == 1.0
    with pytest.raises(ValueError, match="successes <= episodes"):
        success_interval(3, 2)


def test_episode_indices_summaries_and_strict_json():
    """Episodes are object x pose indices (bad poses refused); the summary counts successes over all episodes and Q1
    over the successes; NaN becomes null."""
    assert episodes.test_episodes(2, poses=(0, 5)) == [0, 5, 24, 29]
    assert len(episodes.test_episodes(1)) == 24
    with pytest.raises(ValueError, match=r"0\.\.23, got \[24\]"):
        episodes.test_episodes(1, poses=[24])
    recs = [{"success": True, "q1": 0.3, "stopped": True, "lost": False, "steps": 10},
            {"success": False, "q1": 0.0, "stopped": False, "lost": True, "steps": 30}]  # fmt: skip
    s = summarize_episodes(recs)
    assert (s["episodes"], s["success_rate"], s["mean_q1"], s["stop_rate"], s["mean_steps"], s["lost"]) == (
        2, 0.5, 0.3, 0.5, 20.0, 1,
    )  # fmt: skip
    nan = summarize_episodes([recs[1]])["mean_q1"]
    assert nan != nan and episodes.json_safe({"a": [nan, 1.0], "b": (nan,)}) == {"a": [None, 1.0], "b": [None]}


def test_paths_are_recorded_relative_to_the_checkout(tmp_path):
    assert checkout_root() == ROOT and checkout_root(ROOT / "crossgrasp" / "eval") == ROOT
    assert in_checkout(POLICY) == "checkpoints/policy/shadow_cpu/policy.pt"
    assert in_checkout("checkpoints/adapters/mano.pt") == "checkpoints/adapters/mano.pt"  # relative to the cwd
    assert in_checkout(tmp_path / "x.json") == str(tmp_path / "x.json")  # outside: absolute
    assert checkout_root(tmp_path) == tmp_path.resolve()  # outside git: the folder itself


def test_seeded_episodes_give_the_same_records_alone_as_after_others():
    """With `episode_seed` an episode does not depend on the episodes run before it in the same env (the GraspEnv's,
    torch's and the IBS resampling's streams restart per episode): the hand's targets step by step are the same
    alone and after another episode; without it they are not."""
    import numpy as np

    from crossgrasp.adaptation.checkpoint import load_adapter
    from crossgrasp.hands import load_hand
    from crossgrasp.objects import load_object_set
    from crossgrasp.training.config import ObservationSettings
    from crossgrasp.training.env import make_grasp_env
    from crossgrasp.training.policy import load_policy, read_policy

    spec = load_hand("allegro")
    obs = ObservationSettings.from_dict(read_policy(POLICY)["observation"])

    def targets(indices, episode_seed):
        env = make_grasp_env(spec, obs, load_object_set("smoke"), 3, adapter=load_adapter(ADAPTERS / "allegro.pt", spec),
                             split="test", max_steps=4)  # fmt: skip
        try:
            actor = load_policy(POLICY, spec, example=env.reset())
            res = episodes.evaluate_policy(actor, env, indices, episode_seed=episode_seed,
                                           frames=lambda w: np.concatenate([w.base_target[0], w.q_target]))  # fmt: skip
        finally:
            env.close()
        return np.stack(res["records"][-1]["frames"])

    assert np.array_equal(targets([3, 31], 5), targets([31], 5))
    assert not np.allclose(targets([3, 31], None), targets([31], None))


# --------------------------------------------------------------------------------------------------------------------
# the Table 1 runner


def main(argv: list[str]) -> int:
    """`crossgrasp table1 ARGV` with its errors raised (the CLI's handler would print them as one line)."""
    from crossgrasp.cli import build_parser

    args = build_parser().parse_args(["table1", *argv])
    return args.handler(args)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--hands", "shadow", "nohand"], r"--hands: \['nohand'\] is not a list of shipped hands; valid hands: "),
        (["--objects", "0"], r"objects: 0 is out of range: valid values are >= 1"),
        (["--objects", "74"], r"--objects must be in 1..73 \(the YCB test objects\), got 74"),
        (["object_set=nowhere"], r"unknown object set 'nowhere'; valid sets: train, ycb, smoke, or a folder"),
        (["--poses", "3", "24"], r"poses: 24 is out of range: valid values are >= 0 and < 24"),
        (["--max-steps", "0"], "max_steps: 0 is out of range: valid values are >= 1"),
        (["--workers", "0"], "workers: 0 is out of range"),
        (["--chunk", "-1", "--episode-seed", "1"], "chunk: -1 is out of range"),
        (["--chunk", "1"], "--chunk 1 needs --episode-seed"),
        (["--resume"], "--resume needs --out"),
        (["--report"], "--report needs a result file"),
        (["--policy", "nowhere.pt"], "--policy: no policy file at nowhere.pt"),
        (["objects=2", "bogus=1"], "unknown key 'bogus'"),
        (["objects=1e3"], "objects: '1000.0' is not an integer"),
    ],
)
def test_table1_settings_errors_name_the_option(argv, message):
    with pytest.raises(ValueError, match=message):
        main(argv)


def test_table1_in_resumed_chunks_gives_the_whole(tmp_path, capsys):
    """Seeded, one object per chunk, stopped after a chunk and resumed, gives the records of the whole run; --report
    tables a file's finished chunks without running anything; a resume with other settings, or onto chunks of
    another adapter file, is refused; the benchmarks wrapper runs the same command line."""
    base = ["--hands", "allegro", "--poses", "0", "--max-steps", "3", "--workers", "1", "--episode-seed", "4"]
    whole, part = tmp_path / "whole.json", tmp_path / "part.json"
    assert main([*base, "--objects", "2", "--out", str(whole)]) == 0
    assert main([*base, "--objects", "2", "--chunk", "1", "--out", str(part)]) == 0
    capsys.readouterr()
    data = json.loads(part.read_text())
    assert sorted(data["chunks"]["allegro"]) == ["0-1", "1-2"]
    assert data["args"]["policy"] == "checkpoints/policy/shadow_cpu/policy.pt"  # resumable from another clone
    first = data["chunks"]["allegro"]["0-1"]
    assert (
        first["policy"] == "checkpoints/policy/shadow_cpu/policy.pt"
        and first["adapter"] == "checkpoints/adapters/allegro.pt"
    )
    assert first["eval_code"] and first["eval_seconds"] > 0 and len(first["policy_sha256"]) == 64
    assert first["torch_cpu_capability"] == torch.backends.cpu.get_cpu_capability()
    del data["chunks"]["allegro"]["1-2"]  # as if stopped after the first chunk
    data["results"] = []
    part.write_text(json.dumps(data))
    assert main([*base, "--objects", "2", "--chunk", "1", "--resume", "--out", str(part)]) == 0
    resumed = capsys.readouterr().out
    assert "objects 0-1" not in resumed and "objects 1-2" in resumed
    a, b = (json.loads(p.read_text())["results"][0] for p in (whole, part))
    assert a["episodes"] == b["episodes"] == 2 and a["records"] == b["records"]
    # --report runs nothing: it tables the finished chunks of --out (a hand with a chunk missing shows what it has)
    part.write_text(json.dumps(data))  # the first chunk only, as before the resume
    png = tmp_path / "grid.png"
    assert main([*base, "--objects", "2", "--chunk", "1", "--report", "--out", str(part), "--plot", str(png)]) == 0
    shown = capsys.readouterr().out
    assert "objects 1-2" not in shown and png.exists()
    assert "| allegro | checkpoints/adapters/allegro.pt | 1 of 2 |" in shown
    assert "allegro by start elevation: 30 deg " in shown and "% of 1" in shown  # pose 0: 30 deg
    assert "allegro by start azimuth: 0 deg " in shown  # and azimuth 0
    assert "evaluated at: " in shown and "s per episode in one worker" in shown and "torch CPU kernels: " in shown
    with pytest.raises(ValueError, match="does not exist"):
        main([*base, "--objects", "2", "--report", "--out", str(tmp_path / "none.json")])
    with pytest.raises(ValueError, match="was made with"):
        main([*base, "--objects", "3", "--chunk", "1", "--resume", "--out", str(part)])
    adapter_sha256 = first["adapter_sha256"]
    data["chunks"]["allegro"]["0-1"]["adapter_sha256"] = "0" * 64  # as if the adapter were retrained since
    part.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="measured another policy or adapter"):
        main([*base, "--objects", "2", "--chunk", "1", "--resume", "--out", str(part)])
    data["chunks"]["allegro"]["0-1"] |= {"adapter_sha256": adapter_sha256, "torch_cpu_capability": "SVE256"}
    part.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="ATEN_CPU_CAPABILITY=sve256"):
        main([*base, "--objects", "2", "--chunk", "1", "--resume", "--out", str(part)])
    # `make table1`'s command line: the wrapper prints the same report; a settings error is one line, exit 2
    script = [sys.executable, str(ROOT / "benchmarks" / "eval_policy.py"), *base, "--objects", "2"]
    shown = subprocess.run([*script, "--report", "--out", str(whole)], capture_output=True, text=True, timeout=120)
    assert shown.returncode == 0 and "| allegro | checkpoints/adapters/allegro.pt | 2 of 2 |" in shown.stdout
    unseeded = [sys.executable, str(ROOT / "benchmarks" / "eval_policy.py"), "--hands", "allegro", "--chunk", "1"]
    bad = subprocess.run(unseeded, capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and bad.stderr.strip().splitlines() == [
        "error: --chunk 1 needs --episode-seed (an integer): unseeded episodes depend on the ones run before them"
    ]


def test_shipped_policy_reproduces_the_committed_table1_records(tmp_path, monkeypatch):
    """The runner on a piece of the committed Table 1 (Shadow, the first YCB object, three poses, --episode-seed 1)
    gives each episode the record benchmarks/results/table1_full.json holds for it, field by field and bit for bit,
    with the policy and adapter files it records and the lift test they ran ("legacy"). Those records ran torch's AVX2 CPU kernels: other kernels (AVX512)
    round a few matrix products differently and the trajectories part within a few dozen steps, so the worker is
    started with them."""
    if torch.backends.cpu.get_cpu_capability() not in ("AVX2", "AVX512"):
        pytest.skip("the committed records ran torch's AVX2 kernels, which this CPU does not have")
    committed = json.loads(TABLE1.read_text())
    assert committed["args"]["episode_seed"] == 1 and committed["args"]["max_steps"] == 200
    kept = committed["chunks"]["shadow"]
    by_episode = {(r["object"], r["pose"]): r for chunk in kept.values() for r in chunk["records"]}
    monkeypatch.setenv("ATEN_CPU_CAPABILITY", "avx2")  # read by torch in the spawned worker
    out = tmp_path / "piece.json"
    argv = ["--policy", str(POLICY), "--hands", "shadow", "--objects", "1", "--poses", "14", "18", "19",
            "--episode-seed", "1", "--workers", "1", "--out", str(out), "lift_procedure=legacy"]  # fmt: skip
    assert main(argv) == 0
    chunk = json.loads(out.read_text())["chunks"]["shadow"]["0-1"]
    assert chunk["torch_cpu_capability"] == "AVX2"
    assert [(r["object"], r["pose"]) for r in chunk["records"]] == [("002_master_chef_can", p) for p in (14, 18, 19)]
    for record in chunk["records"]:
        assert record == by_episode[(record["object"], record["pose"])]
    hashed = next(c for c in kept.values() if c.get("policy_sha256"))
    assert (chunk["policy_sha256"], chunk["adapter_sha256"]) == (hashed["policy_sha256"], hashed["adapter_sha256"])
    same = ("hand", "objects", "max_steps", "seed", "episode_seed", "trained_on", "policy_counters", "policy_code")
    assert {k: chunk[k] for k in same} == {k: kept["0-4"][k] for k in same}
    assert chunk["policy"] == "checkpoints/policy/shadow_cpu/policy.pt"
    assert chunk["adapter"] == "checkpoints/policy/shadow_cpu/adapter.pt"


# --------------------------------------------------------------------------------------------------------------------
# adapters on held-out requests


class _Zero(torch.nn.Module):
    def forward(self, qpos, key_points, displacement):
        return torch.zeros_like(qpos)


@pytest.fixture(scope="module")
def one_thread():
    """One intra-op thread: these are many small ops, and two threads on a shared 2-core machine stall."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def test_held_out_requests_have_collision_free_starts_and_targets(one_thread):
    from crossgrasp.adaptation import FingerKeyPoints
    from crossgrasp.adaptation.contacts import COLLISION_THRESHOLD as THR
    from crossgrasp.adaptation.losses import point_error
    from crossgrasp.eval.adapter import held_out_requests
    from crossgrasp.hands import HandKinematics, load_hand

    kin = HandKinematics(load_hand("shadow"), num_surface_points=500)
    # ~7 % of its free starts' exact targets penetrate: the filter is not vacuous here
    fk = FingerKeyPoints(kin)
    req, target_free = held_out_requests(kin, 96, torch.Generator().manual_seed(11), fk=fk)
    assert len(req) == 96 and req.reachable.all()
    assert 0.5 < target_free < 1.0
    with torch.no_grad():
        assert (kin.self_collision(req.qpos) <= THR).all()
        assert (kin.self_collision(req.qpos + req.dq_true) <= THR).all()
        miss = point_error(fk, req, req.dq_true).flatten(1).norm(dim=1)  # |FK(j + dq) - p - dp| over the 2K points
    assert miss.max() < 1e-5  # dj_true answers them exactly
    assert req.dq_true.abs().max() <= 0.025 + 1e-7


def test_evaluate_adapter_zero_action_baseline(one_thread):
    from crossgrasp.eval.adapter import evaluate_adapter
    from crossgrasp.hands import HandKinematics, load_hand

    r = evaluate_adapter(HandKinematics(load_hand("allegro"), num_surface_points=500), _Zero(), samples=32)
    assert r["median_residual"] == pytest.approx(1.0) and r["self_collision_rate"] == 0.0
    assert 1.0 < r["median_request_mm"] < 10.0 and 0.0 < r["target_free_fraction"] <= 1.0


def test_a_distilled_student_drives_every_hand_through_the_adapters_it_was_trained_through(tmp_path):
    """`adapter_for`: a policy file whose meta says ``method: distill`` names its adapters in its recipe (empty: the
    Jacobian adapter for every hand); the shipped SAC policy keeps its co-trained Shadow and transfer adapters."""
    from crossgrasp.eval.runner import adapter_for
    from crossgrasp.paths import SHIPPED_CLONE
    from crossgrasp.training.policy import read_policy

    shipped = checkout_root() / SHIPPED_CLONE
    assert adapter_for("shadow", shipped) == shipped.parent / "adapter.pt"
    assert adapter_for("allegro", shipped) == checkout_root() / "checkpoints/adapters/allegro.pt"
    payload = read_policy(shipped)
    for folder, want in (("", None), ("checkpoints/adapters", checkout_root() / "checkpoints/adapters/allegro.pt")):
        payload["meta"] = {"method": "distill", "recipe": {"adapters": folder}}
        path = tmp_path / f"student{len(folder)}.pt"
        torch.save(payload, path)
        assert adapter_for("allegro", path) == want
        assert adapter_for("shadow", path) == (None if want is None else want.parent / "shadow.pt")

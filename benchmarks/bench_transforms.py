"""Per-frame cost of the transforms, and of the IBS against dense-grid references timed in the same run.

Part 1 (IBS): the Shadow hand (13,000 surface points) near the YCB tomato soup can on the table (2,048 object points +
the 8 mm table grid), palm centre 6 / 8 / 10 cm from the can, one thread. Timed in the same run on the same inputs: the
narrow-band sampler with its default "numba" backend (compiled hint-seeded BVH queries; the hand tree refit to each
frame) and with the old "pykdtree" backend, and two references over every cell of the dense grid inside the sphere:
the same KD-tree queries, and brute-force distances (`ibs_dense_reference`). Configurations: the paper's (r = 0.18 m,
v = 20, n = 4096) and a smaller CPU one (v = 10, n = 512). Also: the first call of the numba backend in this process
(JIT compilation, or loading numba's on-disk cache), and a moving hand (12 frames, fingers and distance changing, one
sampler: the hand tree is refit or rebuilt per frame, as in a rollout).

Part 2 (transforms): each transform on one GraspEnv observation (Shadow, smoke objects), then the whole chain of
`grasp_transforms`, per frame, one thread; the depth transform on a 128 x 128 frame of the default camera.

    OMP_NUM_THREADS=1 python benchmarks/bench_transforms.py            # a table
    OMP_NUM_THREADS=1 python benchmarks/bench_transforms.py --json     # one JSON object
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import time

import numpy as np
import torch
from common import machine_info, report, timeit

from crossgrasp.envs import GraspEnv
from crossgrasp.envs.static_scene import make_static_scene
from crossgrasp.geometry.ibs import IBSConfig, IBSSampler, ibs_dense_reference
from crossgrasp.hands import HandKinematics, load_hand
from crossgrasp.objects import load_object_set
from crossgrasp.sim.camera import CameraConfig
from crossgrasp.transforms import (
    AdapterTransform,
    ContactMapTransform,
    DepthSceneTransform,
    IBSTransform,
    KeyPointTransform,
    grasp_transforms,
)

CONFIGS = {"paper (v=20, n=4096)": IBSConfig(), "cpu (v=10, n=512)": IBSConfig(v=10, num_points=512)}


def bench_ibs(repeats: int, brute: bool) -> tuple[list[dict], dict]:
    kin = HandKinematics(load_hand("shadow"), num_surface_points=13000, dtype=torch.float64)
    asset = load_object_set("ycb").get("005_tomato_soup_can")
    rows, extra = [], {}
    for name, cfg in CONFIGS.items():
        old_cfg = dataclasses.replace(cfg, backend="pykdtree")
        for dist in (0.06, 0.08, 0.10):
            sc = make_static_scene(kin, asset, distance=dist, elevation_deg=40, azimuth_deg=20)
            args = (sc.palm_centre, sc.hand_points, sc.scene_points)
            kw = {"hand_normals": sc.hand_normals, "scene_normals": sc.scene_normals}
            sampler, old = IBSSampler(cfg), IBSSampler(old_cfg)
            if "first_call_s" not in extra:
                t0 = time.perf_counter()
                sampler.sample(*args, **kw)
                extra["first_call_s"] = time.perf_counter() - t0
            ibs = sampler.sample(*args, **kw)
            fast = timeit(lambda s=sampler, a=args, k=kw: s.sample(*a, **k), repeats)
            slow = timeit(lambda s=old, a=args, k=kw: s.sample(*a, **k), max(3, repeats // 4), 1)
            dense_kd = timeit(lambda a=args, k=kw, c=cfg: ibs_dense_reference(*a, c, brute_force=False, **k), 3, 1)
            row = {
                "config": name, "distance_m": dist, "ibs_points_found": ibs.count, "cells_evaluated": ibs.evaluated,
                "numba_ms": fast, "pykdtree_ms": slow, "ratio_vs_pykdtree": slow / fast,
                "dense_kdtree_ms": dense_kd, "ratio_vs_dense_kdtree": dense_kd / fast,
            }  # fmt: skip
            if brute:
                t0 = time.perf_counter()
                ibs_dense_reference(*args, cfg, brute_force=True, **kw)
                row["dense_brute_force_ms"] = (time.perf_counter() - t0) * 1e3
                row["ratio_vs_dense_brute_force"] = row["dense_brute_force_ms"] / fast
            rows.append(row)
    extra["moving_hand"] = bench_moving_hand(kin, asset)
    return rows, extra


def bench_moving_hand(kin: HandKinematics, asset, frames: int = 12) -> dict:
    """Per-frame time of one sampler over frames whose fingers and palm distance change (the paper config)."""
    lo, hi, rest = kin.lower.numpy(), kin.upper.numpy(), np.asarray(kin.spec.rest_pose)
    goal = np.clip(rest + 0.4 * (hi - lo), lo, hi)  # fingers closing
    scenes = [
        make_static_scene(kin, asset, distance=0.10 - 0.04 * t, elevation_deg=40, azimuth_deg=20, q=rest + t * (goal - rest))
        for t in np.linspace(0, 1, frames)
    ]  # fmt: skip
    out = {}
    for backend in ("numba", "pykdtree"):
        sampler = IBSSampler(IBSConfig(backend=backend))
        times = []
        for i, sc in enumerate([scenes[0], *scenes]):  # the first call warms up: compiled, scene tree built
            t0 = time.perf_counter()
            sampler.sample(
                sc.palm_centre, sc.hand_points, sc.scene_points, hand_normals=sc.hand_normals,
                scene_normals=sc.scene_normals,
            )  # fmt: skip
            if i:
                times.append((time.perf_counter() - t0) * 1e3)
        out[f"{backend}_median_ms"] = statistics.median(times)
        out[f"{backend}_max_ms"] = max(times)
        if backend == "numba":
            out["hand_tree_builds"] = sampler.hand_tree_builds
    out["frames"] = frames
    return out


def bench_transforms(repeats: int) -> list[dict]:
    env = GraspEnv(hand="shadow", objects="smoke", seed=0)
    td = env.reset()
    spec = env.spec
    kp = KeyPointTransform(spec)
    with_hand = kp(td.clone())
    rows = []

    def add(name: str, fn, note: str = "") -> None:
        rows.append({"transform": name, "ms_per_frame": timeit(fn, repeats), "note": note})

    add("KeyPointTransform", lambda: kp(td.clone()), "13,000 surface points")
    kp_only = KeyPointTransform(spec, surface=False)
    add("KeyPointTransform (surface=False)", lambda: kp_only(td.clone()), "key points only")
    ibs = IBSTransform(spec)
    add("IBSTransform", lambda: ibs(with_hand.clone()), "paper config")
    ibs_cpu = IBSTransform(spec, CONFIGS["cpu (v=10, n=512)"])
    add("IBSTransform (v=10, n=512)", lambda: ibs_cpu(with_hand.clone()), "cpu config")
    for mode in ("object", "gripper"):
        cm = ContactMapTransform(spec, mode)
        add(f"ContactMapTransform ({mode})", lambda cm=cm: cm(with_hand.clone()), "n = 4096")
    adapter = AdapterTransform(spec)
    act = td.clone()
    act["action"] = torch.zeros(adapter.action_dim)
    add("AdapterTransform (inverse)", lambda: adapter.inv(act.clone()), "Jacobian adapter, damped LS")
    chain = grasp_transforms(spec)
    add("grasp_transforms chain (forward)", lambda: chain(td.clone()), "key points + IBS, paper config")
    env.close()
    cam_env = GraspEnv(hand="shadow", objects="smoke", seed=0, camera=CameraConfig())
    cam_td = cam_env.reset()
    depth = DepthSceneTransform(4096)
    add("DepthSceneTransform", lambda: depth(cam_td.clone()), "128 x 128 frame -> 4096 points")
    cam_env.close()
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--no-brute-force", action="store_true", help="skip the brute-force reference (~7 s each)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of tables")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    meta = machine_info(omp_threads=os.environ.get("OMP_NUM_THREADS", "default"), repeats=args.repeats)
    ibs_rows, ibs_extra = bench_ibs(args.repeats, not args.no_brute_force)
    t_rows = bench_transforms(args.repeats)
    if args.json:
        import json

        print(json.dumps({"meta": meta, "ibs": ibs_rows, "ibs_extra": ibs_extra, "transforms": t_rows}, indent=2))
        return 0
    cols = [
        ("config", "config", "{}"), ("distance_m", "palm-object m", "{:.2f}"), ("ibs_points_found", "IBS pts", "{}"),
        ("cells_evaluated", "cells evaluated", "{}"), ("numba_ms", "numba ms", "{:.1f}"),
        ("pykdtree_ms", "pykdtree ms", "{:.1f}"), ("ratio_vs_pykdtree", "ratio", "{:.1f}x"),
        ("dense_kdtree_ms", "dense KD ms", "{:.0f}"), ("ratio_vs_dense_kdtree", "ratio", "{:.1f}x"),
    ]  # fmt: skip
    if not args.no_brute_force:
        cols += [
            ("dense_brute_force_ms", "dense brute ms", "{:.0f}"),
            ("ratio_vs_dense_brute_force", "ratio", "{:.0f}x"),
        ]
    report(meta, "ibs", ibs_rows, cols, False)
    print(f"first numba call: {ibs_extra['first_call_s']:.2f} s; moving hand: {ibs_extra['moving_hand']}")
    print()
    report(meta, "transforms", t_rows, [("transform", "transform", "{}"), ("ms_per_frame", "ms / frame", "{:.1f}"),
                                        ("note", "note", "{}")], False)  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Generalized Q1 timings: contacts x wrench directions, vectorised numpy against a plain-python loop.

Each figure is the median of several timed repeats after a warm-up. The in-run baseline is the plain-python loop of
the stated formula (`crossgrasp.geometry.q1_reference.supports_loop`) on a subset of the directions, scaled to the whole
grid, so the speed-up is a ratio that survives a noisy machine; the same run checks that both agree on that subset.
Inputs are random (92 contacts is the Shadow hand's candidate count in the predecessor's code); the kernel has no
data-dependent branches, so the values do not change the timings.

    python benchmarks/bench_q1.py            # a table
    python benchmarks/bench_q1.py --json     # one JSON object
    python benchmarks/bench_q1.py --contacts 16 92 --repeats 50
"""

from __future__ import annotations

import argparse
import os

import numpy as np
from common import machine_info, report, timeit

from crossgrasp.geometry import contact_supports, generalized_q1, wrench_directions
from crossgrasp.geometry.q1_reference import supports_loop


def random_contacts(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`n` points in a 10 cm box, random normals, distances in [-1, 3] cm."""
    rng = np.random.default_rng(seed)
    return rng.uniform(-0.05, 0.05, (n, 3)), rng.normal(size=(n, 3)), rng.uniform(-0.01, 0.03, n)


def bench_contacts(n: int, repeats: int, loop_directions: int) -> dict:
    points, normals, d = random_contacts(n)
    grid = wrench_directions(4)
    out = {"contacts": n, "directions": len(grid)}
    out["q1_res4_ms"] = timeit(lambda: generalized_q1(points, normals, d), repeats)
    out["q1_res4_array_path_ms"] = timeit(lambda: generalized_q1(points, normals, d, directions=grid), repeats)
    out["q1_res5_ms"] = timeit(lambda: generalized_q1(points, normals, d, directions=5), max(3, repeats // 4))
    out["supports_matrix_res4_ms"] = timeit(lambda: contact_supports(points, normals, d), repeats)

    subset = grid[np.random.default_rng(1).choice(len(grid), loop_directions, replace=False)]
    kwargs = {"mu": 0.7, "torque_weight": 1e-2, "alpha": 60.0, "centre": points.mean(axis=0), "directions": subset}
    loop_ms = timeit(lambda: supports_loop(points, normals, d, **kwargs), max(3, repeats // 10), warmup=1)
    out["loop_subset_directions"] = loop_directions
    out["loop_subset_ms"] = loop_ms
    out["loop_full_grid_ms_extrapolated"] = loop_ms * len(grid) / loop_directions
    out["speedup_vs_loop"] = out["loop_full_grid_ms_extrapolated"] / out["q1_res4_ms"]
    out["loop_max_abs_diff"] = float(
        np.abs(
            supports_loop(points, normals, d, **kwargs) - contact_supports(points, normals, d, directions=subset)
        ).max()
    )
    out["ns_per_direction_contact"] = out["q1_res4_ms"] * 1e6 / (len(grid) * n)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--contacts", nargs="*", type=int, default=[1, 16, 92, 256])
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--loop-directions", type=int, default=32, help="directions the plain loop is timed on")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    args = parser.parse_args(argv)
    rows = [bench_contacts(n, args.repeats, args.loop_directions) for n in args.contacts]
    meta = machine_info(openblas_threads=os.environ.get("OPENBLAS_NUM_THREADS", "default"), repeats=args.repeats)
    cols = [
        ("contacts", "contacts", "{}"),
        ("q1_res4_ms", "Q1 res 4 ms", "{:.2f}"),
        ("q1_res4_array_path_ms", "res 4 as array ms", "{:.2f}"),
        ("q1_res5_ms", "Q1 res 5 ms", "{:.1f}"),
        ("supports_matrix_res4_ms", "(D, N) matrix ms", "{:.2f}"),
        ("ns_per_direction_contact", "ns / pair", "{:.1f}"),
        ("loop_full_grid_ms_extrapolated", "loop ms (extrap.)", "{:.0f}"),
        ("speedup_vs_loop", "speed-up", "{:.0f}x"),
        ("loop_max_abs_diff", "max |diff|", "{:.1e}"),
    ]
    report(meta, "q1", rows, cols, args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""What every benchmark script shares: a median timer, the machine description, and the table/JSON printer."""

from __future__ import annotations

import json
import os
import platform
import statistics
import time
from collections.abc import Callable, Sequence


def timeit(fn: Callable[[], object], repeats: int, warmup: int = 2) -> float:
    """Median wall time of `fn()` in milliseconds (`warmup` untimed calls first)."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def machine_info(**extra) -> dict:
    """The machine and library versions a figure was measured with."""
    import numpy as np
    import torch

    return {
        "machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
        "cpus": os.cpu_count(),
        "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(),
        "numpy": np.__version__,
        **extra,
    }


def report(meta: dict, name: str, rows: list[dict], cols: Sequence[tuple[str, str, str]], as_json: bool) -> None:
    """Print `rows` as one JSON object or as a markdown table of `cols` (key, header, format)."""
    if as_json:
        print(json.dumps({"meta": meta, name: rows}, indent=2))
        return
    print(f"# {meta}")
    print("| " + " | ".join(c[1] for c in cols) + " |")
    print("|" + "---|" * len(cols))
    for r in rows:
        print("| " + " | ".join(fmt.format(r[k]) for k, _, fmt in cols) + " |")


def rate(k: int, n: int) -> dict:
    """A success count as {k, n, rate, wilson95} (the Wilson 95 % interval; (0, 1) with no episodes)."""
    from crossgrasp.eval import success_interval

    lo, hi = success_interval(k, n) if n else (0.0, 1.0)
    return {"k": int(k), "n": int(n), "rate": k / n if n else None, "wilson95": [lo, hi]}

"""Learning curves of a training run: held-out success and Q1 (eval.json) and the training scalars (log/scalars).

Example:
    >>> import json, tempfile, pathlib
    >>> run = pathlib.Path(tempfile.mkdtemp())
    >>> _ = (run / "eval.json").write_text(json.dumps({"history": [
    ...     {"frames": 10, "success_rate": 0.1, "mean_q1": 0.2}, {"frames": 20, "success_rate": 0.3, "mean_q1": None}]}))
    >>> plot_learning_curve(run, run / "curve.png").name
    'curve.png'
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

__all__ = [
    "plot_distill_curve",
    "plot_learning_curve",
    "plot_run_comparison",
    "plot_runs",
    "plot_success_by_object",
    "read_scalar",
]


def read_scalar(run: str | Path, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(steps, values) of one scalar of TorchRL's CSVLogger under `run/log/scalars/name.csv` (empty if absent)."""
    path = Path(run) / "log" / "scalars" / f"{name}.csv"
    if not path.exists():
        return np.zeros(0), np.zeros(0)
    rows = [line.split(",") for line in path.read_text().splitlines() if line.strip()]
    data = np.array([[float(a), float(b)] for a, b in rows]) if rows else np.zeros((0, 2))
    return data[:, 0], data[:, 1]


def _evals(run: str | Path) -> list[dict]:
    """A run's evaluation history (eval.json; empty when it has none)."""
    path = Path(run) / "eval.json"
    return json.loads(path.read_text())["history"] if path.exists() else []


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, out: str | Path) -> Path:
    """The figure as a PNG at `out`, written atomically; the figure is closed."""
    from crossgrasp.io import atomic_write_with

    fig.tight_layout()
    out = atomic_write_with(out, lambda path: fig.savefig(path, format="png", dpi=110))
    _pyplot().close(fig)
    return out


def _smooth(y: np.ndarray, window: int) -> np.ndarray:
    if len(y) < window or window <= 1:
        return y
    return np.convolve(y, np.ones(window) / window, mode="valid")


def plot_learning_curve(run: str | Path, out: str | Path, *, title: str | None = None) -> Path:
    """A PNG: held-out success rate and mean Q1 against frames (top), training episode success and the critic's
    loss (bottom). Missing pieces are left empty."""
    plt = _pyplot()
    run = Path(run)
    evals = _evals(run)
    fig, (ax_eval, ax_train) = plt.subplots(2, 1, figsize=(7, 6.5), sharex=True)
    if evals:
        f = np.array([e["frames"] for e in evals], dtype=float)
        sr = np.array([e["success_rate"] for e in evals], dtype=float)
        q1 = np.array([np.nan if e.get("mean_q1") is None else e["mean_q1"] for e in evals], dtype=float)
        ax_eval.plot(f, 100 * sr, "o-", color="tab:blue", label="held-out success (%)")
        ax_eval.set_ylabel("success (%)", color="tab:blue")
        ax_eval.set_ylim(0, 100)
        ax_q = ax_eval.twinx()
        ax_q.plot(f, q1, "s--", color="tab:orange", label="mean Q1 of successes")
        ax_q.set_ylabel("mean Q1", color="tab:orange")
        ax_q.set_ylim(0, max(0.3, np.nanmax(q1) * 1.2) if np.isfinite(q1).any() else 0.3)
        n = evals[-1].get("episodes", "?")
        ax_eval.set_title(title or f"{run.name}: deterministic policy on held-out episodes ({n} per point)")
    else:
        ax_eval.text(0.5, 0.5, "no evaluation yet", ha="center", va="center", transform=ax_eval.transAxes)
    steps, eps = read_scalar(run, "episodes")
    _, succ = read_scalar(run, "successes")
    if len(steps) > 1:  # the success rate of the training episodes finished between two log points, smoothed
        d_eps, d_succ = np.diff(eps), np.diff(succ)
        window = max(1, len(d_eps) // 30)
        rate = _smooth(d_succ, window) / np.maximum(_smooth(d_eps, window), 1e-9)
        ax_train.plot(steps[1:][len(steps[1:]) - len(rate) :], 100 * rate, color="tab:green", label="training episodes")
    ax_train.set_ylabel("training success (%)", color="tab:green")
    ax_train.set_ylim(0, 100)
    ax_train.set_xlabel("env frames")
    qs, qv = read_scalar(run, "loss_qvalue")
    if len(qs):
        ax_l = ax_train.twinx()
        ax_l.plot(qs, qv, color="tab:gray", alpha=0.6)
        ax_l.set_yscale("log")
        ax_l.set_ylabel("critic loss", color="tab:gray")
    return _save(fig, out)


def _distill_history(run: str | Path) -> list[dict] | None:
    """A distillation run's round records: its state.json's ``history``, or, in a folder without one (a shipped
    student's, checkpoints/policy/student_cpu), its ``history.json``; None when the folder is neither."""
    path = Path(run) / "state.json"
    if path.exists():
        state = json.loads(path.read_text())
        return state.get("history") if isinstance(state, dict) and "round" in state else None
    path = Path(run) / "history.json"
    if not path.exists():
        return None
    history = json.loads(path.read_text())
    ok = isinstance(history, list) and all(isinstance(r, dict) and "round" in r for r in history)
    return history if ok else None


def plot_distill_curve(run: str | Path, out: str | Path, *, title: str | None = None) -> Path:
    """A PNG of a distillation run (`crossgrasp.training.distill`): validation success per hand against the round,
    with Wilson 95 % intervals, a held-out hand dashed (top); the share of each round's collected episodes that
    lifted, the teacher's share of the mixture, and the cloning loss per hand (bottom)."""
    from crossgrasp.eval.episodes import success_interval

    plt = _pyplot()
    from matplotlib.ticker import MaxNLocator

    run = Path(run)
    history = _distill_history(run)
    if not history:
        raise ValueError(f"{run}: no finished distillation round (state.json history) to plot")
    fig, (ax_val, ax_col) = plt.subplots(2, 1, figsize=(7.5, 7), sharex=True)
    hands = list(dict.fromkeys(h for r in history for h in (r.get("validation") or {})))
    losses = list(dict.fromkeys(h for r in history for h in r.get("loss", {})))
    colour = {h: f"C{i}" for i, h in enumerate(dict.fromkeys([*losses, *hands]))}  # one colour per hand, both panels
    n = None
    for i, hand in enumerate(hands):
        pts = [(r["round"], r["validation"][hand]) for r in history if hand in (r.get("validation") or {})]
        x = np.array([p[0] for p in pts], dtype=float)
        k = np.array([round(v["success_rate"] * v["episodes"]) for _, v in pts])
        m = np.array([v["episodes"] for _, v in pts])
        lo, hi = np.array([success_interval(int(a), int(b)) for a, b in zip(k, m, strict=True)]).T
        rate = k / m
        held = pts[-1][1].get("held_out", False)
        ax_val.errorbar(
            x + 0.06 * (i - len(hands) / 2), 100 * rate, yerr=100 * np.stack([rate - lo, hi - rate]), capsize=3,
            marker="o", linestyle="--" if held else "-", label=f"{hand}{' (held out)' if held else ''}",
            color=colour[hand],
        )  # fmt: skip
        n = int(m[-1])
    ax_val.set_ylabel("validation success (%)")
    ax_val.set_ylim(0, 100)
    ax_val.grid(alpha=0.3)
    if hands:
        ax_val.legend(fontsize=8, ncol=2)
    else:
        ax_val.text(0.5, 0.5, "no validation yet", ha="center", va="center", transform=ax_val.transAxes)
    ax_val.set_title(title or f"{run.name}: the student on the validation split ({n or '?'} episodes per hand)")
    rounds = np.array([r["round"] for r in history], dtype=float)
    lifted = [r["collect"].get("lifted", r["collect"].get("teacher_success", np.nan)) for r in history]
    ax_col.plot(rounds, 100 * np.array(lifted, dtype=float), "o-", color="black", label="collected episodes lifted")
    ax_col.plot(rounds, [100 * r["teacher_share"] for r in history], "s:", color="tab:gray", label="teacher share")
    ax_col.set_ylabel("%")
    ax_col.set_ylim(0, 100)
    ax_col.set_xlabel("DAgger round")
    ax_col.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax_col.legend(fontsize=8, loc="upper left")
    ax_l = ax_col.twinx()
    for hand in losses:
        loss = [r.get("loss", {}).get(hand, np.nan) for r in history]
        ax_l.plot(rounds, loss, alpha=0.5, linewidth=1, color=colour[hand])
    ax_l.set_yscale("log")
    ax_l.set_ylabel("cloning loss per hand", color="tab:gray")
    return _save(fig, out)


def plot_run_comparison(runs: list[str | Path], out: str | Path, *, labels: list[str] | None = None) -> Path:
    """A PNG comparing runs' held-out evaluations (eval.json): success rate (top) and stop rate (bottom) against
    frames, one line per run (a run without evaluations is left out of the plot, named in the legend)."""
    plt = _pyplot()
    labels = labels or [Path(r).name for r in runs]
    if len(labels) != len(runs):
        raise ValueError(f"{len(labels)} labels for {len(runs)} runs")
    fig, (ax_sr, ax_stop) = plt.subplots(2, 1, figsize=(7, 6.5), sharex=True)
    for run, label in zip(runs, labels, strict=True):
        evals = _evals(run)
        if not evals:
            ax_sr.plot([], [], label=f"{label} (no evaluation)")
            continue
        f = [e["frames"] for e in evals]
        ax_sr.plot(f, [100 * e["success_rate"] for e in evals], "o-", label=label)
        ax_stop.plot(f, [100 * e["stop_rate"] for e in evals], "o-", label=label)
    ax_sr.set_ylabel("held-out success (%)")
    ax_stop.set_ylabel("held-out stops (%)")
    ax_stop.set_xlabel("env frames")
    for ax in (ax_sr, ax_stop):
        ax.set_ylim(0, 100)
        ax.grid(alpha=0.3)
    ax_sr.legend(fontsize=8)
    ax_sr.set_title("deterministic policy on each run's held-out episodes")
    return _save(fig, out)


def plot_runs(runs: list[str | Path], out: str | Path | None = None, *, labels: list[str] | None = None) -> Path:
    """One run: its learning curve (`plot_learning_curve`, or `plot_distill_curve` for a distillation run, at
    ``RUN/learning_curve.png`` unless `out`); several: their
    comparison (`plot_run_comparison`, which needs `out`).

    Raises:
        FileNotFoundError: a run that is not a folder.
        ValueError: no run with metrics (one run without any; in a comparison, at least one must have them),
            several runs without `out`, or labels that do not match the runs.
    """
    runs = [Path(r) for r in runs]
    if not runs:
        raise ValueError("no run to plot")
    bad = [str(r) for r in runs if not r.is_dir()]
    if bad:
        raise FileNotFoundError(f"{', '.join(bad)}: not a training run's folder")
    if len(runs) == 1 and _distill_history(runs[0]) is not None:
        return plot_distill_curve(runs[0], out or runs[0] / "learning_curve.png")
    empty = [str(r) for r in runs if not (r / "log" / "scalars").is_dir() and not (r / "eval.json").exists()]
    if len(empty) == len(runs):  # in a comparison, a run that has not logged yet is named in the picture
        raise ValueError(
            f"{', '.join(empty)}: no training metrics (log/scalars/*.csv or eval.json); name a folder that "
            "crossgrasp train wrote (its checkpoint.out)"
        )
    if len(runs) == 1:
        return plot_learning_curve(runs[0], out or runs[0] / "learning_curve.png")
    if out is None:
        raise ValueError("comparing several runs needs an output path for the PNG")
    return plot_run_comparison(runs, out, labels=labels)


def success_grid(records: dict[str, list[dict]]) -> tuple[list[str], list[str], np.ndarray, np.ndarray]:
    """(objects in first-seen order, hands, successes [object, hand], episodes [object, hand]) of evaluation
    records ({hand: [{"object", "success", ...}, ...]}); an object a hand has not run has 0 episodes there."""
    hands = list(records)
    objects = list(dict.fromkeys(r["object"] for h in hands for r in records[h]))
    row = {o: i for i, o in enumerate(objects)}
    wins = np.zeros((len(objects), len(hands)), dtype=int)
    runs = np.zeros_like(wins)
    for j, hand in enumerate(hands):
        for r in records[hand]:
            runs[row[r["object"]], j] += 1
            wins[row[r["object"]], j] += bool(r["success"])
    return objects, hands, wins, runs


def plot_success_by_object(records: dict[str, list[dict]], out: str | Path, *, title: str | None = None) -> Path:
    """A PNG heat map: one row per object, one column per hand, coloured by the share of that object's episodes
    (poses) the hand lifted, with the count written in; cells a hand has not run yet are grey."""
    plt = _pyplot()
    objects, hands, wins, runs = success_grid(records)
    if not objects:
        raise ValueError("no evaluation records to plot")
    share = np.ma.masked_where(runs == 0, wins / np.maximum(runs, 1))
    fig, ax = plt.subplots(figsize=(1.1 * len(hands) + 3.2, 0.17 * len(objects) + 1.6))
    cmap = plt.get_cmap("viridis").with_extremes(bad="0.85")
    top = max(0.1, float(share.max()))  # the colour scale spans the rates seen, not 0-100 %
    im = ax.imshow(share, cmap=cmap, vmin=0, vmax=top, aspect="auto", interpolation="nearest")
    for i, j in zip(*np.nonzero(runs), strict=True):
        ax.text(j, i, str(wins[i, j]), ha="center", va="center", fontsize=5.5,
                color="black" if share[i, j] > top / 2 else "white")  # fmt: skip
    totals = [f"{h}\n{100 * wins[:, j].sum() / max(runs[:, j].sum(), 1):.1f} % of {runs[:, j].sum()}" for j, h in
              enumerate(hands)]  # fmt: skip
    ax.set_xticks(range(len(hands)), totals, fontsize=7)
    ax.xaxis.tick_top()
    ax.set_yticks(range(len(objects)), objects, fontsize=5.5)
    fig.colorbar(im, ax=ax, fraction=0.04, pad=0.02, label="share of poses lifted")
    ax.set_title(title or "lift-test successes per object (count in each cell)", fontsize=8, pad=24)
    return _save(fig, out)

"""Evaluation: policies on the fixed test episodes, the chunked Table 1 runner and its report, adapters held out.

- `episodes`: `evaluate_policy` (an actor on test episodes of an env), `evaluate_policy_file` (a policy file on a
  hand, stamped with what was evaluated), `test_episodes`, `reseed_episode`, `summarize_episodes`,
  `success_interval` (Wilson), `json_safe`.
- `runner`: `run_table1`, the paper's Table 1 per hand in resumable, provenance-stamped chunks of objects.
- `report`: `table1_report` and `plot_table1` for a result file's finished chunks, beside the paper's row (`PAPER`).
- `adapter`: `evaluate_adapter` on held-out requests (`held_out_requests`, `collision_free_poses`).
- `crossgrasp.paths.checkout_root`, `in_checkout` (re-exported): result files name paths relative to the checkout.
- `recipe`: `Table1Recipe`, `load_table1_recipe` (recipes/eval/; the command is `crossgrasp table1`).

Example:
    >>> from crossgrasp.eval import success_interval
    >>> [round(x, 3) for x in success_interval(0, 10)]
    [0.0, 0.278]
"""

from __future__ import annotations

from crossgrasp.eval.adapter import collision_free_poses, evaluate_adapter, held_out_requests
from crossgrasp.eval.episodes import (
    NUM_TEST_POSES,
    evaluate_policy,
    evaluate_policy_file,
    json_safe,
    reseed_episode,
    success_interval,
    summarize_episodes,
    test_episodes,
)
from crossgrasp.eval.report import PAPER, hand_records, load_table1, plot_table1, table1_report
from crossgrasp.eval.runner import (
    DEFAULT_POLICY,
    DEFAULT_POSES,
    HANDS,
    SETTINGS,
    adapter_for,
    check_settings,
    object_spans,
    read_chunks,
    refuse_other_files,
    run_table1,
)
from crossgrasp.paths import checkout_root, in_checkout

__all__ = [
    "DEFAULT_POLICY",
    "DEFAULT_POSES",
    "HANDS",
    "NUM_TEST_POSES",
    "PAPER",
    "SETTINGS",
    "adapter_for",
    "check_settings",
    "checkout_root",
    "collision_free_poses",
    "evaluate_adapter",
    "evaluate_policy",
    "evaluate_policy_file",
    "hand_records",
    "held_out_requests",
    "in_checkout",
    "json_safe",
    "load_table1",
    "object_spans",
    "plot_table1",
    "read_chunks",
    "refuse_other_files",
    "reseed_episode",
    "run_table1",
    "success_interval",
    "summarize_episodes",
    "table1_report",
    "test_episodes",
]

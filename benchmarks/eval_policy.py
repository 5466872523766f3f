"""Table 1 of the paper for a trained policy (`make table1`): a thin wrapper of `crossgrasp.eval.verb_table1`.

    python benchmarks/eval_policy.py --policy checkpoints/policy/shadow_cpu/policy.pt --objects 8 \\
        --poses 0 3 9 14 18 23 --workers 2 --out benchmarks/results/policy_eval.json

Same options as `python -m crossgrasp.eval.verb_table1 --help`; a settings error is one line on stderr, exit 2.
"""

from __future__ import annotations

import sys

from crossgrasp.eval.verb_table1 import run_main

if __name__ == "__main__":
    sys.exit(run_main())

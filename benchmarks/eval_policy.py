"""Table 1 of the paper for a trained policy: `crossgrasp table1` (kept so that older commands still run).

    python benchmarks/eval_policy.py --objects 8 --poses 0 3 9 14 18 23 --workers 2 --out benchmarks/results/q.json

Same arguments as `crossgrasp table1 --help`; a settings error is one line on stderr, exit 2.
"""

from __future__ import annotations

import sys

from crossgrasp.cli import main

if __name__ == "__main__":
    sys.exit(main(["table1", *sys.argv[1:]]))

"""``python -m crossgrasp.cli ...``: the `crossgrasp` command."""

import sys

from crossgrasp.cli import main

sys.exit(main())

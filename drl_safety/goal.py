"""``python -m drl_safety.goal``: see :mod:`drl_safety.experiments.goal`."""

from __future__ import annotations

import sys

from drl_safety.experiments.goal import main

if __name__ == "__main__":
    sys.exit(main())

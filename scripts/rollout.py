"""`shared-env rollout` as a script (the command lives in shared_env/cli/rollout.py).

python scripts/rollout.py --help
"""

from __future__ import annotations

import sys

from shared_env.cli import run_command
from shared_env.cli.rollout import main, parse_args

__all__ = ["main", "parse_args"]

if __name__ == "__main__":
    raise SystemExit(run_command("rollout", sys.argv[1:]))

"""`shared-env train` as a script (the command lives in shared_env/cli/train.py).

python scripts/train_operator.py --help
"""

from __future__ import annotations

import sys

from shared_env.cli import run_command
from shared_env.cli.train import main, parse_args

__all__ = ["main", "parse_args"]

if __name__ == "__main__":
    raise SystemExit(run_command("train", sys.argv[1:]))

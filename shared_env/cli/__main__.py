"""``python -m shared_env.cli``: the ``shared-env`` command line."""

from shared_env.cli import main

raise SystemExit(main())

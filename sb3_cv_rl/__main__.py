"""``python -m sb3_cv_rl``: the ``sb3-cv-rl`` command line (train, evaluate, record, list-envs)."""

import sys

from sb3_cv_rl.cli import main

sys.exit(main())

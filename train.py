#!/usr/bin/env python
"""Train an agent: ``python train.py --env ID [...]``. The same as ``sb3-cv-rl train``."""

import sys

from sb3_cv_rl.cli import train_main

if __name__ == "__main__":
    sys.exit(train_main())

"""A git commit checked out beside the working tree, for benchmarks that compare two versions."""

from __future__ import annotations

import contextlib
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


@contextlib.contextmanager
def checked_out(ref: str) -> Iterator[Path]:
    """A temporary ``git worktree`` of ``ref`` (removed afterwards); exits with status 2 and a
    one-line message when ``ref`` is not a commit of this repository."""
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "ref"
        added = subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree), ref],
                               capture_output=True, text=True, check=False)
        if added.returncode != 0:
            lines = (added.stderr or added.stdout).strip().splitlines() or ["git worktree add failed"]
            print(f"error: --ref {ref}: {lines[-1]}", file=sys.stderr)
            raise SystemExit(2)
        try:
            yield tree
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tree)],
                           capture_output=True, check=False)

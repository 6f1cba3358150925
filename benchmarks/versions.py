"""Two versions of the code side by side: a git commit checked out beside the working tree, and
running a benchmark script against either tree."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import tempfile
from collections.abc import Iterator, Sequence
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


def run_against(tree: Path, script: str, args: Sequence[str], prefix: Sequence[str] = (),
                env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """Run ``python script args`` (behind ``prefix``, e.g. valgrind) with ``tree`` first on the
    import path, so that its ``sb3_cv_rl`` is the one imported; exits with a one-line message
    (status 1) when the run fails."""
    result = subprocess.run([*prefix, sys.executable, str(Path(script).resolve()), *args],
                            env={**os.environ, **(env or {}), "PYTHONPATH": str(tree)},
                            capture_output=True, text=True, check=False)
    if result.returncode != 0:
        lines = result.stderr.strip().splitlines() or [f"exit status {result.returncode}"]
        print(f"error: {Path(script).name} against {tree} failed: {lines[-1]}", file=sys.stderr)
        raise SystemExit(1)
    return result

"""Atomic writes: a file is written to a temporary name beside it, then renamed."""

from __future__ import annotations

import os
from pathlib import Path


def temporary_name(path: str | Path) -> Path:
    """A hidden name in the same folder, so the final ``os.replace`` is atomic."""
    path = Path(path)
    return path.with_name(f".{path.name}.tmp-{os.getpid()}")


def write_bytes_atomic(path: str | Path, data: bytes) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = temporary_name(path)
    try:
        temporary.write_bytes(data)
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)
    return path


def write_text_atomic(path: str | Path, text: str) -> Path:
    return write_bytes_atomic(path, text.encode("utf-8"))

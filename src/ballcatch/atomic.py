"""Atomic file outputs: every file is written to a temporary name in its own directory and
renamed over the target when complete, so a crash or a full disk mid-write leaves the old file
(or none), never a cut one.

``with atomic_path(path) as tmp:`` hands a temporary path with the target's suffix (so
``savefig``, ``np.savez`` or a video writer pick the same format) and renames it to ``path``
when the block ends without an exception; on an exception the temporary file is removed.
``write_atomic(path, text_or_bytes)`` and ``open_atomic(path, mode)`` are the common cases.
Temporary names start with ``.`` and contain ``.tmp-`` (`is_temporary`).
"""

from __future__ import annotations

import contextlib
import os
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import IO

TMP_MARK = ".tmp-"


def temporary_name(path: Path) -> Path:
    """A fresh temporary name beside ``path``, with its suffix."""
    return path.with_name(f".{path.stem}{TMP_MARK}{uuid.uuid4().hex[:12]}{path.suffix}")


def is_temporary(name: str) -> bool:
    """Whether a file name is one of `temporary_name`'s (a leftover of a crash)."""
    return name.startswith(".") and TMP_MARK in name


def _fsync(path: Path) -> None:
    with contextlib.suppress(OSError), open(path, "rb") as f:
        os.fsync(f.fileno())


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """A temporary path to write ``path``'s content to; renamed to ``path`` on success."""
    path = Path(path)
    tmp = temporary_name(path)
    try:
        yield tmp
        _fsync(tmp)
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


@contextlib.contextmanager
def open_atomic(path: str | os.PathLike, mode: str = "w", **kwargs) -> Iterator[IO]:
    """``open`` a temporary file for writing (``"w"`` or ``"wb"``); renamed to ``path`` when
    the block ends without an exception."""
    if mode not in ("w", "wb"):
        raise ValueError(f"mode: expected 'w' or 'wb', got {mode!r}")
    with atomic_path(path) as tmp, open(tmp, mode, **kwargs) as f:
        yield f
        f.flush()


def write_atomic(path: str | os.PathLike, data: str | bytes) -> Path:
    """Write ``data`` (text as UTF-8, or bytes) to ``path`` atomically; returns the path."""
    with atomic_path(path) as tmp:
        if isinstance(data, bytes):
            tmp.write_bytes(data)
        else:
            tmp.write_text(data, encoding="utf-8")
    return Path(path)


def save_figure(fig, path, **kwargs) -> None:
    """``fig.savefig(path, **kwargs)`` atomically (the format from ``path``'s suffix); a file
    object (an in-memory buffer) is written to directly."""
    if not isinstance(path, str | os.PathLike):
        fig.savefig(path, **kwargs)
        return
    with atomic_path(path) as tmp:
        fig.savefig(tmp, **kwargs)


def write_json(path: str | os.PathLike, value) -> Path:
    """``json.dumps(value, indent=2)`` and a newline, atomically."""
    import json

    return write_atomic(path, json.dumps(value, indent=2) + "\n")


__all__ = [
    "atomic_path",
    "is_temporary",
    "open_atomic",
    "save_figure",
    "temporary_name",
    "write_atomic",
    "write_json",
]

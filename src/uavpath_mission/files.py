"""Atomic output: a file, or a set of files, is either written whole or not at all."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from pathlib import Path


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` (UTF-8, LF) to ``path`` via a temporary file in the same folder and a rename."""
    write_atomic_bytes(path, text.encode("utf-8"))


def write_atomic_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file in the same folder and a rename."""
    write_atomic_all([(path, data)])


def write_atomic_all(outputs: Sequence[tuple[Path, str | bytes]]) -> None:
    """Write every ``(path, text or bytes)`` or, as far as the file system allows, none.

    All contents are staged in temporary files beside their targets first, and only when every
    one is on disk are they renamed, so a full disk or a target that is a folder leaves none of
    the set behind (an operator must never find a new ``.plan`` beside a stale ``.waypoints``).
    A failure is an ``OSError`` naming the target, not the temporary file.
    """
    staged: list[tuple[str, Path]] = []
    path = None
    try:
        for path, content in outputs:
            path = Path(path)
            if path.is_dir():
                raise IsADirectoryError(21, "Is a directory", str(path))
            data = content.encode("utf-8") if isinstance(content, str) else content
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
            staged.append((tmp, path))
            os.fchmod(fd, 0o644)  # mkstemp makes 0600; an exported mission is for others to read
            with os.fdopen(fd, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
        for tmp, path in staged:
            os.replace(tmp, path)
    except OSError as exc:
        _discard(staged)
        raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from None
    except BaseException:
        _discard(staged)
        raise


def _discard(staged: list[tuple[str, Path]]) -> None:
    for tmp, _ in staged:
        Path(tmp).unlink(missing_ok=True)

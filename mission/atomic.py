"""Atomic file writes: write a temporary file beside the target, then rename over it.

The file gets the mode a plain ``open(path, "w")`` would give it, ``0o666 & ~umask``
(``tempfile.mkstemp`` alone makes it 0600 whatever the umask); ``private=True`` keeps it 0600
(for anything derived from a signing key).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from sim.atomic import current_umask


def file_mode(private: bool = False) -> int:
    """Mode for a new output file: ``0o666 & ~umask``, or ``0o600`` when ``private``."""
    return 0o600 if private else 0o666 & ~current_umask()


@contextlib.contextmanager
def atomic_open(
    path: str | os.PathLike[str], mode: str = "w", private: bool = False
) -> Iterator[IO]:
    """Open a temp file next to ``path``; on success fsync and rename it to ``path``.

    On any exception the temp file is removed and ``path`` is left untouched, so readers never
    see a half-written file.  The file's mode honours the umask (see the module docstring).
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        os.fchmod(fd, file_mode(private))
        binary = "b" in mode
        with os.fdopen(
            fd, "wb" if binary else "w", **({} if binary else {"encoding": "utf-8"})
        ) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_text(path: str | os.PathLike[str], text: str) -> None:
    """Atomically write ``text`` (UTF-8) to ``path``."""
    with atomic_open(path, "w") as f:
        f.write(text)


def write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Atomically write ``data`` to ``path``."""
    with atomic_open(path, "wb") as f:
        f.write(data)

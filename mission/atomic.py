"""Atomic file writes: write a temporary file beside the target, then rename over it.

The file gets the mode a plain ``open(path, "w")`` would give it, ``0o666 & ~umask``
(``tempfile.mkstemp`` alone makes it 0600 whatever the umask); ``private=True`` keeps it 0600
(for anything derived from a signing key).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import IO

_UMASK_LOCK = threading.Lock()


def current_umask() -> int:
    """The process umask (e.g. ``0o022``), read without changing it where the OS allows."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    with _UMASK_LOCK:  # elsewhere: set and restore (the only portable way to read it)
        old = os.umask(0o077)
        os.umask(old)
    return old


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

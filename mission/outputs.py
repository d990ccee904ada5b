"""Output paths, checked before any work starts.

Every verb that writes (``plan -o/--plot``, ``sim/fly/replay/demo --out``) checks each output
path here first, so a bad one is a one-line bad-input error (exit 2) before planning or flying,
never a traceback after the work, and nothing is left half-written.  A path is usable when:

* it is not a directory (for a file) or not a non-directory (for a folder), and an existing
  file there is a regular file (``/dev/null`` would be replaced by the rename);
* every name in it is at most 255 bytes and the whole path at most 4095 (Linux limits), with no
  NUL byte;
* its nearest existing folder is a folder in which a file can really be created (probed with a
  temporary file that is removed at once: permission bits alone do not tell, e.g. for root or in
  ``/proc``);
* for a plot, its suffix is an image format matplotlib writes.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

from mission.errors import InputError, Problem

#: Longest file name (one path component) and whole path, bytes (Linux NAME_MAX, PATH_MAX).
NAME_MAX = 255
PATH_MAX = 4095


def _fail(path: str, option: str, msg: str) -> InputError:
    return InputError(Problem(path, 0, option, msg))


def _names(path: str, option: str) -> Path:
    if "\0" in path:
        raise _fail(repr(path), option, "path contains a NUL byte")
    if not path:
        raise _fail(path, option, "path is empty")
    raw = os.fsencode(path)
    if len(raw) > PATH_MAX:
        raise _fail(path[:60] + "...", option, f"path is longer than {PATH_MAX} bytes")
    for part in Path(path).parts:
        if len(os.fsencode(part)) > NAME_MAX:
            raise _fail(
                path[:60] + "...",
                option,
                f"a file name in the path is longer than {NAME_MAX} bytes",
            )
    return Path(path)


def _probe(folder: Path, path: str, option: str) -> None:
    """A file can be created in ``folder`` (tried, then removed)."""
    try:
        fd, tmp = tempfile.mkstemp(prefix=".skyform-probe.", dir=folder)
    except OSError as e:
        raise _fail(path, option, f"cannot create files in {folder}: {e.strerror or e}") from None
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(tmp)


def _existing_ancestor(p: Path, path: str, option: str) -> Path:
    """The nearest existing folder above ``p`` (``p`` itself excluded); it must be a folder."""
    cur = p.parent if str(p.parent) else Path(".")
    while True:
        try:
            if cur.is_dir():
                return cur
            if cur.exists() or cur.is_symlink():
                raise _fail(path, option, f"{cur} is not a directory")
        except OSError as e:
            raise _fail(path, option, f"cannot use {cur}: {e.strerror or e}") from None
        if cur.parent == cur:
            return cur
        cur = cur.parent


def check_output_file(path: str | os.PathLike[str], option: str) -> Path:
    """Check that ``path`` can be written as a file (see the module docstring); returns it.

    Raises:
        InputError: one line naming the path and ``option`` (e.g. ``-o``), with the reason.
    """
    name = os.fspath(path)
    p = _names(name, option)
    try:
        if p.is_dir():
            raise _fail(name, option, "is a directory, expected a file name")
        if p.exists() and not p.is_file():
            raise _fail(name, option, "exists and is not a regular file")
    except OSError as e:
        raise _fail(name, option, f"cannot use this path: {e.strerror or e}") from None
    _probe(_existing_ancestor(p, name, option), name, option)
    return p


def check_output_dir(
    path: str | os.PathLike[str], option: str, files: tuple[str, ...] = ()
) -> Path:
    """Check that ``path`` is (or can be created as) a writable folder, and that each of
    ``files`` can be written in it; returns the folder.

    Raises:
        InputError: one line naming the path and ``option`` (e.g. ``--out``), with the reason.
    """
    name = os.fspath(path)
    p = _names(name, option)
    try:
        if p.exists() and not p.is_dir():
            raise _fail(name, option, "exists and is not a directory")
        here = p if p.is_dir() else _existing_ancestor(p, name, option)
    except OSError as e:
        raise _fail(name, option, f"cannot use this path: {e.strerror or e}") from None
    _probe(here, name, option)
    for f in files:
        check_output_file(p / f, option)
    return p


def plot_formats() -> tuple[str, ...]:
    """Image file suffixes matplotlib can write (``png``, ``pdf``, ``svg``, ...)."""
    from matplotlib.backend_bases import FigureCanvasBase

    return tuple(sorted(FigureCanvasBase.get_supported_filetypes()))


def check_plot_file(path: str | os.PathLike[str], option: str) -> Path:
    """:func:`check_output_file` plus a suffix naming a format matplotlib writes (none: png).

    Raises:
        InputError: one line naming the path and ``option``, with the reason.
    """
    p = check_output_file(path, option)
    fmt = p.suffix.lstrip(".").lower()
    formats = plot_formats()
    if fmt and fmt not in formats:
        raise _fail(
            os.fspath(path), option, f"image format {fmt!r} is not supported ({', '.join(formats)})"
        )
    return p

"""The ``skyform`` command line (also ``python -m mission``).

Each verb lives in its own module under :mod:`mission.commands` and exposes
``register(subparsers)``, which adds its parser and sets ``func`` to a handler
``(args) -> int``.  Handlers raise :class:`mission.errors.InputError` for bad input; this module
turns it into located one-line messages and exit code 2, never a traceback.  Any other exception
is a bug, never reported as bad input: one ``internal error`` line naming the exception and a
file holding its traceback (in the temporary folder, ``skyform-internal-error-*.txt``; when that
file cannot be written the traceback follows the line on stderr), and exit code 3.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import sys
import tempfile
import traceback
from collections.abc import Sequence

from mission.errors import EXIT_BAD_INPUT, EXIT_INTERNAL, InputError

#: Verb modules, in the order ``skyform --help`` lists them.
VERBS = ("validate", "plan", "demo", "verify", "sitl", "envelope", "replay", "sim", "fly")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # usage errors are bad input: exit 2, one line
        self.print_usage(sys.stderr)
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


def build_parser(verbs: Sequence[str] = VERBS) -> argparse.ArgumentParser:
    """The argument parser with ``verbs`` registered (default: every verb)."""
    parser = _Parser(
        prog="skyform",
        description="Feasible formation guidance for fixed-wing UAV teams over MAVLink.",
    )
    from mission import __version__

    parser.add_argument("--version", action="version", version=f"skyform {__version__}")
    sub = parser.add_subparsers(dest="verb", metavar="VERB", parser_class=_Parser)
    for verb in verbs:
        importlib.import_module(f"mission.commands.{verb}").register(sub)
    return parser


def internal_error(verb: str, exc: BaseException) -> int:
    """Report the unexpected exception ``exc`` of ``skyform VERB`` as the bug it is.

    Writes its traceback to a new file in the temporary folder (``$TMPDIR``) and prints one
    line on stderr naming the exception and that file (when the file cannot be written, the
    traceback follows the line on stderr instead).

    Args:
        verb: the verb that was running ('' before one was known).
        exc: the exception.

    Returns:
        :data:`mission.errors.EXIT_INTERNAL` (3).
    """
    text = "".join(traceback.format_exception(exc))
    msg = " ".join(str(exc).split())[:300]
    head = f"skyform {verb}: internal error" if verb else "skyform: internal error"
    head += f" (a bug, not bad input): {type(exc).__name__}: {msg}"
    try:
        fd, path = tempfile.mkstemp(prefix="skyform-internal-error-", suffix=".txt")
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
    except OSError:
        print(f"{head}; traceback follows", file=sys.stderr)
        print(text, end="", file=sys.stderr)
    else:
        print(f"{head}; traceback in {path}", file=sys.stderr)
    return EXIT_INTERNAL


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code (0 ok, 1 violation, 2 bad input, 3 internal error)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    # Import only the verb being run: the simulator and bridge stacks are slow to import, and
    # `skyform validate` should not pay for them. `skyform --help` imports every verb.
    first = next((a for a in argv if not a.startswith("-")), None)
    verb = first if first in VERBS else ""
    try:
        parser = build_parser((first,) if first in VERBS else VERBS)
        args = parser.parse_args(argv)
    except Exception as e:  # a verb module that fails to import is a bug, not bad input
        return internal_error(verb, e)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_BAD_INPUT
    try:
        return int(args.func(args))
    except InputError as e:
        for p in e.problems:
            print(str(p), file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("skyform: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader went away (`skyform verify P | head`): not our error
        with contextlib.suppress(OSError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141  # as a shell reports SIGPIPE
    except Exception as e:  # a bug, not bad input: one line naming it and its traceback file
        return internal_error(args.verb, e)


if __name__ == "__main__":
    sys.exit(main())

"""The ``skyform`` command line (also ``python -m mission``).

Each verb lives in its own module under :mod:`mission.commands` and exposes
``register(subparsers)``, which adds its parser and sets ``func`` to a handler
``(args) -> int``.  Handlers raise :class:`mission.errors.InputError` for bad input; this module
turns it into located one-line messages and exit code 2, never a traceback.  Any other exception
is a bug: one ``internal error`` line and exit code 3.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import sys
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


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code (0 ok, 1 violation, 2 bad input, 3 internal error)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    # Import only the verb being run: the simulator and bridge stacks are slow to import, and
    # `skyform validate` should not pay for them. `skyform --help` imports every verb.
    first = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser((first,) if first in VERBS else VERBS)
    args = parser.parse_args(argv)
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
    except Exception as e:  # a bug, not bad input: one line, never a traceback
        msg = " ".join(str(e).split())[:300]
        print(f"skyform {args.verb}: internal error: {type(e).__name__}: {msg}", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())

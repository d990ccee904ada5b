"""``skyform verify PLAN [--json]``: re-check a plan independently of the planner.

Every sample of every vehicle (and of the phantom, when the plan has one) is checked against the
envelope stored in the plan by :mod:`mission.verify.plan`'s own code, and the plan's kinematics are
checked for consistency. Exit 0 compliant, 1 violation, 2 bad input.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

from mission.errors import EXIT_OK, EXIT_VIOLATION, InputError, Problem
from mission.verify.margins import REL_TOL
from mission.verify.plan import verify_file


def run(args: argparse.Namespace) -> int:
    """Handler: verify the plan, print the table (or JSON), return 0 or 1."""
    if not (math.isfinite(args.rel_tol) and 0 <= args.rel_tol < 1):
        raise InputError(
            Problem("skyform verify", 0, "--rel-tol", f"must be in [0, 1), got {args.rel_tol}")
        )
    verdict = verify_file(args.plan, rel_tol=args.rel_tol)
    if args.json:
        json.dump(verdict.to_dict(), sys.stdout, indent=2, allow_nan=False)
        sys.stdout.write("\n")
    else:
        print(verdict.table())
    sys.stdout.flush()
    return EXIT_OK if verdict.ok else EXIT_VIOLATION


def register(sub: Any) -> None:
    """Add the ``verify`` verb to the CLI's subparsers."""
    p = sub.add_parser(
        "verify",
        help="re-check every sample of a plan against its envelopes",
        description=(
            "Re-check every sample of every vehicle (and the phantom) of a plan file against "
            "the envelope stored in the plan, and the plan's kinematic consistency, by a code "
            "path independent of the planner. Reports the worst margin of each constraint "
            "and its time. Exit 0 compliant, 1 violation, 2 bad input."
        ),
    )
    p.add_argument("plan", metavar="PLAN", help="plan file (skyform.plan/1 JSON)")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument(
        "--rel-tol",
        type=float,
        default=REL_TOL,
        metavar="X",
        help=f"relative tolerance on envelope margins (default {REL_TOL:g}: rounding only)",
    )
    p.set_defaults(func=run)

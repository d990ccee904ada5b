"""Digests of every bundled example's plan and ``verify --json`` report, for the test that
holds refactors to bit-identical behaviour (issue 13).

A digest is the SHA-256 of the document as canonical JSON (sorted keys, Python's shortest
round-trip float repr, so two digests agree only when every float is bit-identical), with what
legitimately differs between runs taken out: the plan's planning-time figures (CPU seconds, real
time factor) and the report's path of the plan.  ``python -m tests._golden`` rewrites
``tests/data/example_digests.json`` (only when a change of behaviour is intended and said so).
"""

from __future__ import annotations

import hashlib
import json
import re
import sys
import tempfile
from pathlib import Path

from tests._cli import ROOT, run_cli

EXAMPLES = ROOT / "examples"
DIGESTS = ROOT / "tests" / "data" / "example_digests.json"
_TIMING = re.compile(r"cpu|real_time_factor|wall")


def _canonical(doc: object) -> bytes:
    return json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()


def plan_digest(plan: dict) -> str:
    """SHA-256 of a plan without its planning-time figures."""
    doc = dict(plan)
    doc["planning"] = {k: v for k, v in plan.get("planning", {}).items() if not _TIMING.search(k)}
    return hashlib.sha256(_canonical(doc)).hexdigest()


def report_digest(report: dict) -> str:
    """SHA-256 of a ``verify --json`` report without the plan's path."""
    doc = {k: v for k, v in report.items() if k != "plan"}
    return hashlib.sha256(_canonical(doc)).hexdigest()


def example_digests(example: Path, workdir: Path) -> dict[str, str]:
    """Plan ``example`` with the real CLI, verify it; the two digests."""
    plan = workdir / f"{example.stem}.plan.json"
    r = run_cli("plan", str(example), "-o", str(plan), "--quiet", timeout=300)
    if r.returncode != 0:
        raise RuntimeError(f"{example.name}: plan exit {r.returncode}: {r.stderr.strip()}")
    v = run_cli("verify", str(plan), "--json", timeout=300)
    if v.returncode != 0:
        raise RuntimeError(f"{example.name}: verify exit {v.returncode}: {v.stderr.strip()}")
    return {
        "plan": plan_digest(json.loads(plan.read_text())),
        "verify": report_digest(json.loads(v.stdout)),
    }


def main() -> int:
    out: dict[str, dict[str, str]] = {}
    with tempfile.TemporaryDirectory() as d:
        for ex in sorted(EXAMPLES.glob("*.yaml")):
            out[ex.name] = example_digests(ex, Path(d))
            print(ex.name, out[ex.name]["plan"][:12], out[ex.name]["verify"][:12])
    tmp = DIGESTS.with_suffix(".tmp")
    tmp.write_text(json.dumps(out, indent=2, sort_keys=True) + "\n")
    tmp.replace(DIGESTS)
    return 0


if __name__ == "__main__":
    sys.exit(main())

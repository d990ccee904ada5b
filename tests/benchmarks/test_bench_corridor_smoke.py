"""The corridor benchmark still runs (tiny sizes; never a timing assertion)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_bench_corridor_quick_prints_both_parts() -> None:
    r = subprocess.run(
        [sys.executable, "benchmarks/bench_corridor.py", "--quick"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    out = r.stdout
    assert "(a) real-time factor per example" in out and "corridor_c172p_4" in out
    assert "mixed_fleet_3" in out
    rows = out.split("(b)")[1].splitlines()[2:4]
    assert [ln.split()[0] for ln in rows] == ["4", "16"]
    # zero envelope violations in every example row
    for ln in out.split("(b)")[0].splitlines():
        if ln.startswith(("corridor_c172p_4", "mixed_fleet_3")):
            assert ln.split()[-1] == "0", ln
    assert "Traceback" not in r.stderr

"""benchmarks/bench_bridge.py still runs (tiny case; no timing assertion)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_bench_bridge_runs_and_counts_every_frame():
    r = subprocess.run(
        [
            sys.executable,
            "benchmarks/bench_bridge.py",
            "--seconds",
            "1",
            "--cases",
            "3x10",
            "--compare-gc",
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    rows = [ln.split() for ln in r.stdout.strip().splitlines()[-2:]]
    assert [row[2] for row in rows] == ["plain", "freeze"]  # side by side, old then new
    for row in rows:
        n, hz, sent, dropped = int(row[0]), float(row[1]), int(row[3]), int(row[4])
        assert (n, hz) == (3, 10.0)
        assert 20 <= sent <= 40 and dropped == 0  # 3 vehicles x 10 Hz x 1 s
    assert "Traceback" not in r.stderr

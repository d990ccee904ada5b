"""The leader-follower benchmark still runs (tiny sizes; never a timing assertion)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_bench_leader_follower_quick_prints_all_three_parts() -> None:
    r = subprocess.run(
        [sys.executable, "benchmarks/bench_leader_follower.py", "--quick"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    out = r.stdout
    assert "(a) planning examples/leader_follower_c172p_5.yaml" in out
    assert "distributed" in out and "centralised" in out
    part_b = out.split("(b)")[1].split("(c)")[0]
    rows = [ln.split() for ln in part_b.splitlines()[3:5]]
    assert [r_[0] for r_ in rows] == ["5", "10"]
    assert all(r_[-1] == "0" for r_ in rows)  # no envelope violation in the closed loop
    assert "(c) control-graph assignment" in out
    assert "Traceback" not in r.stderr

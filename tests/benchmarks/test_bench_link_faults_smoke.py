"""benchmarks/bench_link_faults.py still runs (one short case; never a timing assertion)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.sitl
def test_bench_link_faults_quick_prints_a_judged_row(tmp_path: Path) -> None:
    rows = tmp_path / "rows.json"
    r = subprocess.run(
        [sys.executable, "benchmarks/bench_link_faults.py", "--quick", "--json", str(rows)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=180,
        check=False,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert "| loss | delay ms |" in r.stdout and "| 20% | 100 |" in r.stdout
    import json

    (row,) = json.loads(rows.read_text())
    assert row["violations"] == [] and row["failsafe_ok"] and row["exit"] == 0
    assert 0.1 < row["downlink_lost"] < 0.3 and row["formation_rms_m"] < 5.0

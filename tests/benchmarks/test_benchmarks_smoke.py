"""The benchmark scripts still run (tiny sizes; never a timing assertion)."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
HAVE_CASADI = importlib.util.find_spec("casadi") is not None


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, *args], capture_output=True, text=True, cwd=ROOT, timeout=120
    )


def test_bench_planner_quick_prints_all_three_parts() -> None:
    r = _run("benchmarks/bench_planner.py", "--quick")
    assert r.returncode == 0, r.stdout + r.stderr
    out = r.stdout
    assert "(a) real-time factor per example" in out
    assert "formation_c172p_4" in out
    assert "(b) rigid-formation scaling" in out
    scaling = out.split("(b)")[1].split("(c)")[0]
    assert [ln.split()[0] for ln in scaling.splitlines()[3:5]] == ["4", "16"]
    assert "(c) NLP receding-horizon baseline" in out
    if HAVE_CASADI:
        assert "NLP IPOPT H=20" in out and "skyform (distributed)" in out
        assert "CPU per step, NLP median / skyform median" in out
    else:
        assert "(c) skipped: casadi is not installed" in out
    assert "error:" not in out and "Traceback" not in r.stderr


def test_nlp_baseline_runs_alone() -> None:
    r = _run("benchmarks/nlp_baseline.py", "--steps", "3")
    assert r.returncode == 0, r.stdout + r.stderr
    if HAVE_CASADI:
        assert "median_ms" in r.stdout and "violating_samples" in r.stdout
    else:
        assert "skipped: casadi is not installed" in r.stdout

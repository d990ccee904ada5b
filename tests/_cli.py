"""The real CLI as a subprocess (``python -m mission ...``), for the tests that drive it."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_cli(
    *args: str, timeout: float = 120, cwd: Path | None = ROOT, **env: str
) -> subprocess.CompletedProcess[str]:
    """Run ``skyform ARGS`` (text output captured; never raises on a non-zero exit).

    Args:
        args: the command line after ``skyform``.
        timeout: seconds before the run is killed (a hang fails the test).
        cwd: working directory (the repository root by default).
        env: extra environment variables.
    """
    return subprocess.run(
        [sys.executable, "-m", "mission", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        env={**os.environ, **env},
        timeout=timeout,
        check=False,
    )

"""``skyform demo`` runs from the installed console script on the bundled example."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

SCRIPT = Path(sys.executable).parent / "skyform"


def test_demo_runs_the_bundled_example(tmp_path):
    # from another working directory: the example is found relative to the package, not the cwd
    r = subprocess.run(
        [str(SCRIPT), "demo"],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=tmp_path,
        check=False,
    )
    assert r.returncode == 0, r.stderr
    assert "formation_c172p_4" in r.stdout
    assert "Traceback" not in r.stderr


def test_demo_bad_mission_exits_2(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\n")
    r = subprocess.run(
        [str(SCRIPT), "demo", "--mission", str(bad)],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert r.returncode == 2
    assert f"{bad}:1: origin: required field missing" in r.stderr

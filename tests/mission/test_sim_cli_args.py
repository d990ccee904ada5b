"""`skyform sim --cut-link` bad input: one line, exit 2, nothing flown."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "formation_c172p_4.yaml"


@pytest.mark.parametrize(
    ("arg", "needle"),
    [("zz@10", "zz: not a vehicle"), ("d@x", "expected ID@SECONDS"), ("d@-1", "ID@SECONDS")],
)
def test_bad_cut_link(arg: str, needle: str, tmp_path: Path) -> None:
    out = tmp_path / "out"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "mission",
            "sim",
            str(EXAMPLE),
            "--cut-link",
            arg,
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2
    assert needle in r.stderr and "Traceback" not in r.stderr
    assert not out.exists()

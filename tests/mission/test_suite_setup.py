"""tests/conftest.py's speed-ups change how the suite runs, never what it checks (issue 13 item 7).

The fast part (``-m "not sitl"``) runs on pytest-xdist workers; anything that can select a SITL
flight runs in one process, in order.  The CLI subprocesses get a byte-code cache in the
session's scratch folder when the environment forbids writing one next to the sources.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import selects_sitl

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(
    ("markexpr", "sitl"),
    [
        ("", True),  # the README's command: everything, serially
        ("not sitl", False),  # the fast part: workers
        ("(not sitl)", False),
        ("not sitl and not slow", False),
        ("slow and not sitl", False),
        ("not (sitl or slow)", False),
        ("not slow", True),  # sitl flights that are not slow are selected
        ("sitl", True),
        ("not sitl or slow", True),  # the slow sitl flights are selected
        ("sitl and not slow", True),
        ("not sitl or not slow", True),
        ("-x", True),  # unreadable: counts as selecting them
        ("f(x=1)", True),
    ],
)
def test_only_a_selection_without_sitl_flights_runs_on_workers(markexpr: str, sitl: bool) -> None:
    assert selects_sitl(markexpr) is sitl


def test_cli_subprocesses_write_byte_code_only_to_the_session_folder(tmp_path: Path) -> None:
    session = Path(os.environ["SKYFORM_TEST_SESSION_DIR"])
    assert session.is_dir()
    prefix = os.environ.get("PYTHONPYCACHEPREFIX")
    if prefix is None:  # the environment allows byte code next to the sources: left alone
        assert not os.environ.get("PYTHONDONTWRITEBYTECODE")
        pytest.skip("PYTHONDONTWRITEBYTECODE is not set: nothing for the session to change")
    assert Path(prefix).parent == session and "PYTHONDONTWRITEBYTECODE" not in os.environ
    r = subprocess.run(
        [sys.executable, "-m", "mission", "validate", str(ROOT / "examples" / "formation_6.yaml")],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
        check=False,
    )
    assert r.returncode == 0, r.stderr
    cached = Path(prefix) / str(ROOT / "mission").lstrip("/")
    assert (cached / f"schema.{sys.implementation.cache_tag}.pyc").is_file()

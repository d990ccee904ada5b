"""``skyform --help`` and every verb's ``--help`` work from the installed console script."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from mission.cli import VERBS

SCRIPT = Path(sys.executable).parent / "skyform"


def run(*args: str) -> subprocess.CompletedProcess:
    assert SCRIPT.is_file(), f"console script 'skyform' not installed next to {sys.executable}"
    return subprocess.run(
        [str(SCRIPT), *args], capture_output=True, text=True, timeout=60, check=False
    )


def test_top_level_help_lists_every_verb():
    r = run("--help")
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("usage: skyform")
    for verb in VERBS:
        assert verb in r.stdout


@pytest.mark.parametrize("verb", VERBS)
def test_verb_help(verb):
    r = run(verb, "--help")
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith(f"usage: skyform {verb}")
    assert "Traceback" not in r.stderr


def test_python_m_mission_is_the_same_cli():
    r = subprocess.run(
        [sys.executable, "-m", "mission", "--help"], capture_output=True, text=True, check=False
    )
    assert r.returncode == 0
    assert r.stdout == run("--help").stdout


def test_usage_errors_exit_2():
    r = run("no-such-verb")
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    r = run()
    assert r.returncode == 2  # no verb: help, and bad-input exit


def test_version():
    from mission import __version__

    r = run("--version")
    assert r.returncode == 0 and r.stdout.strip() == f"skyform {__version__}"

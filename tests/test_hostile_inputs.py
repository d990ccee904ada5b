"""Hostile files and CLI edges (issue 12): every bad input is a clean exit 2, no check lies.

Each test runs the real CLI (``python -m mission``) in a subprocess on real files in a temporary
folder and checks the exit code, that stderr is one located line per problem naming the file and
field (never a traceback), and that no output file was left behind.
"""

from __future__ import annotations

import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest
from _missions import BASE_YAML

ROOT = Path(__file__).resolve().parents[1]
#: a short mission (dt 0.5 s): plans in about a second
FAST = BASE_YAML.replace("dt_s: 0.1", "dt_s: 0.5")


def cli(
    *args: str, cwd: Path, umask: int | None = None, timeout: float = 300
) -> subprocess.CompletedProcess[str]:
    """Run ``python -m mission ARGS`` in ``cwd``."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}

    def pre() -> None:
        if umask is not None:
            os.umask(umask)

    return subprocess.run(
        [sys.executable, "-m", "mission", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
        preexec_fn=pre,
        stdin=subprocess.DEVNULL,
    )


def bad_input(res: subprocess.CompletedProcess[str], *needles: str, lines: int = 1) -> str:
    """Assert exit 2, no traceback, ``lines`` stderr lines containing every needle."""
    err = res.stderr
    assert "Traceback" not in err, err
    assert res.returncode == 2, (res.returncode, err, res.stdout)
    got = [ln for ln in err.splitlines() if ln.strip()]
    assert len(got) == lines, got
    for n in needles:
        assert n in err, (n, err)
    return err


def write(tmp: Path, name: str, text: str) -> Path:
    p = tmp / name
    p.write_text(text, encoding="utf-8")
    return p


def listing(d: Path) -> set[str]:
    return {str(p.relative_to(d)) for p in d.rglob("*")}


# --- the CLI never prints a traceback ----------------------------------------------------------


def test_unexpected_exception_is_internal_error_exit_3(capsys: pytest.CaptureFixture[str]) -> None:
    import argparse

    from mission import cli

    def boom(_args: argparse.Namespace) -> int:
        raise RuntimeError("a bug\nover two lines")

    parser = cli.build_parser(("validate",))
    args = parser.parse_args(["validate", "x.yaml"])
    args.func = boom
    real = cli.build_parser

    class _P:
        def parse_args(self, _argv: list[str]) -> argparse.Namespace:
            return args

    cli.build_parser = lambda verbs=cli.VERBS: _P()  # type: ignore[assignment,misc]
    try:
        rc = cli.main(["validate", "x.yaml"])
    finally:
        cli.build_parser = real
    err = capsys.readouterr().err
    assert rc == 3
    assert err.strip() == "skyform validate: internal error: RuntimeError: a bug over two lines"


# --- inputs that are not regular files ---------------------------------------------------------


@pytest.mark.parametrize("verb", ["validate", "verify"])
def test_fifo_input_is_refused_not_waited_on(tmp_path: Path, verb: str) -> None:
    fifo = tmp_path / ("in.json" if verb == "verify" else "in.yaml")
    os.mkfifo(fifo)
    res = cli(verb, str(fifo), cwd=tmp_path, timeout=60)  # before: blocked forever
    bad_input(res, str(fifo), "FIFO", "not a regular file")


def test_device_input_is_refused(tmp_path: Path) -> None:
    res = cli("validate", "/dev/zero", cwd=tmp_path, timeout=60)
    bad_input(res, "/dev/zero", "character device")


# --- YAML 1.1 number forms ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("written", "kind"),
    [
        ("017", "leading-zero octal"),
        ("2:30", "base-60"),
        ("0x1F", "hexadecimal"),
        ("0b101", "binary"),
        ("1_000", "digit separators"),
    ],
)
def test_yaml11_number_forms_are_refused(tmp_path: Path, written: str, kind: str) -> None:
    text = FAST.replace("- {north_m: 2000, east_m: 0}", f"- {{north_m: 2000, east_m: {written}}}")
    p = write(tmp_path, "m.yaml", text)
    line = text[: text.index(written)].count("\n") + 1
    res = cli("validate", str(p), cwd=tmp_path)
    bad_input(res, f"m.yaml:{line}:", "mission.waypoints.0.east_m", repr(written), kind)


def test_yaml11_forms_in_strings_and_plain_decimals_are_fine(tmp_path: Path) -> None:
    text = FAST.replace("name: formation_c172p_4", 'name: "017"').replace(
        "- {north_m: 2000, east_m: 0}", "- {north_m: 2000, east_m: 0.0}"
    )
    p = write(tmp_path, "m.yaml", text)
    res = cli("validate", str(p), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "mission '017'" in res.stdout


def test_yes_no_booleans_are_refused(tmp_path: Path) -> None:
    text = FAST.replace("name: formation_c172p_4", "name: formation\nextra_flag: yes")
    p = write(tmp_path, "m.yaml", text)
    res = cli("validate", str(p), cwd=tmp_path)
    err = res.stderr
    assert res.returncode == 2 and "Traceback" not in err
    assert "extra_flag: 'yes' is a YAML 1.1 boolean" in err


# --- output paths are checked before any work ---------------------------------------------------


@pytest.mark.parametrize(
    ("out", "needle"),
    [
        (["-o", "x.json", "--plot", "x.bmp"], "x.bmp: --plot: image format 'bmp' is not supported"),
        (["-o", "adir"], "adir: -o: is a directory"),
        (["-o", "/proc/x.json"], "/proc/x.json: -o: cannot create files in /proc"),
        (["-o", "k" * 300 + ".json"], "-o: a file name in the path is longer than 255 bytes"),
        (["-o", "/dev/null"], "/dev/null: -o: exists and is not a regular file"),
        (["-o", "afile/x.json"], "-o: afile is not a directory"),
        (["-o", "same.png", "--plot", "same.png"], "--plot: is the same file as -o"),
    ],
)
def test_plan_outputs_checked_before_planning(tmp_path: Path, out: list[str], needle: str) -> None:
    m = write(tmp_path, "m.yaml", FAST)
    (tmp_path / "adir").mkdir()
    (tmp_path / "afile").write_text("x")
    before = listing(tmp_path)
    res = cli("plan", str(m), *out, cwd=tmp_path)
    bad_input(res, needle)
    assert res.stdout == ""  # nothing planned
    assert listing(tmp_path) == before  # x.json not written, no temp file left


@pytest.mark.parametrize(("umask", "mode"), [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_plan_outputs_honour_the_umask(tmp_path: Path, umask: int, mode: int) -> None:
    m = write(tmp_path, "m.yaml", FAST)
    res = cli("plan", str(m), "-o", "p.json", "--plot", "p.png", cwd=tmp_path, umask=umask)
    assert res.returncode == 0, res.stderr
    for f in ("p.json", "p.png"):
        assert stat.S_IMODE((tmp_path / f).stat().st_mode) == mode, f

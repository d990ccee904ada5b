"""``skyform validate``: every bad-input class exits 2 naming the right field and line.

Run through the real CLI in a subprocess (``python -m mission``), and once more in a batch
through the installed console script. Expected lines are found in each bad file's own text.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import pytest
from _missions import BASE_YAML, EXAMPLE, radar, reconfiguration

from mission.loader import MAX_BYTES

SCRIPT = Path(sys.executable).parent / "skyform"
BASE = BASE_YAML
LINE_RE = re.compile(r"^\S+?(:\d+){0,2}: .+$")


def line_of(text: str, needle: str, nth: int = 1) -> int:
    """1-based line of the nth occurrence of needle in text."""
    pos = -1
    for _ in range(nth):
        pos = text.index(needle, pos + 1)
    return text.count("\n", 0, pos) + 1


def sub(old: str, new: str, nth: int = 1, text: str = BASE) -> str:
    """text with the nth occurrence of old replaced."""
    pos = -1
    for _ in range(nth):
        pos = text.index(old, pos + 1)
    return text[:pos] + new + text[pos + len(old) :]


@dataclass
class Case:
    """A bad input: how to make it and what validate must say (line 0: whole-file problem)."""

    name: str
    make: Callable[[Path], tuple[Path, int]]  # -> (path, expected line)
    field: str
    message: str


def text_case(name: str, text: str, needle: str, field: str, message: str, nth: int = 1) -> Case:
    def make(tmp: Path) -> tuple[Path, int]:
        p = tmp / f"{name}.yaml"
        p.write_text(text, encoding="utf-8")
        return p, line_of(text, needle, nth)

    return Case(name, make, field, message)


def dict_case(
    name: str, build: Callable[[], str], needle: str, field: str, msg: str, nth=1
) -> Case:
    return text_case(name, build(), needle, field, msg, nth)


def _missing(tmp: Path) -> tuple[Path, int]:
    return tmp / "does_not_exist.yaml", 0


def _directory(tmp: Path) -> tuple[Path, int]:
    (tmp / "adir.yaml").mkdir()
    return tmp / "adir.yaml", 0


def _not_a_dir(tmp: Path) -> tuple[Path, int]:
    (tmp / "plain.yaml").write_text(BASE)
    return tmp / "plain.yaml" / "inner.yaml", 0


def _io_error(tmp: Path) -> tuple[Path, int]:
    return Path("/proc/self/mem"), 0  # open succeeds, read fails with EIO (Linux)


def _not_utf8(tmp: Path) -> tuple[Path, int]:
    data = sub("formation_c172p_4\n", "formation\xff\n").encode("utf-8")
    data = data.replace("\xff".encode(), b"\xff")
    p = tmp / "latin.yaml"
    p.write_bytes(data)
    return p, data[: data.index(b"\xff")].count(b"\n") + 1


def _too_large(tmp: Path) -> tuple[Path, int]:
    p = tmp / "huge.yaml"
    p.write_text(BASE + "#" * MAX_BYTES + "\n")
    return p, 0


def _no_vehicles() -> str:
    head, rest = BASE.split("vehicles:\n", 1)
    return head + "vehicles: []\n" + rest[rest.index("wind:") :]


def _radar_short() -> str:
    import yaml

    d = radar(3)
    d["mission"]["radars"].pop()
    return yaml.safe_dump(d, sort_keys=False)


def _shapes_order() -> str:
    import yaml

    d = reconfiguration()
    d["mission"]["shapes"][1]["from_waypoint"] = 0
    return yaml.safe_dump(d, sort_keys=False)


ENV_A = "    airframe: c172p\n"  # first vehicle's airframe line, to add an envelope after

CASES = [
    Case("missing_file", _missing, "", "file not found"),
    Case("directory", _directory, "", "is a directory"),
    Case("not_a_directory", _not_a_dir, "", "cannot read file"),
    Case("io_error", _io_error, "", "cannot read file"),
    Case("not_utf8", _not_utf8, "", "not UTF-8"),
    Case("too_large", _too_large, "", "1 MiB limit"),
    text_case("not_mapping", "- a\n- b\n", "- a", "", "top level must be a mapping"),
    text_case("scalar", "just text\n", "just", "", "top level must be a mapping"),
    text_case("empty", "", "", "", "empty"),
    text_case(
        "yaml_syntax",
        sub("  cruise_mps: 40\n", "  cruise_mps: 40: 41\n"),
        "cruise_mps: 40: 41",
        "",
        "YAML syntax error",
    ),
    text_case(
        "missing_field", sub("    sysid: 3\n", ""), "  - id: c", "vehicles.2.sysid", "required"
    ),
    text_case(
        "missing_block",
        sub("  acceptance_radius_m: 150\n", ""),
        "mission:\n",
        "mission.acceptance_radius_m",
        "required",
    ),
    text_case(
        "wrong_type",
        sub("sysid: 3", "sysid: three"),
        "sysid: three",
        "vehicles.2.sysid",
        "valid integer",
    ),
    text_case(
        "wrong_type_list",
        sub("  waypoints:\n", "  waypoints: 7\n  _w:\n"),
        "waypoints: 7",
        "mission.waypoints",
        "expected a list",
    ),
    text_case(
        "unknown_key",
        sub("airspeed_mps: 40}", "airpseed_mps: 40}", 2),
        "airpseed_mps",
        "vehicles.1.initial.airpseed_mps",
        "did you mean 'airspeed_mps'",
    ),
    text_case(
        "unknown_top_key",
        sub("wind:", "wnd:"),
        "wnd:",
        "wnd",
        "unknown key",
    ),
    text_case(
        "nan", sub("cruise_mps: 40", "cruise_mps: .nan"), ".nan", "mission.cruise_mps", "finite"
    ),
    text_case(
        "inf",
        sub("{north_m: 4000, east_m: 2000}", "{north_m: 4000, east_m: .inf}"),
        ".inf",
        "mission.waypoints.2.east_m",
        "finite",
    ),
    text_case(
        "overflow",
        sub(
            "up_m: 300, heading_deg: 0, airspeed_mps: 40}\n    link: udpout:127.0.0.1:14564",
            "up_m: 1e999, heading_deg: 0, airspeed_mps: 40}\n    link: udpout:127.0.0.1:14564",
        ),
        "1e999",
        "vehicles.3.initial.up_m",
        "finite",
    ),
    text_case("duplicate_id", sub("id: d", "id: c"), "id: c", "vehicles.3.id", "duplicate", 2),
    text_case(
        "duplicate_sysid",
        sub("sysid: 4", "sysid: 1"),
        "sysid: 1",
        "vehicles.3.sysid",
        "duplicate sysid 1",
        2,
    ),
    text_case(
        "duplicate_key",
        sub("  dt_s: 0.1\n", "  dt_s: 0.1\n  dt_s: 0.2\n"),
        "dt_s: 0.2",
        "mission.dt_s",
        "duplicate key",
    ),
    text_case(
        "vmin_ge_vmax",
        sub(ENV_A, ENV_A + "    envelope: {v_min_mps: 50, v_max_mps: 45}\n"),
        "envelope:",
        "vehicles.0.envelope.v_min_mps",
        "must be below v_max_mps 45",
    ),
    text_case(
        "vmin_below_stall",
        sub(ENV_A, ENV_A + "    envelope: {v_min_mps: 26}\n"),
        "envelope:",
        "vehicles.0.envelope.v_min_mps",
        "1.2*24 = 28.8",
    ),
    text_case(
        "unknown_airframe",
        sub("airframe: c172p", "airframe: c17"),
        "c17\n",
        "vehicles.0.airframe",
        "unknown airframe 'c17'",
    ),
    text_case(
        "custom_incomplete",
        sub("airframe: c172p", "airframe: custom", 2),
        "- id: b",
        "vehicles.1.envelope",
        "required for airframe 'custom'",
    ),
    text_case(
        "negative_radius",
        sub(ENV_A, ENV_A + "    envelope:\n      r_min_m: -100\n"),
        "r_min_m",
        "vehicles.0.envelope.r_min_m",
        "must be > 0",
    ),
    text_case(
        "negative_acceptance",
        sub("acceptance_radius_m: 150", "acceptance_radius_m: -150"),
        "acceptance_radius_m",
        "mission.acceptance_radius_m",
        "greater than 0",
    ),
    text_case("no_vehicles", _no_vehicles(), "vehicles: []", "vehicles", "at least 1 vehicle"),
    text_case(
        "bad_sysid_range",
        sub("sysid: 2", "sysid: 255"),
        "sysid: 255",
        "vehicles.1.sysid",
        "less than or equal to 254",
    ),
    text_case(
        "unknown_mission_type",
        sub("type: rigid_formation", "type: rigid"),
        "type: rigid",
        "mission.type",
        "unknown mission type",
    ),
    text_case(
        "dt_range",
        sub("dt_s: 0.1", "dt_s: 5"),
        "dt_s: 5",
        "mission.dt_s",
        "less than or equal",
    ),
    text_case(
        "offsets_missing_vehicle",
        sub("    d: {forward_m: -100, right_m: 0}\n", ""),
        "  offsets:",
        "mission.offsets",
        "no slot for vehicle(s) d",
    ),
    text_case(
        "offsets_extra_vehicle",
        sub("    d: {forward_m", "    e: {forward_m"),
        "    e:",
        "mission.offsets.e",
        "not a vehicle id",
    ),
    text_case(
        "bad_link",
        sub("udpout:127.0.0.1:14562", "udpout:127.0.0.1:99999"),
        "99999",
        "vehicles.1.link",
        "PORT 1-65535",
    ),
    dict_case("radar_count", _radar_short, "  radars:", "mission.radars", "one radar per vehicle"),
    dict_case(
        "shapes_order",
        _shapes_order,
        "from_waypoint: 0",
        "mission.shapes.1.from_waypoint",
        "greater than the previous",
        nth=2,
    ),
]


def run(*args: str | os.PathLike[str], script: bool = False) -> subprocess.CompletedProcess:
    cmd = [str(SCRIPT)] if script else [sys.executable, "-m", "mission"]
    return subprocess.run(
        [*cmd, *map(str, args)], capture_output=True, text=True, timeout=60, check=False
    )


def expect_line(stderr: str, path: Path, line: int, field: str, message: str) -> None:
    loc = re.escape(f"{path}:{line}" if line else f"{path}")
    col = r"(:\d+)?" if line else ""
    head = re.compile(f"^{loc}{col}: " + (re.escape(f"{field}: ") if field else ""))
    assert any(head.match(s) and message in s for s in stderr.splitlines()), (
        f"expected a line matching {head.pattern!r} containing {message!r}; got:\n{stderr}"
    )


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    """Every case made and run through ``python -m mission validate`` (in parallel: speed)."""
    made = {}
    for c in CASES:
        made[c.name] = c.make(tmp_path_factory.mktemp(c.name))
    with ThreadPoolExecutor(max_workers=max(2, os.cpu_count() or 2)) as pool:
        runs = {n: pool.submit(run, "validate", p) for n, (p, _) in made.items()}
        return {n: (*made[n], f.result()) for n, f in runs.items()}


@pytest.mark.xdist_group("validate_cli_results")  # one worker runs the module fixture's batch
@pytest.mark.parametrize("case", CASES, ids=lambda c: c.name)
def test_bad_input(results, case):
    path, line, r = results[case.name]
    assert r.returncode == 2, r.stdout + r.stderr
    assert "Traceback" not in r.stderr
    assert r.stdout == ""
    lines = r.stderr.splitlines()
    assert lines and all(LINE_RE.match(s) for s in lines), r.stderr
    expect_line(r.stderr, path, line, case.field, case.message)


def test_syntax_error_has_column(tmp_path):
    text = sub("  cruise_mps: 40\n", "  cruise_mps: 40: 41\n")
    p = tmp_path / "syn.yaml"
    p.write_text(text)
    r = run("validate", p)
    n = line_of(text, "40: 41")
    col = text.splitlines()[n - 1].index(": 41") + 1
    assert f"{p}:{n}:{col}: YAML syntax error" in r.stderr


def test_not_utf8_names_byte_offset(tmp_path):
    p, _ = _not_utf8(tmp_path)
    r = run("validate", p)
    offset = p.read_bytes().index(b"\xff")
    assert f"byte offset {offset}" in r.stderr


@pytest.mark.skipif(os.geteuid() == 0, reason="root can read a mode-000 file")
def test_unreadable(tmp_path):
    p = tmp_path / "secret.yaml"
    p.write_text(BASE)
    p.chmod(0)
    r = run("validate", p)
    assert r.returncode == 2
    assert f"{p}: permission denied" in r.stderr


def test_valid_examples_exit_0():
    r = run("validate", EXAMPLE)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith(f"{EXAMPLE}: ok: mission 'formation_c172p_4': 4 vehicles")
    assert r.stderr == ""


def test_console_script_batch(tmp_path):
    """All bad files in one call of the installed script: exit 2, every problem located."""
    assert SCRIPT.is_file(), f"console script not installed next to {sys.executable}"
    made = []
    for c in CASES:
        d = tmp_path / c.name
        d.mkdir()
        made.append((c, *c.make(d)))
    r = run("validate", EXAMPLE, *[p for _, p, _ in made], script=True)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert r.stdout.startswith(f"{EXAMPLE}: ok:")  # the good file is still summarised
    for c, path, line in made:
        expect_line(r.stderr, path, line, c.field, c.message)

"""Bad input versus bugs (issue 13 item 5): only typed input errors exit 2.

Each test runs the real CLI (``python -m mission``) in a subprocess.  A fault is injected
through a real seam: a ``sitecustomize`` module on ``PYTHONPATH`` (written by the test into its
own folder; Python imports it at start-up) replaces one function of the stack with one that
raises.  An unexpected exception must exit 3 with one stderr line naming it as an internal error
and the file holding its traceback; a typed input error (an infeasible start) still exits 2.
"""

from __future__ import annotations

import os
import re
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from _missions import BASE_YAML

ROOT = Path(__file__).resolve().parents[2]
#: a short mission (dt 0.5 s): plans in about a second
FAST = BASE_YAML.replace("dt_s: 0.1", "dt_s: 0.5")

#: the fault plugin: FAULT = "module:attr[.attr]:exception:message" (exception: a builtin name
#: or module.Class) replaces that function by one raising the exception
SITECUSTOMIZE = """
import builtins, importlib, os
_spec = os.environ.get("SKYFORM_TEST_FAULT")
if _spec:
    _mod, _attr, _exc, _msg = _spec.split(":", 3)
    if "." in _exc:
        _m, _, _c = _exc.rpartition(".")
        _cls = getattr(importlib.import_module(_m), _c)
    else:
        _cls = getattr(builtins, _exc)
    _owner = importlib.import_module(_mod)
    *_path, _name = _attr.split(".")
    for _p in _path:
        _owner = getattr(_owner, _p)

    def injected_fault(*args, **kwargs):
        raise _cls(_msg)

    setattr(_owner, _name, injected_fault)
"""

LINE = re.compile(
    r"^skyform (?P<verb>\w+): internal error \(a bug, not bad input\): "
    r"(?P<exc>\w+): (?P<msg>.*); traceback in (?P<path>\S+)$"
)


def run(
    tmp_path: Path, *args: str, fault: str | None = None, timeout: float = 300
) -> subprocess.CompletedProcess[str]:
    """``python -m mission ARGS`` in ``tmp_path``, with the fault plugin when ``fault``."""
    plugin = tmp_path / "plugin"
    plugin.mkdir(exist_ok=True)
    (plugin / "sitecustomize.py").write_text(SITECUSTOMIZE, encoding="utf-8")
    tmp = tmp_path / "tmp"
    tmp.mkdir(exist_ok=True)
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(plugin), str(ROOT)]),
        "TMPDIR": str(tmp),
    }
    env.pop("SKYFORM_TEST_FAULT", None)
    if fault is not None:
        env["SKYFORM_TEST_FAULT"] = fault
    return subprocess.run(
        [sys.executable, "-m", "mission", *args],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
        check=False,
    )


def mission(tmp_path: Path) -> Path:
    p = tmp_path / "m.yaml"
    p.write_text(FAST, encoding="utf-8")
    return p


def internal(res: subprocess.CompletedProcess[str], verb: str, exc: str, msg: str) -> Path:
    """Exit 3, one stderr line naming the bug, its traceback in the file that line names."""
    assert res.returncode == 3, res.stdout + res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, res.stderr
    m = LINE.match(lines[0])
    assert m is not None, lines[0]
    assert (m["verb"], m["exc"], m["msg"]) == (verb, exc, msg)
    assert "Traceback" not in res.stderr
    path = Path(m["path"])
    assert path.is_file(), path
    text = path.read_text(encoding="utf-8")
    assert text.startswith("Traceback (most recent call last):"), text
    assert "injected_fault" in text and f"{exc}: {msg}" in text.splitlines()[-1]
    return path


def test_bad_input_is_exit_2_one_line(tmp_path: Path) -> None:
    res = run(tmp_path, "plan", "missing.yaml", "-o", "p.json")
    assert res.returncode == 2, res.stdout + res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("missing.yaml"), res.stderr
    assert "internal error" not in res.stderr
    assert not (tmp_path / "p.json").exists()


def test_plugin_without_fault_changes_nothing(tmp_path: Path) -> None:
    res = run(tmp_path, "plan", str(mission(tmp_path)), "-o", "p.json")
    assert res.returncode == 0, res.stdout + res.stderr
    assert (tmp_path / "p.json").is_file()


@pytest.mark.parametrize("exc", ["ValueError", "KeyError", "RuntimeError"])
def test_a_bug_in_planning_is_internal_not_bad_input(tmp_path: Path, exc: str) -> None:
    # before: ValueError -> exit 2 "mission: cannot plan", KeyError -> exit 2 "mission.type"
    res = run(
        tmp_path,
        "plan",
        str(mission(tmp_path)),
        "-o",
        "p.json",
        fault=f"planner.engine.registry:plan_mission:{exc}:boom in the planner",
    )
    msg = "'boom in the planner'" if exc == "KeyError" else "boom in the planner"
    path = internal(res, "plan", exc, msg)
    assert path.parent == tmp_path / "tmp"
    assert not (tmp_path / "p.json").exists()


@pytest.mark.parametrize(
    "exc",
    [
        "planner.engine.problem.InfeasibleStartError",
        "planner.problems.reconfiguration.shapes.ShapeChangeError",
    ],
)
def test_a_typed_planning_refusal_is_still_bad_input(tmp_path: Path, exc: str) -> None:
    res = run(
        tmp_path,
        "plan",
        str(mission(tmp_path)),
        "-o",
        "p.json",
        fault=f"planner.engine.registry:plan_mission:{exc}:no admissible backup",
    )
    assert res.returncode == 2, res.stdout + res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert lines == [f"{tmp_path / 'm.yaml'}: mission: cannot plan: no admissible backup"]
    assert not list((tmp_path / "tmp").iterdir())


def test_a_bug_in_sim_planning_is_internal(tmp_path: Path) -> None:
    res = run(
        tmp_path,
        "sim",
        str(mission(tmp_path)),
        "--out",
        "out",
        "--quiet",
        fault="planner.engine.registry:plan_mission:ValueError:bad shape (3,) vs (4,)",
    )
    internal(res, "sim", "ValueError", "bad shape (3,) vs (4,)")


def test_a_bug_opening_the_bridge_is_internal_not_a_bad_link(tmp_path: Path) -> None:
    # before: exit 2 "vehicles.link: ..." for any ValueError out of Bridge.from_mission
    res = run(
        tmp_path,
        "fly",
        str(mission(tmp_path)),
        "--out",
        "out",
        fault="autopilot_bridge.bridge:Bridge.from_mission:ValueError:negative index",
    )
    internal(res, "fly", "ValueError", "negative index")


def test_a_bug_in_envelope_derivation_is_internal(tmp_path: Path) -> None:
    # before: exit 2 "cannot derive the envelope" for any RuntimeError
    res = run(
        tmp_path,
        "envelope",
        "c172p",
        fault="sim.envelope_derive:derive:RuntimeError:lost the trim table",
    )
    internal(res, "envelope", "RuntimeError", "lost the trim table")


def test_a_bug_before_the_verb_runs_is_internal(tmp_path: Path) -> None:
    # a verb module whose import fails: before, a raw traceback and exit 1
    res = run(
        tmp_path,
        "validate",
        str(mission(tmp_path)),
        fault="importlib:import_module:ImportError:broken install",
    )
    internal(res, "validate", "ImportError", "broken install")


def test_a_sitl_port_in_use_is_bad_input(tmp_path: Path) -> None:
    from _ports import formation_on_free_ports

    path, ports = formation_on_free_ports(tmp_path, "m.yaml")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", ports[1]))
        res = run(tmp_path, "sitl", str(path), "--duration", "1", "--processes", "2")
    assert res.returncode == 2, res.stdout + res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith(f"{path}: vehicles: vehicle b") and "in use" in lines[0]


def test_a_bug_building_the_sitl_fleet_is_internal(tmp_path: Path) -> None:
    # before: any worker exception became exit 2 "vehicles: RuntimeError: ..."
    from _ports import formation_on_free_ports

    path, _ = formation_on_free_ports(tmp_path, "m.yaml")
    res = run(
        tmp_path,
        "sitl",
        str(path),
        "--duration",
        "1",
        fault="sim.fleet:build_vehicle:RuntimeError:no such trim",
    )
    assert res.returncode == 3, res.stdout + res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, res.stderr
    m = LINE.match(lines[0])
    assert m is not None and m["verb"] == "sitl" and m["exc"] == "RuntimeError", lines[0]
    assert "no such trim" in m["msg"]
    assert "no such trim" in Path(m["path"]).read_text(encoding="utf-8")

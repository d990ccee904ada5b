"""``skyform fly``: pre-flight refusals and a real-time flight, against a SITL fleet started here.

The SITL fleet (sim.fleet.Fleet, JSBSim + ArduPlane personality, real UDP) plays the real
vehicles: it runs in a thread at real time, serving the mission's connection strings, and the
real CLI (``python -m mission fly``) talks to it.  The skyform SITL speaks equivalent airspeed
like a real ArduPlane, so ``fly`` runs with its defaults (no ``--tas``).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from _ports import formation_on_free_ports
from _sitl import cruising_fleet

from sim.fleet import Fleet


def _fly(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "mission", "fly", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def test_fly_refuses_with_one_line_per_problem(tmp_path: Path) -> None:
    mission = formation_on_free_ports(tmp_path)[0]

    def tamper(fleet: Fleet) -> None:
        a = next(sv for sv in fleet.vehicles if sv.spec.id == "a")
        a.personality.params["AIRSPEED_MIN"] = 33.0  # above the plan's v_min of 30 m/s
        b = next(sv for sv in fleet.vehicles if sv.spec.id == "b")
        b.personality.set_mode(0, 0.0)  # MANUAL: a pilot is flying it

    # vehicle d is absent
    with cruising_fleet(mission, only=["a", "b", "c"], setup=tamper):
        r = _fly(str(mission), "--confirm", "--timeout", "3", "--out", str(tmp_path / "o"))
    assert r.returncode == 2, r.stdout + r.stderr
    lines = [s for s in r.stderr.splitlines() if s.strip()]
    assert "Traceback" not in r.stderr
    assert any("vehicle d" in s and "missing: no HEARTBEAT within 3 s" in s for s in lines)
    assert any("vehicle b" in s and "in mode MANUAL" in s for s in lines)
    assert any("vehicle a" in s and "AIRSPEED_MIN 33 m/s" in s for s in lines)
    assert not any("vehicle c" in s for s in lines)
    assert len(lines) == 3, lines
    assert all(s.startswith(str(mission)) for s in lines)
    # refused before anything was commanded: no flight log
    assert not (tmp_path / "o" / "flight.tlog").exists()


def test_fly_checks_then_flies_a_sitl_fleet(tmp_path: Path) -> None:
    mission = formation_on_free_ports(tmp_path)[0]
    out = tmp_path / "flight"
    with cruising_fleet(mission) as fleet:
        dry = _fly(str(mission), "--timeout", "5")
        assert dry.returncode == 0, dry.stdout + dry.stderr
        assert "checks passed; nothing was commanded" in dry.stdout
        assert "switch to the guided mode and fly" in dry.stdout
        assert {sv.personality.mode_name() for sv in fleet.vehicles} == {"CRUISE"}
        r = _fly(
            str(mission),
            "--confirm",
            "--timeout",
            "5",
            "--duration",
            "6",
            "--out",
            str(out),
        )
        modes = {sv.personality.mode_name() for sv in fleet.vehicles}
    assert r.returncode == 0, r.stdout + r.stderr
    assert modes == {"GUIDED"}  # taken over (and left loitering about the guided point)
    rep = json.loads((out / "report.json").read_text())
    assert rep["schema"] == "skyform.fly-report/1" and rep["compliant"] is True
    assert rep["time_zero"] == "plan_start mark"
    assert {v["id"] for v in rep["vehicles"]} == {"a", "b", "c", "d"}
    for vid, sp in rep["setpoints"].items():
        assert sp["admissible"] and sp["count"] >= 50, vid  # 6 s at 10 Hz, plus the hold
    assert rep["compliance"]["compliant"] is True
    assert rep["losses"] == []
    assert (out / "flight.tlog").stat().st_size > 10_000
    assert (out / "plan.json").is_file()

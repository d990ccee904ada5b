"""Issue 5 item 8: the acceptance flights, closed loop through the real CLI.

``skyform sim`` flies examples/formation_c172p_4.yaml and examples/radar_deception_c172p_4.yaml
(plan -> JSBSim SITL fleet in lock step -> bridge over UDP loopback -> trackers on measured
state).  Both flights run once, side by side (two processes, as fast as the machine allows),
and every assertion below reads their outputs: report.json, flight.tlog, plan.json, report.png.

What is asserted, honestly:
* zero flown-compliance violations for every vehicle (simulator truth sampled at 20 Hz) and
  every setpoint sent admissible: the promise of the project;
* the formation goal of issue 5 (pairwise-distance RMS <= 5 m at 50 m spacing) on the
  formation flight, where it is met (measured ~1.1 m, max ~6 m at the start);
* radar deception: the line-of-sight residual (the mission's own quality measure; measured
  0.055 deg RMS, 0.4 deg max) and the pairwise-distance RMS (1.4 m; 0.95 m after 30 s).
  Both flights' largest errors are in the first 20 s: the plan starts at t = 0 while the
  vehicles are still being switched to GUIDED (~1 s of straight flight, bound by the 1 Hz
  heartbeat that confirms the mode), and the radar plan turns from the first second, so the
  vehicles start behind a turn they can only join at the envelope's turn-acceleration limit.
  The bounds below are what is achieved, with room for the scheduling noise of a loaded
  2-core machine (the prepare phase runs in wall time, so its length varies).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
FLIGHTS = ("formation_c172p_4", "radar_deception_c172p_4")


@pytest.fixture(scope="module")
def flights(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict]:
    """Both acceptance flights, run once in parallel: {name: {'rc', 'out', 'stdout', ...}}."""
    base = tmp_path_factory.mktemp("acceptance")
    procs = {}
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    for name in FLIGHTS:
        out = base / name
        procs[name] = (
            out,
            subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "mission",
                    "sim",
                    str(EXAMPLES / f"{name}.yaml"),
                    "--out",
                    str(out),
                ],
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
                env=env,
            ),
        )
    res = {}
    for name, (out, p) in procs.items():
        stdout, stderr = p.communicate(timeout=600)
        report = None
        if (out / "report.json").is_file():
            report = json.loads((out / "report.json").read_text())
        res[name] = {
            "rc": p.returncode,
            "out": out,
            "stdout": stdout,
            "stderr": stderr,
            "report": report,
        }
    return res


@pytest.mark.parametrize("name", FLIGHTS)
def test_flight_is_compliant(flights: dict, name: str) -> None:
    f = flights[name]
    assert f["rc"] == 0, f["stdout"] + f["stderr"]
    assert "Traceback" not in f["stderr"]
    rep = f["report"]
    assert rep["schema"] == "skyform.sim-report/1" and rep["compliant"] is True
    assert rep["losses"] == []
    assert len(rep["vehicles"]) == 4
    for v in rep["vehicles"]:
        comp = v["compliance"]
        assert comp["compliant"], (v["id"], comp)
        for cname, c in comp["checks"].items():
            assert c["violations"] == [], (v["id"], cname)
        # the checks that matter ran on real channels
        for cname in ("stall_speed", "alpha", "bank", "turn_radius"):
            assert comp["checks"][cname]["applied"], cname
        sp = v["setpoints"]
        assert sp["admissible"] and sp["inadmissible"] == 0
        # guided the whole plan at 10 Hz (plus the profile's hold before guidance)
        span = rep["flight"]["t_end_s"] - rep["flight"]["t_guided_s"]
        assert sp["count"] >= 0.95 * span * 10
        assert v["bridge"]["status"] == "done" and v["bridge"]["rejections"] == []
    assert rep["flight"]["t_end_s"] >= rep["flight"]["plan_end_s"] - 0.2
    assert rep["flight"]["stale_ticks"] == 0


@pytest.mark.parametrize("name", FLIGHTS)
def test_altitudes_agree_between_plan_commands_and_jsbsim(flights: dict, name: str) -> None:
    """Local up in the plan, AMSL in the commands and in JSBSim: the frames must agree.  A
    frame mix-up is a bias of tens to hundreds of metres (origin 510 m AMSL, flights 300-850 m
    above it, the Earth's curvature drop ~30 m at the radar flight's 20 km); what remains is
    the altitude loop's lag in the radar flight's climbs (measured <= 0.9 m RMS, 2 m max, with
    the tracker's 5 s altitude preview; ~3 m RMS without it)."""
    for v in flights[name]["report"]["vehicles"]:
        t = v["tracking"]
        assert abs(t["altitude_error_mean_m"]) < 2.0, v["id"]
        assert t["altitude_error_rms_m"] < 2.0, v["id"]
        assert t["altitude_error_max_m"] < 5.0, v["id"]


def test_formation_goal_met(flights: dict) -> None:
    rep = flights["formation_c172p_4"]["report"]
    f = rep["formation"]
    assert f["pairs"] == 6
    assert f["rms_m"] <= 5.0 and f["goal_met"] is True  # issue 5: <= 5 m at 50 m spacing
    assert f["settled_rms_m"] <= 2.5
    assert f["max_abs_m"] < 12.0
    assert rep["line_of_sight"] is None
    assert "meets the 5 m goal" in flights["formation_c172p_4"]["stdout"]


def test_radar_deception_line_of_sight(flights: dict) -> None:
    rep = flights["radar_deception_c172p_4"]["report"]
    los = rep["line_of_sight"]
    assert los is not None and set(los["per_vehicle_max_deg"]) == {"a", "b", "c", "d"}
    assert los["rms_deg"] < 0.15
    assert los["max_deg"] < 1.0
    f = rep["formation"]
    # achieved 1.4 m overall, 0.95 m after 30 s; see the module docstring
    assert f["rms_m"] < 5.0
    assert f["settled_rms_m"] < 2.5
    out = flights["radar_deception_c172p_4"]["stdout"]
    assert "line of sight: residual RMS" in out


@pytest.mark.parametrize("name", FLIGHTS)
def test_outputs_are_complete_and_readable(flights: dict, name: str) -> None:
    from autopilot_bridge.tlog import TlogStats, read_tlog
    from mission.planfile import read_plan

    out = flights[name]["out"]
    plan = read_plan(out / "plan.json")
    assert plan.mission == name and len(plan.vehicles) == 4
    assert (out / "report.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(out.glob(".*.tmp"))  # atomic writes left nothing behind
    # the tlog has every vehicle, both directions
    stats = TlogStats()
    src: dict[int, set[str]] = {}
    for r in read_tlog(out / "flight.tlog", stats):
        src.setdefault(r.msg.get_srcSystem(), set()).add(r.msg.get_type())
    for sysid in (1, 2, 3, 4):
        assert {"GLOBAL_POSITION_INT", "ATTITUDE", "VFR_HUD", "HEARTBEAT"} <= src[sysid]
    ground = set().union(*(src[s] for s in src if s not in (1, 2, 3, 4)))
    assert {"SET_ATTITUDE_TARGET", "COMMAND_INT", "HEARTBEAT"} <= ground
    # the progress bar went to stderr
    assert "sim s" in flights[name]["stderr"]


def test_replay_of_the_flight_log_agrees(flights: dict) -> None:
    """`skyform replay` rebuilds the flight from the tlog alone (telemetry at 10 Hz, aligned on
    the plan_start mark) and finds the same formation error and compliance."""
    out = flights["formation_c172p_4"]["out"]
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "mission",
            "replay",
            str(out / "flight.tlog"),
            "--plan",
            str(out / "plan.json"),
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    assert rep["time_zero"] == "plan_start mark"
    ours = flights["formation_c172p_4"]["report"]["formation"]["rms_m"]
    assert math.isclose(rep["formation"]["rms_m"], ours, rel_tol=0.15, abs_tol=0.3)
    assert rep["compliance"]["compliant"] is True

"""The closed-loop runner (mission.flight) and ``skyform sim``: lock step, pacing, verdicts.

One short in-process flight (the bundled formation, first 12 s) is shared by the runner and
report tests; the CLI tests run the real ``python -m mission sim``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
from _cli import run_cli

from mission.flight import FlightOptions, fly_sim
from mission.report import build_report, write_report
from mission.schema import load_mission
from planner.core.envelope import admissibility
from planner.engine.registry import plan_mission

ROOT = Path(__file__).resolve().parents[2]
FORMATION = ROOT / "examples" / "formation_c172p_4.yaml"


def _cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return run_cli(*args, timeout=timeout, cwd=None)


@pytest.fixture(scope="module")
def short_flight(tmp_path_factory: pytest.TempPathFactory):
    spec = load_mission(FORMATION)
    plan = plan_mission(spec)
    out = tmp_path_factory.mktemp("short")
    rec = fly_sim(spec, plan, out / "flight.tlog", FlightOptions(duration_s=12.0))
    return rec, out


def test_lockstep_guides_every_tick_on_fresh_telemetry(short_flight) -> None:
    rec, out = short_flight
    assert rec.stale_ticks == 0 and rec.losses == [] and rec.prepare_errors == {}
    assert 0.5 < rec.t_guided_s < 6.0  # a few simulated seconds of handshakes
    assert abs(rec.t_end_s - 12.0) < 0.05
    for vid, log in rec.commands.items():
        t = np.asarray(log.t_s)
        # the hold, then one setpoint per 0.1 s tick of simulation time, none skipped
        assert np.allclose(np.diff(t[1:]), 0.1, atol=1e-6), vid
        assert t[-1] >= 11.85
    # the simulator's states were sampled at 20 Hz from t = 0 (vehicles at their initial state)
    for vid, states in rec.flown.items():
        ts = np.array([s.t_s for s in states])
        assert ts[0] == 0.0 and np.allclose(np.diff(ts), 0.05, atol=1e-6), vid
        v0 = next(v for v in rec.spec.vehicles if v.id == vid).initial
        assert math.hypot(states[0].north_m - v0.north_m, states[0].east_m - v0.east_m) < 0.5
        assert abs(states[0].up_m - v0.up_m) < 0.5
    assert (out / "flight.tlog").stat().st_size > 10_000


def test_sent_setpoints_are_admissible_and_track_the_reference(short_flight) -> None:
    rec, _ = short_flight
    for vp in rec.plan.vehicles:
        c = rec.commands[vp.id].arrays()
        a = admissibility(vp.envelope, c["t_s"], c["airspeed_mps"], c["turn_rate_rps"])
        assert a.all_ok, vp.id
        # measured state is close to the reference once guidance has begun (straight leg)
        late = c["t_s"] > 8.0
        assert np.max(np.abs(c["along_m"][late])) < 10.0
        assert np.max(np.abs(c["cross_m"][late])) < 25.0


def test_report_of_a_good_flight(short_flight) -> None:
    rec, out = short_flight
    rep = build_report(rec)
    assert rep.compliant and rep.exit_code == 0
    assert rep.formation is not None and len(rep.formation.pairs) == 6
    assert rep.formation_rms_m < 5.0
    assert rep.los is None
    write_report(rep, out)
    d = json.loads((out / "report.json").read_text())
    assert d["compliant"] is True and d["formation"]["goal_met"] is True
    assert (out / "report.png").read_bytes()[:4] == b"\x89PNG"
    lines = rep.summary_lines()
    assert any("pairwise-distance RMS" in s for s in lines) and lines[-1].endswith("compliant")


def test_report_flags_a_flown_violation(short_flight) -> None:
    """The verdict is not a rubber stamp: the same flight with 1.5 s of 60 degree bank (beyond
    the c172p's 35 + 3 degrees) in the simulator's record is non-compliant, exit 1."""
    rec, _ = short_flight
    states = list(rec.flown["b"])
    bad = [
        dataclasses.replace(s, roll_rad=math.radians(60.0)) if 6.0 <= s.t_s <= 7.5 else s
        for s in states
    ]
    doctored = dataclasses.replace(rec, flown={**rec.flown, "b": bad})
    rep = build_report(doctored)
    assert not rep.compliant and rep.exit_code == 1
    vb = next(v for v in rep.vehicles if v.id == "b")
    assert vb.compliance.violated == ["bank"]
    assert all(v.compliance.compliant for v in rep.vehicles if v.id != "b")
    assert any("VIOLATED bank" in s for s in rep.summary_lines())


def test_report_flags_an_inadmissible_setpoint(short_flight) -> None:
    rec, _ = short_flight
    log = rec.commands["c"]
    fast = dataclasses.replace(log, airspeed_mps=[*log.airspeed_mps[:-1], 80.0])
    rep = build_report(dataclasses.replace(rec, commands={**rec.commands, "c": fast}))
    vc = next(v for v in rep.vehicles if v.id == "c")
    assert not vc.setpoints_ok and vc.setpoints_bad >= 1
    assert rep.exit_code == 1


def test_sim_cli_paced_run(tmp_path: Path) -> None:
    """--speedup paces the lock step: a 2 s guided stretch at 4x takes >= 0.5 s of wall time."""
    out = tmp_path / "paced"
    r = _cli("sim", str(FORMATION), "--speedup", "4", "--duration", "6", "--out", str(out))
    assert r.returncode == 0, r.stderr
    d = json.loads((out / "report.json").read_text())
    f = d["flight"]
    assert f["speedup"] == 4.0
    sim_s = f["t_end_s"] - f["t_guided_s"]
    assert sim_s > 1.0
    assert f["wall_s"] >= 0.95 * sim_s / 4.0
    assert f["real_time_factor"] <= 4.4
    assert "sim s" in r.stderr  # the progress bar
    for name in ("flight.tlog", "plan.json", "report.json", "report.png"):
        assert (out / name).is_file(), name


@pytest.mark.parametrize("profile", ["ardupilot-heading", "px4"])
def test_sim_cli_other_profiles(tmp_path: Path, profile: str) -> None:
    out = tmp_path / profile
    r = _cli(
        "sim",
        str(FORMATION),
        "--profile",
        profile,
        "--duration",
        "40",
        "--out",
        str(out),
        "--quiet",
    )
    assert r.returncode == 0, r.stdout + r.stderr
    d = json.loads((out / "report.json").read_text())
    assert d["profile"] == profile and d["compliant"] is True
    if profile == "px4":
        assert d["formation"]["rms_m"] < 5.0  # measured ~0.05 m: no GUIDED-entry transient
    else:
        # known shortfall: by GUIDED_CHANGE_HEADING the formation is loose (measured 10-50 m
        # RMS over 40-60 s): near zero commanded turn rate the heading profile's lateral
        # acceleration limit is ~0.3 m/s^2 (~2 deg of bank), so heading corrections are slow
        # and the cross-track loop rings; it stays compliant, which is what is asserted
        assert math.isfinite(d["formation"]["rms_m"])


def test_sim_cli_bad_input(tmp_path: Path) -> None:
    r = _cli("sim", str(tmp_path / "missing.yaml"))
    assert r.returncode == 2 and "Traceback" not in r.stderr
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\n")
    r = _cli("sim", str(bad), "--out", str(tmp_path / "o"))
    assert r.returncode == 2
    assert f"{bad}:1: origin: required field missing" in r.stderr
    assert not (tmp_path / "o").exists()  # nothing half-written
    r = _cli("sim", str(FORMATION), "--speedup", "-3")
    assert r.returncode == 2 and "--speedup" in r.stderr
    # a link the SITL cannot serve: one located line, exit 2
    tcp = tmp_path / "tcp.yaml"
    tcp.write_text(FORMATION.read_text().replace("udpout:127.0.0.1:14561", "tcp:127.0.0.1:5760", 1))
    r = _cli("sim", str(tcp), "--out", str(tmp_path / "t"))
    assert r.returncode == 2, r.stderr
    assert "vehicles[0].link" in r.stderr and "Traceback" not in r.stderr

"""The ground process killed mid-flight and restarted: ``skyform fly --confirm --resume DIR``.

Real processes only: ``skyform sitl`` serves the fleet (real time, UDP), ``skyform fly
--confirm`` flies it and is killed with SIGKILL mid-plan, a few seconds pass with no bridge at
all (each vehicle holds GUIDED: its last roll override for 3 s, then ArduPlane's own loiter at
the fallback point the bridge kept next to it), then ``skyform fly --confirm --resume DIR``
picks the flight up at the current plan time from measured state.  Checked: the first run's
log was put under its final name and replays (``skyform replay``), both logs are compliant,
the vehicles were safe when the bridge came back (GUIDED, airborne at the planned altitude,
above v_min, near their plan), every vehicle rejoined, and the second run's report.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from _ports import formation_on_free_ports

from autopilot_bridge.tlog import read_tlog

ROOT = Path(__file__).resolve().parents[2]


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "mission", *args]


def _replay(tlog: Path, plan: Path) -> tuple[int, dict]:
    r = subprocess.run(
        _cli("replay", str(tlog), "--plan", str(plan), "--json"),
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
        check=False,
    )
    return r.returncode, json.loads(r.stdout) if r.stdout.strip().startswith("{") else {}


def test_resume_refuses_a_folder_that_never_flew(tmp_path: Path) -> None:
    mission = formation_on_free_ports(tmp_path)[0]
    empty = tmp_path / "nothing"
    empty.mkdir()
    r = subprocess.run(
        _cli("fly", str(mission), "--confirm", "--resume", str(empty)),
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
        check=False,
    )
    assert r.returncode == 2 and "Traceback" not in r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "flight.json" in lines[0] and "never started" in lines[0]
    assert list(empty.iterdir()) == []


@pytest.mark.sitl
@pytest.mark.slow
def test_fly_killed_mid_flight_resumes_from_telemetry(tmp_path: Path) -> None:
    mission = formation_on_free_ports(tmp_path)[0]
    out = tmp_path / "flight"
    sitl = subprocess.Popen(
        _cli("sitl", str(mission), "--processes", "1"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
    )
    try:
        time.sleep(3.0)  # the fleet is up and cruising (FBWA, wings level)
        first = subprocess.Popen(
            _cli(
                "fly",
                str(mission),
                "--confirm",
                "--out",
                str(out),
                "--modes",
                "FBWA,GUIDED",
                "--duration",
                "70",
            ),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=ROOT,
        )
        started = out / "flight.json"
        deadline = time.monotonic() + 60
        while not started.exists() and time.monotonic() < deadline and first.poll() is None:
            time.sleep(0.1)
        assert started.exists(), first.communicate(timeout=10)
        t_start = json.loads(started.read_text())["plan_start_unix"]
        time.sleep(max(0.0, t_start + 25.0 - time.time()))  # kill at plan t = 25 s
        os.kill(first.pid, signal.SIGKILL)
        first.wait(10)
        t_kill = time.time() - t_start
        assert first.returncode == -signal.SIGKILL
        part = out / ".flight.tlog.part"
        assert part.exists() and not (out / "flight.tlog").exists()
        time.sleep(4.0)  # no bridge at all: the vehicles are on their own
        second = subprocess.run(
            _cli("fly", str(mission), "--confirm", "--resume", str(out)),
            capture_output=True,
            text=True,
            cwd=ROOT,
            timeout=180,
            check=False,
        )
    finally:
        sitl.send_signal(signal.SIGINT)
        try:
            sitl.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            sitl.kill()
    say = second.stdout + second.stderr
    assert second.returncode == 0, say
    assert "the interrupted run's log is flight.tlog" in say
    assert say.count("rejoins the plan") == 4 and "cannot rejoin" not in say
    # the first log: recovered under its final name, nothing lost up to the kill, replays
    tlog1, tlog2 = out / "flight.tlog", out / "flight-2.tlog"
    assert tlog1.exists() and not part.exists() and tlog2.exists()
    rc1, rep1 = _replay(tlog1, out / "plan.json")
    rc2, rep2 = _replay(tlog2, out / "plan.json")
    assert rc1 == 0, rep1["compliance"]  # the first run, up to the kill: compliant
    assert rep2["vehicles"], rep2
    v1 = {v["id"]: v for v in rep1["vehicles"]}
    v2 = {v["id"]: v for v in rep2["vehicles"]}
    for vid in "abcd":
        # the first log reaches (within a record flush) the moment of the kill
        assert v1[vid]["t_end_s"] > t_kill - 0.5, (vid, v1[vid]["t_end_s"], t_kill)
        # the second picks up after the gap, on the same plan clock
        assert t_kill + 3.0 < v2[vid]["t_start_s"] < t_kill + 15.0
        assert v2[vid]["modes"][0]["mode"] == "GUIDED"  # nobody fell out of GUIDED meanwhile
    # safe when the bridge came back: airborne at the planned height, flying, near the plan
    by_sysid: dict[int, list] = {}
    for rec in read_tlog(tlog2):
        m = rec.msg
        if m.get_type() == "GLOBAL_POSITION_INT" and m.get_srcSystem() in (1, 2, 3, 4):
            by_sysid.setdefault(m.get_srcSystem(), []).append(m)
    for sysid, ms in by_sysid.items():
        first_fix = ms[0]
        assert abs(first_fix.relative_alt * 1e-3 - 300.0) < 20.0, (sysid, first_fix)
        v = (first_fix.vx**2 + first_fix.vy**2) ** 0.5 / 100.0
        assert 30.0 <= v <= 55.0, (sysid, v)
    rep = json.loads((out / "report-2.json").read_text())
    assert rep["complete"] and all(s["admissible"] for s in rep["setpoints"].values())
    assert rep["formation"]["rms_m"] < 15.0
    # the resumed flight is compliant too (it used to fly 2-3 m inside r_min for ~2 s rejoining
    # from ~90 m ahead: the tracker capped the turn rate at the commanded speed, not the flown)
    bad = {
        vid: [n for n, c in v["checks"].items() if not c["ok"]]
        for vid, v in rep2["compliance"]["vehicles"].items()
    }
    assert rc2 == 0 and rep["compliant"], bad

"""``skyform replay``: a real SITL flight's tlog, and logs the bridge did not write."""

from __future__ import annotations

import dataclasses
import json
import math
import socket
import struct
import subprocess
import sys
import time

import numpy as np
import pytest
from _bridge_sitl import fly_for, flying, mission
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot_bridge.bridge import setpoints_from_plan
from autopilot_bridge.replay import load_flight, tracks_by_id
from mission.planfile import write_plan
from mission.verify.tracks import formation_error
from planner.core.plan import Plan, Track, VehiclePlan

W = math.radians(3.0)


def _turn_plan(spec, duration_s: float = 22.0, dt: float = 0.1) -> Plan:
    """Each vehicle: 4 s straight, then a standard-rate right turn, at 40 m/s and 300 m."""
    t = np.arange(0.0, duration_s + 1e-9, dt)
    # ramp the turn rate in at the envelope's turn acceleration
    ramp = np.clip((t - 4.0) * spec.vehicles[0].envelope.turn_accel_max_rps2 * 0.9, 0.0, W)
    w = np.where(t < 4.0, 0.0, ramp)
    vehicles = []
    for v in spec.vehicles:
        h = np.concatenate([[0.0], np.cumsum(w[:-1] * dt)])
        n = v.initial.north_m + np.concatenate([[0.0], np.cumsum(40.0 * np.cos(h[:-1]) * dt)])
        e = v.initial.east_m + np.concatenate([[0.0], np.cumsum(40.0 * np.sin(h[:-1]) * dt)])
        tr = Track(t, n, e, np.full_like(t, 300.0), h, np.full_like(t, 40.0), w)
        vehicles.append(VehiclePlan(v.id, v.sysid, v.airframe, v.envelope, tr))
    return Plan(spec.name, dict(spec.origin), dt, vehicles)


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    d = tmp_path_factory.mktemp("flight")
    spec = mission(2)
    plan = _turn_plan(spec)
    write_plan(d / "plan.json", plan)
    with flying(spec, tlog=d / "flight.tlog") as (_rf, b):
        b.mark()  # plan t = 0
        fly_for(b, 22.0, lambda t: setpoints_from_plan(plan, t))
    return d, plan


def _cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "mission", "replay", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


@pytest.mark.sitl
def test_replay_rebuilds_tracks_and_compares_with_the_plan(flight):
    d, plan = flight
    fl = load_flight(d / "flight.tlog", plan.origin)
    assert fl.marked and sorted(fl.tracks) == [1, 2]
    flown = tracks_by_id(plan, fl)
    for vp in plan.vehicles:
        tr = flown[vp.id]
        assert -3.0 < tr.t_s[0] < 0.0 and tr.t_s[-1] > 20.0  # the log starts before the mark
        # t = 0 is the mark: the flown position then matches the plan's start
        n0, e0 = np.interp(0.0, tr.t_s, tr.north_m), np.interp(0.0, tr.t_s, tr.east_m)
        assert math.hypot(n0 - vp.track.north_m[0], e0 - vp.track.east_m[0]) < 60.0
    fe = formation_error(plan, flown)
    assert fe.pairs == (("v0", "v1"),)
    # the plan keeps the pair 100 m apart; the error is the flown distance minus that
    a, c = flown["v0"], flown["v1"]
    dist = np.hypot(
        np.interp(fe.t_s, a.t_s, a.north_m) - np.interp(fe.t_s, c.t_s, c.north_m),
        np.interp(fe.t_s, a.t_s, a.east_m) - np.interp(fe.t_s, c.t_s, c.east_m),
    )
    rms = float(np.sqrt(np.mean((dist - 100.0) ** 2)))
    assert fe.rms_total_m == pytest.approx(rms, rel=1e-3)
    assert fe.rms_total_m < 50.0  # open loop (no feedback): the spacing drifts, but slowly

    out = d / "out"
    r = _cli(str(d / "flight.tlog"), "--plan", str(d / "plan.json"), "--out", str(out), "--json")
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    assert rep["time_zero"] == "plan_start mark" and rep["origin_source"] == "plan"
    assert [v["id"] for v in rep["vehicles"]] == ["v0", "v1"]
    assert rep["compliance"]["compliant"] is True
    assert set(rep["compliance"]["vehicles"]) == {"v0", "v1"}
    assert rep["formation"]["rms_m"] == pytest.approx(fe.rms_total_m, rel=1e-6)
    assert json.loads((out / "replay.json").read_text()) == rep
    assert (out / "replay.png").stat().st_size > 10_000
    txt = _cli(str(d / "flight.tlog"), "--plan", str(d / "plan.json"))
    assert txt.returncode == 0 and "pairwise-distance RMS" in txt.stdout


@pytest.mark.sitl
def test_replay_judges_the_bank_against_the_plans_envelope(flight, tmp_path):
    """A plan whose envelope lowers only the bank limit is judged by that limit, as ``skyform
    sim`` judges it (replay used the airframe's default bank limit unless the stall speed or
    the minimum radius differed too)."""
    d, plan = flight
    low = math.radians(20.0)
    vehicles = [
        dataclasses.replace(vp, envelope=dataclasses.replace(vp.envelope, bank_max_rad=low))
        for vp in plan.vehicles
    ]
    write_plan(tmp_path / "plan.json", Plan(plan.mission, plan.origin, plan.dt_s, vehicles))
    r = _cli(str(d / "flight.tlog"), "--plan", str(tmp_path / "plan.json"), "--json")
    assert r.returncode in (0, 1), r.stderr
    rep = json.loads(r.stdout)
    fl = load_flight(d / "flight.tlog", plan.origin)
    for vp in plan.vehicles:
        ft = fl.tracks[vp.sysid]
        roll = np.abs(ft.roll_rad[np.isfinite(ft.roll_rad)])
        bank = rep["compliance"]["vehicles"][vp.id]["checks"]["bank"]
        tol = math.radians(3.0)  # ComplianceLimits.bank_tol_rad
        assert bank["worst_margin"] == pytest.approx(low + tol - float(roll.max()), abs=1e-9)


@pytest.mark.sitl
def test_replay_restreams_to_a_ground_station(flight):
    d, _ = flight
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    gcs.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    gcs.settimeout(30.0)  # the CLI analyses the log first
    port = gcs.getsockname()[1]
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "mission",
            "replay",
            str(d / "flight.tlog"),
            "--to",
            f"udpout:127.0.0.1:{port}",
            "--rate",
            "40",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    parser = mavlink.MAVLink(None)
    seen: dict[int, int] = {}
    t_first = time.monotonic()
    t_last = t_first
    try:
        while True:
            try:
                data, _ = gcs.recvfrom(65535)
            except TimeoutError:
                break
            gcs.settimeout(1.0)
            t_last = time.monotonic()
            for m in parser.parse_buffer(data) or []:
                seen[m.get_srcSystem()] = seen.get(m.get_srcSystem(), 0) + 1
    finally:
        _out, err = proc.communicate(timeout=60)
        gcs.close()
    assert proc.returncode == 0
    sent = int(err.split("re-streamed ")[1].split()[0])
    assert set(seen) == {1, 2}  # the vehicles only, not the bridge
    assert sum(seen.values()) == sent > 400
    # paced at 40x the recorded time: a ~25 s log takes about 0.6 s
    assert 0.3 < t_last - t_first < 5.0


def _foreign_log(path) -> None:
    """A log from 'another ground station': sysid 5, position + attitude but no VFR_HUD, a 3 s
    gap, an unknown message, and a truncated last record."""
    mav = mavlink.MAVLink(None, srcSystem=5, srcComponent=1)
    t0 = time.time()
    out = []

    def rec(t, m):
        out.append(struct.pack(">Q", int((t0 + t) * 1e6)) + bytes(m.pack(mav)))

    for i in range(120):
        t = i * 0.1
        if 5.0 <= t < 8.0:
            continue  # the gap
        rec(t, mav.heartbeat_encode(1, 3, 129, 15, 4))
        rec(
            t,
            mav.global_position_int_encode(
                int(t * 1000), 470000000 + i * 36, 80000000, 800000, 300000, 4000, 0, 0, 0
            ),
        )
        rec(t, mav.attitude_encode(int(t * 1000), 0.0, 0.05, 0.0, 0.0, 0.0, 0.0))
        if i == 30:
            out.append(
                struct.pack(">Q", int((t0 + t) * 1e6))
                + bytes([0xFD, 2, 0, 0, 1, 5, 1, 0x10, 0x27, 0x01, 7, 7, 1, 2])
            )
    out.append(struct.pack(">Q", int((t0 + 12) * 1e6)) + b"\xfd\x1c\x00")
    path.write_bytes(b"".join(out))


def test_replay_of_a_foreign_truncated_log(tmp_path):
    p = tmp_path / "other.tlog"
    _foreign_log(p)
    r = _cli(str(p), "--json")
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    assert rep["origin_source"].startswith("first fix")
    (v,) = rep["vehicles"]
    assert v["sysid"] == 5 and v["missing_streams"] == ["VFR_HUD"]
    assert len(v["gaps"]) == 1 and v["gaps"][0]["length_s"] == pytest.approx(3.1, abs=0.05)
    assert rep["log"]["unknown_skipped"] == 1 and rep["log"]["truncated_at_byte"] > 0
    notes = " ".join(rep["notes"])
    assert "no VFR_HUD stream" in notes and "truncated last record" in notes
    assert "no position for 3.1 s" in notes


def test_replay_bad_input_exits_2_with_the_offset(tmp_path):
    p = tmp_path / "junk.tlog"
    p.write_bytes(b"\x00" * 8 + b"PK\x03\x04 this is a zip file" * 4)
    r = _cli(str(p))
    assert r.returncode == 2
    assert r.stderr.strip().startswith(f"{p}: byte 0: not a tlog")
    assert "Traceback" not in r.stderr
    r = _cli(str(tmp_path / "missing.tlog"))
    assert r.returncode == 2 and "no such file" in r.stderr

"""Formation flights against the real ArduPlane SITL through ``skyform fly --confirm``.

Shared by the acceptance tests (tests/real_autopilot/test_real_arduplane_flights.py) and the
closed-loop benchmark against the real autopilot (benchmarks/bench_real_arduplane.py).  The flow
is what a user of ArduPilot does, with the real binaries and the real CLI:

1. one ``arduplane`` process per vehicle (:mod:`sim.arduplane`), homes laid out like the
   formation's slots (heading north), so the take-offs, started together, fly the formation;
2. TAKEOFF mode, arm, climb, GUIDED holding course north and climbing to the start height,
   then herded into the slots by small speed and course trims (take-offs a fraction of a
   second apart leave metres of error; :func:`sim.arduplane.herd_into_formation`), all on each
   autopilot's own SERIAL1: the harness's channel, also recorded as a tlog of what the
   autopilot reported, whatever happens on the bridge's link;
3. a mission file written with the vehicles' starts where they will be when ``fly`` takes over
   (their positions now, dead-reckoned over ``fly``'s start-up), then ``skyform fly MISSION
   --confirm`` as a subprocess over UDP (through :class:`sim.relay.UdpRelay`: loss, delay, a
   cut) or TCP (ArduPilot's own TCP server);
4. after ``fly`` exits the autopilots keep flying (loitering) and are recorded a while longer.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from planner.core.frames import LocalFrame
from sim.arduplane import (
    ArduPlaneSitl,
    Home,
    free_udp_port,
    herd_into_formation,
    start_fleet,
    takeoff_to_guided,
)
from sim.relay import UdpRelay

ORIGIN = LocalFrame(46.9125, 7.4990, 510.0)
#: seconds from writing the mission to ``fly``'s plan t = 0 (imports, planning, checks): the
#: vehicles' starts are dead-reckoned this far (measured 1.9-2.1 s on this machine)
FLY_STARTUP_S = 2.0


@dataclass
class RealFlight:
    """What one flight left behind.

    Attributes:
        fleet: the autopilot processes (stopped when the flight is over).
        mission: the mission file flown.
        out: ``fly``'s output folder (flight.tlog, plan.json, report.json).
        returncode, stdout, stderr: of ``skyform fly``.
        report: report.json, parsed (None when fly wrote none).
        observed: sysid -> the tlog recorded on each autopilot's own channel (SERIAL1).
        mark_unix_s: Unix time of plan t = 0 (the bridge's plan_start mark), nan if none.
        cut_unix_s: Unix time the relay cut the link, nan if no cut.
        relays: vehicle id -> its relay (UDP flights).
        wall_s: wall time of the ``fly`` run, s.
        cpu_s: CPU time of the ``fly`` process, s.
        autopilot_cpu_s: CPU time the autopilot processes spent during the ``fly`` run, s.
        herd_error_m: largest slot error when the herding before ``fly`` ended, m.
    """

    fleet: list[ArduPlaneSitl]
    mission: Path
    out: Path
    returncode: int = -1
    stdout: str = ""
    stderr: str = ""
    report: dict[str, Any] | None = None
    observed: dict[int, Path] = field(default_factory=dict)
    mark_unix_s: float = math.nan
    cut_unix_s: float = math.nan
    relays: dict[str, UdpRelay] = field(default_factory=dict)
    wall_s: float = math.nan
    cpu_s: float = math.nan
    autopilot_cpu_s: float = math.nan
    herd_error_m: float = math.nan


def _proc_cpu_s(pid: int) -> float:
    """utime + stime of a running process (Linux /proc), s; nan elsewhere."""
    import os

    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return math.nan


def _children_cpu_s() -> float:
    import resource

    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def homes_for(slots: dict[str, tuple[float, float]]) -> list[Home]:
    """Homes at the slots (forward_m, right_m) of a formation heading north from the origin."""
    out = []
    for f, r in slots.values():
        lat, lon, _ = ORIGIN.to_geodetic(f, r, 0.0)
        out.append(Home(lat, lon, ORIGIN.alt_m, 0.0))
    return out


def _mark_time(tlog: Path) -> float:
    from autopilot_bridge.tlog import read_tlog

    for rec in read_tlog(str(tlog)):
        m = rec.msg
        if m.get_type() == "STATUSTEXT" and "plan_start" in str(m.text):
            return float(rec.t_s)
    return math.nan


def fly_formation(
    tmp: Path,
    *,
    slots: dict[str, tuple[float, float]],
    waypoints: list[dict[str, float]],
    airframe: str,
    cruise_mps: float = 20.0,
    start_up_m: float = 70.0,
    envelope: dict[str, float] | None = None,
    link: str | dict[str, str] = "udp",
    loss: float = 0.0,
    cut: tuple[str, float] | None = None,
    observe_after_s: float = 0.0,
    fly_args: tuple[str, ...] = (),
    timeout_s: float = 600.0,
) -> RealFlight:
    """Fly a rigid formation of real ArduPlanes through ``skyform fly --confirm``.

    Args:
        tmp: a folder for the mission, fly's output and the recordings.
        slots: vehicle id -> (forward_m, right_m); the first is the lead.
        waypoints: the formation's waypoints relative to the lead's start (north_m, east_m,
            optional up_m, absolute local altitude).
        airframe: every vehicle's airframe (``custom`` with ``envelope``).
        cruise_mps: the formation's cruise airspeed.
        start_up_m: height above the origin the vehicles start the plan at.
        envelope: envelope overrides for every vehicle (mission-file names).
        link: ``udp`` (through a relay per vehicle) or ``tcp`` (ArduPilot's TCP server), for
            every vehicle or by vehicle id.
        loss: datagram loss per direction on every relay (UDP only).
        cut: (vehicle id, plan time s): cut that vehicle's relay both ways then.
        observe_after_s: keep recording this long after ``fly`` exits, s.
        fly_args: extra ``skyform fly`` arguments.
        timeout_s: give up on ``fly`` after this long, s.
    """
    ids = list(slots)
    fleet: list[ArduPlaneSitl] = []
    relays: dict[str, UdpRelay] = {}
    try:
        kinds = {v: link for v in ids} if isinstance(link, str) else dict(link)
        serial0: list[str | None] = []
        links: list[str] = []
        for vid in ids:
            if kinds[vid] == "udp":
                gp = free_udp_port()
                relays[vid] = UdpRelay(gp, loss=loss, seed=len(relays)).start()
                serial0.append(f"udpclient:127.0.0.1:{relays[vid].vehicle_port}")
                links.append(f"udpin:127.0.0.1:{gp}")
            elif kinds[vid] == "tcp":
                serial0.append("tcp:0")
                links.append("")
            else:
                raise ValueError(f"link: udp or tcp, got {kinds[vid]!r}")
        keep = bool(os.environ.get("SKYFORM_KEEP_ARDUPLANE_DIRS"))  # debugging: logs/, output
        fleet = start_fleet(homes_for(slots), serial0=serial0, speedup=10.0, keep_dir=keep)
        links = [lk or f"tcp:127.0.0.1:{v.tcp_port}" for lk, v in zip(links, fleet, strict=True)]
        flight = RealFlight(fleet, tmp / "mission.yaml", tmp / "out", relays=relays)
        takeoff_to_guided(fleet, climb_m=30.0, course_deg=0.0, alt_rel_m=start_up_m)
        for v in fleet:
            flight.observed[v.sysid] = tmp / f"observed_{v.sysid}.tlog"
            v.start_recording(flight.observed[v.sysid])
        # take-offs a fraction of a second apart put a vehicle metres off its slot: herd them
        # in (speed and course trims in GUIDED, as a pilot would), then let them settle
        flight.herd_error_m = herd_into_formation(
            fleet, list(slots.values()), cruise_eas_mps=cruise_mps / 1.029, course_deg=0.0
        )
        end = time.monotonic() + 40.0
        while time.monotonic() < end:
            time.sleep(0.5)
            pos = [v.latest.get("GLOBAL_POSITION_INT") for v in fleet]
            if all(
                p is not None
                and abs(p.relative_alt * 1e-3 - start_up_m) < 2.0
                and abs(((p.hdg * 0.01 + 180.0) % 360.0) - 180.0) < 2.0
                for p in pos
            ):
                break
        lead = fleet[0].latest["GLOBAL_POSITION_INT"]
        n0, e0, _ = ORIGIN.to_local(lead.lat * 1e-7, lead.lon * 1e-7, lead.alt * 1e-3)
        vn = lead.vx * 0.01  # cm/s -> m/s, ground velocity north
        n0 += vn * FLY_STARTUP_S
        vehicles = []
        for (vid, (f, r)), v, lk in zip(slots.items(), fleet, links, strict=True):
            ent: dict[str, Any] = {
                "id": vid,
                "sysid": v.sysid,
                "airframe": airframe,
                "initial": {
                    "north_m": round(n0 + f, 2),
                    "east_m": round(e0 + r, 2),
                    "up_m": start_up_m,
                    "heading_deg": 0.0,
                    "airspeed_mps": cruise_mps,
                },
                "link": lk,
            }
            if envelope:
                ent["envelope"] = dict(envelope)
            vehicles.append(ent)
        wps = []
        for w in waypoints:
            d = {"north_m": round(n0 + w["north_m"], 2), "east_m": round(e0 + w["east_m"], 2)}
            if "up_m" in w:
                d["up_m"] = w["up_m"]
            wps.append(d)
        mission = {
            "name": "real_arduplane",
            "origin": {"lat_deg": ORIGIN.lat_deg, "lon_deg": ORIGIN.lon_deg, "alt_m": 510.0},
            "vehicles": vehicles,
            "mission": {
                "type": "rigid_formation",
                "dt_s": 0.5,
                "duration_max_s": 600,
                "cruise_mps": cruise_mps,
                "acceptance_radius_m": 150,
                "waypoints": wps,
                "offsets": {k: {"forward_m": f, "right_m": r} for k, (f, r) in slots.items()},
            },
        }
        flight.mission.write_text(yaml.safe_dump(mission, sort_keys=False))
        cmd = [sys.executable, "-m", "mission", "fly", str(flight.mission), "--confirm"]
        cmd += ["--out", str(flight.out), *fly_args]
        for v in fleet:  # an autopilot that died (a panic, an abort) is the harness's news
            if not v.alive():
                tail = (v.workdir / "arduplane.out").read_text(errors="replace")[-600:]
                raise RuntimeError(f"arduplane sysid {v.sysid} exited before fly: {tail}")
        t_start = time.time()
        cpu0 = _children_cpu_s()
        ap0 = sum(_proc_cpu_s(v.proc.pid) for v in fleet if v.proc is not None)
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        cutter = None
        if cut is not None:
            vid, at = cut

            def do_cut() -> None:
                relays[vid].cut()
                flight.cut_unix_s = time.time()

            cutter = threading.Timer(FLY_STARTUP_S + at, do_cut)
            cutter.start()
        try:
            flight.stdout, flight.stderr = proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            flight.stdout, flight.stderr = proc.communicate()
        finally:
            if cutter is not None:
                cutter.cancel()
        flight.wall_s = time.time() - t_start
        for v in fleet:
            if not v.alive():
                tail = (v.workdir / "arduplane.out").read_text(errors="replace")[-600:]
                flight.stderr += f"\n[harness] arduplane sysid {v.sysid} exited: {tail}"
        flight.returncode = proc.returncode
        flight.cpu_s = _children_cpu_s() - cpu0
        flight.autopilot_cpu_s = (
            sum(_proc_cpu_s(v.proc.pid) for v in fleet if v.proc is not None) - ap0
        )
        if observe_after_s > 0:
            time.sleep(observe_after_s)
        for v in fleet:
            v.stop_recording()
        rp = flight.out / "report.json"
        if rp.is_file():
            flight.report = json.loads(rp.read_text())
        tl = flight.out / "flight.tlog"
        if tl.is_file():
            flight.mark_unix_s = _mark_time(tl)
        return flight
    finally:
        for v in fleet:
            v.stop()
        for r in relays.values():
            r.close()

"""``skyform fly MISSION [--confirm]``: fly real vehicles through the bridge, closed loop.

The same guidance as ``skyform sim`` (a :class:`planner.tracking.Tracker` per vehicle on the
bridge's telemetry, every setpoint inside the envelope), at the mission's connection strings and
in real time.  Before anything is commanded every vehicle is checked, and the command refuses to
start (exit 2, one line per problem) when a vehicle

* is missing: no HEARTBEAT within ``--timeout`` seconds (or the wrong autopilot family);
* (before any link is opened) its plan does not reach the mission's goal within
  ``duration_max_s``;
* is in an unexpected mode (``--modes``; by default modes in which an autopilot flies the
  aircraft: GUIDED, LOITER, CIRCLE, AUTO, CRUISE, FBWB for ArduPlane; OFFBOARD, AUTO.LOITER,
  AUTO.MISSION for PX4), or disarmed (``fly`` takes over airborne vehicles; it never arms);
* is far from where the plan starts it (``--start-tolerance`` metres, horizontally or in
  altitude);
* has envelope parameters that contradict the plan (AIRSPEED_MIN/MAX, the roll limit:
  :meth:`autopilot_bridge.Bridge.check_envelopes`).

Without ``--confirm`` it only runs these checks and says what it would do (exit 0 when all pass).
With ``--confirm`` it switches every vehicle to the guided mode, flies the plan (or
``--duration`` seconds of it), leaves the vehicles loitering, and writes ``flight.tlog``,
``plan.json`` and ``report.json`` (the tlog re-analysed as ``skyform replay`` does, plus the
admissibility of every setpoint sent) into ``--out``.  Exit 0 compliant, 1 not.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from mission.errors import EXIT_OK, EXIT_VIOLATION, InputError, Problem

#: modes in which an autopilot (not a pilot, not a failsafe) flies the aircraft
DEFAULT_MODES = {
    "ardupilot": ("GUIDED", "LOITER", "CIRCLE", "AUTO", "CRUISE", "FBWB"),
    "px4": ("OFFBOARD", "AUTO.LOITER", "AUTO.MISSION"),
}


def _positive(text: str) -> float:
    try:
        x = float(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from e
    if not (x > 0 and math.isfinite(x)):
        raise argparse.ArgumentTypeError(f"must be a positive finite number, got {text!r}")
    return x


def _rate(text: str) -> float:
    x = _positive(text)
    if not 5.0 <= x <= 50.0:
        raise argparse.ArgumentTypeError(f"must be within 5..50 Hz, got {text!r}")
    return x


def preflight(bridge: Any, spec: Any, plan: Any, args: argparse.Namespace) -> list[str]:
    """Check every vehicle (see the module docstring); one line per problem."""
    from autopilot_bridge.ardupilot import request_streams
    from autopilot_bridge.link import LinkError
    from autopilot_bridge.telemetry import MAV_MODE_FLAG_SAFETY_ARMED, mode_name

    family = "px4" if args.profile == "px4" else "ardupilot"
    modes = (
        tuple(m.strip().upper() for m in args.modes.split(",") if m.strip())
        if args.modes
        else DEFAULT_MODES[family]
    )
    expected_ap = 12 if family == "px4" else 3
    problems: list[str] = []
    present = []
    deadline = time.monotonic() + args.timeout
    for v in spec.vehicles:
        link = bridge.link(v.id)
        try:
            hb = link.wait_heartbeat(max(0.0, deadline - time.monotonic()))
        except LinkError:
            problems.append(
                f"vehicle {v.id} (sysid {v.sysid}, {v.link}): missing: no HEARTBEAT within "
                f"{args.timeout:g} s"
            )
            continue
        if hb.autopilot != expected_ap:
            problems.append(
                f"vehicle {v.id} (sysid {v.sysid}): HEARTBEAT autopilot {hb.autopilot}, expected "
                f"{expected_ap} for profile {args.profile}"
            )
            continue
        mode = mode_name(hb.autopilot, hb.custom_mode)
        if mode not in modes:
            problems.append(
                f"vehicle {v.id} (sysid {v.sysid}): in mode {mode}, expected one of "
                f"{', '.join(modes)}"
            )
        if not hb.base_mode & MAV_MODE_FLAG_SAFETY_ARMED:
            problems.append(
                f"vehicle {v.id} (sysid {v.sysid}): disarmed (fly takes over airborne vehicles "
                "and never arms)"
            )
        present.append(v)
    for v in present:  # positions: ask for the streams the bridge uses (real ArduPlane needs it)
        if family == "ardupilot":
            try:
                request_streams(bridge.profile(v.id).ctx)
            except Exception as e:  # a refusal is reported below as a missing position
                problems.append(f"vehicle {v.id}: telemetry request failed: {e}")
    by_id = {vp.id: vp for vp in plan.vehicles}
    pos_deadline = time.monotonic() + args.timeout
    for v in present:
        st = bridge.state(v.id)
        while st is None and time.monotonic() < pos_deadline:
            time.sleep(0.02)
            st = bridge.state(v.id)
        if st is None:
            problems.append(f"vehicle {v.id}: no position (GLOBAL_POSITION_INT) within the timeout")
            continue
        tr = by_id[v.id].track
        d = math.hypot(st.north_m - tr.north_m[0], st.east_m - tr.east_m[0])
        dz = st.up_m - tr.up_m[0]
        if d > args.start_tolerance or abs(dz) > args.start_tolerance:
            problems.append(
                f"vehicle {v.id}: {d:.0f} m from its plan start horizontally, {dz:+.0f} m in "
                f"altitude (tolerance {args.start_tolerance:g} m)"
            )
    if present:
        found = bridge.check_envelopes(timeout_s=min(args.timeout, 5.0))
        for v in present:
            for msg in found.get(v.id, []):
                problems.append(f"vehicle {v.id} (sysid {v.sysid}): {msg}")
    return problems


def _fly(bridge: Any, plan: Any, args: argparse.Namespace) -> tuple[dict[str, Any], float]:
    """Prepare, fly the plan in real time; the setpoint logs (by vehicle id) and the monotonic
    time of plan t = 0."""
    from autopilot_bridge import Setpoint as BridgeSetpoint
    from mission.flight import CommandLog, _measured, plan_end_s
    from planner.tracking import AUTOPILOT_GAINS, Tracker
    from planner.tracking import Setpoint as TrackSetpoint

    bridge.prepare(timeout_s=args.timeout, require_all=True)
    t0 = time.monotonic()
    bridge.mark()  # plan t = 0: lets `skyform replay` align flown and planned time
    by_id = {vp.id: vp for vp in plan.vehicles}
    trackers = {}
    logs = {vid: CommandLog() for vid in by_id}
    for vid in bridge.active():
        vp = by_id[vid]
        env = vp.envelope
        st = bridge.state(vid)
        v0 = st.airspeed_mps if st is not None and math.isfinite(st.airspeed_mps) else None
        v0 = float(np.clip(v0 or vp.track.airspeed_mps[0], env.v_min_mps, env.v_max_mps))
        # the profile's hold went out before plan t = 0 (when the vehicle's prepare ended)
        hold = TrackSetpoint(-1.0 / args.rate, v0, 0.0, float(vp.track.up_m[0]), 0.0, 0.0)
        trackers[vid] = Tracker(env, vp.track, AUTOPILOT_GAINS, last=hold)
        logs[vid].add(hold)
    t_end = plan_end_s(plan) if args.duration is None else min(plan_end_s(plan), args.duration)
    dt = 1.0 / args.rate
    k = 1
    while trackers:
        t = k * dt
        if t > t_end + 1e-9:
            break
        lag = t0 + t - time.monotonic()
        if lag > 0:
            time.sleep(lag)
        states = bridge.states()
        batch = {}
        for vid, trk in trackers.items():
            st = states.get(vid)
            if st is None:
                continue
            m = _measured(st)
            # live: the measurement's plan time is its arrival on our clock
            m = type(m)(
                st.t_s - t0, m.north_m, m.east_m, m.course_rad, m.heading_rad, m.airspeed_mps
            )
            sp = trk.update(m, t_cmd_s=t)
            logs[vid].add(sp)
            batch[vid] = BridgeSetpoint(sp.airspeed_mps, sp.turn_rate_rps, sp.up_m, None, t)
        if batch:
            bridge.submit(batch)
        for ev in bridge.poll_losses():
            trackers.pop(ev.vehicle, None)
            print(f"fly: vehicle {ev.vehicle} lost: {ev.reason}", file=sys.stderr)
        k += 1
    return logs, t0


def run(args: argparse.Namespace) -> int:
    """Handler: check, then (with --confirm) fly; see the module docstring."""
    from autopilot_bridge import Bridge, BridgeConfig, LinkError, PrepareError, ProfileConfig
    from mission.commands.sim import plan_or_fail
    from mission.schema import load_mission

    # every pymavlink connection string (UDP, TCP, serial,BAUD): validation checked the syntax
    spec = load_mission(args.mission)
    if args.confirm:  # the outputs are checked before anything is planned or opened
        from mission.outputs import check_output_dir

        where = Path(args.out) if args.out else Path("out") / f"{spec.name}-fly"
        check_output_dir(where, "--out", ("flight.tlog", "plan.json", "report.json"))
    plan = plan_or_fail(spec, args.mission)
    if plan.extras.get("planning", {}).get("completed") is False:
        # real aircraft do not fly a plan that gives up at the time limit (an orbit that never
        # captures a waypoint, say): say so before anything is opened
        st = plan.extras["planning"]
        got = f" (waypoints reached {st['waypoints_reached']})" if "waypoints_reached" in st else ""
        raise InputError(
            Problem(
                args.mission,
                0,
                "mission",
                f"the plan does not reach the mission's goal within duration_max_s{got}: "
                "check skyform plan's output (a larger acceptance_radius_m or longer legs)",
            )
        )
    out = Path(args.out) if args.out else Path("out") / f"{spec.name}-fly"
    pc = ProfileConfig(
        rate_hz=args.rate,
        airspeed_is_eas=not args.tas,
        arm=False,
        prepare_timeout_s=args.timeout,
    )
    cfg = BridgeConfig(profile=args.profile, profile_config=pc)
    tlog = out / "flight.tlog" if args.confirm else None
    made_out = not out.exists()
    try:
        bridge = Bridge.from_mission(spec, cfg, tlog_path=tlog)
        bridge.start()
    except (OSError, ValueError, LinkError) as e:
        at = next(
            (f"vehicles.{i}.link" for i, v in enumerate(spec.vehicles) if v.link in str(e)),
            "vehicles.link",
        )
        if made_out and out.is_dir() and not any(out.iterdir()):
            out.rmdir()  # nothing was flown: leave no empty folder behind
        raise InputError(Problem(args.mission, 0, at, str(e))) from None
    logs: dict[str, Any] = {}
    t0 = math.nan
    try:
        problems = preflight(bridge, spec, plan, args)
        if problems:
            # refused before anything was commanded: leave no flight log behind
            if bridge.tlog is not None:
                bridge.tlog.abort()
            bridge.close(loiter=False)
            if made_out and out.is_dir() and not any(out.iterdir()):
                out.rmdir()
            raise InputError([Problem(args.mission, 0, "", p) for p in problems])
        dur = (
            float(plan.vehicles[0].track.t_s[-1])
            if args.duration is None
            else min(args.duration, float(plan.vehicles[0].track.t_s[-1]))
        )
        what = (
            f"fly: {len(spec.vehicles)} vehicles ready ({', '.join(v.id for v in spec.vehicles)}); "
            f"profile {args.profile}: switch to the guided mode and fly {dur:.0f} s of plan "
            f"{plan.mission} closed loop at {args.rate:g} Hz, then loiter"
        )
        if not args.confirm:
            print(what)
            print("fly: checks passed; nothing was commanded (add --confirm to fly)")
            bridge.close(loiter=False)
            return EXIT_OK
        print(what, flush=True)
        try:
            logs, t0 = _fly(bridge, plan, args)
        except PrepareError as e:
            raise InputError(Problem(args.mission, 0, "", f"vehicles not ready: {e}")) from None
    except BaseException:
        bridge.close(loiter=bool(bridge.active()))
        raise
    bridge.close()
    return _report(out, plan, logs, bridge, t0, airspeed_is_eas=not args.tas)


def _rms(x: np.ndarray) -> float | None:
    """RMS of the finite samples (None when there are none)."""
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x * x))) if x.size else None


def _report(
    out: Path, plan: Any, logs: dict[str, Any], bridge: Any, t0: float, airspeed_is_eas: bool
) -> int:
    from mission.atomic import write_text
    from mission.commands.replay import _table, analyse
    from mission.planfile import write_plan
    from mission.report import _setpoint_check

    write_plan(out / "plan.json", plan)
    lost = {e.vehicle: e.t_s - t0 for e in bridge.losses()}
    rep, _flight, verdict = analyse(
        str(out / "flight.tlog"), plan, airspeed_is_eas=airspeed_is_eas, lost_at_s=lost
    )
    rep["schema"] = "skyform.fly-report/1"
    setpoints = {}
    ok = verdict is None or verdict.ok
    for vp in plan.vehicles:
        good, bad, _worst, norm = _setpoint_check(vp.envelope, logs[vp.id].arrays())
        ok &= good
        arr = logs[vp.id].arrays()
        track_s = arr["t_s"] >= 0.0  # the tracker's errors over the plan (not the hold)
        setpoints[vp.id] = {
            "count": len(logs[vp.id].t_s),
            "cross_rms_m": _rms(arr["cross_m"][track_s]),
            "along_rms_m": _rms(arr["along_m"][track_s]),
            "admissible": good,
            "inadmissible": bad,
            "worst_normalised_margin": norm if math.isfinite(norm) else None,
        }
    rep["setpoints"] = setpoints
    rep["losses"] = [
        {"vehicle": e.vehicle, "kind": e.kind, "reason": e.reason, "t_s": lost[e.vehicle]}
        for e in bridge.losses()
    ]
    rep["compliant"] = bool(ok)  # every flown sample and every setpoint inside the envelope
    rep["complete"] = not rep["losses"]  # no vehicle left the formation
    write_text(out / "report.json", json.dumps(rep, indent=2, allow_nan=False) + "\n")
    print(_table(rep))
    for e in rep["losses"]:
        print(f"fly: vehicle {e['vehicle']} lost at t = {e['t_s']:.1f} s: {e['reason']}")
    verdict_s = "compliant" if ok else "NOT compliant"
    if rep["losses"]:
        verdict_s += f", {len(rep['losses'])} vehicle(s) lost"
    print(f"fly: {verdict_s}; wrote {out}/flight.tlog, plan.json, report.json")
    return EXIT_OK if ok and rep["complete"] else EXIT_VIOLATION


def register(sub: Any) -> None:
    """Add the ``fly`` verb."""
    p = sub.add_parser(
        "fly",
        help="fly real vehicles through the bridge (checks only without --confirm)",
        description=(
            "Check every vehicle at the mission's connection strings (present, expected mode, "
            "armed, near its plan start, autopilot envelope parameters consistent with the "
            "plan); with --confirm fly the plan closed loop through the bridge in real time. "
            "Exit 0 ok, 1 not compliant, 2 refused (one line per problem) or bad input."
        ),
    )
    p.add_argument("mission", metavar="MISSION", help="mission file (YAML)")
    p.add_argument("--confirm", action="store_true", help="really fly (default: checks only)")
    p.add_argument(
        "--profile",
        choices=("ardupilot", "ardupilot-heading", "px4"),
        default="ardupilot",
        help="autopilot profile (default ardupilot)",
    )
    p.add_argument(
        "--timeout",
        type=_positive,
        default=10.0,
        metavar="S",
        help="wait this long for each vehicle's heartbeat and position (default 10)",
    )
    p.add_argument("--modes", metavar="M1,M2", help="modes a vehicle may be in before take-over")
    p.add_argument(
        "--start-tolerance",
        type=_positive,
        default=500.0,
        metavar="M",
        help="largest distance from the plan's start, m (default 500)",
    )
    p.add_argument(
        "--rate", type=_rate, default=10.0, metavar="HZ", help="setpoint rate, 5-50 Hz (default 10)"
    )
    p.add_argument(
        "--duration",
        type=_positive,
        default=None,
        metavar="S",
        help="fly only the first S seconds of the plan",
    )
    p.add_argument("--out", metavar="DIR", help="output folder (default ./out/<mission>-fly)")
    p.add_argument(
        "--tas",
        action="store_true",
        help="the autopilot reports and takes true airspeed; default: equivalent airspeed, as "
        "ArduPlane (the real one and skyform's SITL)",
    )
    p.set_defaults(func=run)

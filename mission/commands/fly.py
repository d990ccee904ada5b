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

``--resume DIR`` picks up a flight whose ground process died: ``DIR/plan.json`` and
``DIR/flight.json`` (written before guidance starts) give the plan and its start on the wall
clock; the interrupted run's partial log is renamed into place; every vehicle within
``--start-tolerance`` of its reference (course within 90 degrees, altitude within 30 m) rejoins
at the current plan time from measured state, the others get the failsafe loiter (said on
stdout); the run writes ``flight-N.tlog`` (first record: the original plan start) and
``report-N.json`` beside the first.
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
    from autopilot_bridge.link import LinkError
    from autopilot_bridge.profiles import get_profile
    from autopilot_bridge.telemetry import MAV_MODE_FLAG_SAFETY_ARMED

    family = get_profile(args.profile).family  # mode names, the autonomous modes, the id
    modes = (
        tuple(m.strip().upper() for m in args.modes.split(",") if m.strip())
        if args.modes
        else family.autonomous_modes
    )
    expected_ap = family.mav_autopilot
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
        mode = family.mode_name(hb.custom_mode)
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
    for v in present:  # positions: ask for the streams the checks read (the profile knows)
        try:
            bridge.profile(v.id).request_preflight_streams()
        except LinkError as e:  # a refusal is reported below as a missing position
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
        if getattr(args, "resume", None):
            continue  # resuming mid-plan: where it is decides rejoin or loiter (_rejoin_problem)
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


#: rejoining a plan on resume: the capture margins beside ``--start-tolerance`` (the distance
#: from the reference the tracker captures from, as at a fresh start): a course it turns onto
#: within seconds, and the altitude band a plan's climb rate closes in seconds
REJOIN_COURSE_DEG = 90.0
REJOIN_UP_M = 30.0


def _rejoin_problem(vp: Any, st: Any, t_s: float, tolerance_m: float) -> str | None:
    """Why the vehicle at measured state ``st`` cannot rejoin its plan at plan time ``t_s``
    (None: it can): farther than ``tolerance_m`` from the reference horizontally (the same
    margin ``fly`` checks at a fresh start), more than :data:`REJOIN_COURSE_DEG` off its
    course, or :data:`REJOIN_UP_M` off its altitude."""
    from planner.core.frames import wrap_pi
    from planner.tracking import reference_at, reference_crab

    if st is None:
        return "no position"
    tr = vp.track
    if t_s >= float(tr.t_s[-1]):
        return f"the plan ended at t = {float(tr.t_s[-1]):.0f} s"
    n, e, up, h, _v, _w = reference_at(tr, t_s)
    chi = h + reference_crab(tr, t_s)
    dn, de = n - st.north_m, e - st.east_m
    along = dn * math.cos(chi) + de * math.sin(chi)
    cross = dn * math.sin(chi) - de * math.cos(chi)
    course = st.course_rad if math.isfinite(st.course_rad) else st.heading_rad
    dchi = math.degrees(abs(float(wrap_pi(chi - course))))
    out = []
    if math.hypot(along, cross) > tolerance_m:
        out.append(
            f"{math.hypot(along, cross):.0f} m from its reference ({along:+.0f} m along, "
            f"{cross:+.0f} m across; margin {tolerance_m:g} m)"
        )
    if dchi > REJOIN_COURSE_DEG:
        out.append(f"course {dchi:.0f} deg off (margin {REJOIN_COURSE_DEG:.0f} deg)")
    if abs(st.up_m - up) > REJOIN_UP_M:
        out.append(f"{st.up_m - up:+.0f} m in altitude (margin {REJOIN_UP_M:.0f} m)")
    return "; ".join(out) or None


def _fly(
    bridge: Any,
    plan: Any,
    args: argparse.Namespace,
    plan_start_unix: float | None = None,
    on_start: Any = None,
) -> tuple[dict[str, Any], float]:
    """Prepare, fly the plan in real time; the setpoint logs (by vehicle id) and the monotonic
    time of plan t = 0.

    ``plan_start_unix`` (s since the epoch): resume a plan that started then, at the current
    plan time, each vehicle from its measured state when it is within the capture margins
    (:func:`_rejoin_problem`), else loitered by the failsafe's loiter.  ``on_start(t_unix)``
    is called once plan t = 0 is fixed (a fresh flight)."""
    from autopilot_bridge import Setpoint as BridgeSetpoint
    from mission.flight import CommandLog, measured_state, plan_end_s
    from planner.tracking import AUTOPILOT_GAINS, Tracker
    from planner.tracking import Setpoint as TrackSetpoint

    bridge.prepare(timeout_s=args.timeout, require_all=True)
    if plan_start_unix is None:
        t0 = time.monotonic()
        bridge.mark()  # plan t = 0: lets `skyform replay` align flown and planned time
        if on_start is not None:
            on_start(time.time())
    else:  # the same instant on this process's monotonic clock
        t0 = time.monotonic() - (time.time() - plan_start_unix)
    t_from = time.monotonic() - t0 if plan_start_unix is not None else 0.0
    by_id = {vp.id: vp for vp in plan.vehicles}
    trackers = {}
    logs = {vid: CommandLog() for vid in by_id}
    for vid in bridge.active():
        vp = by_id[vid]
        env = vp.envelope
        st = bridge.state(vid)
        if plan_start_unix is not None:
            why = _rejoin_problem(vp, st, time.monotonic() - t0, args.start_tolerance)
            if why is not None:
                bridge.lose(vid, f"resume: outside the capture margins: {why}")
                print(f"fly: vehicle {vid} cannot rejoin the plan ({why}): loitering", flush=True)
                continue
            print(f"fly: vehicle {vid} rejoins the plan at t = {t_from:.1f} s", flush=True)
        v0 = st.airspeed_mps if st is not None and math.isfinite(st.airspeed_mps) else None
        v0 = float(np.clip(v0 or vp.track.airspeed_mps[0], env.v_min_mps, env.v_max_mps))
        # the profile's hold went out before the first setpoint (when its prepare ended)
        up0 = (
            float(np.interp(t_from, vp.track.t_s, vp.track.up_m))
            if plan_start_unix is not None
            else float(vp.track.up_m[0])
        )
        hold = TrackSetpoint(t_from - 1.0 / args.rate, v0, 0.0, up0, 0.0, 0.0)
        trackers[vid] = Tracker(env, vp.track, AUTOPILOT_GAINS, last=hold)
        logs[vid].add(hold)
    t_end = plan_end_s(plan) if args.duration is None else min(plan_end_s(plan), args.duration)
    dt = 1.0 / args.rate
    k = math.floor(t_from / dt) + 1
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
            m = measured_state(st)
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
    from autopilot_bridge.signing import SigningKeyError
    from mission.commands.sim import plan_or_fail
    from mission.schema import load_mission

    # every pymavlink connection string (UDP, TCP, serial,BAUD): validation checked the syntax
    spec = load_mission(args.mission)
    resume = getattr(args, "resume", None)
    started: dict[str, Any] = {}
    if resume is not None:
        if args.out is not None and Path(args.out) != Path(resume):
            raise InputError(Problem("--out", 0, "", "--resume DIR writes into DIR: no --out"))
        args.out = resume
        plan, started = _resume_state(Path(resume), spec)
        d = started.get("duration_s")
        if args.duration is None and isinstance(d, int | float) and math.isfinite(d) and d > 0:
            args.duration = float(d)  # the interrupted run's --duration still holds
    if args.confirm:  # the outputs are checked before anything is planned or opened
        from mission.outputs import check_output_dir

        where = Path(args.out) if args.out else Path("out") / f"{spec.name}-fly"
        check_output_dir(where, "--out", ("flight.tlog", "plan.json", "report.json"))
    if resume is None:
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
    # every record flushed at once: a ground process killed mid-flight loses nothing
    cfg = BridgeConfig(profile=args.profile, profile_config=pc, tlog_flush_s=0.0)
    tlog_name = "flight.tlog"
    if resume is not None and args.confirm:
        recovered = _recover_tlog(out)
        if recovered is not None:
            print(f"fly: the interrupted run's log is {recovered} (it replays as it is)")
        tlog_name = _next_tlog(out)
    tlog = out / tlog_name if args.confirm else None
    made_out = not out.exists()
    try:
        bridge = Bridge.from_mission(spec, cfg, tlog_path=tlog)
        if resume is not None:  # the log's first record: the original plan t = 0
            bridge.mark(t_unix_s=started["plan_start_unix"])
        bridge.start()
    except (OSError, SigningKeyError, LinkError) as e:  # typed: a bare ValueError is a bug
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
        if resume is not None:
            t_now = time.time() - started["plan_start_unix"]
            what = (
                f"fly: resume plan {plan.mission} at t = {t_now:.1f} s of {dur:.0f} s (started "
                f"{started['plan_start_utc']}): every vehicle within the capture margins "
                "rejoins it from where it is, the others loiter"
            )
        if not args.confirm:
            print(what)
            print("fly: checks passed; nothing was commanded (add --confirm to fly)")
            bridge.close(loiter=False)
            return EXIT_OK
        print(what, flush=True)
        if resume is None:
            from mission.planfile import write_plan

            write_plan(out / "plan.json", plan)  # before anything flies: --resume reads it

        def started_now(t_unix: float) -> None:
            _write_started(out, args, plan, t_unix, tlog_name)

        try:
            logs, t0 = _fly(
                bridge,
                plan,
                args,
                plan_start_unix=started["plan_start_unix"] if resume is not None else None,
                on_start=started_now,
            )
        except PrepareError as e:
            raise InputError(Problem(args.mission, 0, "", f"vehicles not ready: {e}")) from None
    except BaseException:
        bridge.close(loiter=bool(bridge.active()))
        raise
    bridge.close()
    return _report(out, plan, logs, bridge, t0, airspeed_is_eas=not args.tas, tlog_name=tlog_name)


#: what ``fly --confirm`` records about a flight as it starts (``--resume`` reads it)
STARTED_FILE = "flight.json"


def _write_started(
    out: Path, args: argparse.Namespace, plan: Any, t_unix: float, tlog: str
) -> None:
    """Write ``flight.json``: the plan's start on the wall clock and how it is flown."""
    from mission.atomic import write_text

    doc = {
        "schema": "skyform.fly-started/1",
        "mission": str(Path(args.mission).resolve()),
        "plan_mission": plan.mission,
        "plan_start_unix": t_unix,
        "plan_start_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(t_unix)),
        "profile": args.profile,
        "rate_hz": args.rate,
        "tas": bool(args.tas),
        "duration_s": args.duration,
        "tlog": tlog,
    }
    write_text(out / STARTED_FILE, json.dumps(doc, indent=1) + "\n")


def _resume_state(folder: Path, spec: Any) -> tuple[Any, dict[str, Any]]:
    """The plan and start record of an interrupted ``fly --confirm`` in ``folder``."""
    from mission.planfile import read_plan

    name = str(folder)
    if not folder.is_dir():
        raise InputError(Problem(name, 0, "--resume", "not a folder of an earlier fly --confirm"))
    f = folder / STARTED_FILE
    try:
        started = json.loads(f.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(
            Problem(str(f), 0, "--resume", "missing: that flight never started (nothing to resume)")
        ) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise InputError(Problem(str(f), 0, "--resume", f"unreadable: {e}")) from None
    t = started.get("plan_start_unix") if isinstance(started, dict) else None
    if not isinstance(t, int | float) or not math.isfinite(t) or t <= 0:
        raise InputError(Problem(str(f), 0, "plan_start_unix", "missing or not a time"))
    if t > time.time():
        raise InputError(Problem(str(f), 0, "plan_start_unix", "in the future"))
    plan = read_plan(folder / "plan.json")
    if plan.mission != spec.name or {vp.id for vp in plan.vehicles} != {
        v.id for v in spec.vehicles
    }:
        raise InputError(
            Problem(
                str(folder / "plan.json"),
                0,
                "mission",
                f"plan {plan.mission!r} is not mission {spec.name!r}'s (same vehicles needed)",
            )
        )
    started.setdefault("plan_start_utc", "")
    return plan, started


def _recover_tlog(folder: Path) -> str | None:
    """Put the interrupted run's partial log (``.NAME.part``, a valid tlog up to its last
    record) under its final name; returns that name (None when there was none)."""
    import os

    for part in sorted(folder.glob(".flight*.tlog.part")):
        final = folder / part.name[1 : -len(".part")]
        if final.exists():
            final = folder / _next_tlog(folder)
        os.replace(part, final)
        return final.name
    return None


def _next_tlog(folder: Path) -> str:
    """``flight-N.tlog`` with the first N >= 2 not taken."""
    n = 2
    while (folder / f"flight-{n}.tlog").exists() or (folder / f".flight-{n}.tlog.part").exists():
        n += 1
    return f"flight-{n}.tlog"


def _rms(x: np.ndarray) -> float | None:
    """RMS of the finite samples (None when there are none)."""
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x * x))) if x.size else None


def _report(
    out: Path,
    plan: Any,
    logs: dict[str, Any],
    bridge: Any,
    t0: float,
    airspeed_is_eas: bool,
    tlog_name: str = "flight.tlog",
) -> int:
    from mission.atomic import write_text
    from mission.commands.replay import analyse, report_table
    from mission.planfile import write_plan
    from mission.report import setpoint_check

    write_plan(out / "plan.json", plan)
    lost = {e.vehicle: e.t_s - t0 for e in bridge.losses()}
    rep, _flight, verdict = analyse(
        str(out / tlog_name),
        plan,
        airspeed_is_eas=airspeed_is_eas,
        lost_at_s=lost,
        check_match=False,  # the plan just flown: no mismatch check (any start tolerance)
    )
    rep["schema"] = "skyform.fly-report/1"
    setpoints = {}
    ok = verdict is None or verdict.ok
    for vp in plan.vehicles:
        good, bad, _worst, norm = setpoint_check(vp.envelope, logs[vp.id].arrays())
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
    report_name = "report.json" if tlog_name == "flight.tlog" else f"report-{tlog_name[7:-5]}.json"
    write_text(out / report_name, json.dumps(rep, indent=2, allow_nan=False) + "\n")
    print(report_table(rep))
    for e in rep["losses"]:
        print(f"fly: vehicle {e['vehicle']} lost at t = {e['t_s']:.1f} s: {e['reason']}")
    verdict_s = "compliant" if ok else "NOT compliant"
    if rep["losses"]:
        verdict_s += f", {len(rep['losses'])} vehicle(s) lost"
    print(f"fly: {verdict_s}; wrote {out}/{tlog_name}, plan.json, {report_name}")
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
        "--resume",
        metavar="DIR",
        help="pick up the flight an earlier fly --confirm in DIR started (its plan.json and "
        "flight.json) at the current plan time: vehicles within the tracker's capture margins "
        "rejoin it, the others loiter; writes flight-N.tlog and report-N.json beside the first",
    )
    p.add_argument(
        "--tas",
        action="store_true",
        help="the autopilot reports and takes true airspeed; default: equivalent airspeed, as "
        "ArduPlane (the real one and skyform's SITL)",
    )
    p.set_defaults(func=run)

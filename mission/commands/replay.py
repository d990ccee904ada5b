"""``skyform replay FLIGHT.tlog [--plan plan.json] [--out DIR] [--json] [--to URL --rate X]``.

Rebuilds each vehicle's flown track from a tlog (ours or any ground station's), re-runs the
flown-compliance verifier on it (:mod:`mission.verify.flown`), compares the formation
with the plan (pairwise-distance RMS; line-of-sight residual for radar deception), and plots
like ``skyform sim``.  ``--to udpout:HOST:PORT`` re-streams the log (vehicle frames as recorded)
so a ground station can watch, ``--rate`` times faster than recorded.  Logs it did not write are
fine: unknown messages are skipped and counted, gaps and missing streams reported, a truncated
last record ignored.  A file that is not a tlog is bad input (exit 2, with the byte offset).
With ``--plan`` the plan must be the one flown (a vehicle in common, the log's origin near the
plan's, time in common, a vehicle near its planned position: else exit 2), and every planned
vehicle must be in the log with every required check applied (airspeed, roll and position
finite: NaN counts as missing): a check that cannot be applied is reported "not applied: why"
and the flight is not compliant.  Exit 0 when compliant (without ``--plan``: nothing is judged),
1 when the verifier finds a violation or a required check could not be applied.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from autopilot_bridge.replay import Flight, load_flight, restream, tracks_by_id
from autopilot_bridge.tlog import TlogError
from mission.atomic import write_text
from mission.errors import EXIT_OK, EXIT_VIOLATION, InputError, Problem
from mission.verify.flown import FlownSeries, vehicle_limits, verify_flight
from mission.verify.tracks import altitude_error, formation_error, los_residual
from planner.core.envelope import Envelope
from planner.core.plan import Plan


def _f(x: float) -> float | None:
    return float(x) if x is not None and math.isfinite(x) else None


def _vehicle_summary(flight: Flight, sysid: int, vid: str) -> dict[str, Any]:
    ft = flight.tracks[sysid]
    tr = ft.track
    v = tr.airspeed_mps[np.isfinite(tr.airspeed_mps)]
    roll = ft.roll_rad[np.isfinite(ft.roll_rad)]
    return {
        "id": vid,
        "sysid": sysid,
        "samples": len(tr),
        "t_start_s": _f(tr.t_s[0]),
        "t_end_s": _f(tr.t_s[-1]),
        "airspeed_min_mps": _f(float(v.min())) if v.size else None,
        "airspeed_max_mps": _f(float(v.max())) if v.size else None,
        "bank_max_deg": _f(math.degrees(float(np.abs(roll).max()))) if roll.size else None,
        "gaps": [{"t_s": t, "length_s": d} for t, d in ft.gaps],
        "missing_streams": list(ft.missing),
        "modes": [{"t_s": _f(t), "mode": m} for t, m in ft.modes],
    }


@dataclass(frozen=True)
class FlownVerdict:
    """mission.verify.flown over every planned vehicle that flew.

    Attributes:
        results: vehicle id -> :class:`mission.verify.flown.ComplianceResult`.
        not_applied: planned vehicle id -> why its flight could not be checked at all (not in
            the log, too few position samples); any entry makes the verdict not compliant.
    """

    results: dict[str, Any]
    not_applied: dict[str, str] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """True when every planned vehicle was checked and every check held."""
        return not self.not_applied and all(r.compliant for r in self.results.values())

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: overall flag plus each vehicle's checks."""
        return {
            "compliant": self.ok,
            "not_applied": dict(self.not_applied),
            "vehicles": {k: r.to_dict() for k, r in self.results.items()},
        }


def _compliance(plan: Plan | None, flight: Flight, ids: dict[int, str]) -> FlownVerdict | None:
    """Run the flown-compliance verifier (mission.verify.flown) on each planned vehicle's track."""
    if plan is None:
        return None
    from sim.envelope_derive import airframe_limits

    results: dict[str, Any] = {}
    skipped: dict[str, str] = {}
    by_id = {vp.id: vp for vp in plan.vehicles}
    flew = {ids.get(s, ""): s for s in flight.tracks}
    for vp in plan.vehicles:
        if vp.id not in flew:
            skipped[vp.id] = (
                f"not applied: vehicle {vp.id} (sysid {vp.sysid}) has no position "
                "(GLOBAL_POSITION_INT) in the log"
            )
    for sysid, ft in flight.tracks.items():
        vp = by_id.get(ids.get(sysid, ""))
        if vp is None:
            continue
        if len(ft.track) < 2:
            skipped[vp.id] = f"not applied: only {len(ft.track)} position sample(s) in the log"
            continue
        try:
            known: tuple[Envelope, float] | None = airframe_limits(vp.airframe)
        except KeyError:  # custom airframe: the plan's envelope, no alpha check
            known = None
        lim = vehicle_limits(vp.envelope, known)
        tr = ft.track
        wn, we = ft.wind_ne_mps
        series = FlownSeries.from_arrays(
            tr.t_s,
            tr.north_m,
            tr.east_m,
            tr.airspeed_mps,
            climb_rate_mps=ft.climb_mps,
            roll_rad=ft.roll_rad,
            turn_rate_rps=tr.turn_rate_rps,
            alpha_rad=ft.alpha_rad,
            wind_north_mps=np.nan_to_num(wn),
            wind_east_mps=np.nan_to_num(we),
        )
        results[vp.id] = verify_flight(series, lim)
    return FlownVerdict(results, skipped)


#: A plan whose every vehicle starts farther than this from where the log's vehicle is at the
#: same plan time is another mission's (or the log's time zero is not the plan's), m.  ``fly``
#: refuses to start more than 500 m (its default ``--start-tolerance``) from the plan.
MISMATCH_START_M = 2000.0
#: A log whose own origin (HOME_POSITION / GPS_GLOBAL_ORIGIN) is farther than this from the
#: plan's is from another place, m.
MISMATCH_ORIGIN_M = 50_000.0


def check_plan_matches(plan: Plan, flight: Flight, source: str, tlog: str) -> None:
    """Refuse a ``--plan`` the log did not fly: no vehicle (sysid) in common, the log's own
    origin far from the plan's, no time in common, or every vehicle far from its plan start.

    Raises:
        InputError: one line naming ``--plan`` and what does not match.
    """
    from planner.core.frames import LocalFrame

    def fail(msg: str) -> InputError:
        return InputError(Problem(source, 0, "--plan", f"does not match {tlog}: {msg}"))

    if not flight.tracks:
        return  # nothing flew: the compliance verdict says "not applied"
    planned = {vp.sysid: vp for vp in plan.vehicles}
    common = sorted(set(planned) & set(flight.tracks))
    if not common:
        raise fail(
            f"none of the plan's vehicles (sysids {', '.join(map(str, sorted(planned)))}) is in "
            f"the log (sysids {', '.join(map(str, sorted(flight.tracks)))})"
        )
    if flight.log_origin is not None and flight.log_origin[1] in (
        "HOME_POSITION",
        "GPS_GLOBAL_ORIGIN",
    ):
        o = flight.log_origin[0]
        frame = LocalFrame(float(plan.origin["lat_deg"]), float(plan.origin["lon_deg"]), 0.0)
        n, e, _ = frame.to_local(o["lat_deg"], o["lon_deg"], 0.0)
        d = math.hypot(float(n), float(e))
        if not d <= MISMATCH_ORIGIN_M:
            raise fail(
                f"the log's {flight.log_origin[1]} is {d / 1000:.0f} km from the plan's origin "
                f"(more than {MISMATCH_ORIGIN_M / 1000:g} km)"
            )
    far: list[str] = []
    overlap = False
    for sysid in common:
        vp, ft = planned[sysid], flight.tracks[sysid]
        pt, fl = vp.track, ft.track
        lo, hi = max(pt.t_s[0], fl.t_s[0]), min(pt.t_s[-1], fl.t_s[-1])
        if not hi >= lo:
            continue
        overlap = True
        i = int(np.searchsorted(fl.t_s, lo))
        i = min(i, len(fl) - 1)
        pn = float(np.interp(fl.t_s[i], pt.t_s, pt.north_m))
        pe = float(np.interp(fl.t_s[i], pt.t_s, pt.east_m))
        d = math.hypot(float(fl.north_m[i]) - pn, float(fl.east_m[i]) - pe)
        if not d <= MISMATCH_START_M:
            far.append(f"{vp.id} {d:.0f} m")
        else:
            return  # one vehicle where its plan says: the same mission
    if not overlap:
        spans = ", ".join(
            f"sysid {s} t = {tr.t_s[0]:.0f}..{tr.t_s[-1]:.0f} s"
            for s in common
            for tr in [flight.tracks[s].track]
        )
        t_end = max(float(vp.track.t_s[-1]) for vp in plan.vehicles)
        raise fail(f"no time in common: the plan spans 0..{t_end:.0f} s, the log {spans}")
    raise fail(
        f"every vehicle is far from its planned position at the first common time "
        f"({', '.join(far)}; more than {MISMATCH_START_M:g} m): another mission's plan, "
        "another origin, or a log whose t = 0 is not the plan's start"
    )


def analyse(
    tlog: str,
    plan: Plan | None,
    airspeed_is_eas: bool | None = None,
    lost_at_s: dict[str, float] | None = None,
    plan_source: str = "",
    check_match: bool = True,
) -> tuple[dict[str, Any], Flight, Any]:
    """The replay report (JSON-ready), the flight, and the compliance verdict (or None).

    ``airspeed_is_eas``: the log's VFR_HUD airspeeds are equivalent airspeeds, converted to true
    airspeed with the ISA density before any check; None: as each vehicle's HEARTBEAT says
    (ArduPilot, real or skyform's SITL, reports EAS).  ``lost_at_s``: plan time
    each lost vehicle left the formation (its pairs stop counting in the formation error).
    ``plan_source``: the plan file's name, for the error when the plan does not match the log
    (:func:`check_plan_matches`; ``check_match=False`` skips it, for ``skyform fly``'s own
    report of the plan it has just flown).
    """
    origin = dict(plan.origin) if plan is not None else None
    try:
        flight = load_flight(tlog, origin, origin_source="plan", airspeed_is_eas=airspeed_is_eas)
    except TlogError as e:
        raise InputError(Problem(tlog, 0, "", f"byte {e.offset}: {e.reason}")) from None
    if plan is not None and check_match:
        check_plan_matches(plan, flight, plan_source or "--plan", tlog)
    notes = list(flight.notes)
    ids: dict[int, str] = {}
    if plan is not None:
        by_sysid = {vp.sysid: vp.id for vp in plan.vehicles}
        for vp in plan.vehicles:
            if vp.sysid not in flight.tracks:
                notes.append(f"vehicle {vp.id} (sysid {vp.sysid}) of the plan is not in the log")
        for s in flight.tracks:
            if s not in by_sysid:
                notes.append(f"sysid {s} flew but is not in the plan")
            ids[s] = by_sysid.get(s, f"sysid{s}")
    else:
        ids = {s: f"sysid{s}" for s in flight.tracks}
    flown = tracks_by_id(plan, flight)
    rep: dict[str, Any] = {
        "schema": "skyform.replay/1",
        "tlog": tlog,
        "origin": {
            k: float(v)
            for k, v in {
                "lat_deg": flight.origin.lat_deg,
                "lon_deg": flight.origin.lon_deg,
                "alt_m": flight.origin.alt_m,
            }.items()
        },
        "origin_source": flight.origin_source,
        "time_zero": "plan_start mark" if flight.marked else "first record",
        "log": {
            "records": flight.stats.records,
            "unknown_skipped": flight.stats.unknown,
            "bad_crc_skipped": flight.stats.bad_crc,
            "unparseable_stretches": len(flight.stats.resyncs),
            "truncated_at_byte": flight.stats.truncated_at,
            "by_type": dict(sorted(flight.stats.by_type.items())),
        },
        "vehicles": [_vehicle_summary(flight, s, ids[s]) for s in sorted(flight.tracks)],
        "formation": None,
        "altitude": None,
        "line_of_sight": None,
        "compliance": None,
        "notes": notes,
    }
    if plan is not None:
        lost = dict(lost_at_s or {})
        fe = formation_error(plan, flown, lost_at_s=lost)
        if fe.pairs and fe.t_s.size:
            late = fe.t_s >= fe.t_s[0] + 30.0
            rep["formation"] = {
                "pairs": len(fe.pairs),
                "rms_m": _f(fe.rms_total_m),
                "max_abs_m": _f(fe.max_abs_m),
                "rms_after_30s_m": _f(float(np.sqrt(np.mean(fe.rms_m[late] ** 2))))
                if np.any(late)
                else None,
                "spacing_m": _f(_spacing(plan)),
                "t_start_s": _f(fe.t_s[0]),
                "t_end_s": _f(fe.t_s[-1]),
                "lost": {k: _f(v) for k, v in sorted(lost.items())},
            }
        alt = {}
        for vp in plan.vehicles:
            if vp.id in flown and len(flown[vp.id]):
                ae = altitude_error(vp.track, flown[vp.id], until_s=lost.get(vp.id, math.inf))
                if ae is not None:
                    alt[vp.id] = {
                        "rms_m": _f(ae.rms_m),
                        "max_abs_m": _f(ae.max_abs_m),
                        "level_max_abs_m": _f(ae.level_max_abs_m),
                        "level_samples": ae.level_samples,
                    }
        rep["altitude"] = alt or None
        los = los_residual(plan, flown)
        if los is not None and los.angle_rad:
            rep["line_of_sight"] = {
                "rms_deg": _f(math.degrees(los.rms_rad)),
                "max_deg": _f(math.degrees(los.max_rad)),
                "per_vehicle_max_deg": {
                    k: _f(math.degrees(float(np.max(a))))
                    for k, a in los.angle_rad.items()
                    if a.size
                },
            }
    verdict = _compliance(plan, flight, ids)
    if verdict is not None:
        rep["compliance"] = verdict.to_dict()
    else:
        notes.append("flown-compliance verifier not run: it needs --plan (the envelopes)")
    if plan is not None and not flight.tracks:
        notes.append("no vehicle positions (GLOBAL_POSITION_INT) in the log: nothing was checked")
    return rep, flight, verdict


def _spacing(plan: Plan) -> float:
    """The formation's spacing: the smallest time-mean planned distance of any pair, m."""
    best = math.inf
    vs = plan.vehicles
    for i, a in enumerate(vs):
        for b in vs[i + 1 :]:
            n = min(len(a.track.t_s), len(b.track.t_s))
            d = np.hypot(
                a.track.north_m[:n] - b.track.north_m[:n], a.track.east_m[:n] - b.track.east_m[:n]
            )
            best = min(best, float(np.mean(d)))
    return best


def report_table(rep: dict[str, Any]) -> str:
    """The human-readable table of a replay/flight report dict (``report.json``'s content)."""
    lines = [f"{rep['tlog']}: {rep['log']['records']} records, t = 0 at {rep['time_zero']}"]
    for v in rep["vehicles"]:
        span = (v["t_end_s"] or 0) - (v["t_start_s"] or 0)
        lines.append(
            f"  {v['id']:<10} sysid {v['sysid']:<3} {v['samples']:>6} samples over {span:7.1f} s"
            f"  V {v['airspeed_min_mps'] or float('nan'):5.1f}..{v['airspeed_max_mps'] or 0:5.1f}"
            f" m/s  |bank| <= {v['bank_max_deg'] or float('nan'):4.1f} deg"
        )
    if rep["formation"]:
        f = rep["formation"]
        lines.append(
            f"  formation: pairwise-distance RMS {f['rms_m']:.2f} m "
            f"(max {f['max_abs_m']:.2f} m, {f['pairs']} pairs; spacing {f['spacing_m']:.0f} m)"
        )
    for vid, a in (rep.get("altitude") or {}).items():
        lvl = a["level_max_abs_m"]
        lines.append(
            f"  altitude {vid}: error RMS {a['rms_m']:.2f} m, max {a['max_abs_m']:.1f} m"
            + (f", {lvl:.1f} m once level" if lvl is not None else "")
        )
    if rep["line_of_sight"]:
        los = rep["line_of_sight"]
        lines.append(f"  line of sight: RMS {los['rms_deg']:.3f} deg (max {los['max_deg']:.3f})")
    comp = rep["compliance"]
    if comp is not None:
        skipped = comp.get("not_applied") or {}
        some_skipped = bool(skipped) or any(r.get("not_applied") for r in comp["vehicles"].values())
        verdict = (
            "compliant"
            if comp["compliant"]
            else "NOT COMPLIANT (checks not applied)"
            if some_skipped
            and not any(
                not c["ok"] and c["applied"]
                for r in comp["vehicles"].values()
                for c in r["checks"].values()
            )
            else "VIOLATED"
        )
        lines.append(f"  flown compliance: {verdict}")
        for vid, why in skipped.items():
            lines.append(f"    {vid}: {why}")
        for vid, res in comp["vehicles"].items():
            bad = [n for n, c in res["checks"].items() if not c["ok"] and c["applied"]]
            na = res.get("not_applied") or {}
            parts = (["violated: " + ", ".join(bad)] if bad else []) + [
                f"{n} {why}" for n, why in na.items()
            ]
            lines.append(f"    {vid}: {'ok' if not parts else '; '.join(parts)}")
    lines.extend(f"  note: {n}" for n in rep["notes"])
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Handler: analyse (and optionally re-stream) the log; 0 ok, 1 violation."""
    if args.out:  # outputs first: nothing is analysed when they cannot be written
        from mission.outputs import check_output_dir

        check_output_dir(
            args.out, "--out", ("replay.json", "replay.png") if args.plan else ("replay.json",)
        )
    plan = None
    if args.plan:
        from mission.planfile import read_plan

        plan = read_plan(args.plan)
    tp = Path(args.tlog)
    if not tp.exists():
        raise InputError(Problem(args.tlog, 0, "", "no such file"))
    if not tp.is_file():  # a directory, FIFO or device: never read (it could block forever)
        raise InputError(Problem(args.tlog, 0, "", "not a regular file: expected a tlog"))
    if args.to and not args.to.startswith(("udpout:", "udpin:", "udp:")):
        raise InputError(Problem("", 0, "--to", f"expected udpout:HOST:PORT, got {args.to!r}"))
    if args.rate is not None and not (math.isfinite(args.rate) and args.rate >= 0):
        raise InputError(
            Problem("", 0, "--rate", f"must be >= 0 (0: as fast as possible), got {args.rate}")
        )
    rep, flight, verdict = analyse(
        args.tlog, plan, airspeed_is_eas=args.airspeed, plan_source=args.plan or ""
    )
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        write_text(out / "replay.json", json.dumps(rep, indent=2, allow_nan=False) + "\n")
        if plan is not None:
            from mission.plots import plot_plan

            plot_plan(
                plan,
                out / "replay.png",
                flown=tracks_by_id(plan, flight),
                title=f"replay of {Path(args.tlog).name} against plan {plan.mission}",
            )
    if args.json:
        json.dump(rep, sys.stdout, indent=2, allow_nan=False)
        sys.stdout.write("\n")
    else:
        print(report_table(rep))
    sys.stdout.flush()
    if args.to:
        n = restream(args.tlog, args.to, 1.0 if args.rate is None else args.rate)
        print(f"re-streamed {n} frames to {args.to}", file=sys.stderr)
    ok = verdict is None or verdict.ok
    return EXIT_OK if ok else EXIT_VIOLATION


def register(sub: Any) -> None:
    """Add the ``replay`` verb."""
    p = sub.add_parser(
        "replay",
        help="rebuild, re-verify and re-stream a flight from its tlog",
        description=(
            "Rebuild each vehicle's flown track from a tlog, re-run the flown-compliance "
            "verifier, compare the formation with the plan, plot it, and optionally re-stream "
            "the log to a ground station. Exit 0 compliant, 1 violation, 2 bad input."
        ),
    )
    p.add_argument("tlog", metavar="FLIGHT.tlog", help="telemetry log (standard tlog format)")
    p.add_argument("--plan", metavar="PLAN", help="plan file the flight flew (skyform.plan/1)")
    p.add_argument("--out", metavar="DIR", help="write replay.json and replay.png here")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    kind = p.add_mutually_exclusive_group()
    kind.add_argument(
        "--eas",
        dest="airspeed",
        action="store_const",
        const=True,
        help="the log's airspeeds are equivalent airspeeds (default: ArduPilot vehicles, real "
        "or skyform's SITL, report EAS; others true airspeed)",
    )
    kind.add_argument(
        "--tas",
        dest="airspeed",
        action="store_const",
        const=False,
        help="the log's airspeeds are true airspeeds",
    )
    p.add_argument("--to", metavar="URL", help="re-stream to udpout:HOST:PORT")
    p.add_argument(
        "--rate",
        type=float,
        default=None,
        metavar="X",
        help="re-stream speed, x recorded time (default 1; 0 = as fast as possible)",
    )
    p.set_defaults(func=run)

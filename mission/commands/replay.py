"""``skyform replay FLIGHT.tlog [--plan plan.json] [--out DIR] [--json] [--to URL --rate X]``.

Rebuilds each vehicle's flown track from a tlog (ours or any ground station's), re-runs the
flown-compliance verifier on it (:mod:`sim.compliance`, when installed), compares the formation
with the plan (pairwise-distance RMS; line-of-sight residual for radar deception), and plots
like ``skyform sim``.  ``--to udpout:HOST:PORT`` re-streams the log (vehicle frames as recorded)
so a ground station can watch, ``--rate`` times faster than recorded.  Logs it did not write are
fine: unknown messages are skipped and counted, gaps and missing streams reported, a truncated
last record ignored.  A file that is not a tlog is bad input (exit 2, with the byte offset).
Exit 0 when compliant (or nothing to judge), 1 when the verifier finds a violation.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from autopilot_bridge.replay import (
    Flight,
    altitude_error,
    formation_error,
    load_flight,
    los_residual,
    restream,
    tracks_by_id,
)
from autopilot_bridge.tlog import TlogError
from mission.atomic import write_text
from mission.errors import EXIT_OK, EXIT_VIOLATION, InputError, Problem
from planner.plan import Plan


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
    """sim.compliance over every planned vehicle that flew.

    Attributes:
        results: vehicle id -> :class:`sim.compliance.ComplianceResult`.
    """

    results: dict[str, Any]

    @property
    def ok(self) -> bool:
        """True when every vehicle's flight is compliant."""
        return all(r.compliant for r in self.results.values())

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: overall flag plus each vehicle's checks."""
        return {"compliant": self.ok, "vehicles": {k: r.to_dict() for k, r in self.results.items()}}


def _compliance(plan: Plan | None, flight: Flight, ids: dict[int, str]) -> FlownVerdict | None:
    """Run the flown-compliance verifier (sim.compliance) on each planned vehicle's track."""
    if plan is None:
        return None
    from sim.compliance import ComplianceLimits, FlownSeries, limits_for, verify_flight

    results: dict[str, Any] = {}
    by_id = {vp.id: vp for vp in plan.vehicles}
    for sysid, ft in flight.tracks.items():
        vp = by_id.get(ids.get(sysid, ""))
        if vp is None or len(ft.track) < 2:
            continue
        try:
            lim = limits_for(vp.airframe)
            if lim.v_stall_mps != vp.envelope.v_stall_mps or lim.r_min_m != vp.envelope.r_min_m:
                lim = ComplianceLimits.from_envelope(vp.envelope, lim.alpha_clmax_rad)
        except KeyError:  # custom airframe: the plan's envelope, no alpha check
            lim = ComplianceLimits.from_envelope(vp.envelope)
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
    return FlownVerdict(results) if results else None


def analyse(
    tlog: str,
    plan: Plan | None,
    airspeed_is_eas: bool | None = None,
    lost_at_s: dict[str, float] | None = None,
) -> tuple[dict[str, Any], Flight, Any]:
    """The replay report (JSON-ready), the flight, and the compliance verdict (or None).

    ``airspeed_is_eas``: the log's VFR_HUD airspeeds are equivalent airspeeds, converted to true
    airspeed with the ISA density before any check; None: as each vehicle's HEARTBEAT says
    (ArduPilot, real or skyform's SITL, reports EAS).  ``lost_at_s``: plan time
    each lost vehicle left the formation (its pairs stop counting in the formation error).
    """
    origin = dict(plan.origin) if plan is not None else None
    try:
        flight = load_flight(tlog, origin, origin_source="plan", airspeed_is_eas=airspeed_is_eas)
    except TlogError as e:
        raise InputError(Problem(tlog, 0, "", f"byte {e.offset}: {e.reason}")) from None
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


def _table(rep: dict[str, Any]) -> str:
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
        lines.append(f"  flown compliance: {'compliant' if comp['compliant'] else 'VIOLATED'}")
        for vid, res in comp["vehicles"].items():
            bad = [n for n, c in res["checks"].items() if not c["ok"]]
            lines.append(f"    {vid}: {'ok' if not bad else 'violated: ' + ', '.join(bad)}")
    lines.extend(f"  note: {n}" for n in rep["notes"])
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Handler: analyse (and optionally re-stream) the log; 0 ok, 1 violation."""
    plan = None
    if args.plan:
        from mission.planfile import read_plan

        plan = read_plan(args.plan)
    if not Path(args.tlog).is_file():
        raise InputError(Problem(args.tlog, 0, "", "no such file"))
    if args.to and not args.to.startswith(("udpout:", "udpin:", "udp:")):
        raise InputError(Problem("", 0, "--to", f"expected udpout:HOST:PORT, got {args.to!r}"))
    if args.rate is not None and not (math.isfinite(args.rate) and args.rate >= 0):
        raise InputError(
            Problem("", 0, "--rate", f"must be >= 0 (0: as fast as possible), got {args.rate}")
        )
    rep, flight, verdict = analyse(args.tlog, plan, airspeed_is_eas=args.airspeed)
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
        print(_table(rep))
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

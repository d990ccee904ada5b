"""The closed-loop flight report: ``report.json`` and ``report.png`` (written atomically).

Built from a :class:`mission.flight.FlightRecord`:

* flown compliance: :func:`mission.verify.flown.verify_flight` on each vehicle's simulator states
  (:class:`sim.vehicle.FlownState` sampled during the run), with the airframe's limits
  (:func:`sim.envelope_derive.airframe_limits`, the plan's envelope when the mission overrides
  it);
* setpoint admissibility: :func:`planner.core.envelope.admissibility` on the stream of airspeed and
  turn-rate setpoints actually sent to each vehicle (the profile's hold before guidance
  included);
* formation error: flown minus planned pairwise distance, RMS over pairs, per time and overall
  (:func:`mission.verify.tracks.formation_error`), and for radar deception the line-of-sight
  residual angle radar -> vehicle vs radar -> phantom
  (:func:`mission.verify.tracks.los_residual`);
* tracking: the trackers' along/cross-track errors, altitude error against the plan, the
  bridge's per-vehicle counters and failsafe events.

The verdict: compliant (exit 0) when every vehicle's flown compliance holds, every setpoint
sent is admissible and no vehicle was lost; else 1.
"""

from __future__ import annotations

import io
import json
import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from mission.atomic import write_bytes, write_text
from mission.errors import EXIT_OK, EXIT_VIOLATION
from mission.flight import FlightRecord
from mission.verify.flown import (
    ComplianceLimits,
    ComplianceResult,
    FlownSeries,
    vehicle_limits,
    verify_flight,
)
from mission.verify.tracks import FormationError, LosResidual, formation_error, los_residual
from planner.core.envelope import Envelope, admissibility
from planner.core.plan import Plan, Track

SCHEMA = "skyform.sim-report/1"
#: issue 5's formation goal: pairwise-distance RMS error at most this, m (at 50 m spacing)
FORMATION_GOAL_M = 5.0
#: the formation error is also given after this settling time from the start of guidance, s
SETTLE_S = 30.0


def _f(x: float | None) -> float | None:
    return float(x) if x is not None and math.isfinite(x) else None


def compliance_limits(airframe: str, env: Envelope) -> ComplianceLimits:
    """Flown-compliance limits of a vehicle (:func:`mission.verify.flown.vehicle_limits`): the
    airframe's (alpha at CLmax included), or the plan's envelope when the mission changed it
    (custom airframes: no alpha check).

    Args:
        airframe: the vehicle's airframe name.
        env: its envelope in the plan.
    """
    from sim.envelope_derive import airframe_limits

    try:
        known: tuple[Envelope, float] | None = airframe_limits(airframe)
    except KeyError:
        known = None
    return vehicle_limits(env, known)


@dataclass(frozen=True)
class VehicleResult:
    """One vehicle's judged flight.

    Attributes:
        id: vehicle id.
        compliance: :class:`mission.verify.flown.ComplianceResult` of the flown states.
        setpoints_ok: every setpoint sent was admissible.
        setpoints_bad: number of inadmissible setpoints.
        setpoint_worst: per constraint, the smallest margin of the setpoints (SI units).
        setpoint_norm_min: smallest normalised setpoint margin (1 = at the centre, 0 = at a limit).
        along_rms_m, cross_rms_m: tracker errors (RMS over the guided flight), m.
        along_max_m, cross_max_m: largest absolute tracker errors, m.
        up_error_rms_m, up_error_max_m: flown minus planned altitude, m.
        up_error_mean_m: mean of that error (a frame mix-up shows as a bias), m.
    """

    id: str
    compliance: ComplianceResult
    setpoints_ok: bool
    setpoints_bad: int
    setpoint_worst: dict[str, float]
    setpoint_norm_min: float
    along_rms_m: float
    cross_rms_m: float
    along_max_m: float
    cross_max_m: float
    up_error_rms_m: float
    up_error_max_m: float
    up_error_mean_m: float


@dataclass(frozen=True)
class FlightReport:
    """The judged flight (see the module docstring).

    Attributes:
        record: the flight.
        vehicles: per-vehicle results, in plan order.
        formation: :class:`mission.verify.tracks.FormationError` (None for one vehicle).
        formation_settled_rms_m: the RMS from ``SETTLE_S`` after guidance began, m.
        los: :class:`mission.verify.tracks.LosResidual` for radar deception, else None.
        flown: vehicle id -> flown :class:`Track`.
    """

    record: FlightRecord
    vehicles: list[VehicleResult]
    formation: FormationError | None
    formation_settled_rms_m: float
    los: LosResidual | None
    flown: dict[str, Track]

    @property
    def compliant(self) -> bool:
        """Flown compliance holds for all, every setpoint admissible, nobody lost but the
        vehicles whose link the flight cut on purpose (``FlightRecord.link_cuts``), and those
        only by the telemetry failsafe into its loiter."""
        return (
            all(v.compliance.compliant and v.setpoints_ok for v in self.vehicles)
            and not self.unexpected_losses
            and len(self.vehicles) == len(self.record.plan.vehicles)
        )

    @property
    def unexpected_losses(self) -> list[Any]:
        """Failsafe events other than the loiter of a vehicle whose link was cut on purpose."""
        cuts = getattr(self.record, "link_cuts", {})
        return [
            ev
            for ev in self.record.losses
            if not (ev.vehicle in cuts and ev.kind == "telemetry" and ev.loitered)
        ]

    @property
    def exit_code(self) -> int:
        """0 compliant, 1 not."""
        return EXIT_OK if self.compliant else EXIT_VIOLATION

    @property
    def formation_rms_m(self) -> float:
        """Pairwise-distance RMS error over the flight, m (nan without pairs)."""
        return float(self.formation.rms_total_m) if self.formation is not None else math.nan

    def summary_lines(self) -> list[str]:
        """Short human-readable summary (what ``skyform sim`` prints)."""
        r = self.record
        out = [
            f"flight {r.plan.mission}: {len(r.flown)} vehicles, guided t = {r.t_guided_s:.1f}.."
            f"{r.t_end_s:.1f} s, {r.real_time_factor:.1f}x real time, profile {r.options.profile}"
        ]
        for v in self.vehicles:
            c = v.compliance.checks
            parts = []
            for name, unit_scale, unit in (
                ("stall_speed", 1.0, "m/s"),
                ("alpha", math.degrees(1.0), "deg"),
                ("bank", math.degrees(1.0), "deg"),
                ("turn_radius", 1.0, "m"),
            ):
                ch = c.get(name)
                if ch is not None and ch.applied:
                    parts.append(f"{name} {ch.worst_margin * unit_scale:+.1f} {unit}")
            tag = "ok" if v.compliance.compliant else "VIOLATED " + ",".join(v.compliance.violated)
            sp = "setpoints ok" if v.setpoints_ok else f"{v.setpoints_bad} setpoints INADMISSIBLE"
            out.append(
                f"  {v.id:<8} {tag}; worst margins: {', '.join(parts)}; {sp}; "
                f"cross-track RMS {v.cross_rms_m:.1f} m"
            )
        cuts = getattr(r, "link_cuts", {})
        if self.formation is not None:
            goal = "meets" if self.formation_rms_m <= FORMATION_GOAL_M else "MISSES"
            out.append(
                f"  formation: pairwise-distance RMS {self.formation_rms_m:.2f} m (max "
                f"{self.formation.max_abs_m:.1f} m; {self.formation_settled_rms_m:.2f} m after "
                f"{SETTLE_S:g} s), {goal} the {FORMATION_GOAL_M:g} m goal"
                + (f" (without {', '.join(sorted(r.link_cuts))}: link cut)" if cuts else "")
            )
        if self.los is not None and self.los.angle_rad:
            out.append(
                f"  line of sight: residual RMS {math.degrees(self.los.rms_rad):.3f} deg, "
                f"max {math.degrees(self.los.max_rad):.3f} deg"
            )
        for ev in r.losses:
            why = f" (link cut at t = {cuts[ev.vehicle]:.1f} s)" if ev.vehicle in cuts else ""
            out.append(f"  LOST {ev.vehicle}{why}: {ev.reason}")
        if r.stale_ticks:
            out.append(f"  note: {r.stale_ticks} ticks ran on telemetry older than one tick")
        out.append(f"  verdict: {'compliant' if self.compliant else 'NOT compliant'}")
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready report (``skyform.sim-report/1``)."""
        r = self.record
        by_id = {b.id: b for b in r.bridge}
        fe = self.formation
        veh = []
        for v in self.vehicles:
            b = by_id.get(v.id)
            veh.append(
                {
                    "id": v.id,
                    "compliance": v.compliance.to_dict(),
                    "setpoints": {
                        "count": len(r.commands[v.id].t_s),
                        "admissible": v.setpoints_ok,
                        "inadmissible": v.setpoints_bad,
                        "worst_margin": {k: _f(x) for k, x in v.setpoint_worst.items()},
                        "worst_normalised_margin": _f(v.setpoint_norm_min),
                    },
                    "tracking": {
                        "along_rms_m": _f(v.along_rms_m),
                        "cross_rms_m": _f(v.cross_rms_m),
                        "along_max_m": _f(v.along_max_m),
                        "cross_max_m": _f(v.cross_max_m),
                        "altitude_error_rms_m": _f(v.up_error_rms_m),
                        "altitude_error_max_m": _f(v.up_error_max_m),
                        "altitude_error_mean_m": _f(v.up_error_mean_m),
                    },
                    "bridge": None
                    if b is None
                    else {
                        "status": b.status,
                        "sent": b.sent,
                        "received": b.received,
                        "bad": b.bad,
                        "invalid": b.invalid,
                        "retries": b.retries,
                        "timeouts": b.timeouts,
                        "rejections": [list(x) for x in b.rejections],
                        "telemetry_tracking_rms": {k: _f(x) for k, x in b.tracking.items()},
                        "error": b.error,
                    },
                }
            )
        form = None
        if fe is not None:
            form = {
                "pairs": len(fe.pairs),
                "rms_m": _f(fe.rms_total_m),
                "max_abs_m": _f(fe.max_abs_m),
                "settled_rms_m": _f(self.formation_settled_rms_m),
                "settle_s": SETTLE_S,
                "goal_rms_m": FORMATION_GOAL_M,
                "goal_met": bool(fe.rms_total_m <= FORMATION_GOAL_M),
                "t_s": [round(float(x), 3) for x in fe.t_s],
                "rms_over_time_m": [round(float(x), 4) for x in fe.rms_m],
            }
        los = None
        if self.los is not None and self.los.angle_rad:
            los = {
                "rms_deg": _f(math.degrees(self.los.rms_rad)),
                "max_deg": _f(math.degrees(self.los.max_rad)),
                "per_vehicle_rms_deg": {
                    k: _f(math.degrees(float(np.sqrt(np.mean(a**2)))))
                    for k, a in self.los.angle_rad.items()
                    if a.size
                },
                "per_vehicle_max_deg": {
                    k: _f(math.degrees(float(np.max(a))))
                    for k, a in self.los.angle_rad.items()
                    if a.size
                },
            }
        return {
            "schema": SCHEMA,
            "mission": r.plan.mission,
            "profile": r.options.profile,
            "compliant": self.compliant,
            "exit_code": self.exit_code,
            "flight": {
                "t_guided_s": r.t_guided_s,
                "t_end_s": r.t_end_s,
                "plan_end_s": max(float(vp.track.t_s[-1]) for vp in r.plan.vehicles),
                "control_hz": r.options.control_hz,
                "sample_hz": r.options.sample_hz,
                "speedup": r.options.speedup if r.options.speedup > 0 else None,
                "wall_s": r.wall_s,
                "prepare_wall_s": r.prepare_wall_s,
                "real_time_factor": _f(r.real_time_factor),
                "stale_ticks": r.stale_ticks,
                "seed": r.options.seed,
            },
            "vehicles": veh,
            "formation": form,
            "line_of_sight": los,
            "losses": [
                {"vehicle": e.vehicle, "kind": e.kind, "reason": e.reason, "t_s": e.vehicle_t_s}
                for e in r.losses
            ],
            "link_cuts": dict(getattr(r, "link_cuts", {})),
            "control_graphs": list(getattr(r, "graphs", [])),
            "files": {"tlog": "flight.tlog", "plan": "plan.json", "figure": "report.png"},
        }


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x**2))) if x.size else math.nan


def _amax(x: np.ndarray) -> float:
    return float(np.max(np.abs(x))) if x.size else math.nan


def setpoint_check(env: Envelope, cmd: dict[str, np.ndarray]) -> tuple[bool, int, dict, float]:
    """Every commanded setpoint (``cmd``: t_s, airspeed_mps, turn_rate_rps arrays) against
    ``env``: (all admissible, bad count, worst margin per constraint, smallest margin)."""
    t, v, w = cmd["t_s"], cmd["airspeed_mps"], cmd["turn_rate_rps"]
    if t.size == 0:
        return True, 0, {}, math.nan
    keep = np.concatenate(([True], np.diff(t) > 0))  # a repeated time is the same command
    a = admissibility(env, t[keep], v[keep], w[keep])
    worst = {name: m for name, (m, _) in a.worst().items()}
    bad = int(np.count_nonzero(~a.ok))
    return bad == 0, bad, worst, float(np.min(a.margin))


def build_report(record: FlightRecord) -> FlightReport:
    """Judge a flight (see the module docstring)."""

    plan = record.plan
    flown = {vid: record.flown_track(vid) for vid, st in record.flown.items() if len(st) >= 2}
    results = []
    for vp in plan.vehicles:
        states = record.flown.get(vp.id, [])
        if len(states) < 2:
            continue
        comp = verify_flight(
            FlownSeries.from_states(states), compliance_limits(vp.airframe, vp.envelope)
        )
        cmd = record.commands[vp.id].arrays()
        ok, bad, worst, norm = setpoint_check(vp.envelope, cmd)
        guided = cmd["t_s"] > record.t_guided_s + 1e-9
        tr = flown[vp.id]
        up_err = tr.up_m - np.interp(tr.t_s, vp.track.t_s, vp.track.up_m)
        results.append(
            VehicleResult(
                vp.id,
                comp,
                ok,
                bad,
                worst,
                norm,
                _rms(cmd["along_m"][guided]),
                _rms(cmd["cross_m"][guided]),
                _amax(cmd["along_m"][guided]),
                _amax(cmd["cross_m"][guided]),
                _rms(up_err),
                _amax(up_err),
                float(np.mean(up_err)),
            )
        )
    # the formation is the vehicles still in it: one whose link was cut on purpose loiters
    # by its failsafe, which is no formation error (its own flight is judged above)
    cuts = getattr(record, "link_cuts", {})
    in_formation = {vid: tr for vid, tr in flown.items() if vid not in cuts}
    fe = formation_error(plan, in_formation) if len(in_formation) >= 2 else None
    if fe is not None and not fe.pairs:
        fe = None
    settled = math.nan
    if fe is not None:
        late = fe.t_s >= record.t_guided_s + SETTLE_S
        settled = _rms(fe.rms_m[late]) if late.any() else math.nan
    los = los_residual(plan, flown)
    return FlightReport(record, results, fe, settled, los, flown)


# --- figure ---------------------------------------------------------------------------------


def _stall_floor(env: Envelope, lim: ComplianceLimits, tr: Track, nz: np.ndarray) -> np.ndarray:
    n = np.where(np.isfinite(nz), np.maximum(nz, 1.0), 1.0)
    return lim.stall_margin * lim.v_stall_mps * np.sqrt(n)


def render_report(rep: FlightReport, max_rows: int = 6) -> Figure:
    """The report figure: tracks planned vs flown; per vehicle airspeed and turn rate (plan,
    commanded, flown) with their bounds, and the flown-compliance margins over time; at the
    bottom the formation error over time and, for radar deception, the LOS residual."""
    from mission.plots import draw_tracks, nice_interval

    rec = rep.record
    plan: Plan = rec.plan
    shown = [vp for vp in plan.vehicles if vp.id in rep.flown][:max_rows]
    rows = max(len(shown), 1) + 1
    fig = Figure(figsize=(18, max(7.0, 2.0 * rows)), layout="constrained")
    gs = fig.add_gridspec(rows, 4, width_ratios=(1.5, 1, 1, 1))
    ax_tr = fig.add_subplot(gs[:-1, 0])
    dur = max(float(vp.track.t_s[-1]) for vp in plan.vehicles)
    draw_tracks(ax_tr, plan, rep.flown, nice_interval(dur))
    ax_tr.set_title("tracks: plan (colour) vs flown (black)", fontsize=9)
    results = {v.id: v for v in rep.vehicles}
    first = None
    for j, vp in enumerate(shown):
        env = vp.envelope
        tr = rep.flown[vp.id]
        states = rec.flown[vp.id]
        nz = np.array([s.nz_g for s in states], dtype=float)
        cas = np.array([s.cas_mps for s in states], dtype=float)
        roll = np.array([s.roll_rad for s in states], dtype=float)
        cmd = rec.commands[vp.id].arrays()
        ax_v = fig.add_subplot(gs[j, 1], sharex=first)
        first = first or ax_v
        ax_w = fig.add_subplot(gs[j, 2], sharex=first)
        ax_m = fig.add_subplot(gs[j, 3], sharex=first)
        ref = vp.track
        ax_v.plot(ref.t_s, ref.airspeed_mps, color="C0", lw=1.0, label="plan")
        ax_v.step(
            cmd["t_s"], cmd["airspeed_mps"], where="post", color="C1", lw=0.8, label="commanded"
        )
        ax_v.plot(tr.t_s, tr.airspeed_mps, color="k", lw=0.7, alpha=0.7, label="flown")
        ax_v.axhline(env.v_min_mps, color="r", ls="--", lw=0.7)
        ax_v.axhline(env.v_max_mps, color="r", ls="--", lw=0.7)
        lim = compliance_limits(vp.airframe, env)
        ax_v.plot(
            tr.t_s,
            _stall_floor(env, lim, tr, nz),
            color="m",
            ls=":",
            lw=0.8,
            label="stall floor (flown n)",
        )
        ax_v.set_ylabel(f"{vp.id}\nV true [m/s]", fontsize=8)
        w_lim = np.degrees(env.turn_rate_max(np.maximum(tr.airspeed_mps, 1.0)))
        ax_w.plot(ref.t_s, np.degrees(ref.turn_rate_rps), color="C0", lw=1.0, label="plan")
        ax_w.step(
            cmd["t_s"],
            np.degrees(cmd["turn_rate_rps"]),
            where="post",
            color="C1",
            lw=0.8,
            label="commanded",
        )
        ax_w.plot(tr.t_s, np.degrees(tr.turn_rate_rps), color="k", lw=0.7, alpha=0.7, label="flown")
        ax_w.plot(tr.t_s, w_lim, color="r", ls="--", lw=0.7)
        ax_w.plot(tr.t_s, -w_lim, color="r", ls="--", lw=0.7)
        ax_w.set_ylabel("turn rate [deg/s]", fontsize=8)
        v_cal = np.where(np.isfinite(cas), cas, tr.airspeed_mps)
        n = np.where(np.isfinite(nz), np.maximum(nz, 1.0), 1.0)
        stall_m = v_cal - lim.stall_margin * lim.v_stall_mps * np.sqrt(n)
        bank_m = np.degrees(lim.bank_max_rad + lim.bank_tol_rad - np.abs(roll))
        ax_m.plot(tr.t_s, stall_m, color="C2", lw=0.8, label="stall speed [m/s]")
        ax_m.plot(tr.t_s, bank_m, color="C4", lw=0.8, label="bank [deg]")
        ax_m.axhline(0.0, color="r", lw=0.8)
        res = results.get(vp.id)
        if res is not None:
            ok = res.compliance.compliant and res.setpoints_ok
            ax_m.set_title(
                f"{vp.id}: {'compliant' if ok else 'VIOLATION'}",
                fontsize=8,
                color="k" if ok else "r",
            )
        ax_m.set_ylabel("margin", fontsize=8)
        for ax in (ax_v, ax_w, ax_m):
            ax.grid(True, lw=0.3)
            ax.tick_params(labelsize=7)
        if j == 0:
            ax_v.set_title("airspeed, v_min/v_max (--), stall floor (:)", fontsize=8)
            ax_w.set_title("turn rate, +/- limit at the flown speed (--)", fontsize=8)
            ax_v.legend(fontsize=6, loc="lower left")
            ax_m.legend(fontsize=6, loc="upper right")
    ax_f = fig.add_subplot(gs[-1, 0:2])
    fe = rep.formation
    if fe is not None:
        ax_f.plot(
            fe.t_s, fe.rms_m, color="C0", lw=1.0, label="pairwise-distance error, RMS over pairs"
        )
        ax_f.axhline(
            FORMATION_GOAL_M, color="r", ls="--", lw=0.8, label=f"goal {FORMATION_GOAL_M:g} m"
        )
        ax_f.set_title(
            f"formation error: RMS {rep.formation_rms_m:.2f} m, max {fe.max_abs_m:.1f} m",
            fontsize=9,
        )
        ax_f.legend(fontsize=7)
    ax_f.axvline(rec.t_guided_s, color="k", ls=":", lw=0.8)
    ax_f.set_xlabel("t [s]")
    ax_f.set_ylabel("[m]", fontsize=8)
    ax_f.grid(True, lw=0.3)
    ax_l = fig.add_subplot(gs[-1, 2:4])
    los = rep.los
    if los is not None and los.angle_rad:
        for k, (vid, a) in enumerate(los.angle_rad.items()):
            ax_l.plot(los.t_s, np.degrees(a), lw=0.9, color=f"C{k % 10}", label=vid)
        ax_l.set_title(
            f"line-of-sight residual: RMS {math.degrees(los.rms_rad):.3f} deg, "
            f"max {math.degrees(los.max_rad):.3f} deg",
            fontsize=9,
        )
        ax_l.set_ylabel("[deg]", fontsize=8)
        ax_l.legend(fontsize=7)
    else:
        for k, v in enumerate(rep.vehicles):
            c = rec.commands[v.id].arrays()
            ax_l.plot(c["t_s"], c["cross_m"], lw=0.8, color=f"C{k % 10}", label=f"{v.id} cross")
        ax_l.set_title("tracker cross-track error (measured - reference)", fontsize=9)
        ax_l.set_ylabel("[m]", fontsize=8)
        ax_l.legend(fontsize=7, ncol=2)
    ax_l.set_xlabel("t [s]")
    ax_l.grid(True, lw=0.3)
    verdict = "compliant" if rep.compliant else "NOT compliant"
    fig.suptitle(
        f"closed-loop flight {plan.mission} ({rec.options.profile}): {verdict}", fontsize=11
    )
    return fig


def write_report(rep: FlightReport, out_dir: str | os.PathLike[str], dpi: int = 100) -> None:
    """Write ``report.json`` and ``report.png`` into ``out_dir`` (each atomically)."""
    from pathlib import Path

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "report.json", json.dumps(rep.to_dict(), indent=2, allow_nan=False) + "\n")
    fig = render_report(rep)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    write_bytes(out / "report.png", buf.getvalue())

"""Independent re-check of a plan: every sample against its envelope, and the plan's own kinematics.

This is deliberately a second code path, not a call into
:func:`planner.core.envelope.admissibility`:
each constraint is written out on its own, from the physics, in the form a reviewer would check
by hand (bank angle of a coordinated level turn, turn radius in metres, load factor
``n = 1/cos(bank)``), so that a bug in either implementation shows up as a disagreement
(``tests/test_verify.py`` cross-checks both on random samples).

The checks live in their own modules: the envelope margins in
:mod:`mission.verify.margins`, the kinematic consistency in :mod:`mission.verify.consistency`,
the line-of-sight geometry in :mod:`mission.verify.tracks`, the verdict and its formats in
:mod:`mission.verify.verdict`.  This module reads the plan, runs them on every track and adds
the mission constraints.

Mission constraints, when the plan carries what they need: ``los`` (angle between
radar->vehicle and radar->phantom <= :data:`LOS_TOL_RAD`) and ``between`` (the vehicle strictly
between its radar and the phantom) for radar deception; ``slot_distance`` (distances to three
anchor members equal to the slot geometry within :data:`SLOT_TOL_M`) for a rigid formation;
``corridor`` (distance to the vehicle's own polyline within the path-dependent half width) and
``spacing`` (each bounded neighbour distance inside its band) for a constraint corridor, at the
path parameter the plan records for each sample.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mission.errors import InputError, Problem
from mission.verify.consistency import CONSISTENCY_UNITS, WindNE, consistency_residuals
from mission.verify.margins import REL_TOL, UNITS, envelope_margins, tolerances
from mission.verify.tracks import line_of_sight
from mission.verify.tracks import shared_samples as _common  # the rows' name for it
from mission.verify.verdict import MISSION_UNITS, TrackVerdict, Verdict, Worst
from planner.core.envelope import Envelope
from planner.core.plan import TRACK_ARRAYS, Plan, Track

FloatArray = NDArray[np.float64]

#: Line-of-sight tolerance: angle between radar->vehicle and radar->phantom (0.3 mm at 30 km).
LOS_TOL_RAD = 1e-8

#: Rigid-formation tolerance on every checked distance (plus 1e-12 of the coordinates), m.
SLOT_TOL_M = 1e-6


# --- mission constraints ----------------------------------------------------------------------


def _residual_row(
    name: str,
    t: FloatArray,
    r: FloatArray,
    tol: FloatArray | float,
    strict: bool = False,
    as_margin: bool = False,
) -> Worst:
    """Worst of residuals ``r`` (per sample at times ``t``) against ``tol`` (``as_margin``:
    report it as the margin ``tol - r`` only, like an envelope constraint)."""
    tol_a = np.broadcast_to(np.asarray(tol, dtype=float), r.shape)
    slack = tol_a - r
    fails = slack <= 0 if strict else slack < 0
    i = int(np.argmin(slack))
    first = float(t[int(np.argmax(fails))]) if fails.any() else math.nan
    return Worst(
        name,
        float(slack[i]),
        MISSION_UNITS[name],
        float(t[i]),
        float(tol_a[i]),
        int(np.count_nonzero(fails)),
        residual=math.nan if as_margin else float(r[i]),
        first_t_s=first,
    )


def _radar_rows(plan: Plan, phantom: Track | None) -> dict[str, list[Worst]]:
    radars = plan.extras.get("radars")
    why = ""
    if phantom is None:
        why = "the plan has radars but no phantom track"
    elif radars is None:
        why = "the plan has a phantom but no radars block"
    elif not isinstance(radars, list) or len(radars) != len(plan.vehicles):
        why = "the plan's radars block is not one {north_m, east_m, up_m} per vehicle"
    if why:
        return {
            v.id: [Worst.skipped("los", why), Worst.skipped("between", why)] for v in plan.vehicles
        }
    assert phantom is not None and isinstance(radars, list)
    out: dict[str, list[Worst]] = {}
    for v, rd in zip(plan.vehicles, radars, strict=True):
        try:
            radar = (float(rd["north_m"]), float(rd["east_m"]), float(rd["up_m"]))
        except (KeyError, TypeError, ValueError):
            why = "its radar is not {north_m, east_m, up_m}"
            out[v.id] = [Worst.skipped("los", why), Worst.skipped("between", why)]
            continue
        t, ang, lam = line_of_sight(radar, v.track, phantom)
        if t.size == 0:
            why = "no sample time in common with the phantom"
            out[v.id] = [Worst.skipped("los", why), Worst.skipped("between", why)]
            continue
        out[v.id] = [
            _residual_row("los", t, ang, LOS_TOL_RAD),
            # margin min(lam, 1 - lam) > 0: strictly between the radar and the phantom
            _residual_row(
                "between", t, np.maximum(-lam, lam - 1.0), 0.0, strict=True, as_margin=True
            ),
        ]
    return out


def _rigid_slots(plan: Plan) -> dict[str, tuple[float, float]] | None:
    """The slots of a rigid formation ({id: (forward, right)}), None when not one shape."""
    shapes = plan.extras.get("offsets")
    if not isinstance(shapes, list) or not shapes:
        return None
    try:
        parsed = [
            {k: (float(o["forward_m"]), float(o["right_m"])) for k, o in sh["offsets"].items()}
            for sh in shapes
        ]
    except (KeyError, TypeError, ValueError, AttributeError):
        return None
    if any(p != parsed[0] for p in parsed[1:]):
        return None  # the shape changes: a reconfiguration, not rigid
    ids = [v.id for v in plan.vehicles]
    return parsed[0] if all(i in parsed[0] for i in ids) else None


def _anchors(slots: FloatArray) -> list[int]:
    """Up to three members whose slots span the plane (distances to them fix a rigid body)."""
    a0 = 0
    d = np.hypot(*(slots - slots[a0]).T)
    a1 = int(np.argmax(d))
    if d[a1] == 0:
        return [a0]
    e = slots[a1] - slots[a0]
    area = np.abs(e[0] * (slots[:, 1] - slots[a0, 1]) - e[1] * (slots[:, 0] - slots[a0, 0]))
    a2 = int(np.argmax(area))
    return [a0, a1, a2] if area[a2] > 1e-9 * d[a1] ** 2 else [a0, a1]


def _rigid_rows(plan: Plan, slots: dict[str, tuple[float, float]]) -> dict[str, list[Worst]]:
    """Per vehicle: the largest error of its distances to the anchor members, m.

    Distances to three non-collinear members determine a point of a rigid planar body, so all
    of them matching the slot geometry means the whole formation keeps its shape (O(N), not
    O(N^2) pairs).
    """
    vs = plan.vehicles
    if len(vs) < 2:
        return {}
    sl = np.array([slots[v.id] for v in vs])  # (forward, right): a rigid planar frame
    anchors = _anchors(sl)
    out: dict[str, list[Worst]] = {}
    for i, v in enumerate(vs):
        worst_t: FloatArray | None = None
        err: FloatArray | None = None
        scale = 0.0
        for j in anchors:
            if j == i:
                continue
            t, ii, jj = _common(v.track.t_s, vs[j].track.t_s)
            dn = v.track.north_m[ii] - vs[j].track.north_m[jj]
            de = v.track.east_m[ii] - vs[j].track.east_m[jj]
            want = math.hypot(*(sl[i] - sl[j]))
            e = np.abs(np.hypot(dn, de) - want)
            scale = max(
                scale, float(np.max(np.abs(v.track.north_m))), float(np.max(np.abs(v.track.east_m)))
            )
            if err is None or e.shape != err.shape:
                err, worst_t = e, t
            else:
                err = np.maximum(err, e)
        if err is not None and worst_t is not None and err.size:
            out[v.id] = [_residual_row("slot_distance", worst_t, err, SLOT_TOL_M + 1e-12 * scale)]
    return out


def _polyline_distance(n: FloatArray, e: FloatArray, pts: FloatArray) -> FloatArray:
    """Distance from points to a polyline whose last leg continues straight beyond its end."""
    best = np.full(n.shape, np.inf)
    for k in range(len(pts) - 1):
        a, d = pts[k], pts[k + 1] - pts[k]
        t = ((n - a[0]) * d[0] + (e - a[1]) * d[1]) / max(float(d @ d), 1e-300)
        t = np.maximum(t, 0.0) if k == len(pts) - 2 else np.clip(t, 0.0, 1.0)
        best = np.minimum(best, np.hypot(n - a[0] - t * d[0], e - a[1] - t * d[1]))
    return best


def _corridor_rows(plan: Plan) -> dict[str, list[Worst]]:
    """Constraint corridor (seed 002): each vehicle's distance to its own path against the
    path-dependent bound, and each bounded neighbour distance (reported on the pair's first
    vehicle) inside its band, at the path parameter of every sample (``corridor.reference``)."""
    cor = plan.extras.get("corridor")
    try:
        s = np.asarray(cor["reference"]["s_m"], dtype=float)
        t_ref = np.asarray(cor["reference"]["t_s"], dtype=float)
        by_vehicle = cor["bounds"].get("corridor_by_vehicle") or {}
        widths = {
            vid: np.interp(s, [k["s_m"] for k in kn], [k["half_width_m"] for k in kn])
            for vid, kn in {
                v.id: by_vehicle.get(v.id, cor["bounds"]["corridor"]) for v in plan.vehicles
            }.items()
        }
        paths = {
            vid: np.array([[p["north_m"], p["east_m"]] for p in pts], dtype=float)
            for vid, pts in cor["paths"].items()
        }
        spacing = [
            (
                str(sp["between"][0]),
                str(sp["between"][1]),
                np.interp(s, [k["s_m"] for k in sp["knots"]], [k["min_m"] for k in sp["knots"]]),
                np.interp(s, [k["s_m"] for k in sp["knots"]], [k["max_m"] for k in sp["knots"]]),
            )
            for sp in cor["bounds"]["spacing"]
        ]
    except (KeyError, TypeError, ValueError, IndexError):
        return {}
    tracks = {v.id: v.track for v in plan.vehicles}
    out: dict[str, list[Worst]] = {}
    for vid, tr in tracks.items():
        if vid not in paths or tr.t_s.shape != t_ref.shape or len(paths[vid]) < 2:
            continue
        d = _polyline_distance(tr.north_m, tr.east_m, paths[vid])
        out[vid] = [_residual_row("corridor", tr.t_s, d, widths[vid] + 1e-9, as_margin=True)]
    for a, b, lo, hi in spacing:
        if a not in tracks or b not in tracks or tracks[a].t_s.shape != t_ref.shape:
            continue
        ta, tb = tracks[a], tracks[b]
        d = np.hypot(ta.north_m - tb.north_m, ta.east_m - tb.east_m)
        row = _residual_row("spacing", ta.t_s, np.maximum(lo - d, d - hi), 1e-9, as_margin=True)
        out.setdefault(a, []).append(row)
    return out


def _shapes(plan: Plan) -> list[dict[str, tuple[float, float]]] | None:
    """Every formation shape of the plan ({id: (forward, right)}), None when unreadable."""
    shapes = plan.extras.get("offsets", plan.extras.get("shapes"))
    if not isinstance(shapes, list) or not shapes:
        return None
    try:
        return [
            {k: (float(o["forward_m"]), float(o["right_m"])) for k, o in sh["offsets"].items()}
            for sh in shapes
        ]
    except (KeyError, TypeError, ValueError, AttributeError):
        return None


def _spacing_rows(plan: Plan, shapes: list[dict[str, tuple[float, float]]]) -> dict[str, Worst]:
    """Per vehicle: its slot's smallest distance to another slot of the same shape, against
    :data:`mission.schema.MIN_SLOT_SPACING_M` (the mission format's minimum)."""
    from mission.schema import MIN_SLOT_SPACING_M

    t0 = (
        float(plan.vehicles[0].track.t_s[0])
        if plan.vehicles and len(plan.vehicles[0].track)
        else 0.0
    )
    out: dict[str, Worst] = {}
    for v in plan.vehicles:
        best, bad = math.inf, 0
        for sh in shapes:
            if v.id not in sh:
                continue
            d = min(
                (
                    math.hypot(sh[v.id][0] - p[0], sh[v.id][1] - p[1])
                    for k, p in sh.items()
                    if k != v.id
                ),
                default=math.inf,
            )
            best = min(best, d)
            bad += d < MIN_SLOT_SPACING_M
        if math.isfinite(best):
            out[v.id] = Worst(
                "slot_spacing",
                best - MIN_SLOT_SPACING_M,
                "m",
                t0,
                0.0,
                bad,
                first_t_s=t0 if bad else math.nan,
            )
    return out


def mission_rows(plan: Plan, phantom: Track | None) -> dict[str, list[Worst]]:
    """Mission-constraint rows per vehicle id: line of sight, slot spacing and rigid slot
    distances, or the constraint corridor's bounds.  A check the plan's kind requires but whose
    data the plan lacks (radars, phantom, offsets) is a :meth:`Worst.skipped` row: not ok."""
    if phantom is not None or "radars" in plan.extras:
        return _radar_rows(plan, phantom)
    if isinstance(plan.extras.get("corridor"), dict):
        return _corridor_rows(plan)
    out: dict[str, list[Worst]] = {}
    shapes = _shapes(plan)
    if shapes is None:
        if "formation" in plan.extras:  # a rigid formation or reconfiguration without its slots
            why = "the plan has a formation block but no readable offsets (its slots)"
            return {v.id: [Worst.skipped("slot_spacing", why)] for v in plan.vehicles}
        return out
    for vid, row in _spacing_rows(plan, shapes).items():
        out.setdefault(vid, []).append(row)
    slots = _rigid_slots(plan)
    if slots is not None:
        for vid, rows in _rigid_rows(plan, slots).items():
            out.setdefault(vid, []).extend(rows)
    return out


# --- whole tracks and plans -------------------------------------------------------------------


def check_track(
    track_id: str,
    kind: str,
    env: Envelope,
    track: Track,
    dt_s: float,
    wind_ne: WindNE = (0.0, 0.0),
    rel_tol: float = REL_TOL,
) -> TrackVerdict:
    """Verify one track against its envelope and its own kinematics."""
    t = track.t_s
    margins = envelope_margins(env, track)
    tols = tolerances(env, rel_tol)
    env_rows: list[Worst] = []
    any_bad = np.zeros(len(track), dtype=bool)
    for name, unit in UNITS.items():
        if name not in margins:  # a limit this envelope does not have
            continue
        m = margins[name]
        bad = m < -tols[name]
        any_bad |= bad
        i = int(np.argmin(m))
        first = float(t[int(np.argmax(bad))]) if bad.any() else math.nan
        env_rows.append(
            Worst(name, float(m[i]), unit, float(t[i]), tols[name], int(bad.sum()), first_t_s=first)
        )
    cons_rows: list[Worst] = []
    if len(track) > 1:
        for name, (r, tol) in consistency_residuals(env, track, dt_s, wind_ne).items():
            slack = tol - r
            i = int(np.argmin(slack))
            fails = slack < 0
            first = float(t[int(np.argmax(fails)) + 1]) if fails.any() else math.nan
            cons_rows.append(
                Worst(
                    name,
                    float(slack[i]),
                    CONSISTENCY_UNITS[name],
                    float(t[i + 1]),
                    float(tol[i]),
                    int(np.count_nonzero(fails)),
                    residual=float(r[i]),
                    first_t_s=first,
                )
            )
    return TrackVerdict(track_id, kind, len(track), env_rows, cons_rows, int(any_bad.sum()))


def _check_finite(source: str, where: str, track: Track) -> list[Problem]:
    out: list[Problem] = []
    for name in TRACK_ARRAYS:
        arr = getattr(track, name)
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            out.append(
                Problem(source, 0, f"{where}.{name}.{int(bad[0])}", f"not finite ({arr[bad[0]]})")
            )
    t = track.t_s
    if len(track) == 0:
        out.append(Problem(source, 0, f"{where}.t_s", "no samples"))
    elif np.all(np.isfinite(t)):
        back = np.flatnonzero(np.diff(t) <= 0)
        if back.size:
            k = int(back[0]) + 1
            out.append(
                Problem(
                    source,
                    0,
                    f"{where}.t_s.{k}",
                    f"times must increase strictly: {t[k - 1]:g} then {t[k]:g}",
                )
            )
    return out


def _phantom(source: str, extras: dict[str, Any]) -> tuple[Envelope, Track] | None:
    """The phantom's envelope and track from the plan's ``phantom`` block, if there is one."""
    ph = extras.get("phantom")
    if ph is None:
        return None
    if not isinstance(ph, dict):
        raise InputError(Problem(source, 0, "phantom", "must be an object with the track arrays"))
    missing = [k for k in TRACK_ARRAYS if k not in ph]
    if missing:
        raise InputError(Problem(source, 0, "phantom", f"missing arrays: {', '.join(missing)}"))
    env_d = ph.get("envelope")
    if not isinstance(env_d, dict):
        raise InputError(
            Problem(source, 0, "phantom.envelope", "missing: the phantom cannot be verified")
        )
    try:
        env = Envelope.from_dict(env_d)
        track = Track.from_dict(ph)
    except (TypeError, ValueError) as e:
        raise InputError(Problem(source, 0, "phantom", str(e))) from None
    return env, track


def _wind(source: str, extras: dict[str, Any]) -> tuple[float, float]:
    w = extras.get("wind")
    if w is None:
        return (0.0, 0.0)
    try:
        n, e = float(w.get("north_mps", 0.0)), float(w.get("east_mps", 0.0))
    except (AttributeError, TypeError, ValueError):
        raise InputError(Problem(source, 0, "wind", "must be {north_mps, east_mps}")) from None
    if not (math.isfinite(n) and math.isfinite(e)):
        raise InputError(Problem(source, 0, "wind", "must be finite"))
    return (n, e)


def _track_wind(source: str, extras: dict[str, Any], track: Track) -> WindNE:
    """The wind along ``track``: the steady ``wind`` block, or, when the block also gives a
    ``variation`` (sinusoidal gusts) or ``gradient`` (altitude shear) as in the mission's wind
    (:class:`planner.core.wind.WindField`), the field at each sample's altitude and time."""
    w = extras.get("wind")
    if not isinstance(w, dict) or not (w.get("variation") or w.get("gradient")):
        return _wind(source, extras)
    from planner.core.wind import WindField

    n, e = _wind(source, extras)
    try:
        grad = w.get("gradient")
        field = WindField(
            n,
            e,
            tuple(tuple(float(x) for x in v) for v in w.get("variation") or ()),  # type: ignore[misc]
            None if not grad else tuple(float(x) for x in grad),  # type: ignore[arg-type]
        )
    except (TypeError, ValueError):
        msg = (
            "variation must be [north, east, period, phase] lists and gradient "
            "[north_per_s, east_per_s, ref_up_m]"
        )
        raise InputError(Problem(source, 0, "wind", msg)) from None
    wn, we = field.sample(track.up_m, track.t_s)
    if not (np.all(np.isfinite(wn)) and np.all(np.isfinite(we))):
        raise InputError(Problem(source, 0, "wind", "must be finite"))
    return (wn, we)


def verify_plan(plan: Plan, source: str = "", rel_tol: float = REL_TOL) -> Verdict:
    """Verify every vehicle (and the phantom when present) of ``plan``.

    Raises:
        InputError: located problems when the plan cannot be checked (non-finite values, times
            not increasing, a phantom without an envelope).
    """
    if not (math.isfinite(plan.dt_s) and plan.dt_s > 0):
        raise InputError(Problem(source, 0, "dt_s", f"must be a positive number, got {plan.dt_s}"))
    todo: list[tuple[str, str, Envelope, Track]] = [
        (v.id, "vehicle", v.envelope, v.track) for v in plan.vehicles
    ]
    ph = _phantom(source, plan.extras)
    if ph is not None:
        todo.append(("phantom", "phantom", ph[0], ph[1]))
    problems: list[Problem] = []
    for i, (_, kind, _, track) in enumerate(todo):
        where = "phantom" if kind == "phantom" else f"vehicles.{i}"
        problems += _check_finite(source, where, track)
    if problems:
        raise InputError(problems)
    tracks = [
        # the phantom is what the radars see: its arrays are a ground track, no wind in them
        check_track(
            tid,
            kind,
            env,
            track,
            plan.dt_s,
            _track_wind(source, plan.extras, track) if kind == "vehicle" else (0, 0),
            rel_tol,
        )
        for tid, kind, env, track in todo
    ]
    extra = mission_rows(plan, ph[1] if ph is not None else None)
    tracks = [replace(t, mission=extra.get(t.id, [])) if t.kind == "vehicle" else t for t in tracks]
    return Verdict(source, plan.mission, tracks, rel_tol)


def verify_file(path: str, rel_tol: float = REL_TOL) -> Verdict:
    """Read a plan file (``mission.planfile.read_plan``) and verify it."""
    from mission.planfile import read_plan

    plan = read_plan(path)  # InputError, located, for anything the plan format rejects
    try:
        return verify_plan(plan, source=str(path), rel_tol=rel_tol)
    except InputError as e:
        raise InputError([_with_line(str(path), p) for p in e.problems]) from None


def _with_line(path: str, p: Problem) -> Problem:
    """``p`` with the line of its field in the plan file filled in (best effort)."""
    if p.line or not p.field:
        return p
    try:
        from mission.loader import line_of
        from mission.planfile import field_lines

        with open(path, encoding="utf-8") as f:
            lines = field_lines(f.read())
        return Problem(p.file, line_of(lines, tuple(p.field.split("."))), p.field, p.message)
    except Exception:  # a line number is a convenience; the field path still locates it
        return p

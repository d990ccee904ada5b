"""Independent re-check of a plan: every sample against its envelope, and the plan's own kinematics.

This is deliberately a second code path, not a call into
:func:`planner.core.envelope.admissibility`:
each constraint is written out on its own, from the physics, in the form a reviewer would check
by hand (bank angle of a coordinated level turn, turn radius in metres, load factor
``n = 1/cos(bank)``), so that a bug in either implementation shows up as a disagreement
(``tests/verify/test_verify.py`` cross-checks both on random samples).

The checks live in their own modules: the envelope margins in
:mod:`mission.verify.margins`, the kinematic consistency in :mod:`mission.verify.consistency`,
the line-of-sight geometry in :mod:`mission.verify.tracks`, the verdict and its formats in
:mod:`mission.verify.verdict`.  This module reads the plan, runs them on every track and adds
the mission constraints.

Mission constraints, when the plan carries what they need, come from each mission type's task
module through the task registry (:func:`mission.verify.mission_rows.mission_rows`): ``los``
(angle between radar->vehicle and radar->phantom <=
:data:`mission.tasks.radar_deception.LOS_TOL_RAD`) and ``between`` (the vehicle strictly
between its radar and the phantom) for radar deception; ``slot_spacing`` for the formations and
``slot_distance`` (distances to three anchor members equal to the slot geometry within
:data:`mission.tasks.slots.SLOT_TOL_M`) for a rigid formation; ``corridor`` (distance to the
vehicle's own polyline within the path-dependent half width) and ``spacing`` (each bounded
neighbour distance inside its band) for a constraint corridor, at the path parameter the plan
records for each sample.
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
from mission.verify.mission_rows import mission_rows
from mission.verify.verdict import TrackVerdict, Verdict, Worst
from planner.core.envelope import Envelope
from planner.core.plan import TRACK_ARRAYS, Plan, Track

FloatArray = NDArray[np.float64]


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

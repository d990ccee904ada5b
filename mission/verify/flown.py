"""Flown-compliance verifier: did a flown time series stay inside the airframe's envelope?

Input is plain arrays (:class:`FlownSeries`), so the same checks run on simulator output
(:meth:`FlownSeries.from_states` over :class:`sim.vehicle.FlownState`) and on a tlog reader's
arrays.  The limits are handed in (:class:`ComplianceLimits`, e.g. from an :class:`Envelope` and
the alpha at CLmax that :func:`sim.envelope_derive.airframe_limits` looks up): this module imports
neither the simulator nor the bridge. Checks (each a signed margin per sample, >= 0 compliant):

* ``stall_speed``: ``V_cal - k Vs sqrt(n)`` (m/s). ``V_cal`` is calibrated airspeed when given
  (Vs is a sea-level equivalent airspeed), else true airspeed. ``n`` is the measured normal load
  factor when given, else the level-turn value ``sqrt(1 + (V_true omega / g)^2)``; ``k`` is
  :attr:`ComplianceLimits.stall_margin` (default 1.1: the planner commands with 1.2; flown speeds
  scatter in gusts and turn entries, so the verifier alarms at a smaller factor).
* ``alpha``: ``alpha_clmax - alpha`` (rad), where the airframe's derived data give alpha at CLmax.
* ``stall_flag``: the model's stall indicator (``0.5 - flag``), where it has one.
* ``elevator_sink``: full nose-up elevator (``elevator_norm <= -0.95``, JSBSim sign) while sinking
  faster than 1 m/s, sustained for 3 s: the "mushing" stall of models whose flag never sets.
  Margin: seconds left before the 3 s are used up.
* ``turn_radius``: flown radius of the air-relative track minus ``r_min`` (m), as curvature
  ``1/r_min - kappa`` (1/m) internally. The ground track (north, east) is resampled to a uniform
  grid; velocity and acceleration come from a Savitzky-Golay filter (cubic, window
  :attr:`ComplianceLimits.radius_window_s`, default 3 s): a least-squares local polynomial, so
  GPS-like position noise of metres is averaged rather than differentiated twice. The wind is
  subtracted from the velocity (steady or per sample); the acceleration is the same in the air
  and ground frames under a steady wind. ``kappa = |v_air x a| / |v_air|^3``.
* ``bank``: ``bank_max + bank_tol - |roll|`` (rad).
* ``airspeed_min``: ``V_true - v_min`` (m/s), where the limits name the envelope's v_min: the
  lowest airspeed the plan and the tracker ever command, so an autopilot that undershoots a
  slow-down below it is caught even when the stall margin still holds.

``stall_speed``, ``turn_radius``, ``bank`` and ``airspeed_min`` are *required*: a series that
cannot feed one of them (airspeed, position or roll missing or not finite: NaN in a log) does not
pass it vacuously: the check is reported "not applied: why" and the result is not compliant.
The model-dependent checks (``alpha``, ``stall_flag``, ``elevator_sink``) are skipped silently
where the series has no such channel (a tlog has none of them).  A required check applied to
fewer than :data:`MIN_COVERAGE` of the samples counts as not applied too.

A check is violated when its margin is negative for at least ``min_duration_s`` (0.5 s by
default; the stall flag and the elevator check count from one sample). The result holds the
worst margin of each check with its time, the violation intervals, and ``exit_code`` with
``skyform verify``'s meaning: 0 compliant, 1 violation.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planner.core.envelope import G0_MPS2, Envelope
from planner.core.frames import LocalFrame

FloatArray = NDArray[np.float64]
EXIT_COMPLIANT = 0
EXIT_VIOLATION = 1
#: Smallest fraction of the samples a required check must see (finite inputs) to count as applied.
MIN_COVERAGE = 0.9


def _arr(x: ArrayLike | None, n: int, fill: float = math.nan) -> FloatArray:
    if x is None:
        return np.full(n, fill)
    a = np.asarray(x, dtype=float)
    if a.ndim == 0:
        return np.full(n, float(a))
    if a.shape != (n,):
        raise ValueError(f"array of shape {a.shape} given where ({n},) was expected")
    return a


@dataclass(frozen=True)
class FlownSeries:
    """A flown time series as arrays (SI, angles in rad). Optional channels are all-nan.

    Attributes:
        t_s: sample times, s, strictly increasing.
        north_m, east_m: ground track in a local frame, m.
        airspeed_mps: true airspeed, m/s.
        cas_mps: calibrated airspeed, m/s (nan: use true airspeed).
        climb_rate_mps: vertical speed, positive up, m/s.
        roll_rad: bank angle, rad.
        turn_rate_rps: heading rate, rad/s (nan: the level-turn load factor uses the track's).
        alpha_rad: angle of attack, rad.
        nz_g: normal load factor, g.
        elevator_norm: elevator position, JSBSim sign (-1 full nose up).
        stall_flag: stall indicator (0/1), nan when the model has none.
        wind_north_mps, wind_east_mps: wind (towards), m/s (0 when unknown).
    """

    t_s: FloatArray
    north_m: FloatArray
    east_m: FloatArray
    airspeed_mps: FloatArray
    cas_mps: FloatArray
    climb_rate_mps: FloatArray
    roll_rad: FloatArray
    turn_rate_rps: FloatArray
    alpha_rad: FloatArray
    nz_g: FloatArray
    elevator_norm: FloatArray
    stall_flag: FloatArray
    wind_north_mps: FloatArray
    wind_east_mps: FloatArray

    @classmethod
    def from_arrays(
        cls,
        t_s: ArrayLike,
        north_m: ArrayLike,
        east_m: ArrayLike,
        airspeed_mps: ArrayLike,
        *,
        cas_mps: ArrayLike | None = None,
        climb_rate_mps: ArrayLike | None = None,
        roll_rad: ArrayLike | None = None,
        turn_rate_rps: ArrayLike | None = None,
        alpha_rad: ArrayLike | None = None,
        nz_g: ArrayLike | None = None,
        elevator_norm: ArrayLike | None = None,
        stall_flag: ArrayLike | None = None,
        wind_north_mps: ArrayLike | None = None,
        wind_east_mps: ArrayLike | None = None,
    ) -> FlownSeries:
        """Build from arrays (scalars broadcast; None = channel not available).

        Raises:
            ValueError: mismatched lengths, fewer than 2 samples, or times not increasing.
        """
        t = np.asarray(t_s, dtype=float)
        n = t.size
        if t.ndim != 1 or n < 2:
            raise ValueError("t_s must be a 1-D array of at least 2 samples")
        if np.any(np.diff(t) <= 0):
            raise ValueError("t_s must be strictly increasing")
        return cls(
            t,
            _arr(north_m, n),
            _arr(east_m, n),
            _arr(airspeed_mps, n),
            _arr(cas_mps, n),
            _arr(climb_rate_mps, n),
            _arr(roll_rad, n),
            _arr(turn_rate_rps, n),
            _arr(alpha_rad, n),
            _arr(nz_g, n),
            _arr(elevator_norm, n),
            _arr(stall_flag, n),
            _arr(wind_north_mps, n, 0.0),
            _arr(wind_east_mps, n, 0.0),
        )

    @classmethod
    def from_geodetic(
        cls,
        t_s: ArrayLike,
        lat_deg: ArrayLike,
        lon_deg: ArrayLike,
        alt_m: ArrayLike,
        origin: LocalFrame,
        airspeed_mps: ArrayLike,
        **channels: ArrayLike | None,
    ) -> FlownSeries:
        """From geodetic positions (e.g. a tlog's GLOBAL_POSITION_INT), converted to ``origin``'s
        local frame; ``channels`` are the optional keyword arrays of :meth:`from_arrays`
        (VFR_HUD's airspeed, an indicated airspeed, belongs in ``cas_mps``)."""
        lat = np.asarray(lat_deg, dtype=float)
        lon = np.asarray(lon_deg, dtype=float)
        alt = np.broadcast_to(np.asarray(alt_m, dtype=float), lat.shape)
        ne = np.array(
            [origin.to_local(a, b, c)[:2] for a, b, c in zip(lat, lon, alt, strict=True)]
        ).reshape(-1, 2)
        return cls.from_arrays(t_s, ne[:, 0], ne[:, 1], airspeed_mps, **channels)

    @classmethod
    def from_states(cls, states: Sequence[Any]) -> FlownSeries:
        """From a sequence of :class:`sim.vehicle.FlownState` (any objects with its fields)."""

        def col(name: str) -> FloatArray:
            return np.array([getattr(s, name) for s in states], dtype=float)

        return cls.from_arrays(
            col("t_s"),
            col("north_m"),
            col("east_m"),
            col("airspeed_mps"),
            cas_mps=col("cas_mps"),
            climb_rate_mps=col("climb_rate_mps"),
            roll_rad=col("roll_rad"),
            turn_rate_rps=col("turn_rate_rps"),
            alpha_rad=col("alpha_rad"),
            nz_g=col("nz_g"),
            elevator_norm=col("elevator_norm"),
            stall_flag=col("stall_flag"),
            wind_north_mps=col("wind_north_mps"),
            wind_east_mps=col("wind_east_mps"),
        )


@dataclass(frozen=True)
class ComplianceLimits:
    """Limits a flight is checked against.

    Attributes:
        v_stall_mps: 1-g stall speed (sea-level equivalent airspeed), m/s.
        stall_margin: factor k in ``V >= k Vs sqrt(n)``.
        alpha_clmax_rad: alpha at CLmax, rad (nan: check skipped).
        r_min_m: minimum turn radius, m.
        bank_max_rad: bank limit, rad.
        bank_tol_rad: allowed bank overshoot, rad.
        min_duration_s: shortest negative-margin run counted as a violation, s.
        radius_window_s: Savitzky-Golay window for the track curvature, s.
        sink_mps: sink rate that counts as sinking in the elevator check, m/s.
        elevator_full: elevator_norm at or below which the elevator is "full nose up".
        sink_duration_s: how long full up elevator with sink must last, s.
        g_mps2: gravity, m/s^2.
        v_min_mps: lowest commanded true airspeed, m/s (0: the ``airspeed_min`` check is off).
    """

    v_stall_mps: float
    stall_margin: float = 1.1
    alpha_clmax_rad: float = math.nan
    r_min_m: float = 0.0
    bank_max_rad: float = math.radians(45.0)
    bank_tol_rad: float = math.radians(3.0)
    min_duration_s: float = 0.5
    radius_window_s: float = 3.0
    sink_mps: float = 1.0
    elevator_full: float = -0.95
    sink_duration_s: float = 3.0
    g_mps2: float = G0_MPS2
    v_min_mps: float = 0.0

    @classmethod
    def from_envelope(
        cls, env: Envelope, alpha_clmax_rad: float = math.nan, **kw: float
    ) -> ComplianceLimits:
        """Limits from an :class:`Envelope` (its Vs, v_min, r_min and bank limit) plus alpha at
        CLmax."""
        kw.setdefault("v_min_mps", env.v_min_mps)
        return cls(
            v_stall_mps=env.v_stall_mps,
            alpha_clmax_rad=alpha_clmax_rad,
            r_min_m=env.r_min_m,
            bank_max_rad=env.bank_max_rad,
            **kw,
        )


@dataclass(frozen=True)
class CheckResult:
    """One check over the whole series.

    Attributes:
        name: check name.
        unit: unit of the margins.
        applied: False when the series lacks the channel (an optional check then passes; a
            required one makes the result not compliant).
        worst_margin: smallest margin (>= 0 compliant).
        t_worst_s: time of the smallest margin, s.
        violations: (t_start_s, t_end_s, worst margin) of each violating interval.
        samples: samples the check could be evaluated on (finite inputs).
        total: samples in the series.
    """

    name: str
    unit: str
    applied: bool
    worst_margin: float
    t_worst_s: float
    violations: tuple[tuple[float, float, float], ...] = ()
    samples: int = 0
    total: int = 0

    @property
    def coverage(self) -> float:
        """Fraction of the samples the check saw (1 for an empty series)."""
        return self.samples / self.total if self.total else 1.0

    @property
    def ok(self) -> bool:
        """True when nothing violated this check."""
        return not self.violations


@dataclass(frozen=True)
class ComplianceResult:
    """Outcome of :func:`verify_flight`.

    Attributes:
        checks: per-check results, by name.
        t_start_s, t_end_s: span of the series, s.
        required: names of the checks that must be applied (see the module docstring).
        why: for each required check, what it needs (named in the "not applied" reason).
    """

    checks: dict[str, CheckResult] = field(default_factory=dict)
    t_start_s: float = 0.0
    t_end_s: float = 0.0
    required: tuple[str, ...] = ()
    why: dict[str, str] = field(default_factory=dict)

    @property
    def not_applied(self) -> dict[str, str]:
        """Required checks that could not be applied (or only to too few samples), and why."""
        out = {}
        for name in self.required:
            c = self.checks.get(name)
            need = self.why.get(name, "its inputs")
            if c is None or not c.applied:
                out[name] = f"not applied: {need} missing or not finite in every sample"
            elif c.coverage < MIN_COVERAGE:
                out[name] = (
                    f"not applied: {need} finite in only {c.samples} of {c.total} samples "
                    f"(at least {MIN_COVERAGE:.0%} needed)"
                )
        return out

    @property
    def compliant(self) -> bool:
        """True when no check was violated and every required check was applied."""
        return all(c.ok for c in self.checks.values()) and not self.not_applied

    @property
    def exit_code(self) -> int:
        """0 compliant, 1 violation (as ``skyform verify``)."""
        return EXIT_COMPLIANT if self.compliant else EXIT_VIOLATION

    @property
    def violated(self) -> list[str]:
        """Names of the violated checks (and of required checks not applied)."""
        return [n for n, c in self.checks.items() if not c.ok or n in self.not_applied]

    def lines(self) -> list[str]:
        """Human-readable summary, one line per check."""
        out = []
        skipped = self.not_applied
        for c in self.checks.values():
            if c.name in skipped:
                out.append(f"{c.name:14s} NOT APPLIED    {skipped[c.name]}")
                continue
            if not c.applied:
                out.append(f"{c.name:14s} n/a (channel missing)")
                continue
            tag = "ok" if c.ok else f"VIOLATED x{len(c.violations)}"
            first = f", first at t={c.violations[0][0]:.1f} s" if c.violations else ""
            out.append(
                f"{c.name:14s} {tag:14s} worst margin {c.worst_margin:+.3g} {c.unit} "
                f"at t={c.t_worst_s:.1f} s{first}"
            )
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""

        def num(x: float) -> float | str:
            return x if math.isfinite(x) else str(x)

        skipped = self.not_applied
        return {
            "compliant": self.compliant,
            "exit_code": self.exit_code,
            "t_start_s": self.t_start_s,
            "t_end_s": self.t_end_s,
            "not_applied": skipped,
            "checks": {
                n: {
                    "applied": c.applied and n not in skipped,
                    "required": n in self.required,
                    "samples": c.samples,
                    "ok": c.ok and n not in skipped,
                    "unit": c.unit,
                    "worst_margin": num(c.worst_margin),
                    "t_worst_s": num(c.t_worst_s),
                    "violations": [[a, b, num(w)] for a, b, w in c.violations],
                }
                for n, c in self.checks.items()
            },
        }


# --- helpers ------------------------------------------------------------------------------------


def _runs(bad: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """(start, end) inclusive index runs where ``bad`` is True."""
    if not bad.any():
        return []
    d = np.diff(np.concatenate(([0], bad.astype(np.int8), [0])))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1) - 1
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def _check(
    name: str,
    unit: str,
    t: FloatArray,
    margin: FloatArray,
    min_duration_s: float,
) -> CheckResult:
    valid = np.isfinite(margin)
    if not valid.any():
        return CheckResult(name, unit, False, math.inf, math.nan, (), 0, int(t.size))
    m = np.where(valid, margin, np.inf)
    i = int(np.argmin(m))
    viol = []
    for a, b in _runs(valid & (margin < 0)):
        if t[b] - t[a] >= min_duration_s - 1e-9:
            viol.append((float(t[a]), float(t[b]), float(np.min(margin[a : b + 1]))))
    return CheckResult(
        name, unit, True, float(m[i]), float(t[i]), tuple(viol), int(valid.sum()), int(t.size)
    )


def track_curvature(
    t_s: ArrayLike,
    north_m: ArrayLike,
    east_m: ArrayLike,
    wind_north_mps: ArrayLike = 0.0,
    wind_east_mps: ArrayLike = 0.0,
    window_s: float = 3.0,
) -> FloatArray:
    """Curvature (1/m) of the air-relative track at each sample.

    Resamples to a uniform grid at the median sample interval, takes velocity and acceleration
    from a cubic Savitzky-Golay filter over ``window_s``, subtracts the wind from the velocity,
    and interpolates ``|v x a| / |v|^3`` back to the sample times.
    """
    from scipy.signal import savgol_filter

    t = np.asarray(t_s, dtype=float)
    n = t.size
    north = np.asarray(north_m, dtype=float)
    east = np.asarray(east_m, dtype=float)
    wn = _arr(wind_north_mps, n, 0.0)
    we = _arr(wind_east_mps, n, 0.0)
    dt = float(np.median(np.diff(t)))
    tu = np.arange(t[0], t[-1] + 0.5 * dt, dt)
    if tu.size < 5:
        return np.full(n, math.nan)
    win = max(5, round(window_s / dt) | 1)  # odd, >= 5 samples
    if win > tu.size:
        win = tu.size if tu.size % 2 else tu.size - 1
    pn = np.interp(tu, t, north)
    pe = np.interp(tu, t, east)
    vn = savgol_filter(pn, win, 3, deriv=1, delta=dt, mode="interp")
    ve = savgol_filter(pe, win, 3, deriv=1, delta=dt, mode="interp")
    an = savgol_filter(pn, win, 3, deriv=2, delta=dt, mode="interp")
    ae = savgol_filter(pe, win, 3, deriv=2, delta=dt, mode="interp")
    van = vn - np.interp(tu, t, wn)
    vae = ve - np.interp(tu, t, we)
    speed = np.hypot(van, vae)
    with np.errstate(divide="ignore", invalid="ignore"):
        kappa = np.abs(van * ae - vae * an) / np.maximum(speed, 1e-6) ** 3
    kappa = np.where(speed > 1.0, kappa, math.nan)  # curvature is meaningless near rest
    return np.interp(t, tu, kappa)


# --- the verifier -------------------------------------------------------------------------------


def verify_flight(series: FlownSeries, limits: ComplianceLimits) -> ComplianceResult:
    """Check a flown series against ``limits`` (see the module docstring for the checks)."""
    s, lim = series, limits
    t = s.t_s
    dur = lim.min_duration_s
    g = lim.g_mps2
    kappa = track_curvature(
        t, s.north_m, s.east_m, s.wind_north_mps, s.wind_east_mps, lim.radius_window_s
    )
    # load factor: measured nz when present, else level turn from the heading (or track) rate
    omega = np.where(np.isfinite(s.turn_rate_rps), s.turn_rate_rps, s.airspeed_mps * kappa)
    n_turn = np.sqrt(1.0 + (s.airspeed_mps * omega / g) ** 2)
    n = np.where(np.isfinite(s.nz_g), np.maximum(s.nz_g, 1.0), n_turn)
    v_cal = np.where(np.isfinite(s.cas_mps), s.cas_mps, s.airspeed_mps)
    checks: dict[str, CheckResult] = {}
    checks["stall_speed"] = _check(
        "stall_speed", "m/s", t, v_cal - lim.stall_margin * lim.v_stall_mps * np.sqrt(n), dur
    )
    checks["alpha"] = _check(
        "alpha", "rad", t, np.full_like(t, lim.alpha_clmax_rad) - s.alpha_rad, dur
    )
    checks["stall_flag"] = _check("stall_flag", "flag", t, 0.5 - s.stall_flag, 0.0)
    # elevator: time spent at full nose-up elevator while sinking, against the allowance
    mush = (s.elevator_norm <= lim.elevator_full) & (s.climb_rate_mps < -lim.sink_mps)
    have = np.isfinite(s.elevator_norm) & np.isfinite(s.climb_rate_mps)
    spent = np.zeros_like(t)
    for a, b in _runs(mush):
        spent[a : b + 1] = t[a : b + 1] - t[a]
    checks["elevator_sink"] = _check(
        "elevator_sink", "s", t, np.where(have, lim.sink_duration_s - spent, math.nan), 0.0
    )
    if lim.r_min_m > 0:
        with np.errstate(divide="ignore"):
            radius_margin = (
                np.where(
                    np.isfinite(kappa), np.minimum(1.0 / np.maximum(kappa, 1e-12), 1e9), math.nan
                )
                - lim.r_min_m
            )
        checks["turn_radius"] = _check("turn_radius", "m", t, radius_margin, dur)
    checks["bank"] = _check(
        "bank", "rad", t, lim.bank_max_rad + lim.bank_tol_rad - np.abs(s.roll_rad), dur
    )
    if lim.v_min_mps > 0:
        checks["airspeed_min"] = _check(
            "airspeed_min", "m/s", t, s.airspeed_mps - lim.v_min_mps, dur
        )
    why = {
        "stall_speed": "airspeed",
        "turn_radius": "position (a track of at least 5 samples moving faster than 1 m/s)",
        "bank": "roll (ATTITUDE)",
        "airspeed_min": "airspeed",
    }
    required = tuple(n for n in why if n in checks)
    return ComplianceResult(checks, float(t[0]), float(t[-1]), required, why)


def vehicle_limits(
    plan_env: Envelope, airframe_limits: tuple[Envelope, float] | None
) -> ComplianceLimits:
    """The limits a vehicle's flight is judged by: its airframe's (alpha at CLmax included), or
    the plan's envelope (with the airframe's alpha) when the mission changed the stall speed,
    the minimum radius or the bank limit; the plan's envelope alone for a custom airframe.

    Args:
        plan_env: the vehicle's envelope in the plan.
        airframe_limits: (envelope, alpha at CLmax in rad) of the named airframe, as
            ``sim.envelope_derive.airframe_limits`` gives them; None when the airframe is not a
            known one.
    """
    if airframe_limits is None:
        return ComplianceLimits.from_envelope(plan_env)
    lim = ComplianceLimits.from_envelope(*airframe_limits)
    if (
        lim.v_stall_mps != plan_env.v_stall_mps
        or lim.r_min_m != plan_env.r_min_m
        or lim.bank_max_rad != plan_env.bank_max_rad
    ):
        lim = ComplianceLimits.from_envelope(plan_env, lim.alpha_clmax_rad)
    return lim

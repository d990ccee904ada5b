"""Airframe flight envelope and the admissibility of speed / turn-rate samples.

Everything is SI (m, s, rad). A sample is admissible when

* ``v_min <= V <= v_max`` where the effective minimum is also never below
  ``stall_margin * Vs * sqrt(n)`` with the level-turn load factor
  ``n = sqrt(1 + (V * omega / g)**2)``;
* ``|omega| <= g * tan(bank_max) / V`` (bank limit);
* ``V / |omega| >= r_min`` (minimum turn radius);
* ``|dV/dt| <= accel_max`` and ``|d omega/dt| <= turn_accel_max`` between consecutive samples.

The seed's form ``|omega| <= (omega_max / v_max) * V`` is the special case ``r_min = v_max /
omega_max`` with the other limits inactive.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: Standard gravity, m/s^2. JSBSim's local gravity is ~9.82; the margin covers the 0.1 %.
G0_MPS2 = 9.80665

FloatArray = NDArray[np.float64]


#: Smallest accepted turn-acceleration limit, rad/s^2 (0.06 deg/s per second).  Far below any
#: real airframe's (0.01-1); below ~1e-15 the planner's turn-rate grid step
#: ``turn_accel_max dt^2 / 4`` is lost in the rounding of a heading, and its backup law's
#: feasibility check fails (an AssertionError in ``planner.engine.loop`` before this floor).
TURN_ACCEL_MIN_RPS2 = 1e-3


@dataclass(frozen=True)
class Envelope:
    """Limits a vehicle must respect. SI units; names carry them at the boundary.

    Attributes:
        v_stall_mps: 1-g wings-level stall speed (equivalent airspeed ~ true at low altitude).
        v_min_mps: lowest commanded airspeed; never below ``stall_margin * v_stall_mps``.
        v_max_mps: highest commanded airspeed.
        bank_max_rad: largest bank angle the autopilot may command.
        r_min_m: minimum turn radius.
        accel_max_mps2: largest |dV/dt|.
        turn_accel_max_rps2: largest |d omega/dt| (turn-rate change, rad/s^2).
        stall_margin: factor on the stall speed (1.2 is the usual approach-speed margin);
            applied with the load factor in turns.
        climb_rate_max_mps: largest climb or sink rate (used by 3-D problems).
        g_mps2: gravity used for bank and load factor.
        flight_path_angle_max_rad: largest |flight-path angle| asin(climb rate / V) (3-D
            problems, :func:`admissibility_3d`).
        vertical_accel_max_mps2: largest |d(climb rate)/dt| (3-D problems); the pull-up it
            implies also enters the load factor of :func:`admissibility_3d`.
    """

    v_stall_mps: float
    v_min_mps: float
    v_max_mps: float
    bank_max_rad: float
    r_min_m: float
    accel_max_mps2: float
    turn_accel_max_rps2: float
    stall_margin: float = 1.2
    climb_rate_max_mps: float = 5.0
    g_mps2: float = G0_MPS2
    flight_path_angle_max_rad: float = 0.15
    vertical_accel_max_mps2: float = 1.0

    def __post_init__(self) -> None:
        problems = self.problems()
        if problems:
            raise ValueError("; ".join(problems))

    def problems(self) -> list[str]:
        """Return human-readable inconsistencies (empty when the envelope is usable)."""
        out: list[str] = []
        vals = asdict(self)
        for name, val in vals.items():
            if not math.isfinite(val):
                out.append(f"{name}: must be finite, got {val}")
        if out:
            return out
        if self.v_stall_mps < 0:
            out.append(f"v_stall_mps: must be >= 0, got {self.v_stall_mps}")
        if self.v_min_mps <= 0:
            out.append(f"v_min_mps: must be > 0 (fixed wing), got {self.v_min_mps}")
        if self.v_min_mps >= self.v_max_mps:
            out.append(f"v_min_mps: {self.v_min_mps} must be below v_max_mps {self.v_max_mps}")
        if self.stall_margin < 1.0:
            out.append(f"stall_margin: must be >= 1, got {self.stall_margin}")
        floor = self.stall_margin * self.v_stall_mps
        if self.v_min_mps < floor * (1 - 1e-9):
            out.append(
                f"v_min_mps: {self.v_min_mps:g} is below stall_margin*v_stall "
                f"({self.stall_margin:g}*{self.v_stall_mps:g} = {floor:.3g} m/s)"
            )
        if not 0 < self.bank_max_rad < math.radians(85):
            out.append(
                f"bank_max_rad: must be in (0, 85 deg), got {math.degrees(self.bank_max_rad):g} deg"
            )
        for name in (
            "r_min_m",
            "accel_max_mps2",
            "turn_accel_max_rps2",
            "climb_rate_max_mps",
            "g_mps2",
            "vertical_accel_max_mps2",
        ):
            if vals[name] <= 0:
                out.append(f"{name}: must be > 0, got {vals[name]}")
        if 0 < self.turn_accel_max_rps2 < TURN_ACCEL_MIN_RPS2:
            out.append(
                f"turn_accel_max_rps2: must be >= {TURN_ACCEL_MIN_RPS2:g} rad/s^2, got "
                f"{self.turn_accel_max_rps2:g} (an aircraft that cannot change its turn rate "
                "faster cannot turn; the planner's turn-rate steps would vanish in rounding)"
            )
        if not 0 < self.flight_path_angle_max_rad < math.radians(60):
            out.append(
                "flight_path_angle_max_rad: must be in (0, 60 deg), got "
                f"{math.degrees(self.flight_path_angle_max_rad):g} deg"
            )
        return out

    def with_overrides(self, **kw: float) -> Envelope:
        """Copy with some limits replaced (raises ValueError when inconsistent)."""
        return replace(self, **kw)

    def to_dict(self) -> dict[str, float]:
        """Plain dict with the unit-suffixed names (the plan file's ``envelope`` block)."""
        return {k: float(v) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Envelope:
        """Inverse of :meth:`to_dict`; unknown keys raise ``TypeError``."""
        return cls(**{k: float(v) for k, v in d.items()})

    # --- derived limits -------------------------------------------------------------------
    def turn_rate_max(self, v_mps: ArrayLike) -> FloatArray:
        """Largest |omega| (rad/s) admissible at airspeed ``v_mps`` (0 where V is out of band).

        The minimum of the bank limit g*tan(bank_max)/V, the radius limit V/r_min and the stall
        limit: V >= m*Vs*sqrt(n) <=> n <= (V/(m*Vs))^2 <=> |omega| <= g*sqrt(n_max^2-1)/V.
        """
        v = np.asarray(v_mps, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            bank = self.g_mps2 * math.tan(self.bank_max_rad) / v
            radius = v / self.r_min_m
            vs = self.stall_margin * self.v_stall_mps
            if vs > 0:
                n_max = (v / vs) ** 2
                stall = self.g_mps2 * np.sqrt(np.maximum(n_max * n_max - 1.0, 0.0)) / v
            else:
                stall = np.full_like(v, np.inf)
            w = np.minimum(np.minimum(bank, radius), stall)
        inside = (v >= self.v_min_mps) & (v <= self.v_max_mps)
        return np.where(inside, w, 0.0)

    def speed_min(self, omega_rps: ArrayLike) -> FloatArray:
        """Lowest admissible airspeed (m/s) while turning at ``omega_rps``.

        The larger of v_min, the stall condition V^2 >= (m Vs)^2 sqrt(1 + (V w/g)^2) solved for V,
        and the radius condition V >= r_min |w|. (The bank limit bounds V*|w| from above; it is
        an upper speed bound, see :meth:`turn_rate_max`.)
        """
        w = np.abs(np.asarray(omega_rps, dtype=float))
        vs = self.stall_margin * self.v_stall_mps
        # V^4 = vs^4 (1 + V^2 w^2/g^2): quadratic in x = V^2: x^2 - (vs^4 w^2/g^2) x - vs^4 = 0
        a = vs**4 * w * w / self.g_mps2**2
        v_stall = np.sqrt(0.5 * (a + np.sqrt(a * a + 4 * vs**4)))
        return np.maximum(np.maximum(self.v_min_mps, v_stall), self.r_min_m * w)

    @property
    def omega_max_rps(self) -> float:
        """The largest turn rate at any admissible airspeed (rad/s)."""
        v = np.linspace(self.v_min_mps, self.v_max_mps, 257)
        return float(np.max(self.turn_rate_max(v)))


@dataclass(frozen=True)
class Admissibility:
    """Per-sample admissibility of a (t, V, omega) series against one envelope.

    Every margin is signed: >= 0 inside the envelope, < 0 outside, in the unit named.
    Rates use the backward difference to the previous sample (0 for the first sample).

    Attributes:
        ok: bool per sample, all margins >= -tol.
        speed_low_mps: V - max(v_min, stall_margin*Vs*sqrt(n)).
        speed_high_mps: v_max - V.
        turn_rate_rps: min(g tan(bank_max)/V, V/r_min) - |omega| (stall is in speed_low_mps).
        curvature_per_m: 1/r_min - |omega|/V (turn radius, as curvature to stay finite).
        accel_mps2: accel_max - |dV/dt|.
        turn_accel_rps2: turn_accel_max - |d omega/dt|.
        margin: the smallest margin of each sample, each normalised by its limit (fraction).
    """

    ok: NDArray[np.bool_]
    speed_low_mps: FloatArray
    speed_high_mps: FloatArray
    turn_rate_rps: FloatArray
    curvature_per_m: FloatArray
    accel_mps2: FloatArray
    turn_accel_rps2: FloatArray
    margin: FloatArray

    #: names of the per-constraint margin arrays, in a stable order
    FIELDS = (
        "speed_low_mps",
        "speed_high_mps",
        "turn_rate_rps",
        "curvature_per_m",
        "accel_mps2",
        "turn_accel_rps2",
    )

    @property
    def all_ok(self) -> bool:
        """True when every sample is admissible."""
        return bool(np.all(self.ok))

    def worst(self) -> dict[str, tuple[float, int]]:
        """Per constraint: (smallest margin, sample index where it occurs)."""
        out: dict[str, tuple[float, int]] = {}
        for name in self.FIELDS:
            arr = getattr(self, name)
            i = int(np.argmin(arr)) if arr.size else 0
            out[name] = (float(arr[i]) if arr.size else math.inf, i)
        return out


#: Default tolerance on margins (absorbs float rounding, never physics).
TOL = 1e-9


def admissibility(
    env: Envelope,
    t_s: ArrayLike,
    airspeed_mps: ArrayLike,
    turn_rate_rps: ArrayLike,
    tol: float = TOL,
) -> Admissibility:
    """Check samples against ``env`` and return signed margins for each constraint.

    Args:
        env: the envelope.
        t_s: sample times, s, strictly increasing.
        airspeed_mps: true airspeed per sample, m/s.
        turn_rate_rps: heading rate per sample, rad/s (positive = right turn).
        tol: margins >= -tol count as admissible.
    """
    t = np.asarray(t_s, dtype=float)
    v = np.asarray(airspeed_mps, dtype=float)
    w = np.asarray(turn_rate_rps, dtype=float)
    if not (t.shape == v.shape == w.shape) or t.ndim != 1:
        raise ValueError("t_s, airspeed_mps and turn_rate_rps must be 1-D arrays of one length")
    g = env.g_mps2
    aw = np.abs(w)
    n = np.sqrt(1.0 + (v * aw / g) ** 2)
    v_floor = np.maximum(env.v_min_mps, env.stall_margin * env.v_stall_mps * np.sqrt(n))
    speed_low = v - v_floor
    speed_high = env.v_max_mps - v
    with np.errstate(divide="ignore", invalid="ignore"):
        w_lim = np.minimum(
            g * math.tan(env.bank_max_rad) / np.maximum(v, 1e-9), np.maximum(v, 0) / env.r_min_m
        )
    turn = w_lim - aw
    curv = 1.0 / env.r_min_m - aw / np.maximum(v, 1e-9)
    dt = np.diff(t)
    if np.any(dt <= 0):
        raise ValueError("t_s must be strictly increasing")
    # the first sample has no predecessor: its rate is 0, so its margin is the whole limit
    acc = np.full_like(v, env.accel_max_mps2)
    tacc = np.full_like(v, env.turn_accel_max_rps2)
    if v.size > 1:
        acc[1:] = env.accel_max_mps2 - np.abs(np.diff(v)) / dt
        tacc[1:] = env.turn_accel_max_rps2 - np.abs(np.diff(w)) / dt
    norm = np.minimum.reduce(
        [
            speed_low / env.v_min_mps,
            speed_high / env.v_max_mps,
            turn / max(env.omega_max_rps, 1e-12),
            curv * env.r_min_m,
            acc / env.accel_max_mps2,
            tacc / env.turn_accel_max_rps2,
        ]
    )
    ok = (
        (speed_low >= -tol)
        & (speed_high >= -tol)
        & (turn >= -tol)
        & (curv >= -tol)
        & (acc >= -tol)
        & (tacc >= -tol)
    )
    return Admissibility(ok, speed_low, speed_high, turn, curv, acc, tacc, norm)


@dataclass(frozen=True)
class Admissibility3D:
    """Per-sample admissibility of a 3-D (t, V, omega, climb rate) series against one envelope.

    Extends :class:`Admissibility` (``planar``: the level-flight check of the same samples)
    with the climb constraints and two stricter forms for climbing flight.  Margins are signed
    (>= 0 inside), in the unit named.

    Attributes:
        ok: bool per sample: ``planar.ok`` and every margin below >= -tol.
        planar: :func:`admissibility` of (t, V, omega).
        speed_low_mps: V - max(v_min, stall_margin*Vs*sqrt(n)), n the 3-D load factor
            ``sqrt((V_h omega/g)^2 + (cos gamma + V gamma'/g)^2)`` (turn and pull-up).
        curvature_per_m: 1/r_min - |omega|/V_h, the horizontal turn radius through the air
            with the horizontal airspeed ``V_h = V cos gamma``.
        climb_mps: climb_rate_max - |climb rate|.
        flight_path_rad: flight_path_angle_max - |gamma|, gamma = asin(climb rate / V).
        vertical_accel_mps2: vertical_accel_max - |d(climb rate)/dt| (backward difference).
    """

    ok: NDArray[np.bool_]
    planar: Admissibility
    speed_low_mps: FloatArray
    curvature_per_m: FloatArray
    climb_mps: FloatArray
    flight_path_rad: FloatArray
    vertical_accel_mps2: FloatArray

    #: names of the margin arrays added to the planar ones
    FIELDS = (
        "speed_low_mps",
        "curvature_per_m",
        "climb_mps",
        "flight_path_rad",
        "vertical_accel_mps2",
    )

    @property
    def all_ok(self) -> bool:
        """True when every sample is admissible."""
        return bool(np.all(self.ok))

    def worst(self) -> dict[str, tuple[float, int]]:
        """Per constraint (planar ones prefixed ``planar.``): (smallest margin, sample index)."""
        out = {f"planar.{k}": v for k, v in self.planar.worst().items()}
        for name in self.FIELDS:
            arr = getattr(self, name)
            i = int(np.argmin(arr)) if arr.size else 0
            out[name] = (float(arr[i]) if arr.size else math.inf, i)
        return out


def load_factor_3d(
    env: Envelope, v: FloatArray, w: FloatArray, climb: FloatArray, gamma_rate: FloatArray
) -> FloatArray:
    """Load factor of a climbing turn: sqrt((V_h omega/g)^2 + (cos gamma + V gamma'/g)^2).

    ``v`` airspeed (m/s), ``w`` heading rate (rad/s), ``climb`` climb rate (m/s),
    ``gamma_rate`` flight-path-angle rate (rad/s).  Level flight gives the level-turn factor.
    """
    g = env.g_mps2
    sg = np.clip(climb / np.maximum(v, 1e-9), -1.0, 1.0)
    cg = np.sqrt(1.0 - sg * sg)
    return np.sqrt((v * cg * w / g) ** 2 + (cg + v * gamma_rate / g) ** 2)


def admissibility_3d(
    env: Envelope,
    t_s: ArrayLike,
    airspeed_mps: ArrayLike,
    turn_rate_rps: ArrayLike,
    climb_rate_mps: ArrayLike,
    tol: float = TOL,
) -> Admissibility3D:
    """Check 3-D samples against ``env``: the planar check plus climb rate, flight-path angle,
    vertical acceleration, the stall floor at the 3-D load factor (turn and pull-up) and the
    turn radius with the horizontal airspeed.  With zero climb rate it accepts exactly what
    :func:`admissibility` accepts.

    Args:
        env: the envelope.
        t_s: sample times, s, strictly increasing.
        airspeed_mps: true airspeed per sample, m/s.
        turn_rate_rps: heading rate per sample, rad/s (positive = right turn).
        climb_rate_mps: air-relative climb rate per sample, m/s (positive up).
        tol: margins >= -tol count as admissible.
    """
    planar = admissibility(env, t_s, airspeed_mps, turn_rate_rps, tol)
    t = np.asarray(t_s, dtype=float)
    v = np.asarray(airspeed_mps, dtype=float)
    w = np.asarray(turn_rate_rps, dtype=float)
    c = np.asarray(climb_rate_mps, dtype=float)
    if c.shape != v.shape:
        raise ValueError("climb_rate_mps must have the length of airspeed_mps")
    vp = np.maximum(v, 1e-9)
    gam = np.arcsin(np.clip(c / vp, -1.0, 1.0))
    gdot = np.zeros_like(v)
    vacc = np.full_like(v, env.vertical_accel_max_mps2)
    if v.size > 1:
        dt = np.diff(t)
        gdot[1:] = np.diff(gam) / dt
        vacc[1:] = env.vertical_accel_max_mps2 - np.abs(np.diff(c)) / dt
    n = load_factor_3d(env, v, np.abs(w), c, gdot)
    floor = np.maximum(env.v_min_mps, env.stall_margin * env.v_stall_mps * np.sqrt(n))
    speed_low = v - floor
    vh = vp * np.cos(gam)
    curv = 1.0 / env.r_min_m - np.abs(w) / np.maximum(vh, 1e-9)
    climb = env.climb_rate_max_mps - np.abs(c)
    fpa = env.flight_path_angle_max_rad - np.abs(gam)
    ok = (
        planar.ok
        & (speed_low >= -tol)
        & (curv >= -tol)
        & (climb >= -tol)
        & (fpa >= -tol)
        & (vacc >= -tol)
    )
    return Admissibility3D(ok, planar, speed_low, curv, climb, fpa, vacc)

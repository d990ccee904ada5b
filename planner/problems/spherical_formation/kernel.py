"""The spherical formation's feasibility kernel: one envelope's limits as floats, the sample
check of an air-state sequence (speed, stall at the 3-D load factor, bank, radius, rates, climb)
and the band of phase rates every vehicle can fly on its orbit."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from planner.core.envelope import Envelope
from planner.problems.spherical_formation.setup import SphereSetup

FloatArray = NDArray[np.float64]


#: Relative shrink of every limit in the agents' checks.  0: the checks are deterministic (the
#: backup is re-verified from the same floats), and the margins they accept differ from those
#: of :func:`planner.core.envelope.admissibility` only by the rounding of equivalent formulas
#: (~1e-15 relative), far inside its 1e-9 tolerance; a vehicle may start at exactly v_min.
GUARD = 0.0


class Limits:
    """One envelope's limits, guarded (shrunk by :data:`GUARD`), as floats."""

    def __init__(self, env: Envelope, dt: float) -> None:
        g1 = 1.0 - GUARD
        self.env = env
        self.vmin = env.v_min_mps * (1.0 + GUARD)
        self.vmax = env.v_max_mps * g1
        self.svs4 = (env.stall_margin * env.v_stall_mps) ** 4 * (1.0 + GUARD)
        self.g = env.g_mps2
        self.gtan = env.g_mps2 * math.tan(env.bank_max_rad) * g1
        self.rmin = env.r_min_m * (1.0 + GUARD)
        self.dv = env.accel_max_mps2 * dt * g1
        self.dw = env.turn_accel_max_rps2 * dt * g1
        self.climb = env.climb_rate_max_mps * g1
        self.sfpa = math.sin(env.flight_path_angle_max_rad) * g1
        self.dc = env.vertical_accel_max_mps2 * dt * g1
        self.dt = dt
        self._vs = env.stall_margin * env.v_stall_mps

    def turn_rate_max(self, v: float) -> float:
        """Scalar :meth:`Envelope.turn_rate_max` (unguarded), rad/s."""
        env = self.env
        if not env.v_min_mps <= v <= env.v_max_mps:
            return 0.0
        w = min(self.g * math.tan(env.bank_max_rad) / v, v / env.r_min_m)
        if self._vs > 0:
            n_max = (v / self._vs) ** 2
            w = min(w, self.g * math.sqrt(max(n_max * n_max - 1.0, 0.0)) / v)
        return w

    def speed_min(self, w: float) -> float:
        """Scalar :meth:`Envelope.speed_min` (unguarded), m/s."""
        vs4 = self._vs**4
        a = vs4 * w * w / self.g**2
        v_stall = math.sqrt(0.5 * (a + math.sqrt(a * a + 4 * vs4)))
        return max(self.env.v_min_mps, v_stall, self.env.r_min_m * abs(w))


def seq_ok(lim: Limits, v: FloatArray, w: FloatArray, c: FloatArray) -> bool:
    """Samples 1.. of (v, w, c) admissible against their predecessors (only + - * / sqrt:
    the same numbers whatever the array length).  The stall floor uses the larger of the level
    load factor and an upper bound of the 3-D one (|gamma'| <= |d sin gamma| / (dt min cos))."""
    v1, w1, c1 = v[1:], w[1:], c[1:]
    s = c / v
    cg = np.sqrt(1.0 - s * s)
    cg1 = cg[1:]
    aw = np.abs(w1)
    vw = v1 * aw
    ig = 1.0 / lim.g
    gdot = np.abs(s[1:] - s[:-1]) / (lim.dt * np.minimum(cg1, cg[:-1]))
    vh = v1 * cg1
    n2 = np.maximum(1.0 + (vw * ig) ** 2, (vh * aw * ig) ** 2 + (cg1 + v1 * gdot * ig) ** 2)
    v2 = v1 * v1
    ac1 = np.abs(c1)
    ok = (v1 >= lim.vmin) & (v1 <= lim.vmax) & (v2 * v2 >= lim.svs4 * np.sqrt(n2))
    ok &= (vw <= lim.gtan) & (aw * lim.rmin <= vh) & (ac1 <= lim.climb) & (ac1 <= v1 * lim.sfpa)
    ok &= np.abs(v1 - v[:-1]) <= lim.dv
    ok &= np.abs(w1 - w[:-1]) <= lim.dw
    ok &= np.abs(c1 - c[:-1]) <= lim.dc
    return bool(ok.all())


def flyable_rate_band(setup: SphereSetup) -> tuple[float, float]:
    """[lo, hi] of |Omega| every vehicle can fly on its orbit: tangential ground speed
    R_i |Omega| with every wind up to the field's bound, inside the airspeed band (2 % inside
    v_max) at the orbit's air turn rate (2 % above its stall-with-load-factor speed), rad/s."""
    lo, hi = 0.0, math.inf
    o0 = abs(setup.leader_rate)
    g_band = 1.0 + setup.gains.rate_band
    for i, veh in enumerate(setup.vehicles):
        env = veh.envelope
        r = float(setup.orbit_radius[i])
        up = float(setup.orbit_up[i])
        wmax = setup.wind.bound(min(up, veh.initial.up_m), max(up, veh.initial.up_m))
        g_hi = r * o0 * g_band
        # air turn rate on a ground circle: at most (Vg^2 / R + |dw/dt|) / (Vg - W)
        a_lo = max(r * o0 * (2.0 - g_band) - wmax, 1e-3)
        w_need = (g_hi * g_hi / r + setup.wind.max_rate()) / a_lo
        v_lo = float(env.speed_min(w_need)) * 1.02
        v_hi = 0.98 * env.v_max_mps
        lo = max(lo, (v_lo + wmax) / r)
        hi = min(hi, (v_hi - wmax) / r)
    return lo, hi


def rate_band(setup: SphereSetup) -> tuple[float, float]:
    """[lo, hi] of the reference phase rates (signed like Omega_0): the flyable band
    (:func:`flyable_rate_band`) intersected with Omega_0 (1 -+ rate_band)."""
    o0 = abs(setup.leader_rate)
    f_lo, f_hi = flyable_rate_band(setup)
    lo = max(f_lo, o0 * (1.0 - setup.gains.rate_band))
    hi = min(f_hi, o0 * (1.0 + setup.gains.rate_band))
    sign = 1.0 if setup.leader_rate >= 0 else -1.0
    return (lo * sign, hi * sign) if sign > 0 else (hi * sign, lo * sign)

"""The corridor's bounds as functions of the path parameter: the geometry check (every ``s``,
Lipschitz margins) and each member's admissible path-speed interval per grid cell."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from planner.problems.constraint_corridor.paths import CorridorError, FlyablePath, SyncMap
from planner.problems.constraint_corridor.setup import CorridorSetup

FloatArray = NDArray[np.float64]

#: Relative shrink of every envelope limit in the speed intervals (float rounding, never physics).
GUARD = 1e-6


def interp_knots(s: FloatArray, ks: FloatArray, vals: FloatArray) -> FloatArray:
    """A piecewise-linear bound through knots ``(ks, vals)`` (m), constant outside, at path
    parameters ``s`` (m)."""
    return np.interp(s, ks, vals)


def member_geometry(
    paths: Sequence[FlyablePath], sync: SyncMap, s: FloatArray
) -> dict[str, FloatArray]:
    """Positions, headings, speed ratios and turn ratios of all members at ``s``: (N, M)."""
    u, g, gp = sync.evaluate(s)
    out = {k: np.empty_like(u) for k in ("n", "e", "phi", "kap", "dkap")}
    for i, p in enumerate(paths):
        out["n"][i], out["e"][i], out["phi"][i], out["kap"][i], out["dkap"][i] = p.evaluate(u[i])
    out.update(u=u, g=g, gp=gp)
    out["h"] = out["kap"] * g
    out["hp"] = out["dkap"] * g * g + out["kap"] * gp
    return out


def where(su: CorridorSetup, i: int, s: float) -> str:
    """Where vehicle ``i`` is at path parameter ``s`` (m), for messages: 'at s = 1234 m' plus its
    turn (angle, waypoint, radius) when ``s`` falls in one."""
    u = float(su.sync.evaluate(np.array([s]))[0][i, 0])
    for c in su.paths[i].corners:
        if c.u_in - 1.0 <= u <= c.u_out + 1.0:
            return (
                f"at s = {s:.0f} m (its turn of {math.degrees(abs(c.turn_rad)):.0f} deg at "
                f"waypoint {c.vertex}, radius {c.radius_m:.0f} m)"
            )
    return f"at s = {s:.0f} m"


def check_geometry(su: CorridorSetup) -> dict[str, FloatArray]:
    """Verify every geometric bound for every s (grid + Lipschitz margins); return the grid
    geometry.  Raises :class:`CorridorError` naming the first broken bound."""
    s = su.grid
    geo = member_geometry(su.paths, su.sync, s)
    ds = float(np.max(np.diff(s)))
    gmax = np.max(geo["g"], axis=1)  # (N,)
    # turn radius (geometric: V_i / |omega_i| = 1 / |kappa_i|)
    for i, env in enumerate(su.envelopes):
        kmax = float(np.max(np.abs(geo["kap"][i])))
        if kmax * env.r_min_m > 1.0 + 1e-9:
            k = int(np.argmax(np.abs(geo["kap"][i])))
            raise CorridorError(
                f"vehicle {su.ids[i]!r}: {where(su, i, float(s[k]))} its turn radius "
                f"{1 / kmax:.0f} m is below its r_min {env.r_min_m:g} m"
            )
    for i, p in enumerate(su.paths):
        omega = interp_knots(s, *su.corridor_by_vehicle[i])
        d = p.distance_to_polyline(geo["n"][i], geo["e"][i])
        slack = omega - d - gmax[i] * ds
        k = int(np.argmin(slack))
        if slack[k] < 0:
            raise CorridorError(
                f"vehicle {su.ids[i]!r}: {where(su, i, float(s[k]))} the flyable path is "
                f"{d[k]:.1f} m from its path, the corridor allows {omega[k]:.1f} m (r_min "
                f"{su.envelopes[i].r_min_m:g} m, turn-acceleration ramps)"
            )
    for sp in su.spacing:
        i, j = sp.i, sp.j
        d = np.hypot(geo["n"][i] - geo["n"][j], geo["e"][i] - geo["e"][j])
        lip = (gmax[i] + gmax[j]) * ds
        lo = interp_knots(s, sp.s_m, sp.min_m)
        hi = interp_knots(s, sp.s_m, sp.max_m)
        for slack, word in ((d - lip - lo, "below"), (hi - d - lip, "above")):
            k = int(np.argmin(slack))
            if slack[k] < 0:
                raise CorridorError(
                    f"vehicles {su.ids[i]!r} and {su.ids[j]!r}: {where(su, i, float(s[k]))} "
                    f"their distance {d[k]:.1f} m is {word} the band [{lo[k]:.1f}, {hi[k]:.1f}] m"
                )
    return geo


def speed_intervals(
    su: CorridorSetup, geo: dict[str, FloatArray], a_lim: float
) -> tuple[FloatArray, FloatArray]:
    """Per member and grid cell, the path speeds V (m/s) admissible for every |A| <= a_lim:
    (lo, hi), each (N, M-1).  Empty cells have lo > hi."""
    s = su.grid
    ds = np.diff(s)[None, :]

    def cmax(x: FloatArray) -> FloatArray:
        return np.maximum(x[:, :-1], x[:, 1:])

    def cmin(x: FloatArray) -> FloatArray:
        return np.minimum(x[:, :-1], x[:, 1:])

    # Within a cell the derivatives move by at most (Lipschitz constant) * ds: g'' is bounded
    # by the blends (|sigma''| <= 10/sqrt(3) over (2 w)^2 per blend), and since kappa is linear
    # on each piece, d(h')/ds = 3 kappa' g g' + kappa g'' (jumps of kappa' sit at cell ends
    # or are covered by the max over both ends).
    sync = su.sync
    dr = np.abs(np.diff(sync.ratios, axis=1))  # (N, W-2)
    w = sync.half_windows
    g2 = (dr * (10.0 / math.sqrt(3.0)) / np.maximum(2.0 * w, 1e-300) ** 2).sum(axis=1)
    lip_gp = g2[:, None]
    lip_hp = (
        3.0
        * np.max(np.abs(geo["dkap"]), axis=1)
        * np.max(geo["g"], axis=1)
        * np.max(np.abs(geo["gp"]), axis=1)
        + np.max(np.abs(geo["kap"]), axis=1) * g2
    )[:, None]
    gp_abs = cmax(np.abs(geo["gp"])) * 1.001 + lip_gp * ds + 1e-12
    hp_abs = cmax(np.abs(geo["hp"])) * 1.001 + lip_hp * ds + 1e-12
    # g and |h| vary by at most |g'| ds and |h'| ds within a cell
    g_lo = cmin(geo["g"]) - gp_abs * ds
    g_hi = cmax(geo["g"]) + gp_abs * ds
    h_hi = cmax(np.abs(geo["h"])) + hp_abs * ds
    g1 = 1.0 - GUARD
    n = len(su.envelopes)
    lo = np.empty((n, s.size - 1))
    hi = np.empty((n, s.size - 1))
    for i, env in enumerate(su.envelopes):
        gl, gh, hh = g_lo[i], g_hi[i], h_hi[i]
        vlo = env.v_min_mps * (1 + GUARD) / gl
        vs = env.stall_margin * env.v_stall_mps * (1 + GUARD)
        coef = gl**4 - vs**4 * gh**2 * hh**2 / env.g_mps2**2
        with np.errstate(divide="ignore", invalid="ignore"):
            v_stall = np.where(coef > 0, vs / np.maximum(coef, 1e-300) ** 0.25, np.inf)
            vhi = env.v_max_mps * g1 / gh
            bank = np.sqrt(
                env.g_mps2 * math.tan(env.bank_max_rad) * g1 / np.maximum(gh * hh, 1e-300)
            )
            acc_room = env.accel_max_mps2 * g1 - a_lim * gh
            acc = np.where(acc_room > 0, np.sqrt(np.maximum(acc_room, 0) / gp_abs[i]), 0.0)
            tac_room = env.turn_accel_max_rps2 * g1 - a_lim * hh
            tac = np.where(tac_room > 0, np.sqrt(np.maximum(tac_room, 0) / hp_abs[i]), 0.0)
        lo[i] = np.maximum(vlo, v_stall)
        hi[i] = np.minimum.reduce([vhi, bank, acc, tac])
    return lo, hi

"""The radar-deception UAV's feasibility check on its line of sight (pure, vectorised).

A UAV is constructed on the segment from its radar to the phantom, ``p = R + lam (P - R)``;
:func:`uav_eval` checks, for N UAVs x K phantom candidates x O local options at once, every
sample of the next step and of the backup tail against each UAV's envelope (speed band with
stall at the load factor, bank, radius, rate limits, climb rate, ``0 < lam < 1``).  The same
function serves one agent (N = 1) and the centralised engine (all agents): the numbers are
identical.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.core.envelope import Envelope
from planner.problems.radar_deception.phantom import PhantomRollout, PhantomState

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: lam is kept in [LAM_MIN, LAM_MAX] (strictly between radar and phantom).
LAM_MIN = 1e-3
LAM_MAX = 1.0 - 1e-3


@dataclass
class EnvArrays:
    """Envelope limits of several UAVs as (N,) arrays (for the vectorised check)."""

    v_min: FloatArray
    v_max: FloatArray
    vs_m: FloatArray  # stall_margin * v_stall
    g: FloatArray
    gtan: FloatArray
    r_min: FloatArray
    acc: FloatArray
    tacc: FloatArray
    climb: FloatArray

    @classmethod
    def of(cls, envs: Sequence[Envelope]) -> EnvArrays:
        """The limits of ``envs``, in their order."""

        def a(f: Any) -> FloatArray:
            return np.array([f(e) for e in envs], dtype=float)

        return cls(
            a(lambda e: e.v_min_mps),
            a(lambda e: e.v_max_mps),
            a(lambda e: e.stall_margin * e.v_stall_mps),
            a(lambda e: e.g_mps2),
            a(lambda e: e.g_mps2 * math.tan(e.bank_max_rad)),
            a(lambda e: e.r_min_m),
            a(lambda e: e.accel_max_mps2),
            a(lambda e: e.turn_accel_max_rps2),
            a(lambda e: e.climb_rate_max_mps),
        )


def uav_eval(
    dt: float,
    radar: FloatArray,
    env: EnvArrays,
    lam0: FloatArray,
    v_last: FloatArray,
    w_last: FloatArray,
    seq: NDArray[np.int64],
    valid: BoolArray,
    q1: FloatArray,
    jerk: FloatArray,
    ph: PhantomRollout,
    up: float,
    wind: tuple[float, float] = (0.0, 0.0),
) -> tuple[BoolArray, FloatArray, tuple[FloatArray, ...]]:
    """Check N UAVs x K candidates x O options over samples 1..H (vectorised).

    ``seq`` (N, O, H+1, 3) holds the integer local state (n1, n2, j) at samples 0..H (sample 0:
    the current state with j = the option); ``valid`` (N, O) marks options whose backup exists.
    ``wind`` (north, east), m/s: airspeed, heading and turn rate are those of the air-relative
    velocity (ground velocity minus wind; the wind is constant, so the acceleration is the
    same).  Returns ok (N, K, O), lam after one step (N, O) and the next sample's (v, w, vn, ve)
    (air-relative), each (N, K, O).
    """
    h = seq.shape[2] - 1
    q1_ = q1[:, None, None]
    l1 = seq[..., 0] * q1_  # lam' (N, O, H+1)
    l2 = seq[..., 1] * (q1_ * (2.0 / dt))  # lam'' = n2 * J dt
    l3 = seq[..., 2] * jerk[:, None, None]
    inc = l1[..., :-1] * dt + l2[..., :-1] * (0.5 * dt * dt) + l3[..., :-1] * (dt**3 / 6.0)
    lam = np.empty_like(l1)
    lam[..., 0] = lam0[:, None]
    lam[..., 1:] = inc
    lam = np.cumsum(lam, axis=2)
    ld = l1[..., 1:]  # (N, O, H) at samples 1..H
    lm = lam[..., 1:]
    ldd = l2[..., 1:]
    sl = np.s_[:, 1 : h + 1]
    d_n, d_e, dd_n, dd_e = ph.derivatives()
    pn, pe = d_n[sl], d_e[sl]  # P' (K, H)
    qn, qe = dd_n[sl], dd_e[sl]  # P'' (K, H)
    dn = ph.north[sl][None, :, :] - radar[:, 0, None, None]  # D (N, K, H)
    de = ph.east[sl][None, :, :] - radar[:, 1, None, None]
    du = up - radar[:, 2]  # (N,)
    # v = lam' D + lam P' - wind and a = lam'' D + 2 lam' P' + lam P'' (horizontal parts), in
    # separable form: (N, O, H) coefficients times (N, K, H) / (K, H) geometry, so only a few
    # operations run on the full (N, K, O, H) arrays.  x ^ y := x_N y_E - x_E y_N.
    #   |v|^2   = lam'^2 |D|^2 + 2 lam' lam D.P' + lam^2 |P'|^2 - 2 lam' D.w - 2 lam P'.w + |w|^2
    #   v ^ a   = (2 lam'^2 - lam lam'') D^P' + lam' lam D^P'' + lam^2 P'^P''
    #             - lam'' w^D - 2 lam' w^P' - lam w^P''
    c_dd = (ld * ld)[:, None]
    c_dp = (2.0 * ld * lm)[:, None]
    c_pp = (lm * lm)[:, None]
    vh2 = c_dd * (dn * dn + de * de)[:, :, None] + c_dp * (dn * pn + de * pe)[:, :, None]
    vh2 += c_pp * (pn * pn + pe * pe)[None, :, None]
    cross = ((2.0 * ld * ld - lm * ldd)[:, None]) * (dn * pe - de * pn)[:, :, None]
    cross += (0.5 * c_dp) * (dn * qe - de * qn)[:, :, None]
    cross += c_pp * (pn * qe - pe * qn)[None, :, None]
    wn, we = wind
    if wn != 0.0 or we != 0.0:
        vh2 -= (2.0 * ld)[:, None] * (dn * wn + de * we)[:, :, None]
        vh2 -= (2.0 * lm)[:, None] * (pn * wn + pe * we)[None, :, None]
        vh2 += wn * wn + we * we
        cross -= ldd[:, None] * (wn * de - we * dn)[:, :, None]
        cross -= (2.0 * ld)[:, None] * (wn * pe - we * pn)[None, :, None]
        cross -= lm[:, None] * (wn * qe - we * qn)[None, :, None]
    vu = ld * du[:, None, None]  # climb rate (N, O, H)
    v2 = vh2 + (vu * vu)[:, None]
    e = env

    def col(x: FloatArray) -> FloatArray:
        return x[:, None, None, None]

    with np.errstate(divide="ignore", invalid="ignore"):
        v = np.sqrt(v2)
        w = cross / vh2
        vaw = v * np.abs(w)
        vs4 = col(e.vs_m**4)
        dv = np.empty_like(v)
        dv[..., 0] = v[..., 0] - v_last[:, None, None]
        dv[..., 1:] = v[..., 1:] - v[..., :-1]
        dw = np.empty_like(w)
        dw[..., 0] = w[..., 0] - w_last[:, None, None]
        dw[..., 1:] = w[..., 1:] - w[..., :-1]
        good = (
            (v >= col(e.v_min))
            & (v <= col(e.v_max))
            # stall with load factor: V >= m Vs sqrt(n), n = sqrt(1 + (V w / g)^2), squared twice
            & (v2 * v2 >= vs4 + vs4 * (vaw * vaw) / col(e.g * e.g))
            & (vaw <= col(e.gtan))
            # radius with the horizontal speed: |w| r_min <= V_h
            & ((w * w) * col(e.r_min * e.r_min) <= vh2)
            & (np.abs(dv) <= col(e.acc) * dt)
            & (np.abs(dw) <= col(e.tacc) * dt)
        )
    ok = np.all(good, axis=3)
    # local-only conditions (N, O): climb rate, 0 < lam < 1, steady at the horizon's end
    loc = (
        valid
        # climb rate lam' D_up.  Inside a step lam' = q1 (n1 + 2 n2 s + j s^2), s in [0, 1],
        # whose vertex s = -n2 j is an integer: lam' is monotone over the step, so its samples
        # bound it exactly (sample 0 was checked the step before, or is 0 at the start).  No
        # extra margin: one quantum q1 |D_up| may exceed the limit, and the steady state
        # lam' = 0 (climb 0) must stay admissible for the backup (recursive feasibility).
        & np.all(
            np.abs(l1[..., 1:]) * np.abs(du)[:, None, None] <= e.climb[:, None, None],
            axis=2,
        )
        & np.all((lam[..., 1:] >= LAM_MIN) & (lam[..., 1:] <= LAM_MAX), axis=2)
        & np.all(seq[:, :, h, :] == 0, axis=2)
    )
    steady = (ph.u[:, h] == 0.0) & (ph.u[:, h - 1] == 0.0) & (ph.acc[:, h] == 0.0)  # (K,)
    ok &= loc[:, None, :] & steady[None, :, None]
    s0 = np.s_[..., 0]
    # the next sample's air-relative horizontal velocity (for the recorded heading)
    vn1 = ld[:, None, :, 0] * dn[:, :, None, 0] + lm[:, None, :, 0] * pn[None, :, None, 0] - wn
    ve1 = ld[:, None, :, 0] * de[:, :, None, 0] + lm[:, None, :, 0] * pe[None, :, None, 0] - we
    return ok, lam[..., 1], (v[s0], w[s0], vn1, ve1)


def start_air_velocity(
    lam: float, x: PhantomState, wind: tuple[float, float]
) -> tuple[float, float]:
    """Air-relative (north, east) velocity of a UAV at lam flying parallel (lam' = 0), m/s."""
    return (
        lam * x.airspeed_mps * math.cos(x.heading_rad) - wind[0],
        lam * x.airspeed_mps * math.sin(x.heading_rad) - wind[1],
    )


def lam_for_airspeed(v_air: float, x: PhantomState, wind: tuple[float, float]) -> float:
    """The lam at which parallel flight (ground velocity lam P') has airspeed ``v_air``."""
    v = x.airspeed_mps
    tw = wind[0] * math.cos(x.heading_rad) + wind[1] * math.sin(x.heading_rad)
    ww = wind[0] ** 2 + wind[1] ** 2
    disc = tw * tw - ww + v_air * v_air
    return (tw + math.sqrt(disc)) / v if disc > 0 else v_air / v


def pad_sequences(seq: NDArray[np.int64], h: int) -> NDArray[np.int64]:
    """Pad local sequences ``seq`` (N, O, L, 3) with steady zeros to ``h`` + 1 samples."""
    if seq.shape[2] >= h + 1:
        return seq
    out = np.zeros((*seq.shape[:2], h + 1, 3), dtype=np.int64)
    out[:, :, : seq.shape[2]] = seq
    return out

"""Contracts of the circular formation: an agent's committed future, its envelope checks and
the separation test between two contracts (the protocol's building blocks).

:class:`Medium` turns frame motion into air quantities (the vehicle's effective wind),
:class:`Limits` checks samples against an envelope as ``skyform verify`` does, and
:class:`Contract` holds the finite samples then the terminal circle (chunk-cached, bit-exact for
every reader); :func:`separated` proves two contracts keep ``d_sep`` forever.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.core.envelope import Envelope
from planner.core.frames import wrap_pi
from planner.problems.circular_formation.orbit import FrameCircle, circle_clearance

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

#: Relative shrink of every limit in the agents' checks (float rounding, never physics).
GUARD = 1e-7
#: Margin (fraction) of the analytic forever-checks of holding circles and orbits.
FOREVER_GUARD = 0.02
#: Terminal samples are evaluated in aligned chunks of this many samples (cached, bit-exact).
CHUNK = 512


class Medium:
    """A vehicle's effective wind ``w_eff = w - c'`` and its rate on the sample grid."""

    def __init__(self, weff: ComplexArray, weffd: ComplexArray) -> None:
        self.weff = weff
        self.weffd = weffd

    def air(
        self, idx: NDArray[np.int64], zd: ComplexArray, zdd: ComplexArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(airspeed, heading, turn rate) of frame velocity/acceleration at sample ``idx``."""
        va = zd - self.weff[idx]
        aa = zdd - self.weffd[idx]
        vr, vi = va.real, va.imag
        v2 = vr * vr + vi * vi
        w = (vr * aa.imag - vi * aa.real) / np.maximum(v2, 1e-300)
        return np.sqrt(v2), np.arctan2(vi, vr), w


class Limits:
    """One vehicle's envelope limits, shrunk by :data:`GUARD`, for the sample checks."""

    def __init__(self, env: Envelope, dt: float) -> None:
        g1 = 1.0 - GUARD
        self.vmin = env.v_min_mps * (1 + GUARD)
        self.vmax = env.v_max_mps * g1
        self.sm4 = (env.stall_margin * env.v_stall_mps) ** 4 * (1 + GUARD)
        self.ig2 = 1.0 / env.g_mps2**2
        self.gtan = env.g_mps2 * math.tan(env.bank_max_rad) * g1
        self.rmin = env.r_min_m * (1 + GUARD)
        self.dv = env.accel_max_mps2 * dt * g1
        self.dw = env.turn_accel_max_rps2 * dt * g1
        self.head = env.turn_accel_max_rps2 * dt * dt / 4.0 * (1.0 - 1e-6)
        self.dt = dt

    def ok(
        self,
        v: FloatArray,
        psi: FloatArray,
        w: FloatArray,
        prev: tuple[float, float, float],
        rates: bool = True,
    ) -> bool:
        """All samples admissible (``prev``: the (V, heading, omega) sample before them)."""
        aw = np.abs(w)
        p = v * aw
        good = bool(np.all(v >= self.vmin) and np.all(v <= self.vmax))
        good = good and bool(np.all(p <= self.gtan)) and bool(np.all(aw * self.rmin <= v))
        if not good:
            return False
        v2 = v * v
        if not np.all(v2 * v2 >= self.sm4 * (1.0 + p * p * self.ig2)):
            return False
        if not rates:
            return True
        vv = np.concatenate([[prev[0]], v])
        ww = np.concatenate([[prev[2]], w])
        hh = np.concatenate([[prev[1]], psi])
        if np.any(np.abs(np.diff(vv)) > self.dv) or np.any(np.abs(np.diff(ww)) > self.dw):
            return False
        dh = wrap_pi(np.diff(hh))
        return bool(np.all(np.abs(dh - 0.5 * self.dt * (ww[1:] + ww[:-1])) <= self.head))


# --------------------------------------------------------------------------------------------
# contracts: a finite part (arrays) then a terminal circle (closed form, chunk-cached)
# --------------------------------------------------------------------------------------------
class Contract:
    """An agent's committed future: samples ``k0 .. k_term-1`` given, the terminal circle after.

    Every consumer (the owner recording its samples, other agents checking separation) reads
    the same cached arrays, so what was checked is exactly what is flown.

    Attributes:
        k0: first sample index of the finite part.
        k_term: first sample index on the terminal circle.
        term: the terminal circle (frame).
        kind: ``hold`` or ``slot``.
        info: how the contract was made (for the plan's extras).
    """

    def __init__(
        self,
        k0: int,
        z: ComplexArray,
        zd: ComplexArray,
        zdd: ComplexArray,
        term: FrameCircle,
        kind: str,
        medium: Medium,
        dt: float,
        info: dict[str, Any],
    ) -> None:
        self.k0 = k0
        self.k_term = k0 + z.size
        self.term = term
        self.kind = kind
        self.info = info
        self.dt = dt
        self.medium = medium
        idx = np.arange(k0, self.k_term)
        self.z = z
        self.v, self.psi, self.w = medium.air(idx, zd, zdd)
        self._chunks: dict[int, tuple[ComplexArray, FloatArray, FloatArray, FloatArray]] = {}

    def _chunk(self, c: int) -> tuple[ComplexArray, FloatArray, FloatArray, FloatArray]:
        got = self._chunks.get(c)
        if got is None:
            idx = np.arange(c * CHUNK, (c + 1) * CHUNK)
            z, zd, zdd = self.term.motion(idx * self.dt)
            v, psi, w = self.medium.air(idx, zd, zdd)
            got = (z, v, psi, w)
            self._chunks[c] = got
            if len(self._chunks) > 8:  # keep the cache small: old chunks are never read again
                del self._chunks[min(self._chunks)]
        return got

    def block(self, ka: int, kb: int) -> tuple[ComplexArray, FloatArray, FloatArray, FloatArray]:
        """(z, V, heading, omega) for samples ``ka .. kb-1`` (``ka >= k0``)."""
        if ka < self.k0:
            raise ValueError(f"sample {ka} precedes the contract (starts at {self.k0})")
        parts: list[tuple[ComplexArray, FloatArray, FloatArray, FloatArray]] = []
        if ka < self.k_term:
            a, b = ka - self.k0, min(kb, self.k_term) - self.k0
            parts.append((self.z[a:b], self.v[a:b], self.psi[a:b], self.w[a:b]))
        k = max(ka, self.k_term)
        while k < kb:
            c = k // CHUNK
            hi = min(kb, (c + 1) * CHUNK)
            ch = self._chunk(c)
            a, b = k - c * CHUNK, hi - c * CHUNK
            parts.append((ch[0][a:b], ch[1][a:b], ch[2][a:b], ch[3][a:b]))
            k = hi
        if len(parts) == 1:
            return parts[0]
        return (
            np.concatenate([p[0] for p in parts]),
            np.concatenate([p[1] for p in parts]),
            np.concatenate([p[2] for p in parts]),
            np.concatenate([p[3] for p in parts]),
        )

    def positions(self, ka: int, kb: int) -> ComplexArray:
        """Frame positions of samples ``ka .. kb-1``."""
        return self.block(ka, kb)[0]

    def positions_at(self, idx: NDArray[np.int64]) -> ComplexArray:
        """Frame positions at arbitrary sample indices (all >= k0)."""
        out = np.empty(idx.size, dtype=complex)
        fin = idx < self.k_term
        out[fin] = self.z[idx[fin] - self.k0]
        if not fin.all():
            out[~fin] = self.term.motion(idx[~fin] * self.dt)[0]
        return out


def separated(a: Contract, b: Contract, k_from: int, thr: float, d_sep: float) -> bool:
    """True when contracts ``a`` and ``b`` keep ``d_sep`` from sample ``k_from`` on, forever."""
    k_end = max(a.k_term, b.k_term) + 1
    if k_end > k_from:
        d = np.abs(a.positions(k_from, k_end) - b.positions(k_from, k_end))
        if float(np.min(d)) < thr:
            return False
    return circle_clearance(a.term, b.term) >= d_sep * (1 + 1e-9) + 1e-6

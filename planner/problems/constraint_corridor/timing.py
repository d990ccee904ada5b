"""The path-parameter timing law's kernel: the shared state, the backup law and the members'
acceptance test (speed windows, the backup tail rolled out bit for bit)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class TimingState:
    """The shared virtual state: the path parameter and its rate.

    Attributes:
        t: time, s.
        s: shared path parameter, m.
        v: path speed ds/dt, m/s.
        a: path acceleration over the step that ended here, m/s^2.
    """

    t: float
    s: float
    v: float
    a: float = 0.0


#: Hysteresis of the backup law's switching and tolerance of the members' checks, m/s (the
#: speed intervals are already shrunk by GUARD, far more than this).
SWITCH_EPS = 1e-9
CHECK_TOL = 2e-9


class TimingKernel:
    """The speed tables and the acceptance test, shared by the agents and the vectorised path.

    Per member ``i`` and grid cell ``k``: ``cell_lo/hi`` (the speeds admissible on that cell),
    ``win_lo/hi`` (on every cell one step can reach from cell ``k``, plus one on each side),
    ``lo/hi_suf`` (on every cell from ``k`` to the end: holding the speed is safe forever).
    The team's suffix band ``team_lo/hi`` drives the backup law.
    """

    def __init__(
        self,
        grid: FloatArray,
        cell_lo: FloatArray,
        cell_hi: FloatArray,
        dt: float,
        a_lim: float,
    ) -> None:
        self.grid = grid
        self.dt = dt
        self.a_lim = a_lim
        self.lo_suf = np.maximum.accumulate(cell_lo[:, ::-1], axis=1)[:, ::-1]
        self.hi_suf = np.minimum.accumulate(cell_hi[:, ::-1], axis=1)[:, ::-1]
        self.team_lo = self.lo_suf.max(axis=0)
        self.team_hi = self.hi_suf.min(axis=0)
        # the fastest path speed any admissible state has (each member's v_max bounds its cells)
        v_top = float(np.max(np.min(cell_hi, axis=0)))
        n_cells = cell_lo.shape[1]
        reach = math.ceil((v_top * dt + a_lim * dt * dt) / float(np.min(np.diff(grid)))) + 1
        pad = reach + 1
        lo_p = np.pad(cell_lo, ((0, 0), (1, pad)), mode="edge")
        hi_p = np.pad(cell_hi, ((0, 0), (1, pad)), mode="edge")
        win = reach + 2  # cells k-1 .. k+reach
        sw = np.lib.stride_tricks.sliding_window_view
        self.win_lo = sw(lo_p, win, axis=1)[:, :n_cells].max(axis=2)
        self.win_hi = sw(hi_p, win, axis=1)[:, :n_cells].min(axis=2)
        band = float(np.max(self.team_hi) - np.min(self.team_lo)) if n_cells else 0.0
        self.j_max = max(2, math.ceil(max(band, 0.0) / (a_lim * dt)) + 2)
        self.n_cells = n_cells
        # the step and its backup tails are a pure function of the shared state and the
        # candidates: every agent would compute the same arrays, so one step's are kept
        self._memo: tuple[tuple[float, float, bytes], dict[str, Any]] | None = None

    def cells(self, s: FloatArray) -> NDArray[np.intp]:
        """Grid cells containing ``s`` (the last cell beyond the grid)."""
        k = np.searchsorted(self.grid, s, side="right") - 1
        return np.clip(k, 0, self.n_cells - 1)

    def backup_a(self, s: float, v: float) -> float:
        """The backup law (a state feedback, the same for every agent): brake at A_lim while the
        path speed is above what the team may hold from here on, accelerate while below, else
        hold the speed."""
        k = int(self.cells(np.array([s]))[0])
        if v > self.team_hi[k] + SWITCH_EPS:
            return -self.a_lim
        if v < self.team_lo[k] - SWITCH_EPS:
            return self.a_lim
        return 0.0

    def tails(self, s1: FloatArray, v1: FloatArray) -> dict[str, Any]:
        """The backup from each state (s1[k], v1[k]) until it holds: (K, J) speeds and cells
        (the same additions in the same order as :meth:`CorridorProblem.advance`, so the run
        reproduces them bit for bit), the index where it holds, and whether it ever does."""
        dt = self.dt
        k1 = self.cells(s1)
        d = np.where(
            v1 > self.team_hi[k1] + SWITCH_EPS,
            -1.0,
            np.where(v1 < self.team_lo[k1] - SWITCH_EPS, 1.0, 0.0),
        )
        if not np.any(d):
            return {
                "v": v1[:, None],
                "k": k1[:, None],
                "hold": np.zeros(v1.size, int),
                "valid": np.ones(v1.size, bool),
            }
        jn = self.j_max
        acc = d * self.a_lim
        inc_v = np.broadcast_to((acc * dt)[:, None], (v1.size, jn))
        v = np.cumsum(np.concatenate([v1[:, None], inc_v], axis=1), axis=1)
        inc_s = v[:, :-1] * dt + (0.5 * acc * dt * dt)[:, None]
        s = np.cumsum(np.concatenate([s1[:, None], inc_s], axis=1), axis=1)
        k = self.cells(s)
        hi_t, lo_t = self.team_hi[k], self.team_lo[k]
        cont = np.where(
            (d < 0)[:, None],
            v > hi_t + SWITCH_EPS,
            np.where((d > 0)[:, None], v < lo_t - SWITCH_EPS, False),
        )
        stop = ~cont
        hold = np.argmax(stop, axis=1)
        rows = np.arange(v1.size)
        vh = v[rows, hold]
        valid = stop.any(axis=1)
        valid &= (vh >= lo_t[rows, hold] - SWITCH_EPS) & (vh <= hi_t[rows, hold] + SWITCH_EPS)
        return {"v": v, "k": k, "hold": hold, "valid": valid}

    def _shared(self, st: TimingState, cands: FloatArray) -> dict[str, Any]:
        """The next states under each candidate and their backup tails (memoised per step)."""
        key = (st.s, st.v, cands.tobytes())
        if self._memo is not None and self._memo[0] == key:
            return self._memo[1]
        dt = self.dt
        a = cands[:, 0]
        v1 = st.v + a * dt
        s1 = st.s + (st.v * dt + 0.5 * a * dt * dt)
        out = {
            "a": a,
            "v1": v1,
            "k0": int(self.cells(np.array([st.s]))[0]),
            "tails": self.tails(s1, v1),
        }
        self._memo = (key, out)
        return out

    def accept(self, rows: slice, st: TimingState, cands: FloatArray) -> NDArray[np.bool_]:
        """Acceptance masks (n, K) of the members in ``rows``: |A| <= A_lim, the step's speeds
        inside the member's window, and the backup from the next state admissible for it
        until it holds a speed that is admissible from there on forever."""
        sh = self._shared(st, cands)
        a, v1, k0, tl = sh["a"], sh["v1"], sh["k0"], sh["tails"]
        wl = self.win_lo[rows, k0][:, None] - CHECK_TOL
        wh = self.win_hi[rows, k0][:, None] + CHECK_TOL
        ok = (np.abs(a) <= self.a_lim * (1 + 1e-12))[None, :]
        ok = ok & (st.v >= wl) & (st.v <= wh) & (v1[None, :] >= wl) & (v1[None, :] <= wh)
        v, k, hold = tl["v"], tl["k"], tl["hold"]
        ok &= tl["valid"][None, :]
        jn = int(np.max(hold)) if hold.size else 0
        if jn > 0:  # braking or accelerating steps before the hold: inside the windows
            kk = k[:, :jn]
            lo = self.win_lo[rows][:, kk] - CHECK_TOL  # (n, K, jn)
            hi = self.win_hi[rows][:, kk] + CHECK_TOL
            va, vb = v[None, :, :jn], v[None, :, 1 : jn + 1]
            step_ok = (va >= lo) & (va <= hi) & (vb >= lo) & (vb <= hi)
            active = np.arange(jn)[None, :] < hold[:, None]
            ok &= np.all(step_ok | ~active[None, :, :], axis=2)
        r = np.arange(v.shape[0])
        kh = k[r, hold]
        vh = v[r, hold]
        ok &= (vh[None, :] >= self.lo_suf[rows][:, kh] - CHECK_TOL) & (
            vh[None, :] <= self.hi_suf[rows][:, kh] + CHECK_TOL
        )
        return ok

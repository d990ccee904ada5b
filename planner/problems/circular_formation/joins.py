"""The circular formation's join search: a verified contract from a vehicle's holding circle
onto its slot (straight-leg joins through a capture circle, direct blends) or, when none
passes, a transit to a holding circle nearer the orbits.

Every candidate is checked in full before it is returned (:meth:`JoinPlanner.try_join`):
admissible for the vehicle's envelope up to two samples past its terminal start and separated
from every other agent's contract forever; the order of the search affects liveness only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from planner.problems.circular_formation.contract import FOREVER_GUARD, Contract, separated
from planner.problems.circular_formation.motion import (
    blend_mean_rate,
    blend_motion,
    blend_phase_error,
    blend_psi,
    ceil_steps,
    transition,
)
from planner.problems.circular_formation.orbit import FrameCircle, circle_problems

if TYPE_CHECKING:
    from planner.problems.circular_formation.problem import (
        CircularAgent,
        CircularFormationProblem,
    )

ComplexArray = NDArray[np.complex128]

#: Durations of the transit blends (holding circle moved nearer the orbits), s.
TRANSIT_S = (240.0, 360.0, 540.0, 810.0)
#: Capture bands start this many ``min_separation_m`` beyond the separation threshold off
#: every orbit (room for the capture circle's residual offset from the centre).
CAPTURE_MARGIN = 0.1
#: Widest capture band, in ``min_separation_m`` (the capture radius absorbs the exit's miss).
CAPTURE_WIDTH = 1.5
#: Narrowest usable capture band, in ``min_separation_m``.
CAPTURE_MIN_WIDTH = 0.2
#: Speed changes tried for the capture circles (fraction of the orbit speed), first admissible.
CAPTURE_SPEED_FRACTIONS = (0.2, 0.15, 0.1, 0.05)
#: Laps of the holding circle over which exits are searched.
EXIT_LAPS = 3
#: Longest dwell on the capture circle, s.
DWELL_MAX_S = 420.0
#: Durations of the blend from the capture circle onto the slot, s.
BLEND_S = (45.0, 70.0, 100.0)
#: Failed join attempts after which a vehicle no longer makes others wait for it.
STUCK_FAILS = 3
#: Ramp rates of the straight-leg joins (fraction of ``accel_max`` and ``turn_accel_max``).
STRAIGHT_RAMP = 0.6
#: Straight-leg candidates given the full check per attempt (after the coarse prefilter).
STRAIGHT_FULL_CHECKS = 4


@dataclass(frozen=True)
class _Canon:
    """A straight-leg transition in exit coordinates (exit at 0, course north), SI.

    Attributes:
        l0: the shortest straight (the course-rate ramp finishes on it), s.
        ce0: the capture circle's centre.
        chi_s: course of the straight leg relative to the exit course, rad.
        acc, cacc: speed and course-rate ramp rates used, m/s^2 and rad/s^2.
    """

    l0: float
    ce0: complex
    chi_s: float
    acc: float
    cacc: float


@dataclass(frozen=True)
class _Capture:
    """An exact straight-leg transition from a holding-circle exit into a capture circle.

    Attributes:
        k_exit: sample of the exit (first sample of the transition).
        k_arrive: first sample on the capture circle.
        z, zd, zdd: the transition's samples ``k_exit .. k_arrive-1`` (frame).
        circle: the capture circle (phase at absolute time 0).
    """

    k_exit: int
    k_arrive: int
    z: ComplexArray
    zd: ComplexArray
    zdd: ComplexArray
    circle: FrameCircle


class JoinPlanner:
    """The join search of one :class:`CircularFormationProblem` (it reads the problem's setup,
    media, limits, slots and board; keeps its own caches of capture bands and canonical
    straight-leg transitions)."""

    def __init__(self, problem: CircularFormationProblem) -> None:
        self.p = problem
        self._capture_cache: dict[int, list[tuple[float, float, float]]] = {}
        self._canon_cache: dict[tuple[int, float, float, float], _Canon] = {}

    def may_try(self, agent: CircularAgent, k: int) -> bool:
        """Join order (liveness only; safety never depends on it): a vehicle bound for an outer
        orbit waits while a vehicle bound for an inner one still holds outside its orbit (that
        one would have to cross the outer orbit) and has not failed ``STUCK_FAILS`` attempts in a
        row, for at most ``join_max_s``."""
        if k * self.p.dt_s >= self.p.setup.join_max_s:
            return True
        i = agent.index
        r_i = self.p.slots[i].r
        for j, c in enumerate(agent.board):
            if j != i and c.kind == "hold" and self.p.slots[j].r < r_i and abs(c.term.c) > r_i:
                # unless that one is stuck (often behind this one's holding circle)
                if self.p.agents[j].fails < STUCK_FAILS:
                    return False
        return True

    def try_join(self, agent: CircularAgent, k: int) -> Contract | None:
        """A verified join contract for ``agent`` from sample ``k`` (None when none passes); when
        no join onto the slot passes and the holding circle is far out, a verified **transit**
        to a holding circle nearer the orbits (same radius and rate, clear of the orbits)."""
        i = agent.index
        su = self.p.setup
        hold = agent.contract.term
        slot = self.p.slots[i]
        if (hold.rate > 0) != (slot.rate > 0):
            return None
        agent.attempts += 1
        con = self._straight_join(agent, k, hold, slot)
        if con is not None:
            return con
        t0 = k * su.dt
        mean = blend_mean_rate(hold, slot)
        durations = set(self.p.join_steps)
        # durations at which the phase correction vanishes: E(T) = wrap(D0 + (rate_o - M) T)
        dw = slot.rate - mean
        if dw != 0.0:
            d0 = blend_phase_error(t0, 0.0, hold, slot, mean)
            for m in range(-40, 41):
                big_t = (2.0 * math.pi * m - d0) / dw
                if su.join_min_s <= big_t <= su.join_max_s:
                    durations.add(round(big_t / su.dt))
        con = self._try_blend(agent, k, hold, slot, "slot", sorted(durations))
        if con is not None:
            return con
        # transit: move the holding circle inwards (radially, a few bearings around its own)
        d = self.p.d_sep
        r_out = max(o.radius for o in su.orbits)
        r_in = min(o.radius for o in su.orbits)
        hole = r_in - hold.r - 2.0 * d
        dist = abs(hold.c)
        goals = [r_out + hold.r + 1.5 * d] + ([0.5 * hole] if hole > 0 else [])
        goals = [g for g in goals if dist - g > 2.0 * d]
        if not goals or agent.fails < 6 or agent.attempts % 2:
            return None
        base = math.atan2(hold.c.imag, hold.c.real)
        steps = [round(x / su.dt) for x in TRANSIT_S]
        for goal in goals:
            for db in (0.0, 0.25, -0.25, 0.5, -0.5):
                c_t = goal * complex(math.cos(base + db), math.sin(base + db))
                target = FrameCircle(c_t, hold.r, hold.rate, hold.phase)
                if not self.p.ring_clear(target):
                    continue
                con = self._try_blend(agent, k, hold, target, "hold", steps, max_full=1)
                if con is not None:
                    return con
        return None

    def _capture_options(self, i: int) -> list[tuple[float, float, float]]:
        """(lowest radius, highest radius, frame speed) of the capture bands for vehicle ``i``'s
        straight-leg joins: concentric circles outside its orbit flown slower than the orbit and
        inside it flown faster (so the phase to the slot drifts both ways), at least the
        separation threshold from every orbit, each admissible forever across its band for the
        vehicle's wind bounds (cached)."""
        got = self._capture_cache.get(i)
        if got is not None:
            return got
        su = self.p.setup
        orb = su.orbits[self.p.orbit_of[i]]
        env = su.envelopes[i]
        wb = self.p.wind_bounds[i]
        radii = sorted(o.radius for o in su.orbits)
        pos = radii.index(orb.radius)
        gap = self.p.sep_thr + CAPTURE_MARGIN * self.p.d_sep
        width = CAPTURE_WIDTH * self.p.d_sep
        r_in = radii[pos - 1] + gap if pos > 0 else max(orb.radius - gap - width, env.r_min_m)
        r_out = radii[pos + 1] - gap if pos + 1 < len(radii) else orb.radius + gap + width
        bands = (
            (orb.radius + gap, min(r_out, orb.radius + gap + width), -1.0),
            (max(r_in, orb.radius - gap - width), orb.radius - gap, 1.0),
        )
        out: list[tuple[float, float, float]] = []
        for lo, hi, sgn in bands:
            if hi - lo < CAPTURE_MIN_WIDTH * self.p.d_sep:
                continue  # no room between this orbit and the next
            # the circle is flown at the holding speed on arrival, then at the capture speed
            hs = self.p.holding_speed
            if any(circle_problems(env, hs, r, *wb, guard=FOREVER_GUARD) for r in (lo, hi)):
                continue
            for frac in CAPTURE_SPEED_FRACTIONS:
                u = orb.speed * (1.0 + sgn * frac)
                if not any(circle_problems(env, u, r, *wb, guard=FOREVER_GUARD) for r in (lo, hi)):
                    out.append((lo, hi, u))
                    break
        self._capture_cache[i] = out
        return out

    def _canonical(self, i: int, hold: FrameCircle, rho: float) -> _Canon:
        """The straight-leg transition from a holding-circle exit at the origin, course north,
        into a circle of radius ``rho`` at the holding speed (the orbit's direction), with the
        shortest straight that lets the course-rate ramp finish first (cached; every exit of
        this holding circle is this motion rotated and translated, plus extra straight)."""
        key = (i, hold.speed, hold.rate, rho)
        got = self._canon_cache.get(key)
        if got is not None:
            return got
        env = self.p.setup.envelopes[i]
        dt = self.p.dt_s
        acc, cacc = STRAIGHT_RAMP * env.accel_max_mps2, STRAIGHT_RAMP * env.turn_accel_max_rps2
        ta = ceil_steps(1.875 * abs(hold.rate) / cacc, dt) * dt
        u = hold.speed
        rate = math.copysign(u / rho, hold.rate)
        _, _, _, circ = transition(0j, complex(u, 0.0), hold.rate, u, rate, rho, ta, acc, cacc, dt)
        # on the straight the course is the exit course plus half the ramp's turn
        got = _Canon(ta, circ.c, 0.5 * hold.rate * ta, acc, cacc)
        self._canon_cache[key] = got
        return got

    def _captures(self, agent: CircularAgent, k: int, hold: FrameCircle) -> list[_Capture]:
        """Exits from the holding circle over its next ``EXIT_LAPS`` laps whose straight leg
        rolls into a circle concentric with the orbits (the capture radius absorbs the lateral
        miss of the sampled exit), then changes speed on it (a blend between two circles of the
        same centre and radius): computed exactly, kept when the circle lies in its band."""
        i = agent.index
        dt = self.p.dt_s
        lap = max(1, round(2.0 * math.pi / abs(hold.rate) / dt))
        ke = np.arange(k + 1, k + 1 + EXIT_LAPS * lap)
        p, u, _ = hold.motion(ke * dt)
        rot = u / np.abs(u)
        sgn = 1.0 if hold.rate > 0 else -1.0
        radii = [o.radius for o in self.p.setup.orbits]
        out: list[_Capture] = []
        for lo, hi, u_c in self._capture_options(i):
            rho0 = 0.5 * (lo + hi)
            cn = self._canonical(i, hold, rho0)
            dirw = rot * complex(math.cos(cn.chi_s), math.sin(cn.chi_s))
            # the orbit centre in straight-leg coordinates of the canonical capture centre
            q = -(p + rot * cn.ce0) * np.conj(dirw)
            extra = np.round(q.real / (hold.speed * dt))
            delta = sgn * q.imag  # moving the capture centre sideways by delta: rho0 + delta
            good = np.flatnonzero((extra >= 0) & (np.abs(delta) <= 0.5 * (hi - lo)))
            if not good.size:
                continue
            # one exit per contiguous run: the one needing the least radius change
            for run in np.split(good, np.flatnonzero(np.diff(good) > 1) + 1):
                j = int(run[np.argmin(np.abs(delta[run]))])
                rho = rho0 + float(delta[j])
                zt, zdt, zddt, c1 = transition(
                    complex(p[j]),
                    complex(u[j]),
                    hold.rate,
                    hold.speed,
                    math.copysign(hold.speed / rho, hold.rate),
                    rho,
                    cn.l0 + float(extra[j]) * dt,
                    cn.acc,
                    cn.cacc,
                    dt,
                )
                dc = abs(c1.c)
                if min(max(dc - rho - r, abs(rho - r) - dc) for r in radii) < self.p.sep_thr:
                    continue
                k_e = int(ke[j])
                k_a = k_e + zt.size
                c1 = FrameCircle(c1.c, rho, c1.rate, c1.phase - c1.rate * k_e * dt)
                # the speed change on the circle; the end circle's phase makes it exact (E = 0)
                n_u = ceil_steps(1.875 * abs(u_c - hold.speed) / cn.acc, dt)
                c2 = FrameCircle(c1.c, rho, math.copysign(u_c / rho, hold.rate), 0.0)
                psi = blend_psi(np.arange(n_u + 1) / n_u, c1, c2)
                t0, big_t = k_a * dt, n_u * dt
                th_end = c1.phase + c1.rate * t0 + big_t * float(psi[-1])
                c2 = FrameCircle(c1.c, rho, c2.rate, th_end - c2.rate * (t0 + big_t))
                e = blend_phase_error(t0, big_t, c1, c2, float(psi[-1]))
                zs, zds, zdds = blend_motion(
                    np.arange(k_a, k_a + n_u) * dt, t0, big_t, c1, c2, e, psi[:-1]
                )
                out.append(
                    _Capture(
                        k_e,
                        k_a + n_u,
                        np.concatenate([zt, zs]),
                        np.concatenate([zdt, zds]),
                        np.concatenate([zddt, zdds]),
                        c2,
                    )
                )
        return out

    def _straight_join(
        self, agent: CircularAgent, k: int, hold: FrameCircle, slot: FrameCircle
    ) -> Contract | None:
        """The earliest-arriving straight-leg join that passes the full checks: hold until an
        exit, a straight leg into a capture circle, dwell there until a blend of one of the
        ``BLEND_S`` durations needs no phase correction, then the blend onto the slot."""
        i = agent.index
        dt = self.p.dt_s
        cands: list[tuple[int, _Capture, int, int]] = []
        for cp in self._captures(agent, k, hold):
            cap = cp.circle
            dr = slot.rate - cap.rate
            if dr == 0.0:
                continue
            mean = blend_mean_rate(cap, slot)
            t_a = cp.k_arrive * dt
            for big_t in BLEND_S:
                n_t = round(big_t / dt)
                # blend start t0 >= arrival at which the phase correction vanishes:
                # E(t0) = a + dr t0 = 0 (mod 2 pi)
                a = slot.phase + slot.rate * n_t * dt - cap.phase - n_t * dt * mean
                x = (a + dr * t_a) / (2.0 * math.pi)
                m = math.ceil(x) if dr > 0 else math.floor(x)
                k_b = max(cp.k_arrive, round((2.0 * math.pi * m - a) / dr / dt))
                if (k_b - cp.k_arrive) * dt <= DWELL_MAX_S:
                    cands.append((k_b + n_t, cp, k_b, n_t))
        cands.sort(key=lambda x: x[0])
        med = self.p.media[i]
        others = [c for j, c in enumerate(agent.board) if j != i]
        stride = max(1, round(2.0 / dt))
        full = 0
        for _, cp, k_b, n_t in cands:
            cap = cp.circle
            zh, zdh, zddh = hold.motion(np.arange(k, cp.k_exit) * dt)
            zc, zdc, zddc = cap.motion(np.arange(cp.k_arrive, k_b) * dt)
            big_t = n_t * dt
            psi = blend_psi(np.arange(n_t + 1) / n_t, cap, slot)
            t0 = k_b * dt
            e = blend_phase_error(t0, big_t, cap, slot, float(psi[-1]))
            zb, zdb, zddb = blend_motion(
                np.arange(k_b, k_b + n_t) * dt, t0, big_t, cap, slot, e, psi[:-1]
            )
            z = np.concatenate([zh, cp.z, zc, zb])
            # cheap prefilter on a coarse grid: separation from every other contract
            idx = np.arange(k + stride, k + z.size, stride)
            if not self._clear_coarse(z[idx - k], idx, others):
                continue
            zd = np.concatenate([zdh, cp.zd, zdc, zdb])
            zdd = np.concatenate([zddh, cp.zdd, zddc, zddb])
            info = {
                "T_s": big_t,
                "E_rad": e,
                "exit_t_s": cp.k_exit * dt,
                "capture_t_s": cp.k_arrive * dt,
                "capture_radius_m": cap.r,
                "dwell_s": (k_b - cp.k_arrive) * dt,
            }
            con = Contract(k, z, zd, zdd, slot, "slot", med, dt, info)
            full += 1
            if self._passes(agent, con, others):
                return con
            if full >= STRAIGHT_FULL_CHECKS:
                break
        return None

    def _clear_coarse(
        self, z: ComplexArray, idx: NDArray[np.int64], others: list[Contract]
    ) -> bool:
        """Prefilter: positions ``z`` at samples ``idx`` keep the separation threshold from
        every other contract (a coarse grid; :meth:`_passes` is the real check)."""
        return all(float(np.min(np.abs(z - o.positions_at(idx)))) >= self.p.sep_thr for o in others)

    def _passes(self, agent: CircularAgent, con: Contract, others: list[Contract]) -> bool:
        """The acceptance check of a new contract: every sample up to two past its terminal
        start admissible for the agent's envelope (rates against its last sample), and
        separated from every other agent's contract forever."""
        k = con.k0
        v, hd, w = con.block(k + 1, con.k_term + 3)[1:]
        return self.p.limits[agent.index].ok(v, hd, w, agent.last()) and all(
            separated(con, o, k + 1, self.p.sep_thr, self.p.d_sep) for o in others
        )

    def _try_blend(
        self,
        agent: CircularAgent,
        k: int,
        hold: FrameCircle,
        target: FrameCircle,
        kind: str,
        durations: list[int],
        max_full: int = 3,
    ) -> Contract | None:
        """The first blend ``hold -> target`` over ``durations`` (samples) that passes the full
        envelope and separation checks (a coarse prefilter first), as a contract."""
        i = agent.index
        dt = self.p.dt_s
        t0 = k * dt
        med = self.p.media[i]
        lim = self.p.limits[i]
        others = [c for j, c in enumerate(agent.board) if j != i]
        stride = max(1, round(2.0 / dt))
        mean = blend_mean_rate(hold, target)
        full = 0
        for n_t in durations:
            big_t = n_t * dt
            e = blend_phase_error(t0, big_t, hold, target, mean)
            # cheap prefilter on a coarse grid (envelope without rates, separation)
            js = np.arange(stride, n_t + 1, stride)
            idx = k + js
            s_c = np.concatenate([[0.0], js / n_t])
            psi = blend_psi(s_c, hold, target)[1:]
            z, zd, zdd = blend_motion(idx * dt, t0, big_t, hold, target, e, psi)
            v, hd, w = med.air(idx, zd, zdd)
            if not lim.ok(v, hd, w, (0.0, 0.0, 0.0), rates=False):
                continue
            if not self._clear_coarse(z, idx, others):
                continue
            # the full check of the candidate contract
            psi = blend_psi(np.arange(n_t + 1) / n_t, hold, target)
            e = blend_phase_error(t0, big_t, hold, target, float(psi[-1]))
            kk = np.arange(k, k + n_t)
            z, zd, zdd = blend_motion(kk * dt, t0, big_t, hold, target, e, psi[:-1])
            info = {"T_s": big_t, "E_rad": e}
            con = Contract(k, z, zd, zdd, target, kind, med, dt, info)
            full += 1
            if self._passes(agent, con, others):
                return con
            if full >= max_full:
                break
        return None

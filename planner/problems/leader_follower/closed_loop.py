"""The kinematic closed loop the planning mode flies: every vehicle reaches the command of
sample k at sample k + 1 (airspeed and turn rate ramp linearly; heading exact, positions by
8-point Gauss-Legendre quadrature, plus wind), with scheduled link losses."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from planner.core.quadrature import GL8_NODES, GL8_WEIGHTS
from planner.problems.leader_follower.controller import FlightState, LeaderFollowerController
from planner.problems.leader_follower.graphs import ControlGraph

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass
class ClosedLoopLog:
    """Samples of a kinematic closed-loop run (what the plan is made of).

    Attributes:
        t: (K,) times, s; v, w, north, east, up, heading: (K, N) samples (m/s, rad/s, m,
            rad): sample k + 1 of v and w is the command computed at sample k.
        graphs: (t_s, graph) at every (re)assignment.
    """

    t: FloatArray
    v: FloatArray
    w: FloatArray
    north: FloatArray
    east: FloatArray
    up: FloatArray
    heading: FloatArray
    graphs: list[tuple[float, ControlGraph]] = field(default_factory=list)


def _advance(
    n0: FloatArray,
    e0: FloatArray,
    h0: FloatArray,
    v0: FloatArray,
    w0: FloatArray,
    v1: FloatArray,
    w1: FloatArray,
    dt: float,
    wind: tuple[float, float],
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Unicycles whose airspeed and turn rate ramp linearly from (v0, w0) to (v1, w1) over dt:
    heading exact (trapezoid), position by 8-point Gauss-Legendre quadrature, plus wind."""
    dn = np.zeros_like(n0)
    de = np.zeros_like(e0)
    for x, wt in zip(GL8_NODES, GL8_WEIGHTS, strict=True):
        tau = x * dt
        vel = v0 + (v1 - v0) * x
        ang = h0 + w0 * tau + 0.5 * (w1 - w0) * x * tau
        dn += wt * vel * np.cos(ang)
        de += wt * vel * np.sin(ang)
    h1 = h0 + 0.5 * (w0 + w1) * dt
    return n0 + (dn + wind[0]) * dt, e0 + (de + wind[1]) * dt, h1


def run_closed_loop(
    ctl: LeaderFollowerController,
    initial: Sequence[FlightState],
    dt_s: float,
    duration_s: float,
    losses: Sequence[tuple[float, int]] = (),
) -> ClosedLoopLog:
    """Fly the controller on the kinematic model (each vehicle reaches the command of sample k
    at sample k + 1, ramping linearly), cutting the links of ``losses`` = (t_s, vehicle)."""
    n = ctl.n
    steps = round(duration_s / dt_s)
    t = np.arange(steps + 1) * dt_s + initial[0].t_s
    v = np.zeros((steps + 1, n))
    w = np.zeros((steps + 1, n))
    pn = np.zeros((steps + 1, n))
    pe = np.zeros((steps + 1, n))
    up = np.zeros((steps + 1, n))
    hd = np.zeros((steps + 1, n))
    v[0] = [s.airspeed_mps for s in initial]
    w[0] = [s.turn_rate_rps for s in initial]
    pn[0] = [s.north_m for s in initial]
    pe[0] = [s.east_m for s in initial]
    up[0] = [s.up_m for s in initial]
    hd[0] = [s.heading_rad for s in initial]
    ctl.reset(initial, dt_s)
    lost: set[int] = set()
    for k in range(steps):
        for tl, who in losses:
            if tl <= t[k] + 1e-9:
                lost.add(int(who))
        states = [
            FlightState(float(t[k]), pn[k, i], pe[k, i], up[k, i], hd[k, i], v[k, i], w[k, i])
            for i in range(n)
        ]
        g = ctl.update_graph(states, frozenset(lost))
        cmds = ctl.step(states, g)
        v1 = np.array([c.airspeed_mps for c in cmds])
        w1 = np.array([c.turn_rate_rps for c in cmds])
        pn[k + 1], pe[k + 1], hd[k + 1] = _advance(
            pn[k], pe[k], hd[k], v[k], w[k], v1, w1, dt_s, ctl.wind
        )
        v[k + 1] = v1
        w[k + 1] = w1
        up[k + 1] = [c.up_m for c in cmds]
    return ClosedLoopLog(t, v, w, pn, pe, up, hd, list(ctl.graph_log))

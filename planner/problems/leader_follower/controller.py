"""The follower laws of a leader-follower formation (seed 004) and their per-step controller.

Follower laws for fixed wings (:class:`LeaderFollowerController`).  The seed's SB law
asks ``l' = k1 (l_d - l)``, ``psi' = k2 (psi_d - psi)`` of the separation and bearing of the
follower in its leader's frame; the SS law asks ``l_ik' = k1 (l_ik_d - l_ik)`` and the same
for ``j``.  A unicycle's I/O linearisation puts an offset point ahead of the vehicle and may
command any speed; a fixed wing cannot stop.  So the wanted output rates (their norm capped
at ``closure_max``: how fast a separation error is closed) are turned into the follower's
wanted ground velocity (leader velocity + rotation of the leader frame + the wanted relative
velocity), then into an air velocity (minus the wind): its norm is the airspeed command, its
direction the heading to reach with ``omega = omega_leader + k_heading * heading_error``.
Both are then projected into the envelope by :func:`planner.tracking.project_setpoint` (speed
band, turn-rate limit at the commanded speed incl. stall at the load factor, acceleration and
turn-acceleration limits against the previous command).  The follower's speed band is thus
what limits how fast it closes a separation error: at most ``v_max - V_leader`` from behind
and ``V_leader - v_min`` from ahead.  The internal dynamics the seed asks about (heading
error) are stable because the airspeed never drops below ``v_min > 0``.

The root of the graph follows the **virtual leader** (a planned, feasible reference of the
whole formation through the waypoints, :mod:`planner.problems.rigid_formation.problem`) with the
same SB law,
its slot being its offset from the virtual leader.  A vehicle lost from the graph loiters:
a circle of admissible radius about the point where it was lost, as the bridge's failsafe
flies it (:mod:`autopilot_bridge.failsafe`).

Per-step API for the closed loop (``skyform sim``; ``controller_from_plan`` is in
:mod:`planner.problems.leader_follower.problem`)::

    ctl = controller_from_plan(plan, spec)          # virtual leader + slots + graph models
    ctl.reset(states, period_s)                     # optional: rate limits from measured state
    every period:
        states = [FlightState(t, n, e, up, heading, airspeed, turn_rate), ...]  # telemetry
        graph = ctl.update_graph(states, lost)      # lost: indices whose link is cut
        commands = ctl.step(states, graph)          # one Command per vehicle

``update_graph`` re-assigns (:func:`reassign`) only when the lost set changed or a used edge is
no longer visible (geometric visibility when the mission gives ``sensing``), else returns the
current graph.  Each :class:`Command` (airspeed, turn rate, altitude) is admissible for the
vehicle's envelope and rate-limited against the previous command; a ``lost`` vehicle's command
is the loiter its failsafe is expected to fly (not sendable: its link is cut).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planner.core.envelope import Envelope
from planner.core.frames import wrap_pi
from planner.core.loiter import loiter_direction_ccw, safe_loiter_plan, tangent_loiter_centre
from planner.problems.leader_follower.graphs import (
    ControlGraph,
    assign_control_graph,
    communication_from_geometry,
    reassign,
    visibility_from_geometry,
)
from planner.tracking import Setpoint, project_setpoint

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class LFGains:
    """Gains of the leader-follower laws.

    Attributes:
        k_separation_per_s: separation error closing rate k1, 1/s.
        k_bearing_per_s: bearing error closing rate k2, 1/s.
        closure_max_mps: largest wanted relative speed (norm of the wanted output rates), m/s.
        k_heading_per_s: turn-rate command per radian of heading error, 1/s.
        k_loiter_per_m: intercept angle per metre of loiter-radius error, rad/m.
        loiter_radius_factor: loiter radius / smallest admissible radius (as the bridge).
    """

    k_separation_per_s: float = 0.06
    k_bearing_per_s: float = 0.06
    closure_max_mps: float = 5.0
    k_heading_per_s: float = 0.25
    k_loiter_per_m: float = 0.003
    loiter_radius_factor: float = 1.3


@dataclass(frozen=True)
class FlightState:
    """Measured state of one vehicle (local frame, SI).

    Attributes:
        t_s: measurement time, s.
        north_m, east_m, up_m: position, m.
        heading_rad: heading (air-relative), rad, clockwise from north.
        airspeed_mps: true airspeed, m/s.
        turn_rate_rps: heading rate, rad/s (positive right); 0 when not measured.
    """

    t_s: float
    north_m: float
    east_m: float
    up_m: float
    heading_rad: float
    airspeed_mps: float
    turn_rate_rps: float = 0.0


@dataclass(frozen=True)
class Command:
    """One vehicle's setpoint for one control period.

    Attributes:
        t_s: time it is for, s.
        airspeed_mps: commanded true airspeed, m/s (inside the envelope).
        turn_rate_rps: commanded turn rate, rad/s (inside the envelope at that airspeed).
        up_m: commanded altitude, m.
        mode: the vehicle's mode in the graph (:data:`MODES`); ``lost``: what its failsafe
            loiter is expected to fly (the link is cut: the runner cannot send it).
        leaders: the vehicles it follows.
    """

    t_s: float
    airspeed_mps: float
    turn_rate_rps: float
    up_m: float
    mode: str
    leaders: tuple[int, ...]


@dataclass(frozen=True)
class VirtualLeader:
    """A planned reference of the formation frame (north, east over the ground; heading and
    speed air-relative), beyond its end extrapolated straight at the final speed.

    Attributes:
        t_s, north_m, east_m, heading_rad, airspeed_mps, turn_rate_rps: samples.
        wind_ne: steady wind (north, east), m/s.
    """

    t_s: FloatArray
    north_m: FloatArray
    east_m: FloatArray
    heading_rad: FloatArray
    airspeed_mps: FloatArray
    turn_rate_rps: FloatArray
    wind_ne: tuple[float, float] = (0.0, 0.0)

    def at(self, t: float) -> tuple[float, float, float, float, float]:
        """(north, east, heading, airspeed, turn rate) at time ``t``."""
        ts = self.t_s
        if t >= ts[-1]:
            dt = t - float(ts[-1])
            h = float(self.heading_rad[-1])
            v = float(self.airspeed_mps[-1])
            return (
                float(self.north_m[-1]) + (v * math.cos(h) + self.wind_ne[0]) * dt,
                float(self.east_m[-1]) + (v * math.sin(h) + self.wind_ne[1]) * dt,
                h,
                v,
                0.0,
            )
        if t <= ts[0]:
            i, f = 0, 0.0
        else:
            i = int(np.searchsorted(ts, t, side="right") - 1)
            f = (t - float(ts[i])) / float(ts[i + 1] - ts[i])
        j = min(i + 1, len(ts) - 1)

        def lerp(a: FloatArray) -> float:
            return float(a[i] + f * (a[j] - a[i]))

        h = float(self.heading_rad[i]) + f * float(
            wrap_pi(self.heading_rad[j] - self.heading_rad[i])
        )
        return (
            lerp(self.north_m),
            lerp(self.east_m),
            h,
            lerp(self.airspeed_mps),
            lerp(self.turn_rate_rps),
        )


def loiter_radius(env: Envelope, airspeed_mps: float, factor: float = 1.3) -> tuple[float, float]:
    """(radius m, airspeed m/s) of an admissible loiter near ``airspeed_mps``: the bridge's
    failsafe loiter, :func:`planner.core.loiter.safe_loiter_plan`."""
    lp = safe_loiter_plan(env, airspeed_mps, factor)
    return lp.radius_m, lp.airspeed_mps


class LeaderFollowerController:
    """Per-step leader-follower control of a team: measured states + graph -> commands.

    Keeps, per vehicle, only the previous command (rate limits) and, for lost vehicles, the
    loiter centre.  Vehicles are indexed in mission order.

    Args:
        envelopes: per vehicle.
        slots: (N, 2) slot (forward_m, right_m) of each vehicle relative to the virtual leader.
        altitudes_m: (N,) altitude of each vehicle, m.
        virtual_leader: the planned formation reference the root follows.
        vis, comm: the visibility and communication graphs (N, N); replaced by geometry each
            :meth:`update_graph` when ``sensor_range_m`` / ``comm_range_m`` are given.
        gains: law gains.
        sensor_range_m, sensor_half_fov_rad, comm_range_m: geometric graph models (optional).
    """

    def __init__(
        self,
        envelopes: Sequence[Envelope],
        slots: ArrayLike,
        altitudes_m: ArrayLike,
        virtual_leader: VirtualLeader,
        vis: ArrayLike,
        comm: ArrayLike,
        gains: LFGains | None = None,
        sensor_range_m: float | None = None,
        sensor_half_fov_rad: float = math.pi,
        comm_range_m: float | None = None,
        ss_min_angle_rad: float = math.radians(25.0),
    ) -> None:
        self.envs = list(envelopes)
        self.slots = np.asarray(slots, dtype=float)
        self.alt = np.asarray(altitudes_m, dtype=float)
        self.vl = virtual_leader
        self.vis = np.asarray(vis, dtype=bool)
        self.comm = np.asarray(comm, dtype=bool)
        self.gains = gains or LFGains()
        self.sensor_range_m = sensor_range_m
        self.sensor_half_fov_rad = sensor_half_fov_rad
        self.comm_range_m = comm_range_m
        self.ss_min_angle_rad = ss_min_angle_rad
        self.n = len(self.envs)
        self.wind = virtual_leader.wind_ne
        self._last: list[Setpoint | None] = [None] * self.n
        #: n, e, r, v, up, side (+1 clockwise, -1 counter-clockwise) of each lost vehicle's loiter
        self._loiter: dict[int, tuple[float, float, float, float, float, float]] = {}
        self.graph: ControlGraph | None = None
        self.graph_log: list[tuple[float, ControlGraph]] = []
        self._root_hint: int | None = None

    # --- graphs ------------------------------------------------------------------------------
    def _graphs(self, states: Sequence[FlightState]) -> tuple[BoolArray, BoolArray]:
        n_ = [s.north_m for s in states]
        e_ = [s.east_m for s in states]
        vis = self.vis
        comm = self.comm
        if self.sensor_range_m is not None:
            h = [s.heading_rad for s in states]
            vis = visibility_from_geometry(n_, e_, h, self.sensor_range_m, self.sensor_half_fov_rad)
        if self.comm_range_m is not None:
            comm = communication_from_geometry(n_, e_, self.comm_range_m)
        return vis, comm

    def update_graph(
        self, states: Sequence[FlightState], lost: frozenset[int] | set[int] = frozenset()
    ) -> ControlGraph:
        """The graph to use now: reassigned when ``lost`` changed, when a used edge is no longer
        visible, or at the first call; otherwise the current one (no needless switching)."""
        lost = frozenset(int(k) for k in lost)
        vis, comm = self._graphs(states)
        g = self.graph
        need = g is None or g.lost != lost
        if g is not None and not need:
            for k, ls in enumerate(g.leaders):
                if any(not vis[k, i] for i in ls):
                    need = True
                    break
        if need:
            hint = self._root_hint
            if g is None and hint is not None and hint not in lost:
                g = assign_control_graph(
                    vis, comm, self.slots, hint, lost, None, self.ss_min_angle_rad
                )
            else:
                g = reassign(vis, comm, self.slots, lost, g, None, self.ss_min_angle_rad)
            self.graph = g
            self.graph_log.append((float(states[0].t_s), g))
        assert self.graph is not None
        return self.graph

    def set_root(self, root: int) -> None:
        """Use ``root`` as the leader of the first graph (default: chosen by depth)."""
        self._root_hint = int(root)

    # --- commands ----------------------------------------------------------------------------
    def reset(self, states: Sequence[FlightState], period_s: float) -> None:
        """Seed the rate limits with the measured states (one ``period_s`` before them)."""
        for k, s in enumerate(states):
            self.reset_one(k, s, period_s)

    def reset_one(self, k: int, s: FlightState, period_s: float) -> None:
        """Seed vehicle ``k``'s previous command with its measured state (clipped into the
        envelope) ``period_s`` before the measurement."""
        env = self.envs[k]
        v = min(max(s.airspeed_mps, env.v_min_mps), env.v_max_mps)
        wmax = float(env.turn_rate_max(v)) * (1 - 1e-6)
        w = max(-wmax, min(wmax, s.turn_rate_rps))
        self._last[k] = Setpoint(s.t_s - period_s, v, w, s.up_m, 0.0, 0.0)

    def step(self, states: Sequence[FlightState], graph: ControlGraph) -> list[Command]:
        """One command per vehicle at the measurement time, each projected into its envelope.

        Without :meth:`reset`, a vehicle's first command is its measured airspeed and turn rate
        projected into the envelope (no rate-limit budget yet: nothing is assumed about the
        command before)."""
        for k, s in enumerate(states):
            if self._last[k] is None:
                self.reset_one(k, s, 0.0)
        out = []
        for k in range(self.n):
            out.append(self._command(k, states, graph))
        return out

    def _command(self, k: int, states: Sequence[FlightState], g: ControlGraph) -> Command:
        s = states[k]
        t = s.t_s
        mode = g.mode[k]
        gains = self.gains
        up = float(self.alt[k])
        if mode == "lost":
            v_d, w_d = self._loiter_law(k, s)
            up = self._loiter[k][4]  # the failsafe loiters at the altitude where it was lost
        else:
            self._loiter.pop(k, None)
            if mode in ("root", "vl"):
                vn, ve, vh, vv, vw = self.vl.at(t)
                ld = (vn, ve, vh, vv, vw)
                rel = self.slots[k]
                pdot = self._sb_velocity(s, ld, rel)
                w_ff = vw
            elif mode == "sb":
                i = g.leaders[k][0]
                ld = self._leader_tuple(states[i])
                pdot = self._sb_velocity(s, ld, self.slots[k] - self.slots[i])
                w_ff = ld[4]
            else:  # ss
                i, j = g.leaders[k]
                pdot = self._ss_velocity(k, s, states[i], states[j], i, j)
                if pdot is None:  # singular or wrong side now: separation-bearing to i
                    pdot = self._sb_velocity(
                        s, self._leader_tuple(states[i]), self.slots[k] - self.slots[i]
                    )
                w_ff = 0.5 * (states[i].turn_rate_rps + states[j].turn_rate_rps)
            a_n = pdot[0] - self.wind[0]
            a_e = pdot[1] - self.wind[1]
            v_d = math.hypot(a_n, a_e)
            chi = math.atan2(a_e, a_n)
            w_d = w_ff + gains.k_heading_per_s * float(wrap_pi(chi - s.heading_rad))
        v, w = project_setpoint(self.envs[k], self._last[k], t, v_d, w_d)
        self._last[k] = Setpoint(t, v, w, up, 0.0, 0.0)
        return Command(t, v, w, up, mode, g.leaders[k])

    def _leader_tuple(self, s: FlightState) -> tuple[float, float, float, float, float]:
        return (s.north_m, s.east_m, s.heading_rad, s.airspeed_mps, s.turn_rate_rps)

    def _sb_velocity(
        self,
        s: FlightState,
        ld: tuple[float, float, float, float, float],
        rel: FloatArray,
    ) -> tuple[float, float]:
        """Wanted ground velocity of the follower keeping slot ``rel`` (forward, right) of the
        leader ``ld`` = (north, east, heading, airspeed, turn rate) by the SB law."""
        gains = self.gains
        ln, le, lh, lv, lw = ld
        cf, sf = math.cos(lh), math.sin(lh)
        dn, de = s.north_m - ln, s.east_m - le
        zf = dn * cf + de * sf  # follower in the leader frame (forward, right)
        zr = -dn * sf + de * cf
        l_d = math.hypot(rel[0], rel[1])
        psi_d = math.atan2(rel[1], rel[0])
        ll = math.hypot(zf, zr)
        if ll < 1e-6 or l_d < 1e-6:
            # on top of the leader's point (or a zero slot): close in Cartesian form
            rf, rr = (
                gains.k_separation_per_s * (rel[0] - zf),
                gains.k_separation_per_s * (rel[1] - zr),
            )
        else:
            psi = math.atan2(zr, zf)
            l_dot = gains.k_separation_per_s * (l_d - ll)
            p_dot = gains.k_bearing_per_s * float(wrap_pi(psi_d - psi))
            c, sn = math.cos(psi), math.sin(psi)
            rf = l_dot * c - ll * p_dot * sn
            rr = l_dot * sn + ll * p_dot * c
        mag = math.hypot(rf, rr)
        if mag > gains.closure_max_mps:
            rf *= gains.closure_max_mps / mag
            rr *= gains.closure_max_mps / mag
        # frame rotation: a point fixed in the leader frame moves with lw x z
        rf -= lw * zr
        rr += lw * zf
        vn = lv * cf + self.wind[0] + rf * cf - rr * sf
        ve = lv * sf + self.wind[1] + rf * sf + rr * cf
        return vn, ve

    def _ss_velocity(
        self, k: int, s: FlightState, si: FlightState, sj: FlightState, i: int, j: int
    ) -> tuple[float, float] | None:
        """Wanted ground velocity by the SS law, None when the triangle is singular or the
        follower is on the other side of its leaders than the shape says."""
        gains = self.gains
        pk = np.array([s.north_m, s.east_m])
        rows = []
        rhs = []
        for sl, idx in ((si, i), (sj, j)):
            p = np.array([sl.north_m, sl.east_m])
            d = pk - p
            ll = float(np.hypot(*d))
            if ll < 1e-6:
                return None
            e = d / ll
            l_d = float(np.hypot(*(self.slots[k] - self.slots[idx])))
            vel = np.array(
                [
                    sl.airspeed_mps * math.cos(sl.heading_rad) + self.wind[0],
                    sl.airspeed_mps * math.sin(sl.heading_rad) + self.wind[1],
                ]
            )
            rows.append(e)
            rhs.append((gains.k_separation_per_s * (l_d - ll), float(e @ vel)))
        m = np.array(rows)
        det = float(m[0, 0] * m[1, 1] - m[0, 1] * m[1, 0])
        # side of k relative to i -> j, measured and in the shape (heading-frame rotation
        # preserves orientation, so the signs compare directly)
        a = np.array([sj.north_m - si.north_m, sj.east_m - si.east_m])
        b = pk - np.array([si.north_m, si.east_m])
        side = a[0] * b[1] - a[1] * b[0]
        sa = self.slots[j] - self.slots[i]
        sb = self.slots[k] - self.slots[i]
        side_d = sa[0] * sb[1] - sa[1] * sb[0]
        if abs(det) < math.sin(0.5 * self.ss_min_angle_rad) or side * side_d <= 0:
            return None
        closing = np.array([r[0] for r in rhs])
        mag = float(np.hypot(*closing))
        if mag > gains.closure_max_mps:
            closing *= gains.closure_max_mps / mag
        want = closing + np.array([r[1] for r in rhs])
        sol = np.linalg.solve(m, want)
        return float(sol[0]), float(sol[1])

    def _loiter_law(self, k: int, s: FlightState) -> tuple[float, float]:
        """The failsafe's loiter, joined on a tangent where ``k`` was lost and circling the way
        it turned then: the same circle the bridge commands
        (:func:`planner.core.loiter.tangent_loiter_centre`, :func:`loiter_direction_ccw`),
        without the bridge's dead-reckoning delay since this model starts the loiter at once."""
        if k not in self._loiter:
            r, v = loiter_radius(self.envs[k], s.airspeed_mps, self.gains.loiter_radius_factor)
            ccw = loiter_direction_ccw(s.turn_rate_rps, s.airspeed_mps, self.envs[k].g_mps2, False)
            cn, ce = tangent_loiter_centre(
                s.north_m, s.east_m, s.heading_rad, s.airspeed_mps, s.turn_rate_rps, r, 0.0, ccw
            )
            self._loiter[k] = (cn, ce, r, v, s.up_m, -1.0 if ccw else 1.0)
        cn, ce, r, v, _, side = self._loiter[k]
        dn, de = s.north_m - cn, s.east_m - ce
        d = math.hypot(dn, de)
        if d < 1e-6:
            en, ee = math.cos(s.heading_rad), math.sin(s.heading_rad)
        else:
            en, ee = dn / d, de / d
        # tangent of the circle: clockwise (side +1) has its centre on the right
        chi_t = math.atan2(side * en, -side * ee)
        chi = chi_t + side * max(-0.6, min(0.6, self.gains.k_loiter_per_m * (d - r)))
        # wind triangle: the air heading whose ground track has course chi
        un, ue = math.cos(chi), math.sin(chi)
        cross = -self.wind[0] * ue + self.wind[1] * un
        head = chi - math.asin(max(-0.9, min(0.9, cross / v)))
        gs = math.sqrt(max(v * v - cross * cross, 0.0)) + self.wind[0] * un + self.wind[1] * ue
        w = side * gs / r + self.gains.k_heading_per_s * float(wrap_pi(head - s.heading_rad))
        return v, w

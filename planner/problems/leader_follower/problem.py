"""Leader-follower formations with control-graph assignment and reassignment (seed 004).

Three parts, all pure computation:

1. **Control graphs** (seed 004, "Graph assignment algorithm", CGA).  From a visibility graph
   (``vis[k, i]``: vehicle ``k`` can measure vehicle ``i``), a communication graph (``comm[i, k]``,
   symmetric) and the desired shape, :func:`assign_control_graph` decides who follows whom:

   * every follower ``k`` first gets a separation-bearing (SB) edge from its parent in a
     breadth-first spanning tree of the visibility graph rooted at the leader (minimal depth;
     among parents of equal depth the nearest in the shape);
   * ``d_k`` is ``k``'s depth (hops from the leader) in the communication graph; ``P_k`` the
     vehicles visible to ``k`` at communication depth ``d_k`` or ``d_k - 1``; ``P_k`` empty is
     a failure at ``k`` (reported; ``k`` keeps its SB edge if it has one, else it tracks its own
     slot of the virtual leader path, mode ``"vl"``);
   * followers are taken in order of communication depth (then visibility depth, distance to
     the leader in the shape, index); ``S_k`` is ``P_k`` restricted to vehicles already taken
     and not (transitively) following ``k``, sorted by the cost ``dt_ik K_ik S~_ik^2``
     (communication delay x gain x squared formation error of the candidate leader), ties
     broken by the candidate's current control depth (shallow graphs: errors add up along a
     chain), then by the shape distance.  The seed's slide says "pick the last
     two"; with the list sorted by a *cost* we take the two cheapest (interpretation, stated):
     ``i`` first, then ``j`` through the rest in order until ``eps_ijk = l_ik + l_jk - l_ij != 0``
     (``k`` not on the segment ``ij``) **and** the triangle is well conditioned (the angle at
     ``k`` between ``i`` and ``j`` at least ``ss_min_angle``: the separation-separation Jacobian
     is singular for any collinear triple, not only the one ``eps`` catches); then ``k`` uses
     SS with ``(i, j)``.  Skipping candidates that follow ``k`` keeps the graph acyclic by
     construction.

   :func:`reassign` recomputes the graph without the lost vehicles (their links cut); when the
   leader is among them a new one is chosen by :func:`choose_leader`: the vehicle whose graph
   has the fewest failures and then the smallest depth (exact, with pruning by cheap bounds).

2. **Follower laws for fixed wings** (:class:`LeaderFollowerController`).  The seed's SB law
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

3. **Planning mode** (:class:`LeaderFollowerPlanner`, shape (c) of the engine's contract,
   :class:`planner.engine.problem.ClosedLoopPlanner`; registered in
   :mod:`planner.engine.registry`): the virtual leader is planned with the recursive-feasibility
   engine (rigid virtual structure over the same slots), then the controller is run in closed
   loop on a kinematic model of every vehicle (airspeed and turn rate ramp linearly from one
   sample to the next command, i.e. they follow the projected commands exactly; position
   integrated with Gauss-Legendre quadrature), with the scheduled link losses of the mission
   and reassignment.  The plan's samples are those commands, so every sample is admissible and
   the tracks are kinematically consistent (``skyform verify``).  A plan whose vehicles come
   closer than ``min_separation_m`` is refused.

Per-step API for the closed loop (``skyform sim``)::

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
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planner.core.envelope import Envelope
from planner.core.frames import wrap_pi
from planner.core.loiter import loiter_direction_ccw, safe_loiter_plan, tangent_loiter_centre
from planner.core.plan import Plan, Track, VehiclePlan, closest_approach
from planner.core.quadrature import GL8_NODES, GL8_WEIGHTS
from planner.core.spec import MissionSpec
from planner.engine.problem import ClosedLoopPlanner, InfeasibleStartError, Problem, RunResult
from planner.tracking import Setpoint, project_setpoint

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Modes of a vehicle in a control graph.
MODES = ("root", "sb", "ss", "vl", "lost")


# ============================================================================================
# 1. control graphs
# ============================================================================================
@dataclass(frozen=True)
class ControlGraph:
    """Who follows whom (the seed's adjacency ``H(i, k) = 1``: ``i`` leads ``k``).

    Attributes:
        root: index of the leader (follows the virtual leader), -1 when every vehicle is lost.
        mode: per vehicle, one of :data:`MODES`: ``root``; ``sb`` (one leader, separation and
            bearing); ``ss`` (two leaders, two separations); ``vl`` (no usable leader: tracks its
            own slot of the virtual leader path); ``lost`` (link cut: loiters).
        leaders: per vehicle, the indices it follows (``()``, ``(i,)`` or ``(i, j)``).
        depth: per vehicle, control-graph depth (root and ``vl`` 0, a follower 1 + the largest
            depth of its leaders; -1 lost).
        comm_depth: per vehicle, hops from the root in the communication graph (-1 unreachable).
        failures: vehicles where the assignment failed (no candidate leader ``P_k``).
    """

    root: int
    mode: tuple[str, ...]
    leaders: tuple[tuple[int, ...], ...]
    depth: tuple[int, ...]
    comm_depth: tuple[int, ...]
    failures: tuple[int, ...] = ()

    @property
    def n(self) -> int:
        """Number of vehicles."""
        return len(self.mode)

    @property
    def max_depth(self) -> int:
        """Depth of the graph (largest vehicle depth)."""
        return max(self.depth) if self.depth else 0

    @property
    def lost(self) -> frozenset[int]:
        """Vehicles in mode ``lost``."""
        return frozenset(k for k, m in enumerate(self.mode) if m == "lost")

    def adjacency(self) -> NDArray[np.int8]:
        """The seed's H: ``H[i, k] = 1`` when ``i`` is a leader of ``k``."""
        h = np.zeros((self.n, self.n), dtype=np.int8)
        for k, ls in enumerate(self.leaders):
            for i in ls:
                h[i, k] = 1
        return h

    def to_dict(self, ids: Sequence[str]) -> dict[str, Any]:
        """JSON-ready form with vehicle ids."""
        return {
            "root": ids[self.root] if self.root >= 0 else None,
            "max_depth": self.max_depth,
            "failures": [ids[k] for k in self.failures],
            "vehicles": {
                ids[k]: {
                    "mode": self.mode[k],
                    "leaders": [ids[i] for i in self.leaders[k]],
                    "depth": self.depth[k],
                    "comm_depth": self.comm_depth[k],
                }
                for k in range(self.n)
            },
        }


def bfs_depth(adj: ArrayLike, root: int, active: ArrayLike | None = None) -> NDArray[np.int64]:
    """Hops from ``root`` along edges ``adj[a, b]`` (a -> b) over active nodes (-1: unreachable)."""
    a = np.asarray(adj, dtype=bool)
    n = a.shape[0]
    act = np.ones(n, dtype=bool) if active is None else np.asarray(active, dtype=bool)
    depth = np.full(n, -1, dtype=np.int64)
    if not (0 <= root < n) or not act[root]:
        return depth
    depth[root] = 0
    q = deque([root])
    while q:
        u = q.popleft()
        for v in np.flatnonzero(a[u] & act & (depth < 0)):
            depth[v] = depth[u] + 1
            q.append(int(v))
    return depth


def visibility_from_geometry(
    north_m: ArrayLike,
    east_m: ArrayLike,
    heading_rad: ArrayLike,
    range_m: float,
    half_fov_rad: float = math.pi,
) -> BoolArray:
    """``vis[k, i]``: ``i`` within ``range_m`` (m) of ``k`` and ``half_fov_rad`` of its heading."""
    n_ = np.asarray(north_m, dtype=float)
    e_ = np.asarray(east_m, dtype=float)
    h = np.asarray(heading_rad, dtype=float)
    dn = n_[None, :] - n_[:, None]
    de = e_[None, :] - e_[:, None]
    dist = np.hypot(dn, de)
    off = np.abs(wrap_pi(np.arctan2(de, dn) - h[:, None]))
    vis = (dist <= range_m) & (off <= half_fov_rad + 1e-12)
    np.fill_diagonal(vis, False)
    return vis


def communication_from_geometry(north_m: ArrayLike, east_m: ArrayLike, range_m: float) -> BoolArray:
    """Symmetric ``comm[i, k]``: the two vehicles within ``range_m`` of each other."""
    n_ = np.asarray(north_m, dtype=float)
    e_ = np.asarray(east_m, dtype=float)
    comm = np.hypot(n_[None, :] - n_[:, None], e_[None, :] - e_[:, None]) <= range_m
    np.fill_diagonal(comm, False)
    return comm


def _descendants(leaders: list[tuple[int, ...]], src: int) -> set[int]:
    """Vehicles that (transitively) follow ``src``, ``src`` included."""
    followers: dict[int, list[int]] = {}
    for k, ls in enumerate(leaders):
        for i in ls:
            followers.setdefault(i, []).append(k)
    seen = {src}
    q = deque([src])
    while q:
        u = q.popleft()
        for v in followers.get(u, ()):
            if v not in seen:
                seen.add(v)
                q.append(v)
    return seen


def _graph_depths(leaders: list[tuple[int, ...]], mode: list[str]) -> list[int]:
    n = len(leaders)
    depth = [-2] * n

    def d(k: int) -> int:
        if depth[k] != -2:
            return depth[k]
        if mode[k] == "lost":
            depth[k] = -1
        elif not leaders[k]:
            depth[k] = 0
        else:
            depth[k] = -3  # on the stack: a cycle would show up as recursion into it
            depth[k] = 1 + max(d(i) for i in leaders[k])
        return depth[k]

    for k in range(n):
        if d(k) < -1:
            raise AssertionError("control graph has a cycle")
    return depth


def ss_condition(shape: FloatArray, i: int, j: int, k: int, min_angle_rad: float) -> bool:
    """Can ``k`` keep two separations to ``i`` and ``j`` in ``shape`` (N x 2)?

    The seed's test ``eps_ijk = l_ik + l_jk - l_ij != 0`` plus conditioning: the angle at ``k``
    between the directions to ``i`` and ``j`` in ``[min_angle, pi - min_angle]``.
    """
    lik = float(np.hypot(*(shape[k] - shape[i])))
    ljk = float(np.hypot(*(shape[k] - shape[j])))
    lij = float(np.hypot(*(shape[j] - shape[i])))
    scale = max(lik, ljk, lij, 1e-9)
    if lik <= 1e-9 * scale or ljk <= 1e-9 * scale:
        return False
    eps = lik + ljk - lij
    if abs(eps) <= 1e-9 * scale:
        return False
    ei = (shape[k] - shape[i]) / lik
    ej = (shape[k] - shape[j]) / ljk
    sin_a = abs(float(ei[0] * ej[1] - ei[1] * ej[0]))
    return sin_a >= math.sin(min_angle_rad)


def assign_control_graph(
    vis: ArrayLike,
    comm: ArrayLike,
    shape: ArrayLike,
    root: int,
    lost: frozenset[int] | set[int] = frozenset(),
    cost: ArrayLike | None = None,
    ss_min_angle_rad: float = math.radians(25.0),
) -> ControlGraph:
    """The seed's control-graph assignment (CGA), as a pure function.

    Args:
        vis: (N, N) bool, ``vis[k, i]``: ``k`` can measure ``i``.
        comm: (N, N) bool communication links (used symmetrically).
        shape: (N, 2) desired slots (forward_m, right_m) in the formation frame.
        root: the leader (must not be lost).
        lost: vehicles whose link is cut: removed from both graphs, mode ``lost``.
        cost: (N, N) ``cost[i, k] = dt_ik K_ik S~_ik^2`` (candidate leader ``i`` for ``k``);
            default zero, ties broken by the shape distance, then by index.
        ss_min_angle_rad: conditioning threshold of an SS triangle (see :func:`ss_condition`).
    """
    v = np.asarray(vis, dtype=bool)
    c = np.asarray(comm, dtype=bool)
    c = c | c.T
    sh = np.asarray(shape, dtype=float)
    n = v.shape[0]
    if v.shape != (n, n) or c.shape != (n, n) or sh.shape != (n, 2):
        raise ValueError("vis and comm must be (N, N) and shape (N, 2)")
    act = np.ones(n, dtype=bool)
    act[list(lost)] = False
    if not (0 <= root < n) or not act[root]:
        raise ValueError(f"root {root} is not an active vehicle")
    cst = np.zeros((n, n)) if cost is None else np.asarray(cost, dtype=float)
    dist = np.hypot(sh[:, None, 0] - sh[None, :, 0], sh[:, None, 1] - sh[None, :, 1])
    # visibility spanning tree (edge i -> k when k sees i), breadth first from the root
    lead_adj = v.T & act[:, None] & act[None, :]
    vdepth = bfs_depth(lead_adj, root, act)
    cdepth = bfs_depth(c, root, act)
    mode = ["lost" if not act[k] else "vl" for k in range(n)]
    leaders: list[tuple[int, ...]] = [() for _ in range(n)]
    mode[root] = "root"
    for k in range(n):
        if act[k] and k != root and vdepth[k] > 0:
            cand = [i for i in np.flatnonzero(lead_adj[:, k]) if vdepth[i] == vdepth[k] - 1]
            parent = min(cand, key=lambda i: (dist[i, k], i))
            leaders[k] = (int(parent),)
            mode[k] = "sb"
    failures: list[int] = []
    order = sorted(
        (k for k in range(n) if act[k] and k != root),
        key=lambda k: (
            cdepth[k] if cdepth[k] >= 0 else n + 1,
            vdepth[k] if vdepth[k] >= 0 else n,
            dist[root, k],
            k,
        ),
    )
    placed = {root}
    for k in order:
        dk = int(cdepth[k])
        p_k = []
        if dk >= 0:
            p_k = [
                int(i)
                for i in np.flatnonzero(v[k] & act)
                if i != k and int(cdepth[i]) in (dk, dk - 1)
            ]
        placed.add(k)
        if not p_k:
            failures.append(k)
            continue
        # candidates already placed (processed earlier) that do not follow k: acyclic, shallow
        cands = [i for i in p_k if i in placed]
        if len(cands) < 2:
            continue
        below = _descendants(leaders, k)
        cands = [i for i in cands if i not in below]
        if len(cands) < 2:
            continue
        now = _graph_depths(leaders, mode)
        s_k = sorted(cands, key=lambda i: (cst[i, k], now[i], dist[i, k], i))
        i = s_k[0]
        for j in s_k[1:]:
            if ss_condition(sh, i, j, k, ss_min_angle_rad):
                leaders[k] = (i, j)
                mode[k] = "ss"
                break
    depth = _graph_depths(leaders, mode)
    return ControlGraph(
        root=root,
        mode=tuple(mode),
        leaders=tuple(leaders),
        depth=tuple(depth),
        comm_depth=tuple(int(x) for x in cdepth),
        failures=tuple(sorted(failures)),
    )


def _rank(g: ControlGraph, shape: FloatArray) -> tuple[float, ...]:
    act = [d for d in g.depth if d >= 0]
    n_vl = sum(1 for m in g.mode if m == "vl")
    return (len(g.failures) + n_vl, g.max_depth, sum(act), -float(shape[g.root, 0]), g.root)


def choose_leader(
    vis: ArrayLike,
    comm: ArrayLike,
    shape: ArrayLike,
    lost: frozenset[int] | set[int] = frozenset(),
    cost: ArrayLike | None = None,
    ss_min_angle_rad: float = math.radians(25.0),
) -> ControlGraph:
    """The graph of the best leader among the active vehicles: fewest failures (and ``vl``
    vehicles), then smallest graph depth (both exact: every candidate that could do better
    by its bound is assigned).  Among leaders reaching that minimum, the first in the order
    (smallest summed visibility depth, most forward slot, lowest index) is taken, and among
    the assigned ones the smallest summed depth."""
    sh = np.asarray(shape, dtype=float)
    n = sh.shape[0]
    v = np.asarray(vis, dtype=bool) & ~np.eye(n, dtype=bool)
    c = np.asarray(comm, dtype=bool)
    c = c | c.T
    act = np.ones(n, dtype=bool)
    act[list(lost)] = False
    lead_adj = v.T & act[:, None] & act[None, :]
    # Cheap bounds per candidate: the failures + vl count is exact from two BFS (vl: not
    # reachable in the visibility graph; failure: the seed's P_k empty), and every chain of
    # leaders is a path of the visibility graph, so each vehicle's depth is at least its
    # visibility depth (graph depth >= eccentricity, summed depth >= summed visibility depths).
    # Full assignments only for candidates whose bound can still beat the best.
    bounds = []
    for r in np.flatnonzero(act):
        r = int(r)
        vd = bfs_depth(lead_adj, r, act)
        cd = bfs_depth(c, r, act)
        ok_cd = (cd[None, :] == cd[:, None]) | (cd[None, :] == cd[:, None] - 1)
        has_p = np.any(v & act[None, :] & ok_cd & (cd[:, None] >= 0), axis=1)
        bad = act & ~has_p
        bad[r] = False
        unseen = act & (vd < 0)
        n_bad = int(np.count_nonzero(bad | unseen))
        # (a chain may end at a "vl" vehicle instead of the root: no depth bound then)
        if unseen.any():
            bounds.append(((n_bad, 0, 0), r))
        else:  # each vehicle's depth is at least its visibility depth
            bounds.append(((n_bad, int(vd.max()), int(vd[act].sum())), r))
    bounds.sort(key=lambda x: (x[0], -float(sh[x[1], 0]), x[1]))
    best: ControlGraph | None = None
    for bound, r in bounds:
        if best is not None and bound[:2] >= _rank(best, sh)[:2]:
            break  # sorted by bound: no later candidate has fewer failures or a smaller depth
        g = assign_control_graph(v, c, sh, r, lost, cost, ss_min_angle_rad)
        if best is None or _rank(g, sh) < _rank(best, sh):
            best = g
    if best is None:
        return ControlGraph(-1, ("lost",) * n, ((),) * n, (-1,) * n, (-1,) * n, ())
    return best


def reassign(
    vis: ArrayLike,
    comm: ArrayLike,
    shape: ArrayLike,
    lost: frozenset[int] | set[int],
    previous: ControlGraph | None = None,
    cost: ArrayLike | None = None,
    ss_min_angle_rad: float = math.radians(25.0),
) -> ControlGraph:
    """New graph without the ``lost`` vehicles (their links cut, not usable as leaders).

    The previous root stays leader when it is still active (no needless switching); otherwise
    (or without a previous graph) :func:`choose_leader` picks the leader of minimal depth.
    """
    lost = frozenset(int(k) for k in lost)
    if previous is not None and previous.root >= 0 and previous.root not in lost:
        return assign_control_graph(vis, comm, shape, previous.root, lost, cost, ss_min_angle_rad)
    return choose_leader(vis, comm, shape, lost, cost, ss_min_angle_rad)


# ============================================================================================
# 2. follower laws and the per-step controller
# ============================================================================================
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


# ============================================================================================
# 3. planning mode
# ============================================================================================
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


def _task_graphs(spec: MissionSpec, ids: list[str]) -> tuple[BoolArray, BoolArray]:
    """Explicit graphs from the mission (``visibility``/``communication``), or all-true."""
    task = spec.task
    n = len(ids)
    idx = {vid: k for k, vid in enumerate(ids)}
    vis = np.ones((n, n), dtype=bool)
    comm = np.ones((n, n), dtype=bool)
    if task.get("visibility"):
        vis[:] = False
        for k_id, seen in task["visibility"].items():
            for i_id in seen:
                vis[idx[k_id], idx[i_id]] = True
    if task.get("communication"):
        comm[:] = False
        for a, b in task["communication"]:
            comm[idx[a], idx[b]] = comm[idx[b], idx[a]] = True
    np.fill_diagonal(vis, False)
    np.fill_diagonal(comm, False)
    return vis, comm


def build_controller(
    spec: MissionSpec, vl: VirtualLeader, slots: FloatArray
) -> LeaderFollowerController:
    """The controller of a ``leader_follower`` mission over the virtual leader ``vl``
    (``slots`` relative to it, mission order)."""
    task = spec.task
    ids = [v.id for v in spec.vehicles]
    vis, comm = _task_graphs(spec, ids)
    sensing = task.get("sensing") or {}
    ctl = LeaderFollowerController(
        [v.envelope for v in spec.vehicles],
        slots,
        [v.initial.up_m for v in spec.vehicles],
        vl,
        vis,
        comm,
        sensor_range_m=sensing.get("range_m"),
        sensor_half_fov_rad=sensing.get("half_fov_rad", math.pi),
        comm_range_m=task.get("comm_range_m"),
    )
    if task.get("leader"):
        ctl.set_root(ids.index(task["leader"]))
    return ctl


class LeaderFollowerPlanner(ClosedLoopPlanner):
    """A ``leader_follower`` mission as shape (c) of the engine's contract
    (:class:`planner.engine.problem.ClosedLoopPlanner`): the reference is the virtual leader, a
    rigid virtual structure over the same slots (:class:`FormationProblem`, voted by the engine);
    the closed loop flies the follower laws along it on the kinematic model, with the mission's
    scheduled link losses and reassignment.

    Why not the agent protocol: a follower's command depends on its leaders' states, not only
    on its own and the shared state.  The guarantee instead: every command is projected into
    its envelope (:func:`planner.tracking.project_setpoint`), positions integrate the commands
    exactly, and a run whose vehicles come closer than ``min_separation_m`` is refused.

    Attributes:
        spec: the mission.
        ids: vehicle ids, mission order.
        shape: the formation's shape as recorded in ``extras['shapes']``.
        setup: the virtual structure's setup (waypoints, slots, wind, dt).
        dt_s: sample period, s.
    """

    def __init__(self, spec: MissionSpec) -> None:
        """Set up the virtual leader of ``spec`` (a ``leader_follower`` mission).

        Args:
            spec: the validated mission.

        Raises:
            InfeasibleStartError: the virtual leader cannot start safely.
        """
        from planner.problems.rigid_formation.setup import setup_from_spec, slots_array

        task = spec.task
        self.spec = spec
        self.ids = [v.id for v in spec.vehicles]
        offsets = task["offsets"]
        mslots = slots_array(self.ids, offsets)
        self.shape: dict[str, Any] = {
            "from_waypoint": 0,
            "offsets": {k: dict(offsets[k]) for k in self.ids},
        }
        vs_task = {**task, "type": "leader_follower"}
        self.setup = setup_from_spec(
            replace(spec, task=vs_task), mslots[None], [0], [0], [self.shape], False, 0.0
        )
        self.dt_s = self.setup.dt

    def reference(self) -> Problem[Any]:
        """The virtual leader's problem (a fresh :class:`FormationProblem`)."""
        from planner.problems.rigid_formation.problem import FormationProblem

        return FormationProblem(self.setup)

    def to_plan(self, result: RunResult[Any], planning: dict[str, Any]) -> Plan:
        """Fly the laws along the virtual leader of ``result``; the plan of their commands.

        Args:
            result: the finished run of :meth:`reference`.
            planning: the engine's statistics of that run (``mode``, ``cpu_s``).

        Raises:
            InfeasibleStartError: vehicles closer than ``min_separation_m`` anywhere in the
                closed-loop run (named with the time).
        """
        import time

        spec, ids, setup = self.spec, self.ids, self.setup
        task = spec.task
        states = result.shared
        t_vl = float(planning["cpu_s"])
        vl = VirtualLeader(
            np.array([s.t for s in states]),
            np.array([s.north for s in states]),
            np.array([s.east for s in states]),
            np.array([s.psi for s in states]),
            np.array([s.v for s in states]),
            np.array([s.u for s in states]),
            setup.wind,
        )
        slots = setup.phases[0]  # relative to the structure centre (the virtual leader)
        ctl = build_controller(spec, vl, slots)
        initial = [
            FlightState(
                0.0,
                v.initial.north_m,
                v.initial.east_m,
                v.initial.up_m,
                v.initial.heading_rad,
                v.initial.airspeed_mps,
                0.0,
            )
            for v in spec.vehicles
        ]
        losses = [(float(x["at_s"]), ids.index(x["vehicle"])) for x in task.get("losses") or []]
        t1 = time.process_time()
        duration = float(vl.t_s[-1])
        log = run_closed_loop(ctl, initial, setup.dt, duration, losses)
        t_cl = time.process_time() - t1
        ap = closest_approach(log.t, log.north, log.east, log.up)
        sep = (ap.distance_m, *ap.between, ap.t_s)
        need = float(task.get("min_separation_m", 0.0))
        if sep[0] < need:
            raise InfeasibleStartError(
                f"vehicles {ids[sep[1]]!r} and {ids[sep[2]]!r} come within {sep[0]:.1f} m of "
                f"each other at t = {sep[3]:.1f} s (min_separation_m {need:g})"
            )
        vehicles = []
        for k, v in enumerate(spec.vehicles):
            tr = Track(
                t_s=log.t,
                north_m=log.north[:, k],
                east_m=log.east[:, k],
                up_m=log.up[:, k],
                heading_rad=wrap_pi(log.heading[:, k]),
                airspeed_mps=log.v[:, k],
                turn_rate_rps=log.w[:, k],
            )
            vehicles.append(VehiclePlan(v.id, v.sysid, v.airframe, v.envelope, tr))
        steps = len(log.t) - 1
        cpu = t_vl + t_cl
        stats = {
            "mode": planning["mode"],
            "steps": steps,
            "fallback_steps": result.fallback_steps,
            "waypoints_reached": int(states[-1].wp),
            "completed": bool(states[-1].wp >= len(setup.waypoints)),
            "cpu_s": cpu,
            "cpu_virtual_leader_s": t_vl,
            "cpu_closed_loop_s": t_cl,
            "cpu_per_step_s": cpu / max(steps, 1),
            "real_time_factor": steps * setup.dt / cpu if cpu > 0 else float("inf"),
            **result.traffic.per_step(),
        }
        cx, cy = setup.centre
        extras: dict[str, Any] = {
            "shapes": [self.shape],
            "leader_follower": {
                "virtual_leader": {
                    "t_s": vl.t_s.tolist(),
                    "north_m": vl.north_m.tolist(),
                    "east_m": vl.east_m.tolist(),
                    "heading_rad": vl.heading_rad.tolist(),
                    "airspeed_mps": vl.airspeed_mps.tolist(),
                    "turn_rate_rps": vl.turn_rate_rps.tolist(),
                },
                "structure_centre": {"forward_m": cx, "right_m": cy},
                "waypoints": [
                    {"north_m": float(a), "east_m": float(b)} for a, b in setup.waypoints
                ],
                "losses": [{"vehicle": ids[k], "at_s": t} for t, k in losses],
                "graphs": [{"t_s": t, **g.to_dict(ids)} for t, g in log.graphs],
                "min_separation": {
                    "distance_m": sep[0],
                    "between": [ids[sep[1]], ids[sep[2]]] if sep[1] >= 0 else [],
                    "t_s": sep[3],
                    "required_m": need,
                },
            },
            "planning": stats,
        }
        return Plan(spec.name, dict(spec.origin), setup.dt, vehicles, extras)


def build_leader_follower(spec: MissionSpec) -> LeaderFollowerPlanner:
    """Builder for :data:`planner.engine.registry.BUILDERS` (``type: leader_follower``).

    Args:
        spec: the validated mission.
    """
    return LeaderFollowerPlanner(spec)


def controller_from_plan(plan: Plan, spec: MissionSpec) -> LeaderFollowerController:
    """A fresh controller for closed-loop flight of a planned ``leader_follower`` mission
    (virtual leader and slots from the plan's extras, graphs and gains from the mission)."""
    lf = plan.extras["leader_follower"]
    r = lf["virtual_leader"]
    wind = plan.extras.get("wind") or {}
    vl = VirtualLeader(
        np.asarray(r["t_s"], float),
        np.asarray(r["north_m"], float),
        np.asarray(r["east_m"], float),
        np.asarray(r["heading_rad"], float),
        np.asarray(r["airspeed_mps"], float),
        np.asarray(r["turn_rate_rps"], float),
        (float(wind.get("north_mps", 0.0)), float(wind.get("east_mps", 0.0))),
    )
    c = lf["structure_centre"]
    offsets = spec.task["offsets"]
    slots = np.array(
        [
            [offsets[v.id]["forward_m"] - c["forward_m"], offsets[v.id]["right_m"] - c["right_m"]]
            for v in spec.vehicles
        ]
    )
    return build_controller(spec, vl, slots)

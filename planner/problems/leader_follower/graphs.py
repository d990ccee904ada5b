"""Control graphs of a leader-follower formation (seed 004): who follows whom.

The seed's "Graph assignment algorithm" (CGA).  From a visibility graph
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
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planner.core.frames import wrap_pi

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Modes of a vehicle in a control graph.
MODES = ("root", "sb", "ss", "vl", "lost")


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

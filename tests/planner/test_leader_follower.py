"""Leader-follower formations (seed 004): control-graph assignment, reassignment, SB/SS laws.

The closed-loop tests fly the per-step controller on unicycles written here (airspeed and turn
rate slew towards the command at the envelope's acceleration and turn-acceleration limits,
integrated in 20 substeps per control period), not on the planner's own kinematic model.
"""

from __future__ import annotations

import math
import subprocess
import sys
from dataclasses import replace
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mission.errors import InputError
from mission.planfile import read_plan
from mission.schema import load_mission, parse_mission_text
from planner.core.envelope import admissibility
from planner.core.spec import MissionSpec
from planner.engine.problem import InfeasibleStartError
from planner.engine.registry import plan_mission
from planner.problems.leader_follower.controller import (
    FlightState,
    LeaderFollowerController,
    loiter_radius,
)
from planner.problems.leader_follower.graphs import (
    ControlGraph,
    assign_control_graph,
    bfs_depth,
    choose_leader,
    reassign,
    ss_condition,
    visibility_from_geometry,
)
from planner.problems.leader_follower.problem import controller_from_plan

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "leader_follower_c172p_5.yaml"

#: the example's chevron (forward_m, right_m), mission order a..e
CHEVRON = np.array([[0, 0], [-60, -60], [-60, 60], [-120, -120], [-120, 120]], dtype=float)


# --------------------------------------------------------------------------------------------
# graph assignment
# --------------------------------------------------------------------------------------------
def _chevron_graphs() -> tuple[np.ndarray, np.ndarray]:
    # heading north: forward = north, right = east
    vis = visibility_from_geometry(CHEVRON[:, 0], CHEVRON[:, 1], np.zeros(5), 400.0, 1.92)
    comm = np.ones((5, 5), dtype=bool)
    np.fill_diagonal(comm, False)
    return vis, comm


def _check_invariants(g: ControlGraph, vis: np.ndarray, comm: np.ndarray, shape, lost) -> None:
    """What every assignment must satisfy, whatever the graphs."""
    n = g.n
    act = np.array([k not in lost for k in range(n)])
    assert g.mode[g.root] == "root" and g.depth[g.root] == 0
    cdepth = bfs_depth(comm | comm.T, g.root, act)
    vdepth = bfs_depth(vis.T & act[:, None] & act[None, :], g.root, act)
    assert tuple(int(x) for x in cdepth) == g.comm_depth
    for k in range(n):
        ls = g.leaders[k]
        if not act[k]:
            assert g.mode[k] == "lost" and ls == () and g.depth[k] == -1
            continue
        # a follower only follows active vehicles it can see
        for i in ls:
            assert act[i] and vis[k, i] and i != k
        if g.mode[k] == "sb":
            assert len(ls) == 1
            assert vdepth[ls[0]] == vdepth[k] - 1  # an edge of the BFS spanning tree
        elif g.mode[k] == "ss":
            assert len(ls) == 2 and ss_condition(shape, ls[0], ls[1], k, math.radians(25))
            for i in ls:  # the seed's candidate set P_k: depths d_k and d_k - 1
                assert g.comm_depth[i] in (g.comm_depth[k], g.comm_depth[k] - 1)
        elif g.mode[k] == "vl":
            assert ls == () and vdepth[k] < 0  # nobody to follow
        if ls:
            assert g.depth[k] == 1 + max(g.depth[i] for i in ls)
        # failure <=> the seed's P_k is empty
        dk = g.comm_depth[k]
        p_k = [
            i
            for i in range(n)
            if i != k and act[i] and vis[k, i] and dk >= 0 and g.comm_depth[i] in (dk, dk - 1)
        ]
        assert (k in g.failures) == (k != g.root and not p_k)
    # acyclic: Kahn's algorithm removes every vehicle
    h = g.adjacency().astype(int)
    indeg = h.sum(axis=0)
    free = [k for k in range(n) if indeg[k] == 0]
    removed = 0
    while free:
        u = free.pop()
        removed += 1
        for v in np.flatnonzero(h[u]):
            indeg[v] -= 1
            if indeg[v] == 0:
                free.append(int(v))
    assert removed == n


def test_assignment_on_the_chevron():
    """The seed's algorithm on the example: SB from the visibility tree, SS where the
    triangle allows; ``d`` is collinear with ``a`` and ``b`` (eps != 0 but singular)."""
    vis, comm = _chevron_graphs()
    g = assign_control_graph(vis, comm, CHEVRON, 0)
    assert g.mode == ("root", "sb", "ss", "ss", "ss")
    assert g.leaders == ((), (0,), (0, 1), (0, 2), (0, 1))
    assert g.depth == (0, 1, 2, 3, 2) and g.max_depth == 3 and g.failures == ()
    h = g.adjacency()
    assert h[0, 1] == 1 and h[0, 2] == h[1, 2] == 1 and h.sum() == 7
    _check_invariants(g, vis, comm, CHEVRON, frozenset())
    # the same graphs always give the same assignment (pure function)
    assert assign_control_graph(vis, comm, CHEVRON, 0) == g


def test_ss_condition_eps_and_conditioning():
    """eps_ijk = 0 (k between i and j) and any collinear triple are refused; a right angle is
    accepted."""
    line = np.array([[0.0, 0.0], [100.0, 0.0], [50.0, 0.0], [200.0, 0.0], [50.0, 50.0]])
    assert not ss_condition(line, 0, 1, 2, math.radians(25))  # eps = 0
    assert not ss_condition(line, 0, 1, 3, math.radians(25))  # collinear outside: eps != 0
    assert ss_condition(line, 0, 1, 4, math.radians(25))  # 90 degrees at k


def test_assignment_failures_reported():
    """A vehicle without communication to the team is a failure (the seed's P_k = {}); one that
    sees nobody tracks its own slot of the virtual leader path."""
    vis, comm = _chevron_graphs()
    comm2 = comm.copy()
    comm2[4, :] = comm2[:, 4] = False
    g = assign_control_graph(vis, comm2, CHEVRON, 0)
    assert g.failures == (4,) and g.comm_depth[4] == -1
    assert g.mode[4] == "sb"  # it can still see its tree parent: keeps the SB edge
    vis2 = vis.copy()
    vis2[3, :] = False
    g2 = assign_control_graph(vis2, comm, CHEVRON, 0)
    assert g2.mode[3] == "vl" and 3 in g2.failures
    _check_invariants(g2, vis2, comm, CHEVRON, frozenset())


@st.composite
def _graphs(draw):
    n = draw(st.integers(2, 9))
    pts = draw(
        st.lists(
            st.tuples(st.integers(-6, 6), st.integers(-6, 6)), min_size=n, max_size=n, unique=True
        )
    )
    shape = 40.0 * np.array(pts, dtype=float)
    vis = np.array(draw(st.lists(st.booleans(), min_size=n * n, max_size=n * n))).reshape(n, n)
    c = np.array(draw(st.lists(st.booleans(), min_size=n * n, max_size=n * n))).reshape(n, n)
    np.fill_diagonal(vis, False)
    c = c | c.T
    np.fill_diagonal(c, False)
    lost = frozenset(draw(st.sets(st.integers(0, n - 1), max_size=n - 1)))
    root = draw(st.sampled_from([k for k in range(n) if k not in lost]))
    return shape, vis, c, lost, root


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_graphs())
def test_assignment_invariants_on_random_graphs(case):
    """Any graphs: leaders visible and active, SB edges from the BFS tree, SS triangles
    conditioned, failures exactly where P_k is empty, acyclic with consistent depths."""
    shape, vis, comm, lost, root = case
    g = assign_control_graph(vis, comm, shape, root, lost)
    _check_invariants(g, vis, comm, shape, lost)


def test_reassign_when_the_leader_is_lost_picks_a_minimal_depth_leader():
    vis, comm = _chevron_graphs()
    g0 = assign_control_graph(vis, comm, CHEVRON, 0)
    g1 = reassign(vis, comm, CHEVRON, {0}, g0)
    assert g1.root != 0 and g1.mode[0] == "lost"
    assert all(0 not in ls for ls in g1.leaders)
    _check_invariants(g1, vis, comm, CHEVRON, frozenset({0}))
    # brute force: no other leader gives a shallower graph without failures
    depths = []
    for r in range(1, 5):
        g = assign_control_graph(vis, comm, CHEVRON, r, {0})
        if not g.failures and "vl" not in g.mode:
            depths.append(g.max_depth)
    assert g1.max_depth == min(depths) and not g1.failures
    # a follower lost: the leader stays, nobody follows the lost one
    g2 = reassign(vis, comm, CHEVRON, {2}, g0)
    assert g2.root == 0 and g2.mode[2] == "lost" and all(2 not in ls for ls in g2.leaders)
    _check_invariants(g2, vis, comm, CHEVRON, frozenset({2}))
    # choose_leader is what reassign falls back on
    assert choose_leader(vis, comm, CHEVRON, {0}) == g1


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_graphs())
def test_reassignment_depth_is_minimal_on_random_graphs(case):
    shape, vis, comm, lost, _ = case
    g = reassign(vis, comm, shape, lost)
    _check_invariants(g, vis, comm, shape, lost)
    best = min(
        (len(h.failures) + h.mode.count("vl"), h.max_depth)
        for h in (
            assign_control_graph(vis, comm, shape, r, lost)
            for r in range(len(shape))
            if r not in lost
        )
    )
    assert (len(g.failures) + g.mode.count("vl"), g.max_depth) == best


# --------------------------------------------------------------------------------------------
# closed loop on unicycles with the envelope's rate limits
# --------------------------------------------------------------------------------------------
@lru_cache(maxsize=2)
def _planned(wind: tuple[float, float] = (0.0, 0.0)):
    """The example planned without losses (the virtual leader the closed loop follows)."""
    spec = load_mission(EXAMPLE)
    from planner.core.spec import WindSpec

    task = {**spec.task, "losses": []}
    spec = replace(spec, task=task, wind=WindSpec(*wind) if any(wind) else None)
    return spec, plan_mission(spec, distributed=False)


def _fly(
    spec: MissionSpec,
    ctl: LeaderFollowerController,
    cut: tuple[float, int] | None,
    duration_s: float,
    period_s: float = 0.5,
    perturb: np.ndarray | None = None,
    wind: tuple[float, float] = (0.0, 0.0),
):
    """Unicycles slewing to the commands within the rate limits: (t, commands (V, omega, up),
    positions (north, east, up), headings, [(t, graph) at each change])."""
    envs = [v.envelope for v in spec.vehicles]
    n = len(envs)
    x = np.array(
        [
            [
                v.initial.north_m,
                v.initial.east_m,
                v.initial.up_m,
                v.initial.heading_rad,
                v.initial.airspeed_mps,
                0.0,
            ]
            for v in spec.vehicles
        ]
    )
    if perturb is not None:
        x += perturb
    sub = 20
    h = period_s / sub
    steps = round(duration_s / period_s)
    cmds = np.zeros((steps, n, 3))
    pos = np.zeros((steps, n, 3))
    hdg = np.zeros((steps, n))
    graphs = []
    lost: set[int] = set()

    def states(t: float) -> list[FlightState]:
        return [FlightState(t, *x[k]) for k in range(n)]

    ctl.reset(states(0.0), period_s)
    for s in range(steps):
        t = s * period_s
        if cut is not None and t >= cut[0]:
            lost.add(cut[1])
        meas = states(t)
        g = ctl.update_graph(meas, frozenset(lost))
        if not graphs or graphs[-1][1] is not g:
            graphs.append((t, g))
        out = ctl.step(meas, g)
        for k, c in enumerate(out):
            cmds[s, k] = (c.airspeed_mps, c.turn_rate_rps, c.up_m)
        pos[s] = x[:, :3]
        hdg[s] = x[:, 3]
        for _ in range(sub):
            for k in range(n):
                e = envs[k]
                dv = np.clip(cmds[s, k, 0] - x[k, 4], -e.accel_max_mps2 * h, e.accel_max_mps2 * h)
                dw = np.clip(
                    cmds[s, k, 1] - x[k, 5], -e.turn_accel_max_rps2 * h, e.turn_accel_max_rps2 * h
                )
                x[k, 4] += dv
                x[k, 5] += dw
                x[k, 3] += x[k, 5] * h
                x[k, 0] += (x[k, 4] * math.cos(x[k, 3]) + wind[0]) * h
                x[k, 1] += (x[k, 4] * math.sin(x[k, 3]) + wind[1]) * h
                # altitude: first order towards the command within the climb limit
                dz = np.clip(
                    cmds[s, k, 2] - x[k, 2], -e.climb_rate_max_mps * h, e.climb_rate_max_mps * h
                )
                x[k, 2] += dz
    t = np.arange(steps) * period_s
    return t, cmds, pos, hdg, graphs


def _violations(spec: MissionSpec, t: np.ndarray, cmds: np.ndarray) -> int:
    bad = 0
    for k, v in enumerate(spec.vehicles):
        a = admissibility(v.envelope, t, cmds[:, k, 0], cmds[:, k, 1])
        bad += int(np.count_nonzero(~a.ok))
    return bad


def _min_separation(pos: np.ndarray) -> float:
    d = np.linalg.norm(pos[:, :, None, :] - pos[:, None, :, :], axis=-1)
    n = pos.shape[1]
    d[:, np.arange(n), np.arange(n)] = np.inf
    return float(d.min())


def _slot_errors(pos: np.ndarray, heading: np.ndarray, root: int, members: list[int], slots):
    """Per sample and member: distance from its slot relative to the root (root frame), m."""
    c, s = np.cos(heading), np.sin(heading)
    out = []
    for k in members:
        dn = pos[:, k, 0] - pos[:, root, 0]
        de = pos[:, k, 1] - pos[:, root, 1]
        f = dn * c + de * s
        r = -dn * s + de * c
        want = slots[k] - slots[root]
        out.append(np.hypot(f - want[0], r - want[1]))
    return np.array(out).T


@pytest.mark.parametrize("wind", [(0.0, 0.0), (3.0, -4.0)])
def test_closed_loop_leader_cut_reforms_without_violation(wind):
    """Cut the leader's link at 120 s (mid-turn): a new leader is assigned, the other four
    re-form under the new graph, every command of every vehicle is admissible, separation is
    kept and the lost vehicle loiters.  The followers start off their slots (up to 25 m,
    3 degrees, 1.5 m/s) so the laws have errors to close."""
    spec, plan = _planned(wind)
    ctl = controller_from_plan(plan, spec)
    rng = np.random.default_rng(7)
    pert = np.zeros((5, 6))
    pert[1:, 0:2] = rng.uniform(-25, 25, (4, 2))
    pert[1:, 3] = np.radians(rng.uniform(-3, 3, 4))
    pert[1:, 4] = rng.uniform(-1.5, 1.5, 4)
    t, cmds, pos, hdg, graphs = _fly(spec, ctl, (120.0, 0), 270.0, perturb=pert, wind=wind)
    assert _violations(spec, t, cmds) == 0
    # graphs: the first with root a, then one without a, none following a
    assert graphs[0][1].root == 0
    after = [g for tt, g in graphs if tt >= 120.0]
    assert after and all(g.root != 0 and g.mode[0] == "lost" for g in after)
    assert all(0 not in ls for g in after for ls in g.leaders)
    # separation: 3-D, all pairs, the loitering vehicle included
    assert _min_separation(pos) >= 40.0
    # horizontal separation of the team that stays in formation
    assert _min_separation(pos[:, 1:, :2]) >= 60.0
    # re-formed: the last 40 s, every member within 6 m of its slot about the new root
    root = after[-1].root
    heading = hdg[:, root]  # the formation frame is the leader's (air) heading
    members = [k for k in range(1, 5) if k != root]
    slots = ctl.slots
    err = _slot_errors(pos, heading, root, members, slots)
    tail = t >= t[-1] - 40.0
    assert float(err[tail].max()) < 6.0, err[tail].max(axis=0)
    # ... and they had errors to close before the cut: the laws converge
    assert float(err[0].max()) > 15.0
    # the lost vehicle loiters: the last 60 s on the failsafe's circle, joined on a tangent
    # where it was lost (centre one radius to the right of its course then)
    k_cut = int(np.searchsorted(t, 120.0))
    r, _ = loiter_radius(spec.vehicles[0].envelope, 40.0)
    h = hdg[k_cut, 0]
    centre = pos[k_cut, 0, :2] + r * np.array([-np.sin(h), np.cos(h)])
    d = np.hypot(*(pos[t >= t[-1] - 60.0, 0, :2] - centre).T)
    assert np.all(np.abs(d - r) < 0.1 * r), (d.min(), d.max(), r)


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.integers(0, 4),
    st.floats(20.0, 100.0),
    st.floats(5.0, 40.0),
    st.integers(0, 2**31 - 1),
)
def test_closed_loop_random_losses_never_violate_the_envelope(who, t_cut, err_m, seed):
    """Any vehicle cut at any time, followers started up to ``err_m`` off their slots, a
    control period of 0.2 s: zero envelope violations on every command stream."""
    spec, plan = _planned()
    ctl = controller_from_plan(plan, spec)
    rng = np.random.default_rng(seed)
    pert = np.zeros((5, 6))
    pert[:, 0:2] = rng.uniform(-err_m, err_m, (5, 2))
    pert[:, 3] = np.radians(rng.uniform(-5, 5, 5))
    t, cmds, _, _, graphs = _fly(spec, ctl, (t_cut, who), 120.0, period_s=0.2, perturb=pert)
    assert _violations(spec, t, cmds) == 0
    assert graphs[-1][1].mode[who] == "lost"


# --------------------------------------------------------------------------------------------
# planning mode, CLI, schema
# --------------------------------------------------------------------------------------------
def test_example_plans_and_verifies(tmp_path):
    """`skyform plan` then `skyform verify` on the example: compliant, with the reassignment
    recorded (new root without a), separation above the mission's minimum."""
    out = tmp_path / "lf.json"
    r = subprocess.run(
        [sys.executable, "-m", "mission", "plan", str(EXAMPLE), "-o", str(out), "--centralised"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    v = subprocess.run(
        [sys.executable, "-m", "mission", "verify", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert v.returncode == 0, v.stdout + v.stderr
    plan = read_plan(out)
    lf = plan.extras["leader_follower"]
    assert lf["graphs"][0]["root"] == "a"
    last = lf["graphs"][-1]
    assert last["t_s"] == pytest.approx(120.0) and last["root"] != "a"
    assert last["vehicles"]["a"]["mode"] == "lost"
    assert lf["min_separation"]["distance_m"] >= 40.0
    for vp in plan.vehicles:
        tr = vp.track
        assert admissibility(vp.envelope, tr.t_s, tr.airspeed_mps, tr.turn_rate_rps).all_ok
        # plans start at the vehicles' initial states
        assert tr.north_m[0] == pytest.approx(
            next(x for x in load_mission(EXAMPLE).vehicles if x.id == vp.id).initial.north_m
        )


def test_plan_refuses_lost_separation():
    spec = load_mission(EXAMPLE)
    task = {**spec.task, "min_separation_m": 70.0, "duration_max_s": 200.0}
    with pytest.raises(InfeasibleStartError, match="come within"):
        plan_mission(replace(spec, task=task), distributed=False)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (("  leader: a", "  leader: zz"), "'zz' is not a vehicle id"),
        (
            ("    - {vehicle: a, at_s: 120}", "    - {vehicle: q, at_s: 120}"),
            "'q' is not a vehicle",
        ),
        (("    - {vehicle: a, at_s: 120}", "    - {vehicle: a, at_s: 900}"), "not before"),
        (("  comm_range_m: 1000", "  comm_range_m: 1000\n  communication: [[a, b]]"), "not both"),
        (("    e: {forward_m: -120, right_m: 120}\n", ""), "no slot for vehicle(s) e"),
    ],
)
def test_schema_rejects_bad_leader_follower_blocks(edit, message):
    text = EXAMPLE.read_text()
    assert edit[0] in text
    with pytest.raises(InputError) as e:
        parse_mission_text(text.replace(edit[0], edit[1]), "lf.yaml")
    assert message in str(e.value)
    assert "lf.yaml:" in str(e.value)


def test_schema_converts_the_field_of_view():
    spec = load_mission(EXAMPLE)
    assert spec.task["sensing"]["half_fov_rad"] == pytest.approx(math.radians(110))
    assert spec.task["type"] == "leader_follower"


# --------------------------------------------------------------------------------------------
# the laws themselves
# --------------------------------------------------------------------------------------------
def _one_pair_controller(rel: tuple[float, float]) -> LeaderFollowerController:
    from planner.core.airframes import airframe
    from planner.problems.leader_follower.controller import VirtualLeader

    env = airframe("c172p").envelope
    t = np.array([0.0, 1000.0])
    vl = VirtualLeader(t, t * 40.0, 0 * t, 0 * t, 0 * t + 40.0, 0 * t)
    slots = np.array([[0.0, 0.0], list(rel)])
    return LeaderFollowerController(
        [env, env], slots, [300.0, 300.0], vl, ~np.eye(2, dtype=bool), ~np.eye(2, dtype=bool)
    )


@pytest.mark.parametrize("rel", [(-60.0, 60.0), (-60.0, -60.0), (-120.0, 0.0), (30.0, 80.0)])
def test_sb_law_at_the_slot_of_a_turning_leader_commands_the_rigid_motion(rel):
    """A follower exactly at its slot (forward a, right b) of a leader in a steady turn
    (V, U): the SB law asks the rigid-body motion of the slot, V_i = sqrt((V - b U)^2 + (a U)^2)
    and omega = U (planner.core.virtual_structure.rigid_motion), nothing to correct."""
    from planner.core.virtual_structure import rigid_motion

    ctl = _one_pair_controller(rel)
    v, u, psi = 40.0, 0.05, 0.3
    a, b = rel
    x, y, vi, wi = rigid_motion(np.array(a), np.array(b), v, u, 0.0, 0.0)
    c, s = math.cos(psi), math.sin(psi)
    leader = FlightState(5.0, 1000.0, 200.0, 300.0, psi, v, u)
    fol = FlightState(
        5.0,
        1000.0 + a * c - b * s,
        200.0 + a * s + b * c,
        300.0,
        psi + math.atan2(float(y), float(x)),
        float(vi),
        float(wi),
    )
    g = assign_control_graph(ctl.vis, ctl.comm, ctl.slots, 0)
    assert g.mode == ("root", "sb")
    ctl.reset([leader, fol], 0.5)
    cmd = ctl.step([leader, fol], g)[1]
    assert cmd.airspeed_mps == pytest.approx(float(vi), abs=1e-6)
    assert cmd.turn_rate_rps == pytest.approx(float(wi), abs=1e-6)
    assert cmd.mode == "sb" and cmd.leaders == (0,)


def test_first_command_without_reset_is_the_measured_state_projected():
    """No reset: the first command is the measured state clipped into the envelope (here a
    measured 27 m/s, below v_min 30, in a 0.3 rad/s turn: both clipped), never a jump."""
    ctl = _one_pair_controller((-60.0, 60.0))
    env = ctl.envs[1]
    lead = FlightState(0.0, 0.0, 0.0, 300.0, 0.0, 40.0, 0.0)
    slow = FlightState(0.0, -300.0, 500.0, 300.0, 2.0, 27.0, 0.3)
    g = assign_control_graph(ctl.vis, ctl.comm, ctl.slots, 0)
    cmd = ctl.step([lead, slow], g)[1]
    assert cmd.airspeed_mps == pytest.approx(env.v_min_mps)
    assert abs(cmd.turn_rate_rps) <= float(env.turn_rate_max(cmd.airspeed_mps))
    t = [0.0]
    v = [cmd.airspeed_mps]
    w = [cmd.turn_rate_rps]
    for k in range(1, 200):  # then it closes a 560 m error within the rate limits
        lead = FlightState(0.5 * k, 20.0 * k, 0.0, 300.0, 0.0, 40.0, 0.0)
        st_ = FlightState(0.5 * k, slow.north_m, slow.east_m, 300.0, slow.heading_rad, v[-1], w[-1])
        c = ctl.step([lead, st_], g)[1]
        t.append(0.5 * k)
        v.append(c.airspeed_mps)
        w.append(c.turn_rate_rps)
    assert admissibility(env, t, v, w).all_ok


@st.composite
def _missions(draw):
    """Random leader-follower missions: 3-6 c172p on distinct 60 m grid slots (altitudes
    stepped by rank), a right or left turn, random sensing and a random link cut."""
    from planner.core.airframes import airframe
    from planner.core.spec import InitialState, VehicleSpec

    n = draw(st.integers(3, 6))
    cells = draw(
        st.lists(
            st.tuples(st.integers(-3, 0), st.integers(-2, 2)), min_size=n, max_size=n, unique=True
        )
    )
    env = airframe("c172p").envelope
    vehicles = []
    offsets = {}
    for k, (r, c) in enumerate(cells):
        a, b = 60.0 * r, 60.0 * c
        vehicles.append(
            VehicleSpec(
                f"v{k}",
                k + 1,
                "c172p",
                env,
                InitialState(a, b, 300.0 + 30.0 * r, 0.0, 40.0),
                f"udpout:127.0.0.1:{15500 + k}",
            )
        )
        offsets[f"v{k}"] = {"forward_m": a, "right_m": b}
    turn = draw(st.sampled_from([-1.0, 1.0]))
    task = {
        "type": "leader_follower",
        "dt_s": 0.5,
        "duration_max_s": 120.0,
        "cruise_mps": 40.0,
        "acceptance_radius_m": 150.0,
        "waypoints": [{"north_m": 1500.0, "east_m": 0.0}, {"north_m": 2500, "east_m": turn * 2000}],
        "offsets": offsets,
        "sensing": {
            "range_m": draw(st.floats(150.0, 600.0)),
            "half_fov_rad": math.radians(draw(st.floats(60.0, 180.0))),
        },
        "comm_range_m": draw(st.floats(200.0, 2000.0)),
        "losses": [{"vehicle": f"v{draw(st.integers(0, n - 1))}", "at_s": draw(st.floats(5, 100))}],
        "min_separation_m": 0.0,
    }
    return MissionSpec(
        "random_lf", {"lat_deg": 47.0, "lon_deg": 8.0, "alt_m": 500.0}, tuple(vehicles), None, task
    )


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_missions())
def test_random_missions_plan_with_zero_violations(spec):
    """Planning mode on random missions: every sample admissible and `skyform verify`'s
    kinematic consistency holds; the cut vehicle is lost in the last graph."""
    from mission.verify.plan import verify_plan

    plan = plan_mission(spec, distributed=False)
    for vp in plan.vehicles:
        tr = vp.track
        assert admissibility(vp.envelope, tr.t_s, tr.airspeed_mps, tr.turn_rate_rps).all_ok
    assert verify_plan(plan).ok
    lost = spec.task["losses"][0]["vehicle"]
    last_mode = plan.extras["leader_follower"]["graphs"][-1]["vehicles"][lost]["mode"]
    t_end = float(plan.vehicles[0].track.t_s[-1])
    # a cut takes effect at the first control step at or after its time; a cut at the last
    # sample (the goal reached at that very step: hypothesis found at_s = t_end = 96.5) has no
    # step after it, so it is "before the end" only when strictly earlier
    if spec.task["losses"][0]["at_s"] < t_end:
        assert last_mode == "lost"
    else:  # the plan ended (goal reached) at or before the scheduled cut
        assert last_mode != "lost"


def test_distributed_and_centralised_plans_are_identical():
    """The virtual leader from either engine is the same, so is everything built on it."""
    spec = load_mission(EXAMPLE)
    spec = replace(spec, task={**spec.task, "duration_max_s": 60.0})
    a = plan_mission(spec, distributed=True)
    b = plan_mission(spec, distributed=False)
    for va, vb in zip(a.vehicles, b.vehicles, strict=True):
        for name in ("north_m", "east_m", "airspeed_mps", "turn_rate_rps", "heading_rad"):
            assert np.array_equal(getattr(va.track, name), getattr(vb.track, name))
    assert a.extras["leader_follower"]["graphs"] == b.extras["leader_follower"]["graphs"]


def test_a_vehicle_lost_in_a_left_turn_loiters_counter_clockwise(tmp_path):
    """The example mirrored (a 90 degree left turn): the leader cut mid-turn loiters on the
    circle the bridge would command, counter-clockwise, centred one radius to the left of its
    course where it was lost (a clockwise circle joined from a left turn is the bank reversal
    that made real ArduPlane capture inside r_min, issue 11)."""
    import yaml

    doc = yaml.safe_load(EXAMPLE.read_text())
    for v in doc["vehicles"]:
        v["initial"]["east_m"] = -v["initial"]["east_m"]
        v["initial"]["heading_deg"] = -v["initial"].get("heading_deg", 0.0) % 360.0
    m = doc["mission"]
    for w in m["waypoints"]:
        w["east_m"] = -w["east_m"]
    for o in m["offsets"].values():
        o["right_m"] = -o["right_m"]
    m["losses"] = []
    path = tmp_path / "mirrored.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    spec = load_mission(path)
    plan = plan_mission(spec, distributed=False)
    ctl = controller_from_plan(plan, spec)
    t, cmds, pos, hdg, _graphs = _fly(spec, ctl, (120.0, 0), 270.0)
    assert _violations(spec, t, cmds) == 0
    k_cut = int(np.searchsorted(t, 120.0))
    r, _ = loiter_radius(spec.vehicles[0].envelope, 40.0)
    h = hdg[k_cut, 0]
    centre = pos[k_cut, 0, :2] - r * np.array([-np.sin(h), np.cos(h)])  # left of the course
    tail = t >= t[-1] - 60.0
    d = np.hypot(*(pos[tail, 0, :2] - centre).T)
    assert np.all(np.abs(d - r) < 0.1 * r), (d.min(), d.max(), r)
    turn = np.diff(np.unwrap(hdg[tail, 0]))
    assert np.all(turn < 0)  # counter-clockwise: the heading only decreases

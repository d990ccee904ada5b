"""Radar deception reference generator: feasibility, LOS, recursion, examples (planner only)."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from _plans import example_plan
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mission.verify.plan import verify_plan
from planner.core.envelope import G0_MPS2, Envelope
from planner.core.frames import wrap_pi
from planner.core.plan import Plan
from planner.core.spec import InitialState, MissionSpec, VehicleSpec, WindSpec
from planner.engine.distributed import run
from planner.engine.problem import InfeasibleStartError
from planner.problems.radar_deception.agent import DeceptionAgent
from planner.problems.radar_deception.lattice import OPTIONS, LocalBackup
from planner.problems.radar_deception.phantom import Q_U, Q_V, PhantomModel, quant
from planner.problems.radar_deception.problem import (
    DeceptionResult,
    RadarDeceptionProblem,
    solve,
)

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"

#: LOS residual tolerance, rad: the UAVs are constructed on the line, so only rounding remains
LOS_TOL_RAD = 1e-9


def make_spec(
    phantom_env: Envelope,
    uav_envs: list[Envelope],
    radars: list[tuple[float, float, float]],
    phantom: tuple[float, float, float, float, float],
    goal: tuple[float, float, float],
    speeds: list[float],
    dt: float = 0.5,
    duration: float = 400.0,
    wind: tuple[float, float] | None = None,
) -> MissionSpec:
    """A mission with every UAV placed exactly on its LOS, parallel to the phantom (``speeds``
    are ground speeds lam * V; the initial airspeed and heading include the wind)."""
    n, e, u, hdg_deg, v = phantom
    p = np.array([n, e, u])
    vehicles = []
    for i, (r, vi, env) in enumerate(zip(radars, speeds, uav_envs, strict=True)):
        lam = vi / v
        q = np.array(r) + lam * (p - np.array(r))
        wn, we = wind or (0.0, 0.0)
        an = vi * math.cos(math.radians(hdg_deg)) - wn
        ae = vi * math.sin(math.radians(hdg_deg)) - we
        vehicles.append(
            VehicleSpec(
                f"v{i}",
                i + 1,
                "custom",
                env,
                InitialState(
                    float(q[0]), float(q[1]), float(q[2]), math.atan2(ae, an), math.hypot(an, ae)
                ),
                f"udpout:127.0.0.1:{14561 + i}",
            )
        )
    task = {
        "type": "radar_deception",
        "dt_s": dt,
        "duration_max_s": duration,
        "phantom": {
            "north_m": n,
            "east_m": e,
            "up_m": u,
            "heading_rad": math.radians(hdg_deg),
            "airspeed_mps": v,
            "envelope": phantom_env,
        },
        "goal": {"north_m": goal[0], "east_m": goal[1], "radius_m": goal[2]},
        "radars": [{"north_m": r[0], "east_m": r[1], "up_m": r[2]} for r in radars],
    }
    ws = WindSpec(*wind) if wind else None
    return MissionSpec(
        "t", {"lat_deg": 0.0, "lon_deg": 0.0, "alt_m": 0.0}, tuple(vehicles), ws, task
    )


PH_ENV = Envelope(150, 360, 440, math.radians(80), 5000, 20, 0.01)
UAV_ENV = Envelope(60, 85, 115, math.radians(45), 1500, 3, 0.02, climb_rate_max_mps=15)
RADARS = [(-20000, -10000, 0), (-15000, 25000, 0), (30000, -20000, 0), (50000, 45000, 0)]


def seed_spec(**kw: float) -> MissionSpec:
    return make_spec(
        PH_ENV,
        [UAV_ENV] * 4,
        RADARS,
        (0, 0, 3000, 0, 400),
        (45000, 55000, 1000),
        [94, 98, 103, 107],
        **kw,
    )


def assert_feasible(res: DeceptionResult) -> None:
    """Compliant by the independent verifier ``skyform verify`` uses (mission.verify.plan: every
    UAV and the phantom against its envelope, the plan's kinematic consistency, line of sight and
    0 < lam < 1 for every UAV), LOS residual, 0 < lam < 1, climb rates."""
    plan = res.plan
    wn, we = res.problem.wind
    if (wn, we) != (0.0, 0.0):
        # the wind block `skyform plan` writes with the plan (planner.engine.registry)
        plan = replace(plan, extras={**plan.extras, "wind": {"north_mps": wn, "east_mps": we}})
    verdict = verify_plan(plan, "test_radar_deception")
    assert verdict.ok, verdict.table()
    kinds = [t.kind for t in verdict.tracks]
    assert kinds.count("phantom") == 1 and kinds.count("vehicle") == len(plan.vehicles)
    for t in verdict.tracks:
        assert t.bad_samples == 0, verdict.table()
        if t.kind == "vehicle":
            assert {w.name for w in t.mission if not w.not_applied} >= {"los", "between"}
    ex = res.plan.extras
    assert ex["los_residual_rad"]["max"] < LOS_TOL_RAD
    for a in res.run.agents:
        lam = np.array(a.samples)[:, 7]
        assert np.all((lam > 0) & (lam < 1))
    # climb rate of every UAV within its limit (3-D geometry: radars below the phantom)
    for v in res.plan.vehicles:
        tr = v.track
        climb = np.diff(tr.up_m) / np.diff(tr.t_s)
        assert np.all(np.abs(climb) <= v.envelope.climb_rate_max_mps + 1e-9)
    assert ex["traffic"]["fallback_steps"] >= 0


def plan_arrays(plan: Plan) -> dict[str, np.ndarray]:
    d = plan.to_dict()
    out = {}
    for v in d["vehicles"]:
        for k in (
            "t_s",
            "north_m",
            "east_m",
            "up_m",
            "heading_rad",
            "airspeed_mps",
            "turn_rate_rps",
        ):
            out[f"{v['id']}.{k}"] = np.array(v[k])
    for k in ("north_m", "east_m", "heading_rad", "airspeed_mps", "turn_rate_rps"):
        out[f"phantom.{k}"] = np.array(d["phantom"][k])
    return out


# --- the examples ----------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["radar_deception_4.yaml", "radar_deception_c172p_4.yaml"])
def test_example_reaches_goal_feasibly_and_converges(name: str) -> None:
    from mission.schema import load_mission

    spec = load_mission(EXAMPLES / name)
    dist = solve(spec, distributed=True)
    cent = solve(spec, distributed=False)
    for res in (dist, cent):
        assert_feasible(res)
        ex = res.plan.extras
        assert ex["goal"]["reached"], ex["goal"]
        # Fig. 18: r_i/R_i converges to V_i/V (both to the UAV's mid-band speed over V)
        for vid, diff in ex["range_ratio"]["final_abs_diff"].items():
            assert diff < 1e-3, (vid, diff)
        assert len(ex["radars"]) == len(spec.vehicles)
        assert ex["phantom"]["envelope"]["v_min_mps"] == spec.task["phantom"]["envelope"].v_min_mps
    a, b = plan_arrays(dist.plan), plan_arrays(cent.plan)
    assert a.keys() == b.keys()
    for k in a:
        assert np.array_equal(a[k], b[k]), k
    n = len(spec.vehicles)
    tr = dist.plan.extras["traffic"]
    assert tr["messages_per_step"] == 2 * n  # N replies + one decision to each of N agents
    assert 0 < tr["bytes_per_step"] < 200
    if "c172p" in name:
        assert dist.plan.extras["goal"]["t_s"] < 180
        for v in dist.plan.vehicles:
            assert 300 <= v.track.up_m.min() and v.track.up_m.max() <= 1500
            assert 33 <= v.track.airspeed_mps.min() and v.track.airspeed_mps.max() <= 52


def test_registry_plans_radar_deception() -> None:
    plan = example_plan(EXAMPLES / "radar_deception_c172p_4.yaml")
    assert {"phantom", "radars", "planning"} <= set(plan.extras)
    assert plan.extras["goal"]["reached"]


# --- start checks ----------------------------------------------------------------------------


def test_off_los_start_names_vehicle_and_miss() -> None:
    spec = seed_spec()
    v = spec.vehicles[2]
    moved = VehicleSpec(
        v.id,
        v.sysid,
        v.airframe,
        v.envelope,
        InitialState(
            v.initial.north_m,
            v.initial.east_m + 25.0,
            v.initial.up_m,
            v.initial.heading_rad,
            v.initial.airspeed_mps,
        ),
        v.link,
    )
    bad = MissionSpec(
        spec.name, spec.origin, (*spec.vehicles[:2], moved, spec.vehicles[3]), None, spec.task
    )
    with pytest.raises(InfeasibleStartError, match=r"vehicle v2: .* (2[0-5]\.\d+) m off"):
        RadarDeceptionProblem.from_spec(bad)


def test_start_beyond_phantom_or_wrong_speed_rejected() -> None:
    spec = seed_spec()
    v = spec.vehicles[0]
    r = np.array(RADARS[0], float)
    p = np.array([0.0, 0.0, 3000.0])
    q = r + 1.2 * (p - r)  # on the line, but beyond the phantom
    beyond = VehicleSpec(
        v.id,
        v.sysid,
        v.airframe,
        v.envelope,
        InitialState(*map(float, q), v.initial.heading_rad, 100.0),
        v.link,
    )
    with pytest.raises(InfeasibleStartError, match="not between radar 0"):
        RadarDeceptionProblem.from_spec(
            MissionSpec("t", spec.origin, (beyond, *spec.vehicles[1:]), None, spec.task)
        )
    slow = VehicleSpec(
        v.id,
        v.sysid,
        v.airframe,
        v.envelope,
        InitialState(
            v.initial.north_m, v.initial.east_m, v.initial.up_m, v.initial.heading_rad, 80.0
        ),
        v.link,
    )
    with pytest.raises(InfeasibleStartError, match="initial airspeed 80"):
        RadarDeceptionProblem.from_spec(
            MissionSpec("t", spec.origin, (slow, *spec.vehicles[1:]), None, spec.task)
        )
    # lam * V outside the UAV band: no admissible backup
    fast = make_spec(
        PH_ENV,
        [UAV_ENV] * 4,
        RADARS,
        (0, 0, 3000, 0, 400),
        (45000, 55000, 1000),
        [94, 98, 103, 120],
    )
    with pytest.raises(InfeasibleStartError, match=r"vehicle v3: .*outside its envelope"):
        RadarDeceptionProblem.from_spec(fast)


# --- analytic kinematics and exact recursion -------------------------------------------------


def test_turn_rate_matches_numeric_differentiation() -> None:
    """The UAV's analytic next-sample speed/turn rate equal finite differences of the exact
    continuous trajectory p(t) = R + lam(t) (P(t) - R) over the step."""
    spec = seed_spec()
    prob = RadarDeceptionProblem.from_spec(spec)
    agents = prob.make_agents()
    x = prob.initial_shared()
    checked = 0
    for step in range(60):
        cands = prob.candidates(x)
        acc = prob.evaluate_all(agents, x, cands).all(axis=0)
        k = int(np.argmin(np.where(acc, prob.team_cost(x, cands), np.inf)))
        if step in (8, 25, 45):
            for a in agents:
                ev = a._eval
                o = int(np.argmin(np.where(ev.ok[k], ev.opt_cost, np.inf)))
                j = int(OPTIONS[o])
                w_num, v_num = _numeric_step(prob, a, x, cands[k], j)
                assert ev.w[k, o] == pytest.approx(w_num, rel=1e-6, abs=1e-9)
                assert ev.v[k, o] == pytest.approx(v_num, rel=1e-9)
                checked += 1
        for a in agents:
            a.commit(x, cands[k])
        x = prob.advance(x, cands[k])
    assert checked == 12


def _numeric_step(prob, agent, x, cand, j):
    """Speed and turn rate at the end of one step, by differentiating positions numerically."""
    dt = prob.dt_s
    v1 = float(quant(x.airspeed_mps + cand[0] * dt, Q_V))
    u1 = float(quant(x.turn_rate_rps + cand[1] * dt, Q_U))
    a_v, j_u = (v1 - x.airspeed_mps) / dt, (u1 - x.turn_rate_rps) / dt
    l1, l2, l3 = agent.n1 * agent.q1, agent.n2 * agent.jerk * dt, j * agent.jerk

    def phantom_pos(t: float) -> np.ndarray:
        # direct quadrature of V(s) (cos, sin)(psi(s)), independent of the planner's rule
        s = np.linspace(0.0, t, 4001)
        psi = x.heading_rad + x.turn_rate_rps * s + 0.5 * j_u * s * s
        vv = x.airspeed_mps + a_v * s
        n = np.trapezoid(vv * np.cos(psi), s) if t > 0 else 0.0
        e = np.trapezoid(vv * np.sin(psi), s) if t > 0 else 0.0
        return np.array([x.north_m + n, x.east_m + e, x.up_m])

    def uav(t: float) -> np.ndarray:
        lam = agent.lam + l1 * t + l2 * t * t / 2 + l3 * t**3 / 6
        return agent.radar + lam * (phantom_pos(t) - agent.radar)

    # fit the smooth in-step trajectory, differentiate the fit, then the heading numerically
    ts = np.linspace(dt - 0.3, dt, 31)
    pts = np.array([uav(t) for t in ts]) - uav(dt)
    polys = [np.polynomial.Polynomial.fit(ts, pts[:, c], 7) for c in range(3)]
    vel = [p.deriv() for p in polys]
    h = 0.01
    tk = dt - h * np.arange(4, -1, -1)
    hd = np.unwrap([math.atan2(vel[1](t), vel[0](t)) for t in tk])
    c4 = np.array([1 / 4, -4 / 3, 3, -4, 25 / 12])  # 4th-order backward difference
    w = float(c4 @ hd / h)
    speed = math.sqrt(sum(vc(dt) ** 2 for vc in vel))
    return w, speed


def test_phantom_backup_tail_is_bit_exact_suffix() -> None:
    """The backup simulated from the next state is bit for bit the tail verified from this one
    (the floating-point form of the recursive-feasibility argument)."""
    prob = RadarDeceptionProblem.from_spec(seed_spec())
    m = prob.model
    x = prob.initial_shared()
    for _ in range(12):  # get a turning state
        c = prob.candidates(x)
        x = prob.advance(x, c[1])
    assert x.turn_rate_rps != 0
    cands = prob.candidates(x)
    h = m.horizon_for(x, cands)
    r0 = m.rollout(x, cands, h)
    for k in range(cands.shape[0]):
        x1 = PhantomModel(prob.phantom_env, prob.dt_s).next_state(x, cands, k)
        b = prob.backup_control(x1)[None, :]
        r1 = PhantomModel(prob.phantom_env, prob.dt_s).simulate(x1, b, h - 1)
        for f in ("v", "u", "psi", "north", "east", "cpsi", "spsi"):
            assert np.array_equal(getattr(r0, f)[k, 1:], getattr(r1, f)[0]), (k, f)
        assert np.array_equal(r0.acc[k, 2:], r1.acc[0, 1:])


@pytest.mark.parametrize("nmax", [1, 2, 3, 7])
def test_local_backup_reaches_rest_from_every_even_state(nmax: int) -> None:
    lb = LocalBackup(nmax)
    lengths = []
    for n1 in range(-300, 301):
        for n2 in range(-nmax, nmax + 1):
            if (n1 + n2) % 2:
                continue  # unreachable from the start (0, 0): n1 + n2 mod 2 is invariant
            t = lb.tail(n1, n2)
            assert t is not None, (n1, n2)
            assert tuple(t[-1]) == (0, 0, 0)
            assert np.all(np.abs(t[:, 1]) <= nmax) and np.all(np.abs(t[:, 2]) <= 1)
            # integer dynamics hold row to row
            assert np.array_equal(t[1:, 0], t[:-1, 0] + 2 * t[:-1, 1] + t[:-1, 2])
            assert np.array_equal(t[1:, 1], t[:-1, 1] + t[:-1, 2])
            lengths.append(t.shape[0])
    # near time-optimal: cruise at |n2| = nmax plus the two ramps
    assert max(lengths) <= 300 / (2 * nmax) + 2 * math.sqrt(300) + 2 * nmax + 10


def test_traffic_per_step() -> None:
    spec = seed_spec(duration=20.0)
    res = run(RadarDeceptionProblem.from_spec(spec))
    assert res.traffic.steps == 40
    # per step: N replies (uint16 agent, uint16 K, one byte of mask for K <= 6 candidates) and
    # one decision (uint16 index, uint8 m, 2 float64 rates = 19 bytes) delivered to each agent
    per = res.traffic.per_step()
    assert per["messages_per_step"] == 8
    assert per["bytes_per_step"] == 4 * (4 + 1) + 4 * 19


# --- randomised missions ---------------------------------------------------------------------


@st.composite
def missions(draw: st.DrawFn) -> MissionSpec:
    n = draw(st.integers(2, 20))
    v = draw(st.floats(60.0, 450.0))
    band = draw(st.floats(0.05, 0.2))
    bank = math.radians(draw(st.floats(30.0, 80.0)))
    r_bank = (v * (1 + band)) ** 2 / (G0_MPS2 * math.tan(bank))
    ph_env = Envelope(
        v_stall_mps=v * (1 - band) / draw(st.floats(1.3, 2.5)),
        v_min_mps=v * (1 - band),
        v_max_mps=v * (1 + band),
        bank_max_rad=bank,
        r_min_m=r_bank * draw(st.floats(0.8, 3.0)),
        accel_max_mps2=draw(st.floats(1.0, 30.0)),
        turn_accel_max_rps2=draw(st.floats(0.005, 0.05)),
    )
    alt = draw(st.floats(500.0, 8000.0))
    hdg = draw(st.floats(-180.0, 180.0))
    windy = draw(st.booleans())
    wind_frac = draw(st.floats(0.0, 0.25)) if windy else 0.0
    wind_dir = draw(st.floats(-math.pi, math.pi))
    radars, speeds, envs, lams = [], [], [], []
    for _ in range(n):
        rng = draw(st.floats(3000.0, 80000.0))
        brg = draw(st.floats(-math.pi, math.pi))
        radars.append((rng * math.cos(brg), rng * math.sin(brg), draw(st.floats(0.0, 300.0))))
        lams.append(draw(st.floats(0.05, 0.6)))
    # steady wind: at most a quarter of the slowest UAV's ground speed
    wmag = wind_frac * min(lams) * v
    wind = (wmag * math.cos(wind_dir), wmag * math.sin(wind_dir)) if windy else None
    h = math.radians(hdg)
    for lam in lams:
        vi = lam * v  # ground speed; the envelope is built around the airspeed
        wn, we = wind or (0.0, 0.0)
        va = math.hypot(vi * math.cos(h) - wn, vi * math.sin(h) - we)
        lo, hi = va * draw(st.floats(0.7, 0.97)), va * draw(st.floats(1.03, 1.4))
        ubank = math.radians(draw(st.floats(25.0, 60.0)))
        envs.append(
            Envelope(
                v_stall_mps=lo / (1.2 * draw(st.floats(1.05, 1.6))),
                v_min_mps=lo,
                v_max_mps=hi,
                bank_max_rad=ubank,
                r_min_m=hi * hi / (G0_MPS2 * math.tan(ubank)) * draw(st.floats(0.7, 2.0)),
                accel_max_mps2=draw(st.floats(0.3, 5.0)),
                turn_accel_max_rps2=draw(st.floats(0.01, 0.1)),
                climb_rate_max_mps=draw(st.floats(1.0, 20.0)),
            )
        )
        speeds.append(vi)
    gr = draw(st.floats(5000.0, 60000.0))
    gb = draw(st.floats(-math.pi, math.pi))
    goal = (gr * math.cos(gb), gr * math.sin(gb), draw(st.floats(300.0, 3000.0)))
    dt = draw(st.sampled_from([0.25, 0.5, 1.0]))
    return make_spec(
        ph_env,
        envs,
        radars,
        (0.0, 0.0, alt, hdg, v),
        goal,
        speeds,
        dt=dt,
        duration=draw(st.floats(10.0, 40.0)),
        wind=wind,
    )


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(missions())
def test_random_missions_zero_violations(spec: MissionSpec) -> None:
    res = solve(spec, distributed=False)
    assert_feasible(res)
    assert res.run.choices  # it planned


@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(missions())
def test_random_missions_distributed_equals_centralised(spec: MissionSpec) -> None:
    a = plan_arrays(solve(spec, distributed=True).plan)
    b = plan_arrays(solve(spec, distributed=False).plan)
    for k in a:
        assert np.array_equal(a[k], b[k]), k


def _climb_quantum_mission() -> MissionSpec:
    """The mission hypothesis found (test_random_missions_zero_violations): 7 UAVs parallel to
    a phantom flying over their common radar; for v2 one lam' quantum q1 times the height
    difference |D_up| = 2816 m is 1.00002 m/s, just over its 1 m/s climb limit."""
    slow = Envelope(
        v_stall_mps=79.16666666666667,
        v_min_mps=142.5,
        v_max_mps=237.5,
        bank_max_rad=0.4363323129985824,
        r_min_m=12334.853745671795,
        accel_max_mps2=1.0,
        turn_accel_max_rps2=0.0625,
        climb_rate_max_mps=1.0,
    )
    fast = Envelope(
        v_stall_mps=103.90625000000001,
        v_min_mps=187.03125,
        v_max_mps=267.1875,
        bank_max_rad=0.4363323129985824,
        r_min_m=15611.299271865866,
        accel_max_mps2=1.0,
        turn_accel_max_rps2=0.0625,
        climb_rate_max_mps=1.0,
    )
    vehicles = []
    for i in range(7):
        env, start = (
            (fast, InitialState(1312.5, 0.0, 1584.0, 0.0, 213.75))
            if i == 2
            else (slow, InitialState(1500.0, 0.0, 1408.0, 0.0, 190.0))
        )
        vehicles.append(
            VehicleSpec(f"v{i}", i + 1, "custom", env, start, f"udpout:127.0.0.1:{14561 + i}")
        )
    phantom_env = Envelope(
        v_stall_mps=166.25,
        v_min_mps=332.5,
        v_max_mps=427.5,
        bank_max_rad=0.5235987755982988,
        r_min_m=32278.414178211693,
        accel_max_mps2=1.0,
        turn_accel_max_rps2=0.03125,
    )
    task = {
        "type": "radar_deception",
        "dt_s": 1.0,
        "duration_max_s": 10.0,
        "phantom": {
            "north_m": 0.0,
            "east_m": 0.0,
            "up_m": 2816.0,
            "heading_rad": 0.0,
            "airspeed_mps": 380.0,
            "envelope": phantom_env,
        },
        "goal": {"north_m": 5000.0, "east_m": 0.0, "radius_m": 300.0},
        "radars": [{"north_m": 3000.0, "east_m": 0.0, "up_m": 0.0}] * 7,
    }
    return MissionSpec(
        "t", {"lat_deg": 0.0, "lon_deg": 0.0, "alt_m": 0.0}, tuple(vehicles), None, task
    )


@pytest.mark.parametrize("distributed", [False, True])
def test_backup_admissible_when_one_lam_rate_quantum_exceeds_climb_limit(
    distributed: bool,
) -> None:
    """Regression: the climb check added one quantum q1 to |lam'| (a made-up in-step overshoot),
    so the steady state lam' = 0 of v2 (climb rate 0) counted as inadmissible, its backup was
    rejected at step 0 and the run died with "recursive feasibility broken".  lam' is monotone
    inside a step (its vertex -n2/j is an integer), so the samples bound it exactly."""
    spec = _climb_quantum_mission()
    prob = RadarDeceptionProblem.from_spec(spec)
    v2 = prob.make_agents()[2]
    assert isinstance(v2, DeceptionAgent)
    assert v2.q1 * (prob.phantom0.up_m - v2.radar[2]) > v2.env.climb_rate_max_mps  # the trap
    res = solve(spec, distributed=distributed)
    assert_feasible(res)
    assert res.run.choices  # it planned
    # every committed lam' keeps the climb rate within the limit (samples bound the step)
    for a in res.run.agents:
        assert isinstance(a, DeceptionAgent)
        du = abs(prob.phantom0.up_m - a.radar[2])
        lamd = np.array(a.samples)[:, 8]
        assert np.all(np.abs(lamd) * du <= a.env.climb_rate_max_mps)


def test_wind_makes_airspeed_air_relative() -> None:
    """With a steady wind the UAVs' airspeed/heading are air-relative, still admissible."""
    spec = make_spec(
        PH_ENV,
        [UAV_ENV] * 4,
        RADARS,
        (0, 0, 3000, 0, 400),
        (45000, 55000, 1000),
        [100, 102, 106, 110],
        duration=60.0,
        wind=(12.0, -8.0),
    )
    res = solve(spec, distributed=False)
    assert_feasible(res)
    for v in res.plan.vehicles:
        tr = v.track
        # ground velocity from the positions (midpoints) minus the wind vs mean recorded airspeed
        gn, ge = np.diff(tr.north_m) / 0.5, np.diff(tr.east_m) / 0.5
        gu = np.diff(tr.up_m) / 0.5
        air = np.sqrt((gn - 12.0) ** 2 + (ge + 8.0) ** 2 + gu**2)
        mid = 0.5 * (tr.airspeed_mps[1:] + tr.airspeed_mps[:-1])
        assert np.max(np.abs(air - mid)) < 0.05
        hd = np.arctan2(ge + 8.0, gn - 12.0)
        assert np.max(np.abs(wrap_pi(hd - 0.5 * (tr.heading_rad[1:] + tr.heading_rad[:-1])))) < 2e-3

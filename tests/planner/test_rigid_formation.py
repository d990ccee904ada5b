"""Rigid formation keeping (seed 000 ch. VI) with guaranteed feasibility (issue 3)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from _plans import example_plan
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.integrate import quad

from mission.planfile import read_plan
from mission.schema import load_mission
from planner.core.envelope import Envelope
from planner.core.frames import wrap_pi
from planner.core.virtual_structure import (
    VSState,
    advance_vs,
    blend,
    formation_turn_rate_limit,
    member_motion,
    rigid_motion,
)
from planner.engine.centralised import run_centralised
from planner.engine.problem import InfeasibleStartError
from planner.engine.registry import build_problem, plan_problem
from planner.problems.rigid_formation.kernel import backup_grid
from tests._formation import (
    kinematic_errors,
    make_spec,
    random_formation,
    rigid_residual,
    violations,
)

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
#: pairwise-distance residual guaranteed for rigid formations, m
PAIR_TOL_M = 1e-9


def _slots(spec) -> np.ndarray:
    off = spec.task["offsets"]
    return np.array([[off[v.id]["forward_m"], off[v.id]["right_m"]] for v in spec.vehicles])


# --- kinematics ----------------------------------------------------------------------------
def _member_pos(st: VSState, a: float, b: float) -> np.ndarray:
    c, s = math.cos(st.psi), math.sin(st.psi)
    return np.array([st.north + a * c - b * s, st.east + a * s + b * c])


@pytest.mark.parametrize("moving", [False, True])
def test_member_velocity_and_turn_rate_match_finite_differences(moving):
    """V_i, psi_i and omega_i formulas against numerical derivatives of the member's position."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        st0 = VSState(
            0.0, 10.0, -5.0, rng.uniform(-3, 3), rng.uniform(5, 30), rng.uniform(-0.3, 0.3)
        )
        st0 = VSState(**{**st0.__dict__, "s": rng.uniform(0.1, 0.8), "sd": rng.uniform(0, 0.3)})
        A, B, C = rng.uniform(-1, 1), rng.uniform(-0.1, 0.1), rng.uniform(-0.2, 0.2)
        a0, b0, da, db = rng.uniform(-40, 40, 4)
        if not moving:
            da = db = C = 0.0
            st0 = VSState(**{**st0.__dict__, "sd": 0.0})

        def slot(st, a0=a0, b0=b0, da=da, db=db):
            sig = float(blend(st.s)[0])
            return a0 + sig * da, b0 + sig * db

        def pos(t, st0=st0, A=A, B=B, C=C, slot=slot):
            st = advance_vs(st0, A, B, C, t)
            return _member_pos(st, *slot(st))

        t, h = 0.4, 1e-4
        vel = (pos(t + h) - pos(t - h)) / (2 * h)

        def head(tt, h=h, pos=pos):
            d = pos(tt + h) - pos(tt - h)
            return math.atan2(d[1], d[0])

        w_num = (head(t + h) - head(t - h)) / (2 * h)
        st = advance_vs(st0, A, B, C, t)
        _, d1, d2 = (float(x) for x in blend(st.s))
        r1, r2 = d1 * st.sd, d2 * st.sd**2 + d1 * C
        a, b = slot(st)
        x, y, vi, w = member_motion(
            np.array(a), np.array(b), r1 * da, r1 * db, r2 * da, r2 * db, st.v, st.u, A, B
        )
        assert float(vi) == pytest.approx(float(np.hypot(*vel)), rel=1e-6)
        dpsi = st.psi + math.atan2(float(y), float(x)) - math.atan2(vel[1], vel[0])
        assert abs(float(wrap_pi(dpsi))) < 1e-6
        assert float(w) == pytest.approx(w_num, abs=2e-5)
        if not moving:
            _, _, vr, wr = rigid_motion(np.array(a), np.array(b), st.v, st.u, A, B)
            assert float(vr) == pytest.approx(float(vi), rel=1e-14)
            assert float(wr) == pytest.approx(float(w), rel=1e-12, abs=1e-15)


def test_structure_step_is_exact():
    st0 = VSState(0.0, 1.0, 2.0, 0.7, 35.0, 0.08)
    A, B, dt = 0.4, -0.01, 1.3
    st1 = advance_vs(st0, A, B, 0.0, dt)
    psi = lambda t: 0.7 + 0.08 * t + 0.5 * B * t * t  # noqa: E731
    n = quad(lambda t: (35 + A * t) * math.cos(psi(t)), 0, dt, epsabs=1e-13)[0]
    e = quad(lambda t: (35 + A * t) * math.sin(psi(t)), 0, dt, epsabs=1e-13)[0]
    assert st1.north - 1.0 == pytest.approx(n, abs=1e-10)
    assert st1.east - 2.0 == pytest.approx(e, abs=1e-10)
    assert st1.psi == pytest.approx(psi(dt), abs=1e-15)
    assert st1.v == pytest.approx(35 + A * dt) and st1.u == pytest.approx(0.08 + B * dt)


# --- the examples ----------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["formation_6", "formation_c172p_4"])
def test_example_is_feasible_rigid_and_consistent(name):
    spec = load_mission(EXAMPLES / f"{name}.yaml")
    plan = example_plan(EXAMPLES / f"{name}.yaml", distributed=False)
    st = plan.extras["planning"]
    assert st["completed"], st  # every waypoint reached within the time limit
    assert violations(plan) == 0
    assert rigid_residual(plan, _slots(spec)) < PAIR_TOL_M
    e_pos, e_head = kinematic_errors(plan)
    assert e_pos <= 1.0 and e_head <= 1.0, (e_pos, e_head)
    # the plan passes through every waypoint with the structure's reference point
    ref = plan.extras["formation"]["reference"]
    g = np.stack([ref["guide_north_m"], ref["guide_east_m"]], 1)
    for w in spec.task["waypoints"]:
        d = np.min(np.hypot(*(g - [w["north_m"], w["east_m"]]).T))
        assert d <= spec.task["acceptance_radius_m"] + 1e-9


def test_outer_member_limits_the_formation_turn():
    """Seed ch. VI: the formation turns slower than one vehicle could (outer member's speed)."""
    spec = load_mission(EXAMPLES / "formation_6.yaml")
    env = spec.vehicles[0].envelope
    v = spec.task["cruise_mps"]
    single = float(env.turn_rate_max(v))  # 0.6 m/s / 0.4 m = 1.5 rad/s
    sl = _slots(spec)
    sl = sl - sl.mean(axis=0)
    envs = [x.envelope for x in spec.vehicles]
    form = formation_turn_rate_limit(envs, sl[:, 0], sl[:, 1], v)
    assert 0 < form < 0.6 * single
    # just above the limit the outer (or inner) member leaves its band, not the centre one
    u = form * 1.02
    vi = np.hypot(v - sl[:, 1] * u, sl[:, 0] * u)
    outer = int(np.argmax(vi))
    assert vi[outer] > env.v_max_mps or np.min(vi) / u < env.r_min_m
    plan = example_plan(EXAMPLES / "formation_6.yaml", distributed=False)
    u_flown = plan.extras["planning"]["max_abs_structure_turn_rate_rps"]
    assert 0.5 * form < u_flown <= form  # it turns, at up to its (outer-member) limit
    w_max = max(float(np.max(np.abs(x.track.turn_rate_rps))) for x in plan.vehicles)
    assert w_max < single


# --- start checks ----------------------------------------------------------------------------
def _square(env: Envelope, **kw):
    slots = np.array([[0.0, 0.0], [-50.0, -50.0], [-50.0, 50.0], [-100.0, 0.0]])
    base = dict(v0=40.0, waypoints=[(3000.0, 0.0)], dt=0.5, duration=20.0, cruise=40.0)
    base.update(acceptance=150.0)
    base.update(kw)
    return make_spec([env] * 4, slots, **base), slots


def test_infeasible_start_names_the_vehicle():
    from planner.core.airframes import AIRFRAMES

    env = AIRFRAMES["c172p"].envelope
    spec, _ = _square(env)
    build_problem(spec)  # fine as given
    v2 = spec.vehicles[2]
    moved = replace(v2, initial=replace(v2.initial, east_m=v2.initial.east_m + 20.0))
    bad = replace(spec, vehicles=(*spec.vehicles[:2], moved, spec.vehicles[3]))
    with pytest.raises(InfeasibleStartError, match=r"vehicle 'v2'.*from its slot"):
        build_problem(bad)
    slow = env.with_overrides(v_min_mps=42.0, v_max_mps=55.0)
    spec2 = make_spec(
        [env, env, slow, env],
        _square(env)[1],
        v0=40.0,
        waypoints=[(3000.0, 0.0)],
        dt=0.5,
        duration=20.0,
        cruise=40.0,
        acceptance=150.0,
    )
    with pytest.raises(InfeasibleStartError, match=r"vehicle 'v2'.*outside its band"):
        build_problem(spec2)


# --- property test ----------------------------------------------------------------------------
@settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(spec=random_formation())
def test_random_rigid_formations_have_zero_violations(spec):
    problem = build_problem(spec)
    result = run_centralised(problem)  # raises if the backup were ever rejected
    plan = problem.to_plan(result)
    assert violations(plan) == 0
    assert rigid_residual(plan, _slots(spec)) < PAIR_TOL_M * max(1.0, problem.setup.cruise)
    w = (spec.wind.north_mps, spec.wind.east_mps) if spec.wind else (0.0, 0.0)
    e_pos, e_head = kinematic_errors(plan, w)
    assert e_pos <= 1.0 and e_head <= 1.0, (e_pos, e_head)


# --- CLI --------------------------------------------------------------------------------------
def test_plan_cli_writes_a_verified_plan(tmp_path):
    out = tmp_path / "plan.json"
    png = tmp_path / "plan.png"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "mission",
            "plan",
            str(EXAMPLES / "formation_6.yaml"),
            "-o",
            str(out),
            "--plot",
            str(png),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    assert "messages/step" in r.stdout and "goal reached" in r.stdout
    plan = read_plan(out)
    assert violations(plan) == 0
    assert plan.extras["offsets"][0]["from_waypoint"] == 0
    assert png.stat().st_size > 10_000
    v = subprocess.run(
        [sys.executable, "-m", "mission", "verify", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert v.returncode == 0, v.stdout + v.stderr


def test_plan_cli_rejects_an_infeasible_start(tmp_path):
    text = (EXAMPLES / "formation_6.yaml").read_text()
    bad = text.replace("initial: {north_m: -1, east_m: 1,", "initial: {north_m: -0.4, east_m: 1,")
    assert bad != text
    m = tmp_path / "bad.yaml"
    m.write_text(bad)
    out = tmp_path / "plan.json"
    r = subprocess.run(
        [sys.executable, "-m", "mission", "plan", str(m), "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2
    assert "vehicle 'f'" in r.stderr and "Traceback" not in r.stderr
    assert not out.exists()
    json.dumps(r.stderr)  # one printable line


def test_plan_problem_records_planning_stats():
    spec = load_mission(EXAMPLES / "formation_6.yaml")
    plan = plan_problem(build_problem(spec), distributed=True)
    st = plan.extras["planning"]
    n = len(spec.vehicles)
    assert st["mode"] == "distributed" and st["messages_per_step"] == 2 * n
    k = st["candidates"]
    assert st["bytes_per_step"] == n * (4 + math.ceil(k / 8)) + n * (3 + 8 * 2)
    assert st["real_time_factor"] > 1


# --- the integer turn-rate law -------------------------------------------------------------------
@settings(max_examples=300, deadline=None)
@given(m=st.integers(-1500, 1500), qp=st.integers(-12, 12), q_max=st.integers(1, 12))
def test_turn_law_stops_exactly_and_is_a_state_feedback(m, qp, q_max):
    qp = max(-q_max, min(q_max, qp))
    ms, qs, steady = backup_grid(m, qp, q_max)
    assert steady and ms[-1] == 0 and qs[-1] == 0
    prev = qp
    for j, (mj, qj) in enumerate(zip(ms, qs, strict=True)):
        assert abs(qj - prev) <= 1 and abs(qj) <= q_max  # jerk and rate limits
        if j + 1 < len(ms):
            assert ms[j + 1] == mj + qj
        prev = qj
    # from the next state the law continues the same sequence (Markov: recursive feasibility)
    if len(ms) > 1:
        ms2, qs2, _ = backup_grid(ms[1], qs[0], q_max)
        assert ms2 == ms[1:] and qs2 == qs[1:]
    # no overshoot when starting at rest
    if qp == 0 and m != 0:
        assert all(x * m >= 0 for x in ms)
    # about as fast as the jerk limit allows: |m| / q_max + 2 q_max + 2 steps
    assert len(ms) <= abs(m) / q_max + 2 * q_max + abs(qp) + 3

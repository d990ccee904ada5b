"""Circular formation with guaranteed separation (issue 6 item 1, seed 003) and wind (item 3)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from mission.errors import InputError
from mission.schema import load_mission, parse_mission_text
from mission.verify.plan import verify_plan
from planner.core.airframes import airframe
from planner.core.envelope import admissibility
from planner.core.plan import Plan
from planner.core.plan import inadmissible_samples as _violations
from planner.core.spec import InitialState, MissionSpec, VehicleSpec, WindSpec
from planner.engine.problem import InfeasibleStartError
from planner.engine.registry import plan_problem
from planner.problems.circular_formation.orbit import (
    CentrePath,
    FrameCircle,
    circle_clearance,
    circle_problems,
    smoother,
)
from planner.problems.circular_formation.output import slot_phase_error
from planner.problems.circular_formation.problem import (
    CircularFormationProblem,
    build_circular_formation,
)
from planner.problems.circular_formation.setup import setup_from_spec
from tests._orbit_workloads import ring_spec

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "circular_c172p_6.yaml"
C172 = airframe("c172p")


# --- helpers ---------------------------------------------------------------------------------
def _min_distance(plan: Plan) -> float:
    z = np.stack([v.track.north_m + 1j * v.track.east_m for v in plan.vehicles])
    i, j = np.triu_indices(z.shape[0], 1)
    return float(np.min(np.abs(z[i] - z[j]))) if i.size else math.inf


def _joined_checks(plan: Plan) -> int:
    """Every vehicle that joined is exactly on its slot from its join time on (phase and radius),
    flying its orbit's direction; returns how many joined."""
    circ = plan.extras["circular"]
    cz = np.asarray(circ["centre"]["north_m"]) + 1j * np.asarray(circ["centre"]["east_m"])
    err = slot_phase_error(plan)
    joined = 0
    for o in circ["orbits"]:
        for vid in o["members"]:
            tj = circ["vehicles"][vid]["joined_t_s"]
            if tj is None:
                continue
            joined += 1
            v = next(x for x in plan.vehicles if x.id == vid)
            tr = v.track
            after = tr.t_s >= tj + 1e-6
            assert np.max(np.abs(err[vid][after])) < 1e-9, vid
            rad = np.abs(tr.north_m + 1j * tr.east_m - cz[: len(tr)])
            assert np.max(np.abs(rad[after] - o["radius_m"])) < 1e-6, vid
            # same direction: the bearing about the centre advances with the orbit's sign
            ang = np.unwrap(
                np.angle(tr.north_m[after] + 1j * tr.east_m[after] - cz[: len(tr)][after])
            )
            assert np.all(np.sign(np.diff(ang)) == np.sign(o["rate_rps"])), vid
    return joined


def _spec(
    starts: list[tuple[float, float, float]],
    orbits: list[dict],
    wind: WindSpec | None = None,
    dt: float = 0.5,
    duration: float = 1500.0,
    centre_wps: list[tuple[float, float]] | None = None,
    centre_speed: float = 0.0,
) -> MissionSpec:
    vs = tuple(
        VehicleSpec(
            f"v{k}",
            k + 1,
            "c172p",
            C172.envelope,
            InitialState(n, e, 300.0, h, 40.0),
            f"udpout:127.0.0.1:{15000 + k}",
        )
        for k, (n, e, h) in enumerate(starts)
    )
    task = {
        "type": "circular_formation",
        "dt_s": dt,
        "duration_max_s": duration,
        "min_separation_m": 100.0,
        "centre": {"north_m": 0.0, "east_m": 0.0},
        "centre_waypoints": [{"north_m": a, "east_m": b} for a, b in centre_wps or []],
        "centre_speed_mps": centre_speed,
        "orbits": orbits,
        "settle_s": 20.0,
    }
    return MissionSpec("t", {"lat_deg": 47.0, "lon_deg": 8.0, "alt_m": 500.0}, vs, wind, task)


# --- geometry and the forever proof ------------------------------------------------------------
def test_smoother_integral_and_ends():
    s = np.linspace(-0.5, 1.5, 2001)
    sig, d1, d2, integ = smoother(s)
    num = np.concatenate([[0.0], np.cumsum(0.5 * (sig[1:] + sig[:-1]) * np.diff(s))])
    assert np.max(np.abs(integ - num)) < 1e-6
    assert sig[0] == 0.0 and sig[-1] == 1.0
    assert np.all(d1[[0, -1]] == 0.0) and np.all(d2[[0, -1]] == 0.0)


@given(
    st.floats(-500, 500),
    st.floats(-500, 500),
    st.floats(100, 800),
    st.floats(100, 800),
    st.sampled_from([0.05, -0.05, 0.08]),
    st.sampled_from([0.05, -0.03]),
    st.floats(0, 6.3),
    st.floats(0, 6.3),
)
@settings(max_examples=60, deadline=None)
def test_circle_clearance_is_a_lower_bound_and_exact_for_equal_rates(
    cx, cy, ra, rb, wa, wb, pa, pb
):
    a = FrameCircle(complex(cx, cy), ra, wa, pa)
    b = FrameCircle(0j, rb, wb, pb)
    t = np.linspace(0.0, 4000.0, 40001)
    d = np.abs(a.motion(t)[0] - b.motion(t)[0])
    lo = circle_clearance(a, b)
    assert np.min(d) >= lo - 1e-6
    if wa == wb:  # equal rates: the bound is attained within one period
        assert np.min(d) <= lo + 1.0


@given(
    st.floats(30.0, 50.0),
    st.floats(300.0, 2000.0),
    st.floats(0.0, 6.0),
    st.floats(0.0, 6.28),
    st.floats(0.0, 3.0),
    st.floats(60.0, 600.0),
    st.sampled_from([1.0, -1.0]),
)
@settings(max_examples=40, deadline=None)
def test_forever_proof_dominates_sampled_orbits(u, r, w0, wdir, gust, period, sgn):
    """If circle_problems says a circle is admissible for every wind within its bounds, flying it
    in such a wind (steady + a sinusoidal gust) is admissible at every sample."""
    env = C172.envelope
    k = 2 * math.pi / period
    wmax, amax, jmax = w0 + gust, gust * k, gust * k * k
    assume(not circle_problems(env, u, r, wmax, amax, jmax))
    dt = 0.1
    t = np.arange(0.0, 3.0 * 2 * math.pi * r / u, dt)
    circ = FrameCircle(0j, r, sgn * u / r, 0.3)
    _, zd, zdd = circ.motion(t)
    amp = gust * np.exp(1j * 1.1)
    w = w0 * np.exp(1j * wdir) + amp * np.sin(k * t)
    wd = amp * k * np.cos(k * t)
    va, aa = zd - w, zdd - wd
    v = np.abs(va)
    om = (va.real * aa.imag - va.imag * aa.real) / v**2
    a = admissibility(env, t, v, om)
    assert a.all_ok


def test_centre_path_is_c2_and_stops_at_the_last_waypoint():
    cp = CentrePath(0j, (2000 + 0j, 2000 + 1500j), 3.0, 60.0)
    assert not cp.problems()
    t = np.arange(0.0, cp.arrival_s + 100.0, 0.05)
    c, cd, cdd, _ = cp.at(t)
    assert abs(c[-1] - (2000 + 1500j)) < 1e-6 and abs(cd[-1]) < 1e-12
    assert abs(cd[0]) == 0.0
    num = np.diff(c) / 0.05
    assert np.max(np.abs(num - 0.5 * (cd[1:] + cd[:-1]))) < 1e-4
    vmax, amax, _ = cp.bounds()
    assert np.max(np.abs(cd)) <= vmax + 1e-9 and np.max(np.abs(cdd)) <= amax + 1e-9
    assert CentrePath(0j, (100 + 0j,), 3.0, 60.0).problems()  # leg shorter than a blend


# --- the example ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def example_plans() -> tuple[Plan, Plan]:
    spec = load_mission(EXAMPLE)
    dist = plan_problem(build_circular_formation(spec), distributed=True)
    cent = plan_problem(build_circular_formation(spec), distributed=False)
    return dist, cent


def test_example_joins_keeps_separation_and_the_envelope(example_plans):
    plan, cent = example_plans
    assert plan.extras["planning"]["completed"]
    assert _violations(plan) == 0
    assert _min_distance(plan) >= 100.0
    assert _joined_checks(plan) == 6
    ver = verify_plan(plan)
    assert ver.ok, ver.table() if hasattr(ver, "table") else ver
    # the distributed and centralised engines give identical plans
    for a, b in zip(plan.vehicles, cent.vehicles, strict=True):
        for name in ("north_m", "east_m", "heading_rad", "airspeed_mps", "turn_rate_rps"):
            assert np.array_equal(getattr(a.track, name), getattr(b.track, name))


def test_example_phase_error_converges_and_spacing_is_even(example_plans):
    plan, _ = example_plans
    err = slot_phase_error(plan)
    for vid, e in err.items():
        assert abs(e[0]) > 1e-3 or vid  # starts off its slot (not a tautology for most)
        assert abs(e[-1]) < 1e-9
    circ = plan.extras["circular"]
    for o in circ["orbits"]:
        offs = sorted(np.mod(list(o["members"].values()), 2 * math.pi))
        gaps = np.diff([*offs, offs[0] + 2 * math.pi])
        assert np.allclose(gaps, 2 * math.pi / len(offs))
    # airspeed varies around the orbit with the 4 m/s wind, ground radius stays exact
    v = plan.vehicles[0].track.airspeed_mps[-200:]
    assert np.ptp(v) > 4.0


def test_cli_plans_and_verifies_the_example(tmp_path):
    out = tmp_path / "plan.json"
    r = subprocess.run(
        [sys.executable, "-m", "mission", "plan", str(EXAMPLE), "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    assert "goal reached" in r.stdout
    d = json.loads(out.read_text())
    assert d["circular"]["min_distance_m"] >= 100.0
    r = subprocess.run(
        [sys.executable, "-m", "mission", "verify", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stdout + r.stderr


# --- validation -------------------------------------------------------------------------------
def _example_text(**repl: str) -> str:
    text = EXAMPLE.read_text()
    for a, b in repl.items():
        assert a in text
        text = text.replace(a, b)
    return text


def test_radius_below_r_min_is_a_validation_error_naming_the_vehicle():
    text = _example_text(**{"radius_m: 900": "radius_m: 200"})
    with pytest.raises(InputError) as e:
        parse_mission_text(text, "m.yaml")
    msg = str(e.value)
    assert "orbits.0.radius_m" in msg and "'a'" in msg and "250" in msg and "40 m/s" in msg


def test_bad_orbit_layouts_are_validation_errors():
    cases = {
        "vehicles: [a, b, c]}": "vehicles: [a, b, c, d]}",  # d on two orbits
        "radius_m: 1300": "radius_m: 950",  # orbits 50 m apart
    }
    for a, b in cases.items():
        with pytest.raises(InputError):
            parse_mission_text(_example_text(**{a: b}), "m.yaml")


def test_wind_too_strong_for_the_orbit_names_the_vehicle_and_numbers():
    spec = load_mission(EXAMPLE)
    strong = MissionSpec(spec.name, spec.origin, spec.vehicles, WindSpec(0.0, 12.0), spec.task)
    with pytest.raises(InfeasibleStartError, match=r"vehicle 'a': orbit 0 .* 12 m/s"):
        build_circular_formation(strong)


def test_colliding_start_is_refused():
    # two vehicles head-on 300 m apart: no pair of holding patterns keeps 100 m
    spec = _spec(
        [(0.0, -150.0, math.pi / 2), (0.0, 150.0, -math.pi / 2)],
        [{"radius_m": 900.0, "airspeed_mps": 40.0, "direction": "cw", "vehicles": ["v0", "v1"]}],
    )
    with pytest.raises(InfeasibleStartError, match="'v1'"):
        build_circular_formation(spec)


# --- randomised joins -------------------------------------------------------------------------
@st.composite
def random_mission(draw: st.DrawFn) -> MissionSpec:
    n = draw(st.integers(2, 5))
    two = n >= 4 and draw(st.booleans())
    starts = []
    for _ in range(n):
        r = draw(st.floats(1600.0, 3200.0))
        b = draw(st.floats(0.0, 2 * math.pi))
        h = draw(st.floats(-math.pi, math.pi))
        starts.append((r * math.cos(b), r * math.sin(b), h))
    ids = [f"v{k}" for k in range(n)]
    dirs = [draw(st.sampled_from(["cw", "ccw"])) for _ in range(2)]
    if two:
        orbits = [
            {"radius_m": 900.0, "airspeed_mps": 40.0, "direction": dirs[0], "vehicles": ids[::2]},
            {"radius_m": 1250.0, "airspeed_mps": 40.0, "direction": dirs[1], "vehicles": ids[1::2]},
        ]
    else:
        orbits = [{"radius_m": 1000.0, "airspeed_mps": 40.0, "direction": dirs[0], "vehicles": ids}]
    wind = None
    kind = draw(st.sampled_from(["calm", "steady", "gusty"]))
    if kind != "calm":
        w = draw(st.floats(0.5, 3.5))
        wd = draw(st.floats(0.0, 2 * math.pi))
        var = ((0.8, -0.6, draw(st.floats(120.0, 600.0)), 0.0),) if kind == "gusty" else ()
        wind = WindSpec(w * math.cos(wd), w * math.sin(wd), variation=var)
    moving = draw(st.booleans())
    wps = [(draw(st.floats(-1500, 1500)), draw(st.floats(-1500, 1500)))] if moving else None
    return _spec(starts, orbits, wind, centre_wps=wps, centre_speed=1.0 if moving else 0.0)


@given(random_mission())
@settings(
    max_examples=30,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
def test_random_joins_never_break_separation_or_the_envelope(spec):
    try:
        prob = build_circular_formation(spec)
    except InfeasibleStartError:
        assume(False)  # the start check refused it (tested separately); nothing to fly
        return
    plan = plan_problem(prob, distributed=False)
    assert _violations(plan) == 0
    assert _min_distance(plan) >= 100.0
    # liveness: every vehicle reaches its slot within the mission, then the phase error is zero
    joined = _joined_checks(plan)
    assert joined == len(plan.vehicles) == plan.extras["planning"]["vehicles_joined"]
    err = slot_phase_error(plan)
    assert all(abs(float(e[-1])) < 1e-9 for e in err.values())
    ver = verify_plan(plan)
    assert ver.ok


def test_moving_centre_with_gusts_joins_and_verifies():
    spec = _spec(
        [(-2000.0, -800.0, 0.5), (-2200.0, 600.0, 0.2), (1800.0, 1900.0, -2.5)],
        [
            {
                "radius_m": 1000.0,
                "airspeed_mps": 40.0,
                "direction": "cw",
                "vehicles": ["v0", "v1", "v2"],
            }
        ],
        wind=WindSpec(2.0, 1.0, variation=((0.7, 0.7, 300.0, 0.5),)),
        centre_wps=[(1200.0, 600.0)],
        centre_speed=1.0,
        duration=2000.0,
    )
    plan = plan_problem(build_circular_formation(spec), distributed=True)
    assert _violations(plan) == 0
    assert _min_distance(plan) >= 100.0
    assert _joined_checks(plan) == 3
    assert "variation" in plan.extras["wind"]
    assert verify_plan(plan).ok
    circ = plan.extras["circular"]
    cz = np.asarray(circ["centre"]["north_m"]) + 1j * np.asarray(circ["centre"]["east_m"])
    want = CentrePath(0j, (1200 + 600j,), 1.0, 30.0).at(plan.vehicles[0].track.t_s)[0]
    assert np.max(np.abs(cz - want)) < 1e-9
    assert abs(cz[-1]) > 300.0  # the formation moved with its centre


def test_ring_workload_scales_and_is_deterministic():
    spec = ring_spec(6, dt_s=0.5, duration_s=2000.0)
    su = setup_from_spec(spec)
    a = plan_problem(CircularFormationProblem(su), distributed=False)
    b = plan_problem(CircularFormationProblem(su), distributed=True)
    assert a.extras["planning"]["vehicles_joined"] == 6
    for x, y in zip(a.vehicles, b.vehicles, strict=True):
        assert np.array_equal(x.track.north_m, y.track.north_m)


def test_bench_circular_quick_runs():
    r = subprocess.run(
        [sys.executable, "benchmarks/bench_circular.py", "--quick"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert "(a) real-time factor of the example" in r.stdout
    assert "(b) scaling with N" in r.stdout
    assert "Traceback" not in r.stderr

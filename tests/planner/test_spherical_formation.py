"""Spherical 3-D formation with delayed directed communication and wind (issue 6, items 2-3)."""

from __future__ import annotations

import dataclasses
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
from mission.planfile import read_plan
from mission.schema import load_mission, parse_mission_text, to_spec
from mission.verify.plan import verify_plan
from planner.core.airframes import airframe
from planner.core.envelope import admissibility, admissibility_3d
from planner.core.spec import WindSpec
from planner.core.wind import WindField
from planner.engine.centralised import run_centralised
from planner.engine.distributed import run
from planner.engine.problem import InfeasibleStartError
from planner.problems.spherical_formation.network import (
    DelayedNetwork,
    DelayModel,
    StateMessage,
    spanning_tree_problems,
)
from planner.problems.spherical_formation.problem import (
    GRID_UNITS,
    Option,
    SphereAgent,
    SphericalFormationProblem,
    build_spherical_formation,
)
from planner.problems.spherical_formation.setup import Gains, setup_from_spec
from tests._orbit_workloads import sphere_spec

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"


def _violations(agents) -> int:
    """Samples failing the planar or the 3-D admissibility check, all vehicles."""
    bad = 0
    for a in agents:
        x = a.array()
        ok = admissibility_3d(a.env, x[:, 0], x[:, 5], x[:, 6], x[:, 7]).ok
        ok &= admissibility(a.env, x[:, 0], x[:, 5], x[:, 6]).ok
        bad += int(np.count_nonzero(~ok))
    return bad


def _run(spec, controller=None, centralised=False):
    p = SphericalFormationProblem(setup_from_spec(spec, controller=controller))
    res = run_centralised(p) if centralised else run(p)
    agents = [a for a in res.agents if isinstance(a, SphereAgent)]
    return p, res, agents, p.metrics(res)["summary"]


# --- envelope: the 3-D check -------------------------------------------------------------------
@settings(max_examples=60, deadline=None)
@given(
    v=st.lists(st.floats(25.0, 60.0), min_size=2, max_size=8),
    w=st.floats(-0.2, 0.2),
)
def test_admissibility_3d_level_equals_planar(v, w):
    env = airframe("c172p").envelope
    t = np.arange(len(v)) * 0.1
    ww = np.full(len(v), w)
    a3 = admissibility_3d(env, t, v, ww, np.zeros(len(v)))
    a2 = admissibility(env, t, v, ww)
    assert np.array_equal(a3.ok, a2.ok)


def test_admissibility_3d_catches_climb_limits():
    env = airframe("c172p").envelope  # climb 3 m/s, flight path 0.15 rad, vertical accel 1
    t = np.array([0.0, 0.1, 0.2])
    v = np.full(3, 40.0)
    w = np.zeros(3)
    assert admissibility_3d(env, t, v, w, [0.0, 0.05, 0.1]).all_ok
    assert not admissibility_3d(env, t, v, w, [3.2, 3.2, 3.2]).all_ok  # climb rate
    assert not admissibility_3d(env, t, v, w, [0.0, 0.2, 0.4]).all_ok  # vertical accel 2 m/s^2
    steep = env.with_overrides(climb_rate_max_mps=20.0)
    assert not admissibility_3d(steep, t, v, w, [7.0, 7.0, 7.0]).all_ok  # gamma 0.175 > 0.15
    # radius through the air with the horizontal airspeed: V/omega = r_min is level-ok only
    w_edge = np.full(3, 40.0 / env.r_min_m)
    assert admissibility(env, t, v, w_edge).all_ok
    assert not admissibility_3d(env, t, v, w_edge, [2.0, 2.0, 2.0]).all_ok


# --- graph and delays ---------------------------------------------------------------------------
def test_spanning_tree_rooted_at_leader():
    assert spanning_tree_problems(3, [(-1, 0), (0, 1), (1, 2)]) == []
    assert spanning_tree_problems(3, [(-1, 0), (1, 2), (2, 1)]) == [1, 2]  # cycle unreachable
    assert spanning_tree_problems(2, [(0, 1), (1, 0)]) == [0, 1]  # nobody hears the leader
    spec = sphere_spec(3, duration_s=1.0)
    spec.task["communication"]["edges"] = [["leader", "u0"], ["u1", "u2"], ["u2", "u1"]]
    with pytest.raises(InfeasibleStartError, match="u1, u2"):
        build_spherical_formation(spec)


@settings(max_examples=40, deadline=None)
@given(
    dmax=st.floats(0.0, 1.0),
    period=st.floats(0.5, 20.0),
    seed=st.integers(0, 1000),
)
def test_network_delivers_only_delayed_newest_state(dmax, period, seed):
    dt = 0.1
    net = DelayedNetwork(dt, DelayModel(0.0, dmax, period, seed), [[(1, 0)], []], 2)
    ages = []
    last = -1
    for k in range(300):
        net.post(0, k, StateMessage(0, k, float(k), 0.0).encode())
        got = net.receive(1, k)
        if 0 in got:
            m = got[0]
            assert m.step <= k and m.psi_ref == float(m.step)
            assert m.step >= last  # never an older state than one already seen
            last = m.step
            ages.append(k - m.step)
    # a message is used at the first sample after it arrives: age <= d rounded up to a sample
    assert ages and max(ages) <= math.ceil(dmax / dt - 1e-9)
    if dmax >= 0.5:
        assert max(ages) * dt >= 0.5 * dmax  # the delays are really there, and vary
        assert min(ages) < max(ages)


# --- the examples through the CLI -----------------------------------------------------------------
@pytest.mark.parametrize("name", ["spherical_4", "spherical_c172p_4_wind"])
def test_example_plans_verifies_and_converges(tmp_path, name):
    out = tmp_path / "plan.json"
    png = tmp_path / "plan.png"
    r = subprocess.run(
        [sys.executable, "-m", "mission", "plan", str(EXAMPLES / f"{name}.yaml"), "-o", str(out),
         "--plot", str(png)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 0, r.stdout + r.stderr
    v = subprocess.run(
        [sys.executable, "-m", "mission", "verify", str(out)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert v.returncode == 0 and "COMPLIANT" in v.stdout, v.stdout + v.stderr
    plan = read_plan(out)
    spec = load_mission(EXAMPLES / f"{name}.yaml")
    for vp, veh in zip(plan.vehicles, spec.vehicles, strict=True):  # starts at the initial state
        tr = vp.track
        assert (tr.north_m[0], tr.east_m[0], tr.up_m[0]) == (
            veh.initial.north_m, veh.initial.east_m, veh.initial.up_m)  # fmt: skip
        assert tr.airspeed_mps[0] == veh.initial.airspeed_mps
    sph = plan.extras["spherical"]
    summ = sph["summary"]
    assert summ["formation_error_rad"]["initial"] > 0.3
    assert summ["formation_error_rad"]["final"] < 3e-3
    assert summ["leader_error_rad"]["final"] < 5e-3
    assert summ["altitude_error_m"]["final"] < 0.1  # on the sphere's circles
    assert summ["orbit_error_m"]["final"] < 5.0
    assert sph["delay"]["max_age_s"] >= 0.9  # delays up to 1 s were in force
    sep = sph["min_separation"]
    assert sep["required_m"] == spec.task["min_separation_m"] > 0
    assert sep["lower_bound_m"] >= sep["required_m"]
    assert png.stat().st_size > 10_000


def test_plan_closer_than_min_separation_is_refused(tmp_path):
    """spherical_4 keeps 115.6 m (v3/v4 at 38 s); asking for 120 m is refused at planning:
    exit 2, one line naming the pair, nothing written."""
    text = (EXAMPLES / "spherical_4.yaml").read_text()
    assert "  min_separation_m: 50\n" in text
    mission = tmp_path / "tight.yaml"
    mission.write_text(text.replace("  min_separation_m: 50\n", "  min_separation_m: 120\n"))
    out = tmp_path / "plan.json"
    r = subprocess.run(
        [sys.executable, "-m", "mission", "plan", str(mission), "-o", str(out)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 2, r.stdout + r.stderr
    err = r.stderr.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert "'v3' and 'v4'" in err and "min_separation_m 120" in err
    assert not out.exists()


def test_verify_needs_the_time_varying_wind(tmp_path):
    """The wind example's positions are consistent only with the time-varying, sheared field."""
    spec = load_mission(EXAMPLES / "spherical_c172p_4_wind.yaml")
    spec.task["duration_max_s"] = 60.0
    p, res, _, _ = _run(spec)
    plan = p.to_plan(res)
    assert verify_plan(plan).ok
    steady = dataclasses.replace(
        plan, extras={**plan.extras, "wind": {"north_mps": 0.0, "east_mps": 3.0}}
    )
    assert not verify_plan(steady).ok


# --- the delay-aware design against the delay-free one (seed Fig. 3) ------------------------------
def test_delay_aware_converges_where_delay_free_degrades():
    spec = load_mission(EXAMPLES / "spherical_c172p_4_wind.yaml")
    spec.task["duration_max_s"] = 300.0
    res = {}
    for dmax in (1.0, 0.0):
        spec.task["communication"]["delay"]["max_s"] = dmax
        for ctrl in ("delay_aware", "delay_free"):
            _, _, agents, summ = _run(spec, controller=ctrl)
            assert _violations(agents) == 0
            res[dmax, ctrl] = summ["formation_error_rad"]["final"]
    # with delays: the delay-aware design converges, the delay-free one keeps a large error
    assert res[1.0, "delay_aware"] < 0.01
    assert res[1.0, "delay_free"] > 8 * res[1.0, "delay_aware"]
    assert res[1.0, "delay_free"] > 0.04
    # without delay both reach the formation: the difference is the delay
    assert res[0.0, "delay_free"] < 0.25 * res[1.0, "delay_free"]
    assert res[0.0, "delay_aware"] < 0.01


def test_distributed_and_centralised_agree():
    spec = sphere_spec(
        4, duration_s=30.0, wind=WindSpec(2.0, 1.0, variation=((1.0, 0.5, 30.0, 0.2),))
    )
    _, _, a1, _ = _run(spec)
    _, _, a2, _ = _run(spec, centralised=True)
    for x, y in zip(a1, a2, strict=True):
        assert np.array_equal(x.array(), y.array())


# --- randomised missions: feasibility never depends on what is heard ------------------------------
@settings(max_examples=12, deadline=None, suppress_health_check=list(HealthCheck))
@given(
    n=st.integers(2, 5),
    wind_n=st.floats(-3.0, 3.0),
    wind_e=st.floats(-3.0, 3.0),
    gust=st.floats(0.0, 1.5),
    gust_period=st.floats(5.0, 120.0),
    shear=st.floats(-0.002, 0.002),
    controller=st.sampled_from(["delay_aware", "delay_free"]),
    dmax=st.floats(0.0, 1.0),
    phase_err=st.floats(0.0, 90.0),
    up_off=st.floats(0.0, 150.0),
    k_heading=st.floats(0.1, 3.0),
    k_radial=st.floats(0.01, 0.5),
    dh=st.floats(-60.0, 60.0),
    dv=st.floats(-4.0, 4.0),
    dr=st.floats(-150.0, 150.0),
    seed=st.integers(0, 10_000),
)
def test_random_missions_every_sample_admissible(
    monkeypatch, n, wind_n, wind_e, gust, gust_period, shear, controller, dmax, phase_err,
    up_off, k_heading, k_radial, dh, dv, dr, seed,
):  # fmt: skip
    monkeypatch.setattr(SphereAgent, "recheck_backup", True)  # verify the backup every step
    wind = WindSpec(wind_n, wind_e, variation=((gust, -gust, gust_period, 0.3),),
                    gradient=(shear, -shear, 1200.0))  # fmt: skip
    spec = sphere_spec(n, radius_m=1500.0, polar_deg=(20.0, 10.0, 0.0, -10.0), wind=wind,
                       controller=controller, duration_s=40.0, delay_max_s=dmax,
                       phase_error_deg=phase_err, up_offset_m=up_off, seed=seed)  # fmt: skip
    env = spec.vehicles[0].envelope
    vehicles = []
    for k, v in enumerate(spec.vehicles):  # joins: off the orbit, off the tangent, off speed
        ini = v.initial
        sign = 1 if k % 2 else -1
        r = math.hypot(ini.north_m, ini.east_m)
        f = (r + sign * dr) / r
        vel = min(max(ini.airspeed_mps + sign * dv, env.v_min_mps), env.v_max_mps)
        vehicles.append(dataclasses.replace(v, initial=dataclasses.replace(
            ini, north_m=ini.north_m * f, east_m=ini.east_m * f,
            heading_rad=ini.heading_rad + math.radians(sign * dh), airspeed_mps=vel)))  # fmt: skip
    spec = dataclasses.replace(spec, vehicles=tuple(vehicles))
    setup = setup_from_spec(spec)
    setup = dataclasses.replace(setup, gains=Gains(k_heading=k_heading, k_radial=k_radial))
    try:
        p = SphericalFormationProblem(setup)
    except InfeasibleStartError:  # the drawn wind leaves no common phase rate: rejected, fine
        assume(False)
    res = run(p)
    agents = [a for a in res.agents if isinstance(a, SphereAgent)]
    assert _violations(agents) == 0
    # the wind really is planned through: ground track = air velocity + the field
    field = WindField.from_spec(wind)
    for a in agents:
        x = a.array()
        wn, we = field.sample(x[:, 3], x[:, 0])
        assert np.allclose(x[:, 10], wn) and np.allclose(x[:, 11], we)


@pytest.mark.parametrize("corrupt", ["guidance", "messages"])
def test_feasibility_survives_wild_guidance_and_corrupt_messages(monkeypatch, corrupt):
    """The guarantee is the agent's own backup: garbage options (a broken guidance) or garbage
    received states (NaN, random phases) change what is preferred, never admissibility."""
    monkeypatch.setattr(SphereAgent, "recheck_backup", True)
    rng = np.random.default_rng(7)
    if corrupt == "guidance":

        def wild(self, shared, rate):
            g = GRID_UNITS
            return Option(
                self.v + float(rng.uniform(-3.0, 3.0)) * self.lim.dv,
                self.m + int(rng.integers(-3 * g, 3 * g + 1)),
                self.nc + int(rng.integers(-3 * g, 3 * g + 1)),
            )

        monkeypatch.setattr(SphereAgent, "guidance", wild)
    else:
        real = DelayedNetwork.receive

        def noisy(self, receiver, step):
            got = real(self, receiver, step)
            return {
                j: StateMessage(
                    m.sender,
                    m.step,
                    float(rng.choice([np.nan, 1e6, -50.0])),
                    float(rng.normal(0.0, 100.0)),
                )
                for j, m in got.items()
            }

        monkeypatch.setattr(DelayedNetwork, "receive", noisy)
    spec = sphere_spec(4, duration_s=60.0, wind=WindSpec(3.0, -2.0, variation=((1.0, 1.0, 20.0,
                                                                               0.0),)))  # fmt: skip
    _, _, agents, _ = _run(spec)
    assert _violations(agents) == 0
    counts = np.array([a.option_counts for a in agents]).sum(axis=0)
    if corrupt == "guidance":
        assert counts[1] + counts[2] > 100  # the fallbacks did the work
    assert counts.sum() == 4 * 600


# --- mission schema ----------------------------------------------------------------------------
def _text(edges: str, extra: str = "") -> str:
    base = (EXAMPLES / "spherical_4.yaml").read_text()
    head, _, _ = base.partition("    edges:")
    return head + f"    edges: {edges}\n" + "  controller: delay_aware\n" + extra


def test_schema_rejects_bad_graphs():
    with pytest.raises(InputError) as e:
        parse_mission_text(_text("[[leader, v1], [v1, v2], [v3, v4], [v4, v3], [v2, nobody]]"))
    msg = str(e.value)
    assert "'nobody' is not a vehicle id" in msg
    assert "no directed path to v3, v4" in msg
    with pytest.raises(InputError, match="has no in-neighbours"):
        parse_mission_text(_text("[[leader, v1], [v1, v2], [v2, v3], [v3, v4], [v1, leader]]"))
    with pytest.raises(InputError, match="cannot hear itself"):
        parse_mission_text(_text("[[leader, v1], [v1, v2], [v2, v3], [v3, v4], [v2, v2]]"))
    ok = parse_mission_text(_text("[[leader, v1], [leader, v2], [leader, v3], [leader, v4]]"))
    assert ok.mission.type == "spherical_formation"


def test_schema_time_varying_wind_only_where_planned():
    text = (EXAMPLES / "formation_c172p_4.yaml").read_text()
    text = text.replace(
        "wind: {north_mps: 0.0, east_mps: 0.0}",
        "wind: {north_mps: 0.0, east_mps: 0.0, variation: [{north_mps: 1.0, period_s: 30.0}]}",
    )
    with pytest.raises(InputError, match="not supported by mission type 'rigid_formation'"):
        parse_mission_text(text)
    spec = load_mission(EXAMPLES / "spherical_c172p_4_wind.yaml")
    assert spec.wind is not None and spec.wind.variation == ((1.5, 0.0, 60.0, 0.0),)
    assert spec.wind.gradient == (0.0, 0.001, 1200.0)
    assert spec.task["orbits"]["c1"]["polar_rad"] == pytest.approx(math.radians(24.0))


def test_bench_spherical_quick_runs():
    r = subprocess.run(
        [sys.executable, "benchmarks/bench_spherical.py", "--quick"],
        capture_output=True, text=True, cwd=ROOT, timeout=120,
    )  # fmt: skip
    assert r.returncode == 0, r.stdout + r.stderr
    for part in ("(a) real-time factor", "(b) scaling with N", "(c) delay-aware vs delay-free"):
        assert part in r.stdout
    rows = [ln.split() for ln in r.stdout.split("(b)")[1].split("(c)")[0].splitlines()[2:]]
    assert [row[0] for row in rows if row] == ["4", "8"]
    assert all(row[-1] == "0" for row in rows if row)  # zero violations


def test_schema_3d_envelope_fields():
    text = (EXAMPLES / "spherical_c172p_4_wind.yaml").read_text()
    over = (
        "    airframe: c172p\n"
        "    envelope: {flight_path_angle_max_deg: %s, vertical_accel_max_mps2: 0.8}\n"
    )
    good = text.replace("    airframe: c172p\n", over % "10.0", 1)
    assert good != text
    spec = to_spec(parse_mission_text(good))
    env = spec.vehicles[0].envelope
    assert env.flight_path_angle_max_rad == pytest.approx(math.radians(10.0))
    assert env.vertical_accel_max_mps2 == 0.8
    assert spec.vehicles[1].envelope.flight_path_angle_max_rad == 0.15  # the default
    bad = text.replace("    airframe: c172p\n", over % "70.0", 1)
    with pytest.raises(InputError, match=r"vehicles\.0\.envelope\.flight_path_angle_max_deg"):
        parse_mission_text(bad)


@pytest.mark.sitl
@pytest.mark.parametrize("name", ["spherical_4", "spherical_c172p_4_wind"])
def test_example_flies_compliant_in_sitl(tmp_path, name):
    """Closed loop on the JSBSim SITL fleet through the bridge over the whole 420 s plan (the
    wind example with its gusts and shear flown by the simulator): compliant, and the flown
    formation holds after the first 30 s (measured pairwise-distance RMS 0.73 m and 1.10 m;
    the wind example's whole-flight RMS, ~5 m, is the c172p lagging its planned speed in the
    first climbs)."""
    r = subprocess.run(
        [sys.executable, "-m", "mission", "sim", str(EXAMPLES / f"{name}.yaml"), "--duration",
         "420", "--out", str(tmp_path), "--quiet"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert r.returncode == 0, r.stdout + r.stderr
    assert "verdict: compliant" in r.stdout
    assert (tmp_path / "flight.tlog").stat().st_size > 100_000
    rep = json.loads((tmp_path / "report.json").read_text())
    assert rep["compliant"] and rep["flight"]["t_end_s"] >= 419.0
    fm = rep["formation"]
    assert fm["settled_rms_m"] < 3.0

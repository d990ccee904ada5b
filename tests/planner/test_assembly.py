"""Time-coordinated assembly from arbitrary starts (issue 14, first slice):
:mod:`planner.core.assembly` and the rigid formation's assembly phase
(:mod:`planner.problems.rigid_formation.assembly_phase`).

Random admissible starts (positions within a few km, any heading, speeds in the band,
altitudes) for four c172p and for a mixed fleet (J3Cub + two X8) are planned through the
registry; every plan must pass ``skyform verify``'s own checks (every sample, the kinematics,
the slot geometry from the entry on), keep the separation over the continuous tracks, arrive at
T exactly and never beat the lower bound.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mission.verify.plan import verify_plan
from planner.core.airframes import AIRFRAMES
from planner.core.assembly import (
    JoinState,
    dubins,
    lower_bound_s,
    segment_min_distance,
)
from planner.core.plan import Track
from planner.core.spec import InitialState, MissionSpec, VehicleSpec
from planner.engine.registry import build_problem, plan_mission
from planner.problems.rigid_formation.assembly_phase import (
    AssembledFormationProblem,
    AssemblyRefusedError,
)

C172 = AIRFRAMES["c172p"].envelope
CUB = AIRFRAMES["J3Cub"].envelope
X8 = AIRFRAMES["skywalker_x8"].envelope
DIAMOND = {"forward_m": [0, -50, -50, -100], "right_m": [0, -50, 50, 0]}
VEE = {"forward_m": [0, -40, -40], "right_m": [0, -40, 40]}


def scattered_spec(
    envs, slots, starts, *, cruise, dt=0.5, duration=20.0, assembly=None, waypoint=(6000.0, 0.0)
) -> MissionSpec:
    """A rigid formation whose vehicles start at ``starts`` ((n, e, up, heading_rad, V) each)."""
    ids = [f"v{i}" for i in range(len(envs))]
    vehicles = tuple(
        VehicleSpec(
            id=ids[i],
            sysid=i + 1,
            airframe="custom",
            envelope=envs[i],
            initial=InitialState(*starts[i]),
            link=f"udpout:127.0.0.1:{14600 + i}",
        )
        for i in range(len(envs))
    )
    task = {
        "type": "rigid_formation",
        "dt_s": dt,
        "duration_max_s": duration,
        "cruise_mps": cruise,
        "acceptance_radius_m": 150.0,
        "waypoints": [{"north_m": waypoint[0], "east_m": waypoint[1], "up_m": None}],
        "offsets": {
            ids[i]: {
                "forward_m": float(slots["forward_m"][i]),
                "right_m": float(slots["right_m"][i]),
            }
            for i in range(len(envs))
        },
    }
    if assembly is not None:
        task["assembly"] = assembly
    return MissionSpec(
        "scattered", {"lat_deg": 46.9, "lon_deg": 7.5, "alt_m": 500.0}, vehicles, None, task
    )


def starts_strategy(envs, spread_m: float, min_apart_m: float):
    """Random admissible starts, pairwise at least ``min_apart_m`` apart (3-D)."""

    def one(env):
        lo, hi = float(env.speed_min(0.0)), env.v_max_mps
        return st.tuples(
            st.floats(-spread_m, spread_m),
            st.floats(-spread_m, spread_m),
            st.floats(200.0, 400.0),
            st.floats(-math.pi, math.pi),
            st.floats(lo, hi),
        )

    def apart(ss):
        return all(
            math.dist(a[:3], b[:3]) >= min_apart_m for i, a in enumerate(ss) for b in ss[i + 1 :]
        )

    return st.tuples(*[one(e) for e in envs]).filter(apart)


def check_assembled_plan(spec: MissionSpec) -> dict[str, float]:
    """Plan ``spec`` and hold the plan to verify, separation, T and the lower bound."""
    problem = build_problem(spec)
    assert isinstance(problem, AssembledFormationProblem)
    plan = plan_mission(spec)
    a = plan.extras["assembly"]
    t_end = a["t_end_s"]
    verdict = verify_plan(plan)
    assert verdict.ok, verdict.table()
    # arrival at T exactly: a sample at T, flying the formation's heading and speed, in the
    # slots (the slot_distance rows above hold from T on), straight
    for vp in plan.vehicles:
        tr = vp.track
        k = int(np.flatnonzero(np.isclose(tr.t_s, t_end, rtol=0, atol=1e-9))[0])
        assert tr.t_s[k] == pytest.approx(t_end, abs=1e-9)
        assert tr.airspeed_mps[k] == pytest.approx(a["speed_mps"], abs=1e-9)
        assert tr.turn_rate_rps[k] == 0.0
        assert math.cos(tr.heading_rad[k] - a["heading_rad"]) == pytest.approx(1.0, abs=1e-12)
    # separation over the continuous tracks of the assembly (and on into the formation)
    cut = [
        Track(*(getattr(vp.track, f)[vp.track.t_s <= t_end] for f in Track.__dataclass_fields__))
        for vp in plan.vehicles
    ]
    dmin, _ = segment_min_distance(cut)
    assert dmin >= a["separation_m"] - 1e-6
    assert t_end >= a["lower_bound_s"]
    assert a["lower_bound_vmax_s"] >= a["lower_bound_s"]
    return {
        "t_end_s": t_end,
        "lower_bound_s": a["lower_bound_s"],
        "lb_vmax": a["lower_bound_vmax_s"],
        "min_sep_m": dmin,
        "sep": a["separation_m"],
    }


RECORD: list[dict[str, float]] = []


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(starts_strategy([C172] * 4, 2500.0, 150.0))
def test_c172p_random_starts_assemble(starts):
    spec = scattered_spec([C172] * 4, DIAMOND, starts, cruise=40.0)
    RECORD.append(check_assembled_plan(spec))


@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(starts_strategy([CUB, X8, X8], 1500.0, 120.0))
def test_mixed_fleet_random_starts_assemble(starts):
    spec = scattered_spec([CUB, X8, X8], VEE, starts, cruise=22.0)
    RECORD.append(check_assembled_plan(spec))


def test_dubins_words_reach_their_goal_and_bound_the_time():
    rng = np.random.default_rng(3)
    for _ in range(200):
        s = (*rng.uniform(-2000, 2000, 2), rng.uniform(-4, 4))
        g = (*rng.uniform(-2000, 2000, 2), rng.uniform(-4, 4))
        words = dubins(s, g, 250.0)
        assert "LSL" in words and "RSR" in words  # the CSC words that always exist
        best = min(w[0] for w in words.values())
        assert best >= math.hypot(g[0] - s[0], g[1] - s[1]) - 1e-6
    a = JoinState(0.0, 0.0, 300.0, 0.0, 40.0)
    b = JoinState(3000.0, 0.0, 300.0, 0.0, 40.0)
    assert lower_bound_s(C172, a, b) == pytest.approx(3000.0 / C172.v_max_mps)


def test_starts_in_the_slots_take_the_unchanged_path():
    starts = [
        (f, r, 300.0, 0.0, 40.0)
        for f, r in zip(DIAMOND["forward_m"], DIAMOND["right_m"], strict=True)
    ]
    spec = scattered_spec([C172] * 4, DIAMOND, starts, cruise=40.0)
    problem = build_problem(spec)
    assert not isinstance(problem, AssembledFormationProblem)
    assert "assembly" not in plan_mission(spec).extras
    # asked for explicitly, the same start assembles
    spec2 = replace(spec, task={**spec.task, "assembly": {"mode": "asap"}})
    assert isinstance(build_problem(spec2), AssembledFormationProblem)


def test_at_s_is_met_exactly_or_refused():
    starts = [
        (-1500.0, 800.0, 320.0, math.radians(200), 35.0),
        (600.0, -1200.0, 280.0, math.radians(45), 45.0),
        (1800.0, 1500.0, 300.0, math.radians(300), 40.0),
        (-300.0, -2500.0, 350.0, math.radians(90), 50.0),
    ]
    asap = scattered_spec([C172] * 4, DIAMOND, starts, cruise=40.0)
    t_asap = plan_mission(asap).extras["assembly"]["t_end_s"]
    later = scattered_spec([C172] * 4, DIAMOND, starts, cruise=40.0, assembly={"at_s": t_asap + 40})
    got = check_assembled_plan(later)
    assert got["t_end_s"] == t_asap + 40
    early = scattered_spec([C172] * 4, DIAMOND, starts, cruise=40.0, assembly={"at_s": 30.0})
    with pytest.raises(
        AssemblyRefusedError, match=r"^mission\.assembly\.at_s: no assembly at 30 s"
    ):
        build_problem(early)


def test_separation_is_checked_between_samples():
    # two vehicles crossing between samples: at the samples 10 m apart, at mid-step 0
    t = np.array([0.0, 1.0])
    a = Track(
        t,
        np.array([-5.0, 5.0]),
        np.zeros(2),
        np.zeros(2),
        np.zeros(2),
        np.full(2, 10.0),
        np.zeros(2),
    )
    b = Track(
        t,
        np.array([5.0, -5.0]),
        np.zeros(2),
        np.zeros(2),
        np.full(2, math.pi),
        np.full(2, 10.0),
        np.zeros(2),
    )
    d, pair = segment_min_distance([a, b])
    assert pair == (0, 1) and d == pytest.approx(0.0, abs=1e-12)


#: The scattered-start mission (kept in tests/data: every file of examples/ needs a digest).
SCATTERED = Path(__file__).resolve().parents[1] / "data" / "formation_c172p_4_scattered.yaml"


def _with_assembly(tmp_path: Path, name: str, block: str) -> Path:
    """The scattered mission with ``block`` (YAML lines under ``mission:``) added."""
    m = tmp_path / name
    m.write_text(SCATTERED.read_text() + block)
    return m


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "mission", *args], capture_output=True, text=True, timeout=300
    )


def test_cli_plans_and_verifies_a_scattered_start(tmp_path):
    m = SCATTERED
    v = _cli("validate", str(m))
    assert v.returncode == 0, v.stderr
    assert "assembly (the vehicles do not start in their slots): 4 vehicles join at t=" in v.stdout
    out = tmp_path / "plan.json"
    p = _cli("plan", str(m), "-o", str(out))
    assert p.returncode == 0, p.stderr
    plan = json.loads(out.read_text())
    t_end = plan["assembly"]["t_end_s"]
    assert plan["vehicles"][0]["t_s"][0] == 0.0 and t_end in plan["vehicles"][0]["t_s"]
    r = _cli("verify", str(out))
    assert r.returncode == 0, r.stdout + r.stderr


def test_cli_refuses_an_infeasible_assembly_with_one_line(tmp_path):
    m = _with_assembly(tmp_path, "early.yaml", "  assembly: {at_s: 30}\n")
    for verb in (("validate", str(m)), ("plan", str(m), "-o", str(tmp_path / "p.json"))):
        r = _cli(*verb)
        assert r.returncode == 2, r.stdout + r.stderr
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and "mission.assembly.at_s" in lines[0], r.stderr
        assert "Traceback" not in r.stderr
    assert not (tmp_path / "p.json").exists()
    both = _with_assembly(tmp_path, "both.yaml", "  assembly: {mode: asap, at_s: 300}\n")
    r = _cli("validate", str(both))
    assert r.returncode == 2 and "mission.assembly.at_s" in r.stderr


def test_cli_explicit_point_heading_and_separation(tmp_path):
    block = (
        "  assembly: {point: {north_m: 3000, east_m: 0}, heading_deg: 0, separation_m: 40,"
        " up_m: 300}\n"
    )
    m = _with_assembly(tmp_path, "explicit.yaml", block)
    v = _cli("validate", str(m))
    assert v.returncode == 0, v.stderr
    assert "assembly (as asked)" in v.stdout and "at (3000, 0) m heading 0.0 deg" in v.stdout
    assert "separation >= 40 m" in v.stdout
    wide = _with_assembly(tmp_path, "wide.yaml", "  assembly: {separation_m: 80}\n")
    r = _cli("validate", str(wide))
    assert r.returncode == 2 and "mission.assembly.separation_m" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1

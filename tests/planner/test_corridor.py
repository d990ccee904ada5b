"""Path-dependent constraint corridors (seed 002, issue 7 item 1): bounds never crossed, every
sample admissible, infeasible bounds rejected at planning time with one line."""

from __future__ import annotations

import json
import math
import os
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from _cli import run_cli
from _plans import example_plan
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mission.schema import load_mission, parse_mission_text, to_spec
from mission.verify.plan import verify_plan
from planner.core.plan import Plan
from planner.engine.problem import InfeasibleStartError
from planner.engine.registry import plan_problem
from planner.problems.constraint_corridor.paths import CorridorError
from planner.problems.constraint_corridor.problem import CorridorProblem, build_constraint_corridor
from tests._formation import kinematic_errors, violations

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "corridor_c172p_4.yaml"


_cli = run_cli


# --- independent checks of a plan ------------------------------------------------------------
def _dist_to_polyline(pn: np.ndarray, pe: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Point-to-polyline distance written out separately (last leg extended beyond its end)."""
    best = np.full(pn.shape, np.inf)
    for k in range(len(pts) - 1):
        a, b = pts[k], pts[k + 1]
        d = b - a
        t = ((pn - a[0]) * d[0] + (pe - a[1]) * d[1]) / float(d @ d)
        t = np.maximum(t, 0.0) if k == len(pts) - 2 else np.clip(t, 0.0, 1.0)
        best = np.minimum(best, np.hypot(pn - a[0] - t * d[0], pe - a[1] - t * d[1]))
    return best


def dense_slack(prob: CorridorProblem, step_m: float = 0.25) -> tuple[float, float]:
    """The same slacks on a dense s grid (between samples), from the flyable geometry."""
    su = prob.setup
    s = np.arange(0.0, su.sync.end, step_m)
    geo = prob.samples(s, np.ones_like(s))
    worst_c = min(
        float(
            np.min(
                np.interp(s, *su.corridor_by_vehicle[i])
                - _dist_to_polyline(geo["n"][i], geo["e"][i], p.pts)
            )
        )
        for i, p in enumerate(su.paths)
    )
    worst_s = math.inf
    for sp in su.spacing:
        d = np.hypot(geo["n"][sp.i] - geo["n"][sp.j], geo["e"][sp.i] - geo["e"][sp.j])
        lo = np.interp(s, sp.s_m, sp.min_m)
        hi = np.interp(s, sp.s_m, sp.max_m)
        worst_s = min(worst_s, float(np.min(d - lo)), float(np.min(hi - d)))
    return worst_c, worst_s


def check_plan(plan: Plan) -> None:
    """Zero envelope violations, consistent kinematics, no bound crossed: the bounds are
    rechecked by the independent verifier ``skyform verify`` runs (mission.verify.plan), which
    must apply the corridor check to every vehicle and the spacing check to every bounded pair,
    with a slack of at least zero at every sample (its rows carry a 1e-9 m tolerance)."""
    assert violations(plan) == 0
    e_pos, e_head = kinematic_errors(plan)
    assert e_pos <= 1.0 and e_head <= 1.0
    ver = verify_plan(plan)
    assert ver.ok, ver.table()
    rows = [(t.id, w) for t in ver.tracks for w in t.mission]
    assert {tid for tid, w in rows if w.name == "corridor"} == {v.id for v in plan.vehicles}
    n_pairs = len(plan.extras["corridor"]["bounds"]["spacing"])
    assert sum(w.name == "spacing" for _, w in rows) == n_pairs
    worst = min(w.margin for _, w in rows if w.name in ("corridor", "spacing"))
    assert worst >= 1e-9, ver.table()


# --- the example -----------------------------------------------------------------------------
def test_example_plans_admissible_within_every_bound_and_both_engines_agree() -> None:
    spec = load_mission(EXAMPLE)
    plan = example_plan(EXAMPLE)
    check_plan(plan)
    assert plan.extras["planning"]["completed"]
    # the bounds are active (the example is not trivially loose): the gap squeezes to 30 m
    sp = plan.extras["corridor"]["reference"]["spacing"][0]
    assert min(sp["distance_m"]) < 31.0 and max(sp["distance_m"]) > 59.0
    c, s = dense_slack(build_constraint_corridor(spec))
    assert c >= 0.0 and s >= 0.0
    central = example_plan(EXAMPLE, distributed=False)
    for a, b in zip(plan.vehicles, central.vehicles, strict=True):
        for name in ("north_m", "east_m", "heading_rad", "airspeed_mps", "turn_rate_rps"):
            np.testing.assert_array_equal(getattr(a.track, name), getattr(b.track, name))
    # each vehicle starts exactly where and how the mission says
    for v, vp in zip(spec.vehicles, plan.vehicles, strict=True):
        assert abs(vp.track.north_m[0] - v.initial.north_m) < 1e-6
        assert abs(vp.track.east_m[0] - v.initial.east_m) < 1e-6
        assert abs(vp.track.airspeed_mps[0] - v.initial.airspeed_mps) < 0.01 * 40


def test_example_plan_and_verify_cli(tmp_path: Path) -> None:
    out = tmp_path / "plan.json"
    r = _cli("plan", str(EXAMPLE), "-o", str(out))
    assert r.returncode == 0, r.stdout + r.stderr
    r = _cli("verify", str(out))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "COMPLIANT" in r.stdout
    assert json.loads(out.read_text())["corridor"]["type"] == "constraint_corridor"


def test_verify_rechecks_the_bounds_and_catches_a_crossed_one(tmp_path: Path) -> None:
    """`skyform verify` recomputes distance to path and spacing from the tracks: a plan whose
    recorded bounds are tighter than what the tracks do is non-compliant (exit 1)."""
    out = tmp_path / "plan.json"
    assert _cli("plan", str(EXAMPLE), "-o", str(out)).returncode == 0
    r = _cli("verify", str(out))
    assert r.returncode == 0 and " corridor " in r.stdout and " spacing " in r.stdout
    data = json.loads(out.read_text())
    for knots in data["corridor"]["bounds"]["corridor_by_vehicle"].values():
        for k in knots:
            k["half_width_m"] = 30.0  # the turn is cut by 62-69 m
    data["corridor"]["bounds"]["spacing"][0]["knots"][3]["min_m"] = 35.0  # the gap is at 30 m
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    r = _cli("verify", str(bad))
    assert r.returncode == 1, r.stdout + r.stderr
    rows = [ln for ln in r.stdout.splitlines() if ln.endswith("VIOLATION")]
    assert {ln.split()[1] for ln in rows} == {"corridor", "spacing"}, r.stdout


# --- rejections at planning time -------------------------------------------------------------
def _example_dict() -> dict[str, Any]:
    return yaml.safe_load(EXAMPLE.read_text())


def _plan_text(tmp_path: Path, data: dict[str, Any]) -> subprocess.CompletedProcess:
    f = tmp_path / "m.yaml"
    f.write_text(yaml.safe_dump(data, sort_keys=False))
    return _cli("plan", str(f), "-o", str(tmp_path / "p.json"))


def _one_line_exit2(r: subprocess.CompletedProcess, tmp_path: Path) -> str:
    assert r.returncode == 2, r.stdout + r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "p.json").exists()
    return lines[0]


def test_corner_tighter_than_the_corridor_allows_is_rejected(tmp_path: Path) -> None:
    data = _example_dict()
    for k in data["mission"]["corridor"]:
        if k["s_m"] in (6900, 8600):
            k["half_width_m"] = 50  # the turn's flyable arcs are 64-78 m off the polylines
    line = _one_line_exit2(_plan_text(tmp_path, data), tmp_path)
    assert "cannot plan" in line and "the corridor allows" in line
    assert "turn of 60 deg at waypoint 5" in line


def test_a_vehicle_s_own_corridor_overrides_the_team_s(tmp_path: Path) -> None:
    data = _example_dict()
    data["mission"]["paths"]["b"]["corridor"] = [{"s_m": 0, "half_width_m": 40}]
    line = _one_line_exit2(_plan_text(tmp_path, data), tmp_path)
    assert "vehicle 'b'" in line and "the corridor allows 40.0 m" in line
    data["mission"]["paths"]["b"]["corridor"] = [{"s_m": 0, "half_width_m": 80}]
    r = _plan_text(tmp_path, data)
    assert r.returncode == 0, r.stderr
    plan = json.loads((tmp_path / "p.json").read_text())
    assert plan["corridor"]["bounds"]["corridor_by_vehicle"]["b"] == [
        {"s_m": 0.0, "half_width_m": 80.0}
    ]


def test_turn_radius_below_r_min_is_rejected(tmp_path: Path) -> None:
    data = _example_dict()
    data["mission"]["paths"]["d"]["turn_radius_m"] = 200  # c172p r_min is 250 m
    line = _one_line_exit2(_plan_text(tmp_path, data), tmp_path)
    assert "'d'" in line and "r_min 250" in line


def test_spacing_band_the_speed_band_cannot_keep_through_a_turn(tmp_path: Path) -> None:
    """Lanes 300 m apart through a 90 degree turn with a narrow speed band (v_max 34 m/s): the
    inner vehicle needs a path speed above what the outer one may fly: no path speed exists."""
    spec = _lane_mission(
        n=2,
        spacing=300.0,
        squeeze=1.0,
        turn_deg=90.0,
        radius=420.0,
        dt=0.5,
        cruise=32.0,
        w_straight=20.0,
        w_turn=400.0,
        band=(0.5, 3.0),
        envelope={"v_max_mps": 34.0},
    )
    with pytest.raises(CorridorError, match="no path speed keeps the team") as e:
        build_constraint_corridor(spec)
    assert "\n" not in str(e.value) and "'v0'" in str(e.value) and "'v1'" in str(e.value)


def test_spacing_band_broken_by_the_paths_is_rejected() -> None:
    spec = _lane_mission(
        n=3,
        spacing=60.0,
        squeeze=0.5,
        turn_deg=0.0,
        radius=400.0,
        dt=0.5,
        cruise=40.0,
        w_straight=20.0,
        w_turn=20.0,
        band=(0.9, 1.1),
    )
    spec.task["spacing"][0]["bounds"] = [{"s_m": 0.0, "min_m": 45.0, "max_m": 75.0}]
    with pytest.raises(CorridorError, match="is below the band") as e:
        build_constraint_corridor(spec)
    assert "'v0' and 'v1'" in str(e.value)


def test_timing_law_brakes_in_time_for_a_tighter_band_ahead() -> None:
    """Lanes 300 m apart: around s = 4000 m the outer vehicle's turn acceleration allows only
    ~36.6 m/s of path speed. The team starts at 44 m/s, holds it, brakes at the timing law's
    limit just in time, and speeds up again after: every sample admissible, no bound crossed,
    both engines identical."""
    spec = _lane_mission(
        n=2,
        spacing=300.0,
        squeeze=1.0,
        turn_deg=90.0,
        radius=420.0,
        dt=0.5,
        cruise=44.0,
        w_straight=20.0,
        w_turn=400.0,
        band=(0.5, 3.0),
    )
    prob = build_constraint_corridor(spec)
    _, hi = prob.band(0.0)
    assert prob.v0 == pytest.approx(44.0) and hi < 40.0  # holding 44 m/s would not be safe
    plan = plan_problem(prob)
    check_plan(plan)
    ref = plan.extras["corridor"]["reference"]
    v, s = np.array(ref["path_speed_mps"]), np.array(ref["s_m"])
    team_hi = prob.cell_hi.min(axis=0)
    k = int(np.argmin(team_hi))  # the tightest cell
    near = np.abs(s - prob.setup.grid[k]) < 30.0
    assert near.any() and np.max(v[near]) <= team_hi[k] + 1e-6  # slow through it
    assert np.max(v[s < 1500.0]) == pytest.approx(44.0)  # not braking earlier than needed
    assert v[-1] > 43.0  # and back to cruise after it
    assert plan.extras["planning"]["completed"]
    central = plan_problem(prob, distributed=False)
    for a, b in zip(plan.vehicles, central.vehicles, strict=True):
        np.testing.assert_array_equal(a.track.airspeed_mps, b.track.airspeed_mps)


def test_the_geometry_check_is_tight() -> None:
    """A corridor 1 m narrower than the flyable path's largest deviation is rejected, one
    1 m wider (plus the check's Lipschitz margin) is accepted."""
    spec = _lane_mission(
        n=1,
        spacing=0.0,
        squeeze=1.0,
        turn_deg=70.0,
        radius=400.0,
        dt=0.5,
        cruise=40.0,
        w_straight=500.0,
        w_turn=500.0,
        band=(0.5, 2.0),
    )
    prob = build_constraint_corridor(spec)
    su = prob.setup
    dev = float(np.max(su.paths[0].distance_to_polyline(prob.geo["n"][0], prob.geo["e"][0])))
    for width, ok in ((dev - 1.0, False), (dev + 2.0, True)):
        spec.task["corridor"] = [{"s_m": 0.0, "half_width_m": width}]
        if ok:
            build_constraint_corridor(spec)
        else:
            with pytest.raises(CorridorError, match="the corridor allows"):
                build_constraint_corridor(spec)


@pytest.mark.parametrize(
    ("edit", "field", "message"),
    [
        (lambda m: m["paths"].pop("d"), "mission.paths", "no path for vehicle(s) d"),
        (
            lambda m: m["paths"]["c"]["waypoints"].pop(),
            "mission.paths.c.waypoints",
            "has 6 waypoints",
        ),
        (
            lambda m: m["corridor"][1].update(s_m=0),
            "mission.corridor.1.s_m",
            "must be greater than the previous knot",
        ),
        (
            lambda m: m["spacing"][0].update(between=["a", "zz"]),
            "mission.spacing.0.between",
            "'zz' is not a vehicle id",
        ),
        (
            lambda m: m["spacing"][0]["bounds"][0].update(min_m=80),
            "mission.spacing.0.bounds.0.min_m",
            "must be below max_m",
        ),
    ],
)
def test_schema_rejects_malformed_corridors(edit, field, message) -> None:
    from mission.errors import InputError

    data = _example_dict()
    edit(data["mission"])
    with pytest.raises(InputError) as e:
        parse_mission_text(yaml.safe_dump(data, sort_keys=False), "m.yaml")
    text = str(e.value)
    assert field in text and message in text, text


# --- random missions -------------------------------------------------------------------------
def _lane_mission(
    *,
    n: int,
    spacing: float,
    squeeze: float,
    turn_deg: float,
    radius: float,
    dt: float,
    cruise: float,
    w_straight: float,
    w_turn: float,
    band: tuple[float, float],
    airframe: str = "c172p",
    scale: float = 1.0,
    envelope: dict[str, float] | None = None,
) -> Any:
    """``n`` lanes abreast (``spacing`` apart) that squeeze by ``squeeze`` through a gap, then a
    ``turn_deg`` turn; spacing bands ``band`` times the nominal lane spacing."""
    th = math.radians(turn_deg)
    cen = [(0, 0), (1500, 0), (2300, 0), (3300, 0), (4100, 0), (5600, 0)]
    cen = [(a * scale, b * scale) for a, b in cen]
    cen.append((cen[-1][0] + 2000 * scale * math.cos(th), 2000 * scale * math.sin(th)))
    sc = [1, 1, squeeze, squeeze, 1, 1, 1]
    offs = [(i - 0.5 * (n - 1)) * spacing for i in range(n)]

    def lane(b0: float) -> list[dict[str, float]]:
        pts = []
        for k, (pn, pe) in enumerate(cen):
            k0, k1 = max(k - 1, 0), min(k + 1, len(cen) - 1)
            h0 = math.atan2(pe - cen[k0][1], pn - cen[k0][0]) if k > 0 else None
            h1 = math.atan2(cen[k1][1] - pe, cen[k1][0] - pn) if k < len(cen) - 1 else None
            h0 = h1 if h0 is None else h0
            h1 = h0 if h1 is None else h1
            b = b0 * sc[k] / math.cos(0.5 * (h1 - h0))
            hb = 0.5 * (h0 + h1)
            pts.append({"north_m": pn - b * math.sin(hb), "east_m": pe + b * math.cos(hb)})
        return pts

    ids = [f"v{i}" for i in range(n)]
    s_turn = 5600 * scale
    vehicles = []
    paths = {}
    for i, vid in enumerate(ids):
        p = lane(offs[i])
        vehicles.append(
            {
                "id": vid,
                "sysid": i + 1,
                "airframe": airframe,
                "initial": {
                    "north_m": p[0]["north_m"],
                    "east_m": p[0]["east_m"],
                    "up_m": 300.0,
                    "heading_deg": 0.0,
                    "airspeed_mps": cruise,
                },
                "link": f"udpout:127.0.0.1:{16000 + i}",
                **({"envelope": dict(envelope)} if envelope else {}),
            }
        )
        r = radius - offs[i] * math.copysign(1.0, turn_deg or 1.0)
        paths[vid] = {"waypoints": p, "turn_radius_m": max(r, radius * 0.5)}
    knots_s = [0.0, 1400 * scale, 2400 * scale, 3200 * scale, 4200 * scale]
    knots_s += [s_turn - 900 * scale, s_turn - 400 * scale, s_turn + 1400 * scale]
    knots_s += [s_turn + 1800 * scale]
    gaps = [1, 1, squeeze, squeeze, 1, 1, 1, 1, 1]
    spacing_bounds = []
    for i in range(n - 1):
        kn = []
        for j, s in enumerate(knots_s):
            nom = spacing * gaps[j]
            turn = 1.6 if s_turn - 400 * scale <= s <= s_turn + 1400 * scale else 1.0
            kn.append({"s_m": s, "min_m": band[0] * nom, "max_m": band[1] * nom * turn + 1.0})
        spacing_bounds.append({"between": [ids[i], ids[i + 1]], "bounds": kn})
    corridor = [
        {"s_m": 0.0, "half_width_m": w_straight},
        {"s_m": s_turn - 900 * scale, "half_width_m": w_straight},
        {"s_m": s_turn - 400 * scale, "half_width_m": w_turn},
        {"s_m": s_turn + 1400 * scale, "half_width_m": w_turn},
        {"s_m": s_turn + 1800 * scale, "half_width_m": w_straight},
    ]
    data = {
        "name": "lanes",
        "origin": {"lat_deg": 47.0, "lon_deg": 8.0, "alt_m": 500.0},
        "vehicles": vehicles,
        "mission": {
            "type": "constraint_corridor",
            "dt_s": dt,
            "duration_max_s": 900.0,
            "cruise_mps": cruise,
            "paths": paths,
            "corridor": corridor,
            "spacing": spacing_bounds,
        },
    }
    return to_spec(parse_mission_text(yaml.safe_dump(data, sort_keys=False), "lanes.yaml"))


@st.composite
def lane_missions(draw: Any) -> Any:
    airframe, scale, lo_cruise, hi_cruise = draw(
        st.sampled_from([("c172p", 1.0, 33.0, 54.0), ("skywalker_x8", 0.15, 13.0, 23.5)])
    )
    return _lane_mission(
        n=draw(st.integers(1, 4)),
        spacing=draw(st.floats(30.0, 150.0)) * scale,
        squeeze=draw(st.floats(0.3, 1.0)),
        turn_deg=draw(st.floats(-100.0, 100.0)),
        radius=draw(st.floats(300.0, 900.0)) * scale,
        dt=draw(st.sampled_from([0.25, 0.5, 1.0])),
        cruise=draw(st.floats(lo_cruise, hi_cruise)),
        w_straight=draw(st.floats(2.0, 30.0)) * scale,
        w_turn=draw(st.floats(20.0, 200.0)) * scale,
        band=(draw(st.floats(0.5, 0.98)), draw(st.floats(1.02, 1.6))),
        airframe=airframe,
        scale=scale,
    )


@settings(
    max_examples=int(os.environ.get("SKYFORM_CORRIDOR_EXAMPLES", "25")),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(lane_missions())
def test_random_corridors_never_cross_a_bound_or_are_rejected_in_one_line(spec) -> None:
    try:
        prob = build_constraint_corridor(spec)
    except InfeasibleStartError as e:  # CorridorError included
        msg = str(e)
        assert msg and "\n" not in msg
        assert "vehicle" in msg or "wind" in msg
        return
    plan = plan_problem(prob, distributed=False)
    check_plan(plan)
    c, s = dense_slack(prob, step_m=0.5)
    assert c >= 0.0 and s >= 0.0
    assert plan.extras["planning"]["completed"]


@st.composite
def braking_missions(draw: Any) -> Any:
    """Wide lanes through a turn: the outer lane's limits ahead often call for a slower path
    speed than the team starts with (the timing law must brake in time)."""
    return _lane_mission(
        n=draw(st.integers(2, 3)),
        spacing=draw(st.floats(150.0, 320.0)),
        squeeze=1.0,
        turn_deg=draw(st.floats(60.0, 100.0)) * draw(st.sampled_from([-1.0, 1.0])),
        radius=draw(st.floats(380.0, 650.0)),
        dt=draw(st.sampled_from([0.25, 0.5, 1.0])),
        cruise=draw(st.floats(36.0, 50.0)),
        w_straight=30.0,
        w_turn=500.0,
        band=(0.3, 3.0),
    )


@settings(
    max_examples=int(os.environ.get("SKYFORM_CORRIDOR_EXAMPLES", "12")),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(braking_missions())
def test_random_speed_changes_are_planned_in_time_or_rejected(spec) -> None:
    try:
        prob = build_constraint_corridor(spec)
    except InfeasibleStartError as e:
        assert str(e) and "\n" not in str(e)
        return
    plan = plan_problem(prob, distributed=False)
    check_plan(plan)
    assert plan.extras["planning"]["completed"]
    v = np.array(plan.extras["corridor"]["reference"]["path_speed_mps"])
    lo, hi = prob.band(0.0)
    if not lo <= prob.v0 <= hi:  # it had to change speed: it did, within A_lim per step
        assert np.max(np.abs(np.diff(v))) <= prob.a_lim * prob.dt_s * (1 + 1e-9)

"""``skyform verify``: independent re-check of plans (exit 0 ok, 1 violation, 2 bad input)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from _plans import example_plan
from _verify_tracks import c172p_plan, integrate, ramp, replace_arrays
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mission.cli import main
from mission.planfile import write_plan
from mission.verify.margins import climbs, envelope_margins, tolerances
from mission.verify.plan import verify_plan
from planner.core.airframes import airframe
from planner.core.envelope import G0_MPS2, Envelope, admissibility, admissibility_3d
from planner.core.plan import Plan, Track, VehiclePlan

ROOT = Path(__file__).resolve().parents[2]
C172 = airframe("c172p").envelope
DT = 0.1


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "mission", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )


def _plan_of(env: Envelope, track: Track, vid: str = "a", extras: dict | None = None) -> Plan:
    return Plan(
        "injected",
        {"lat_deg": 47.0, "lon_deg": 8.0, "alt_m": 500.0},
        DT,
        [VehiclePlan(vid, 1, "custom", env, track)],
        extras or {},
    )


def _report(tmp_path: Path, plan: Plan, capsys: pytest.CaptureFixture) -> tuple[int, dict]:
    path = tmp_path / "plan.json"
    write_plan(path, plan)
    capsys.readouterr()
    rc = main(["verify", str(path), "--json"])
    return rc, json.loads(capsys.readouterr().out)


# --- compliant plans --------------------------------------------------------------------------


def test_compliant_plan_exits_0_with_a_table(tmp_path: Path) -> None:
    path = tmp_path / "plan.json"
    write_plan(path, c172p_plan())
    r = _cli("verify", str(path))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "COMPLIANT" in r.stdout
    for name in ("v_min", "v_max", "stall", "bank", "radius", "accel", "turn_accel", "position"):
        assert name in r.stdout
    r = _cli("verify", str(path), "--json")
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    assert rep["compliant"] is True
    assert [t["id"] for t in rep["tracks"]] == ["a", "b"]
    stall = rep["tracks"][0]["envelope"]["stall"]
    # the worst stall margin is in the turn (10-21 s), where the load factor raises the floor
    assert 10.0 <= stall["t_s"] <= 21.0
    n = 1 / math.cos(math.atan(40 * 0.9 * float(C172.turn_rate_max(40.0)) / C172.g_mps2))
    assert stall["margin"] == pytest.approx(40 - 1.2 * 24.0 * math.sqrt(n), rel=1e-9)


EXAMPLES = (
    "formation_c172p_4.yaml",
    "radar_deception_c172p_4.yaml",
    "formation_6.yaml",
    "reconfiguration_6.yaml",
    "radar_deception_4.yaml",
)


@pytest.mark.parametrize("example", EXAMPLES)
def test_generated_plans_are_compliant(
    tmp_path: Path, capsys: pytest.CaptureFixture, example: str
) -> None:
    """Plans the real planner makes from the bundled examples pass the independent check."""
    plan = example_plan(ROOT / "examples" / example)
    rc, rep = _report(tmp_path, plan, capsys)
    bad = {
        t["id"]: [k for k, w in {**t["envelope"], **t["consistency"]}.items() if not w["ok"]]
        for t in rep["tracks"]
        if not t["compliant"]
    }
    assert rc == 0 and rep["compliant"], bad
    assert len(rep["tracks"]) == len(plan.vehicles) + ("phantom" in plan.extras)
    if "radar" in example:
        assert rep["tracks"][-1]["kind"] == "phantom"


def test_plan_then_verify_through_the_cli_with_wind(tmp_path: Path) -> None:
    """``skyform plan`` then ``skyform verify``: ground positions drift with the wind."""
    text = (ROOT / "examples" / "formation_c172p_4.yaml").read_text()
    windy = text.replace(
        "wind: {north_mps: 0.0, east_mps: 0.0}", "wind: {north_mps: 2.0, east_mps: 6.0}"
    )
    assert windy != text
    mission = tmp_path / "windy.yaml"
    mission.write_text(windy)
    out = tmp_path / "windy.json"
    r = _cli("plan", str(mission), "-o", str(out))
    assert r.returncode == 0, r.stderr
    r = _cli("verify", str(out), "--json")
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr
    rep = json.loads(r.stdout)
    assert all(t["consistency"]["position"]["ok"] for t in rep["tracks"])


# --- injected violations, one constraint class at a time ---------------------------------------

# an envelope where the stall floor binds before the radius and bank limits do
LOW_STALL = Envelope(
    v_stall_mps=24.0,
    v_min_mps=30.0,
    v_max_mps=55.0,
    bank_max_rad=math.radians(45.0),
    r_min_m=50.0,
    accel_max_mps2=0.5,
    turn_accel_max_rps2=0.03,
)


def _turning(
    env: Envelope, v: float, w: float, hold: int = 80
) -> tuple[Track, tuple[float, float]]:
    """Straight, roll (within turn_accel) into turn rate ``w`` at speed ``v``, hold, roll out."""
    up = ramp(0.0, w, 0.9 * env.turn_accel_max_rps2, DT)
    ws = np.concatenate([np.zeros(20), up, np.full(hold, w), up[::-1][1:], np.zeros(20)])
    start = (19 + up.size) * DT  # the last ramp sample already holds w
    return integrate(np.full(ws.size, v), ws, DT), (start, start + hold * DT)


def _stall_case() -> tuple[Envelope, Track, tuple[float, float]]:
    # 31 m/s at 32 deg of bank: floor 1.2*24*sqrt(1/cos 32deg) = 31.27 m/s; radius 157 m > 50 m
    w = G0_MPS2 * math.tan(math.radians(32.0)) / 31.0
    tr, hold = _turning(LOW_STALL, 31.0, w)
    return LOW_STALL, tr, hold


def _radius_case() -> tuple[Envelope, Track, tuple[float, float]]:
    tr, hold = _turning(C172, 40.0, 0.17)  # radius 235 m < 250 m; bank 34.7 deg < 35 deg
    return C172, tr, hold


def _bank_case() -> tuple[Envelope, Track, tuple[float, float]]:
    tr, hold = _turning(C172, 55.0, 0.13)  # bank 36.1 deg > 35 deg; radius 423 m
    return C172, tr, hold


def _speed_case(v_end: float, rate: float) -> tuple[Envelope, Track, tuple[float, float]]:
    v = np.concatenate([np.full(20, 40.0), ramp(40.0, v_end, rate, DT), np.full(30, v_end)])
    return C172, integrate(v, np.zeros(v.size), DT), (2.0, v.size * DT)


def _turn_accel_case() -> tuple[Envelope, Track, tuple[float, float]]:
    w = np.concatenate([np.zeros(20), ramp(0.0, 0.08, 0.045, DT), np.full(20, 0.08)])
    return C172, integrate(np.full(w.size, 40.0), w, DT), (2.0, 2.0 + 0.08 / 0.045 + 0.2)


def _climbing(env: Envelope, c_top: float, rate: float) -> tuple[Track, float, float, float]:
    """Level, climb rate ramped at ``rate`` to ``c_top``, held 3 s, ramped back, level.

    Returns the track and the times the ramp starts, the hold starts and the hold ends.
    """
    up_ramp = ramp(0.0, c_top, rate, DT)
    c = np.concatenate([np.zeros(20), up_ramp, np.full(30, c_top), up_ramp[::-1][1:], np.zeros(20)])
    up = 300.0 + np.concatenate([[0.0], np.cumsum(0.5 * DT * (c[1:] + c[:-1]))])
    tr = integrate(np.full(c.size, 40.0), np.zeros(c.size), DT, up=up)
    hold = (19 + up_ramp.size) * DT
    return tr, 2.0, hold, hold + 30 * DT


CLIMBER = Envelope(
    v_stall_mps=24.0,
    v_min_mps=30.0,
    v_max_mps=55.0,
    bank_max_rad=math.radians(35.0),
    r_min_m=250.0,
    accel_max_mps2=0.5,
    turn_accel_max_rps2=0.03,
    climb_rate_max_mps=10.0,
    flight_path_angle_max_rad=0.1,
    vertical_accel_max_mps2=1.0,
)


def _climb_case() -> tuple[Envelope, Track, tuple[float, float]]:
    tr, _, t0, t1 = _climbing(C172, 4.0, 0.5)  # 4 m/s > 3 m/s; 5.7 deg; 0.5 m/s^2
    return C172, tr, (t0, t1 + DT)


def _flight_path_case() -> tuple[Envelope, Track, tuple[float, float]]:
    tr, _, t0, t1 = _climbing(CLIMBER, 5.0, 0.5)  # asin(5/40) = 7.2 deg > 5.7 deg
    return CLIMBER, tr, (t0, t1 + DT)


def _vertical_accel_case() -> tuple[Envelope, Track, tuple[float, float]]:
    tr, t0, _, t2 = _climbing(C172, 2.0, 1.5)  # 1.5 m/s^2 > 1 m/s^2 pitching up and down
    return C172, tr, (t0, t2 + 2.0 / 1.5 + 2 * DT)


CASES = {
    "stall": _stall_case,
    "radius": _radius_case,
    "bank": _bank_case,
    "accel": lambda: _speed_case(50.0, 0.6),
    "v_max": lambda: _speed_case(56.0, 0.4),
    "v_min": lambda: _speed_case(29.5, 0.4),
    "turn_accel": _turn_accel_case,
    "climb": _climb_case,
    "flight_path": _flight_path_case,
    "vertical_accel": _vertical_accel_case,
}


@pytest.mark.parametrize("constraint", list(CASES))
def test_injected_violation_is_named_with_its_time(
    tmp_path: Path, capsys: pytest.CaptureFixture, constraint: str
) -> None:
    env, track, (t0, t1) = CASES[constraint]()
    rc, rep = _report(tmp_path, _plan_of(env, track), capsys)
    assert rc == 1
    assert rep["compliant"] is False
    tr = rep["tracks"][0]
    failing = {k for k, w in tr["envelope"].items() if not w["ok"]}
    assert failing == {constraint}, tr["envelope"]
    worst = tr["envelope"][constraint]
    assert worst["margin"] < 0
    assert t0 - 1e-9 <= worst["t_s"] <= t1 + 1e-9
    # the first violation may come earlier, while rolling into the turn or speeding up
    assert 2.0 - 1e-9 <= worst["first_violation_t_s"] <= worst["t_s"]
    assert all(c["ok"] for c in tr["consistency"].values()), tr["consistency"]
    # the planner's own planar admissibility agrees that the plan is not admissible (the climb
    # constraints aside, which it does not check)
    adm = admissibility(env, track.t_s, track.airspeed_mps, track.turn_rate_rps)
    assert adm.all_ok == (constraint in ("climb", "flight_path", "vertical_accel"))
    # and the human table names the constraint as a violation
    path = tmp_path / "plan.json"
    capsys.readouterr()
    assert main(["verify", str(path)]) == 1
    text = capsys.readouterr().out
    assert any(constraint in ln and "VIOLATION" in ln for ln in text.splitlines())


def test_violation_exit_code_through_the_real_cli(tmp_path: Path) -> None:
    env, track, _ = _stall_case()
    path = tmp_path / "plan.json"
    write_plan(path, _plan_of(env, track))
    r = _cli("verify", str(path))
    assert r.returncode == 1, r.stdout + r.stderr
    assert "stall" in r.stdout and "VIOLATION" in r.stdout


def test_phantom_is_checked_against_its_own_envelope(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    plan = c172p_plan()
    phantom_env = Envelope(
        v_stall_mps=0.0,
        v_min_mps=360.0,
        v_max_mps=440.0,
        bank_max_rad=math.radians(60.0),
        r_min_m=5000.0,
        accel_max_mps2=20.0,
        turn_accel_max_rps2=0.01,
    )
    n = len(plan.vehicles[0].track)
    good = integrate(np.full(n, 400.0), np.zeros(n), DT)
    extras = {"phantom": {**good.to_dict(), "envelope": phantom_env.to_dict()}}
    ok_plan = Plan(plan.mission, plan.origin, DT, plan.vehicles, extras)
    rc, rep = _report(tmp_path, ok_plan, capsys)
    assert rep["tracks"][-1]["kind"] == "phantom" and rep["tracks"][-1]["compliant"]
    # no radars in this plan: the line-of-sight checks cannot be applied, so it is not compliant
    assert rc == 1
    assert all(not t["mission"]["los"]["applied"] for t in rep["tracks"][:-1])
    # 0.09 rad/s at 400 m/s: radius 4444 m < 5000 m (turned into within turn_accel limits)
    w = np.concatenate([np.zeros(20), ramp(0.0, 0.09, 0.009, DT)])
    w = np.concatenate([w, np.full(n - w.size, 0.09)])
    bad = integrate(np.full(n, 400.0), w, DT)
    extras = {"phantom": {**bad.to_dict(), "envelope": phantom_env.to_dict()}}
    rc, rep = _report(tmp_path, Plan(plan.mission, plan.origin, DT, plan.vehicles, extras), capsys)
    assert rc == 1
    ph = rep["tracks"][-1]
    assert ph["id"] == "phantom" and not ph["compliant"]
    assert not ph["envelope"]["radius"]["ok"]
    assert all(all(w["ok"] for w in t["envelope"].values()) for t in rep["tracks"][:-1])


# --- kinematic consistency ---------------------------------------------------------------------


def test_inconsistent_positions_headings_and_period_are_violations(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    base = c172p_plan(ids=("a",)).vehicles[0]
    tr = base.track
    east = tr.east_m.copy()
    east[150:] += 3.0  # a 3 m jump at t = 15 s: the speeds do not explain it
    rc, rep = _report(tmp_path, _plan_of(C172, replace_arrays(tr, east_m=east)), capsys)
    cons = rep["tracks"][0]["consistency"]
    assert rc == 1 and not cons["position"]["ok"] and cons["position"]["t_s"] == pytest.approx(15.0)
    assert cons["heading"]["ok"] and all(w["ok"] for w in rep["tracks"][0]["envelope"].values())

    # heading stored in degrees while the turn rate is in rad/s
    rc, rep = _report(
        tmp_path, _plan_of(C172, replace_arrays(tr, heading_rad=np.degrees(tr.heading_rad))), capsys
    )
    assert rc == 1 and not rep["tracks"][0]["consistency"]["heading"]["ok"]

    # turn rate of the wrong sign (left-positive convention)
    flipped = replace_arrays(tr, turn_rate_rps=-tr.turn_rate_rps)
    rc, rep = _report(tmp_path, _plan_of(C172, flipped), capsys)
    assert rc == 1 and not rep["tracks"][0]["consistency"]["heading"]["ok"]

    # samples every 0.1 s but the plan claims 0.2 s
    p = _plan_of(C172, tr)
    rc, rep = _report(tmp_path, Plan(p.mission, p.origin, 0.2, p.vehicles), capsys)
    assert rc == 1 and not rep["tracks"][0]["consistency"]["period"]["ok"]


def test_turn_hidden_between_samples_is_caught(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """A turn-rate pulse inside one step: every sample looks admissible, the motion is not."""
    fine_dt, stride = 0.05, 10
    w = np.zeros(401)
    w[201:210] = 0.05  # 10.05-10.45 s, strictly inside the step 10.0 -> 10.5 s
    fine = integrate(np.full(w.size, 40.0), w, fine_dt, sub=4)
    coarse = Track(*(getattr(fine, k)[::stride] for k in fine.__dataclass_fields__))
    assert not coarse.turn_rate_rps.any()
    adm = admissibility(C172, coarse.t_s, coarse.airspeed_mps, coarse.turn_rate_rps)
    assert adm.all_ok  # the samples alone are fine
    plan = Plan(
        "hidden",
        {"lat_deg": 0.0, "lon_deg": 0.0, "alt_m": 0.0},
        fine_dt * stride,
        [VehiclePlan("a", 1, "c172p", C172, coarse)],
    )
    rc, rep = _report(tmp_path, plan, capsys)
    cons = rep["tracks"][0]["consistency"]
    assert rc == 1 and not cons["heading"]["ok"]
    assert cons["heading"]["first_violation_t_s"] == pytest.approx(10.5)


def test_wind_block_is_used_for_position_consistency(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    env = C172
    up = ramp(0.0, 0.1, 0.02, DT)
    w = np.concatenate([np.zeros(50), up, np.full(60, 0.1), up[::-1], np.zeros(100)])
    v = np.full(w.size, 40.0)
    tr = integrate(v, w, DT, wind=(0.0, 5.0))
    rc, _ = _report(tmp_path, _plan_of(env, tr), capsys)
    assert rc == 1  # ground track drifts east: inconsistent without the wind
    rc, rep = _report(
        tmp_path, _plan_of(env, tr, extras={"wind": {"north_mps": 0.0, "east_mps": 5.0}}), capsys
    )
    assert rc == 0, rep


# --- mission constraints: line of sight, rigid slots -------------------------------------------


def _shifted(plan: Plan, index: int, d_north: float, d_east: float) -> Plan:
    """``plan`` with one vehicle's whole track moved (its kinematics stay consistent)."""
    vs = list(plan.vehicles)
    v = vs[index]
    tr = replace_arrays(v.track, north_m=v.track.north_m + d_north, east_m=v.track.east_m + d_east)
    vs[index] = VehiclePlan(v.id, v.sysid, v.airframe, v.envelope, tr)
    return Plan(plan.mission, plan.origin, plan.dt_s, vs, plan.extras)


def test_line_of_sight_and_rigid_slots_are_checked(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    rd = example_plan(ROOT / "examples" / "radar_deception_c172p_4.yaml")
    rc, rep = _report(tmp_path, rd, capsys)
    assert rc == 0
    assert all(set(t["mission"]) == {"los", "between"} for t in rep["tracks"][:-1])
    rc, rep = _report(tmp_path, _shifted(rd, 1, 0.0, 2.0), capsys)  # 2 m off its line of sight
    assert rc == 1
    failing = {
        t["id"]: [
            k
            for k, w in {**t["envelope"], **t["consistency"], **t["mission"]}.items()
            if not w["ok"]
        ]
        for t in rep["tracks"]
    }
    assert failing == {v.id: (["los"] if i == 1 else []) for i, v in enumerate(rd.vehicles)} | {
        "phantom": []
    }

    fm = example_plan(ROOT / "examples" / "formation_c172p_4.yaml")
    rc, rep = _report(tmp_path, fm, capsys)
    assert rc == 0 and all("slot_distance" in t["mission"] for t in rep["tracks"])
    rc, rep = _report(tmp_path, _shifted(fm, 3, 0.5, 0.0), capsys)  # 0.5 m out of its slot
    assert rc == 1
    bad = {t["id"] for t in rep["tracks"] if not t["compliant"]}
    assert fm.vehicles[3].id in bad
    assert all(
        w["ok"] for t in rep["tracks"] for w in {**t["envelope"], **t["consistency"]}.values()
    )


def test_vehicle_beyond_the_phantom_is_not_between(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """A vehicle on the line of sight but past the phantom deceives nobody."""
    wide = Envelope(0.0, 50.0, 600.0, math.radians(60.0), 500.0, 20.0, 0.05)
    n = 100
    ph = integrate(np.full(n, 400.0), np.zeros(n), DT, start=(10_000.0, 0.0, 3000.0, 0.0))
    radar = {"north_m": 0.0, "east_m": 0.0, "up_m": 0.0}
    for lam, ok in ((0.25, True), (1.2, False)):
        tr = Track(
            ph.t_s,
            lam * ph.north_m,
            lam * ph.east_m,
            lam * ph.up_m,
            ph.heading_rad,
            lam * ph.airspeed_mps,
            ph.turn_rate_rps,
        )
        extras = {"phantom": {**ph.to_dict(), "envelope": wide.to_dict()}, "radars": [radar]}
        rc, rep = _report(tmp_path, _plan_of(wide, tr, extras=extras), capsys)
        mission = rep["tracks"][0]["mission"]
        assert mission["los"]["ok"] and mission["between"]["ok"] is ok
        assert rc == (0 if ok else 1), rep
        assert mission["between"]["margin"] == pytest.approx(min(lam, 1 - lam))


# --- bad input ---------------------------------------------------------------------------------


def test_bad_input_exits_2_with_location(tmp_path: Path) -> None:
    r = _cli("verify", str(tmp_path / "missing.json"))
    assert r.returncode == 2 and "missing.json" in r.stderr and "Traceback" not in r.stderr

    path = tmp_path / "plan.json"
    write_plan(path, c172p_plan())
    text = path.read_text().replace('"airspeed_mps": [40.0', '"airspeed_mps": ["fast"', 1)
    bad = tmp_path / "bad.json"
    bad.write_text(text)
    r = _cli("verify", str(bad))
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and r.stdout == ""
    line = next(i for i, ln in enumerate(text.splitlines(), 1) if '"fast"' in ln)
    assert f"{bad}:{line}: vehicles.0.airspeed_mps:" in r.stderr

    broken = tmp_path / "broken.json"
    broken.write_text('{"schema": "skyform.plan/1", "mission": ')
    r = _cli("verify", str(broken))
    assert r.returncode == 2 and f"{broken}:1:" in r.stderr


def test_phantom_without_envelope_is_bad_input(tmp_path: Path) -> None:
    plan = c172p_plan()
    n = len(plan.vehicles[0].track)
    ph = integrate(np.full(n, 400.0), np.zeros(n), DT)
    path = tmp_path / "plan.json"
    write_plan(path, Plan(plan.mission, plan.origin, DT, plan.vehicles, {"phantom": ph.to_dict()}))
    r = _cli("verify", str(path))
    assert r.returncode == 2, r.stdout
    line = next(i for i, ln in enumerate(path.read_text().splitlines(), 1) if '"phantom"' in ln)
    assert f"{path}:{line}: phantom.envelope: missing" in r.stderr


# --- cross-check with planner.core.envelope.admissibility
# -------------------------------------------

envelopes = st.builds(
    lambda vs, vmin_f, span, bank, r, a, al: Envelope(
        v_stall_mps=vs,
        v_min_mps=1.2 * vs * vmin_f + 1.0,
        v_max_mps=(1.2 * vs * vmin_f + 1.0) * span,
        bank_max_rad=math.radians(bank),
        r_min_m=r,
        accel_max_mps2=a,
        turn_accel_max_rps2=al,
    ),
    st.one_of(st.just(0.0), st.floats(1.0, 40.0)),
    st.floats(1.0, 1.5),
    st.floats(1.1, 3.0),
    st.floats(5.0, 75.0),
    st.floats(1.0, 2000.0),
    st.floats(0.05, 5.0),
    st.floats(0.005, 1.0),
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(env=envelopes, seed=st.integers(0, 2**32 - 1), n=st.integers(2, 60))
def test_verify_agrees_with_admissibility_on_random_samples(env: Envelope, seed: int, n: int):
    rng = np.random.default_rng(seed)
    dt = rng.uniform(0.01, 1.0, n)
    t = np.cumsum(dt)
    v = rng.uniform(0.7 * env.v_min_mps, 1.2 * env.v_max_mps, n)
    w_top = float(np.max(env.turn_rate_max(np.linspace(env.v_min_mps, env.v_max_mps, 64))))
    w = rng.uniform(-1.5, 1.5, n) * max(w_top, 1e-3)
    w[rng.random(n) < 0.2] = 0.0  # straight samples: infinite radius
    tr = Track(t, np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n), v, w)
    mine = envelope_margins(env, tr)
    tol = tolerances(env)
    adm = admissibility(env, t, v, w)
    rel = 1e-9

    # constraints written the same way must agree numerically
    np.testing.assert_allclose(
        np.minimum(mine["v_min"], mine["stall"]), adm.speed_low_mps, rtol=rel, atol=1e-9
    )
    np.testing.assert_allclose(mine["v_max"], adm.speed_high_mps, rtol=rel, atol=1e-9)
    np.testing.assert_allclose(mine["accel"], adm.accel_mps2, rtol=rel, atol=1e-9)
    np.testing.assert_allclose(mine["turn_accel"], adm.turn_accel_rps2, rtol=rel, atol=1e-9)

    # the others are written differently (bank angle, radius in metres): the verdicts must agree
    # wherever a sample is not within rounding of a boundary
    def clear(x: np.ndarray, scale: float) -> np.ndarray:
        return np.abs(x) > 1e-7 * scale

    bank_ok = mine["bank"] >= -tol["bank"]
    radius_ok = mine["radius"] >= -tol["radius"]
    turn_ok = adm.turn_rate_rps >= 0
    curv_ok = adm.curvature_per_m >= 0
    sel = clear(adm.curvature_per_m, 1 / env.r_min_m) & clear(mine["radius"], env.r_min_m)
    assert np.array_equal(radius_ok[sel], curv_ok[sel])
    sel = (
        clear(adm.turn_rate_rps, w_top)
        & clear(mine["bank"], 90.0)
        & clear(mine["radius"], env.r_min_m)
    )
    assert np.array_equal((bank_ok & radius_ok)[sel], turn_ok[sel])

    # and so must the overall per-sample verdict
    names = ("v_min", "v_max", "stall", "bank", "radius", "accel", "turn_accel")
    all_mine = np.all([mine[k] >= -tol[k] for k in names], axis=0)
    scales = {
        "v_min": env.v_min_mps,
        "v_max": env.v_max_mps,
        "stall": env.v_max_mps,
        "bank": 90.0,
        "radius": env.r_min_m,
        "accel": env.accel_max_mps2,
        "turn_accel": env.turn_accel_max_rps2,
    }
    sel = np.all([clear(mine[k], scales[k]) for k in names], axis=0)
    for name, scale in (
        ("speed_low_mps", env.v_min_mps),
        ("turn_rate_rps", w_top),
        ("curvature_per_m", 1 / env.r_min_m),
    ):
        sel &= clear(getattr(adm, name), scale)
    assert np.array_equal(all_mine[sel], adm.ok[sel])


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), frac=st.floats(0.2, 1.3))
def test_random_integrated_tracks_verdict_matches_admissibility(seed: int, frac: float) -> None:
    """Consistent random tracks: verify's verdict equals admissibility's (no climb in them)."""
    rng = np.random.default_rng(seed)
    env = C172
    n = 200
    # random accelerations up to frac * the limits, speed kept roughly in the band
    a = rng.uniform(-frac, frac, n) * env.accel_max_mps2
    v = np.clip(40.0 + np.cumsum(a) * DT, 25.0, 60.0)
    al = rng.uniform(-frac, frac, n) * env.turn_accel_max_rps2
    w = np.cumsum(al) * DT
    w = np.clip(w, -frac * env.turn_rate_max(v), frac * env.turn_rate_max(v))
    tr = integrate(v, w, DT, sub=8)
    verdict = verify_plan(_plan_of(env, tr))
    adm = admissibility(env, tr.t_s, v, w)
    (track,) = verdict.tracks
    assert all(c.ok for c in track.consistency) or not adm.all_ok
    env_ok = all(wst.ok for wst in track.envelope)
    assert env_ok == adm.all_ok
    assert track.bad_samples == int(np.count_nonzero(~adm.ok))


# --- 3-D checks: climbing flight (stall with the pull-up, radius at the horizontal airspeed) ----

#: An envelope whose climb limits leave room for steep climbs, so that the 3-D stall floor and
#: the horizontal turn radius are what a climbing track violates.
CLIMB3D = Envelope(
    v_stall_mps=24.0,
    v_min_mps=30.0,
    v_max_mps=55.0,
    bank_max_rad=math.radians(35.0),
    r_min_m=250.0,
    accel_max_mps2=0.5,
    turn_accel_max_rps2=0.03,
    climb_rate_max_mps=15.0,
    flight_path_angle_max_rad=0.25,
    vertical_accel_max_mps2=2.0,
)


def _climbing_turn(
    env: Envelope, v: float, w_top: float, c_top: float, c_rate: float, hold: int = 40
) -> tuple[Track, np.ndarray, tuple[float, float, float]]:
    """Level and straight 2 s, then turn rate (at 0.9 turn_accel_max) and climb rate (at
    ``c_rate``) ramped up together, held ``hold`` samples, ramped back, level and straight.

    Returns the track, the per-sample climb rates and the times the ramps start, both reach
    their top and the hold ends.
    """
    rw = ramp(0.0, w_top, 0.9 * env.turn_accel_max_rps2, DT) if w_top else np.zeros(1)
    rc = ramp(0.0, c_top, c_rate, DT)
    lead, top = 20, max(rw.size, rc.size)
    n = lead + 2 * top + hold + 20
    w, c = np.zeros(n), np.zeros(n)
    for x, r, x_top in ((w, rw, w_top), (c, rc, c_top)):
        x[lead : lead + r.size] = r
        x[lead + r.size : lead + top + hold] = x_top
        x[lead + top + hold : lead + top + hold + r.size - 1] = r[::-1][1:]
    up = 300.0 + np.concatenate([[0.0], np.cumsum(0.5 * DT * (c[1:] + c[:-1]))])
    tr = integrate(np.full(n, v), w, DT, up=up)
    t_top = (lead - 1 + top) * DT  # the last ramp sample already holds the top values
    return tr, c, (lead * DT, t_top, t_top + hold * DT)


def _level(track: Track) -> Track:
    return Track(
        track.t_s,
        track.north_m,
        track.east_m,
        np.full(len(track), 300.0),
        track.heading_rad,
        track.airspeed_mps,
        track.turn_rate_rps,
    )


def _steep_climb_case() -> tuple[Track, np.ndarray, tuple[float, float]]:
    # asin(11/40) = 15.96 deg > 14.3 deg in a gentle turn (radius 770 m)
    tr, c, (_, t_top, t_end) = _climbing_turn(CLIMB3D, 40.0, 0.05, 11.0, 1.0)
    return tr, c, (t_top - 4.0, t_end + DT)  # the angle passes the limit before the top


def _pull_up_stall_case() -> tuple[Track, np.ndarray, tuple[float, float]]:
    # straight at 30.5 m/s (level floor 28.8 m/s), pulling up at 1.5 m/s^2: gamma' = 0.049
    # rad/s, n = (V gamma' + g cos gamma) / g = 1.15, floor 28.8 * sqrt(1.15) = 30.9 m/s
    tr, c, (t0, t_top, _) = _climbing_turn(CLIMB3D, 30.5, 0.0, 3.0, 1.5)
    return tr, c, (t0, t_top + 2 * DT)


def _climbing_radius_case() -> tuple[Track, np.ndarray, tuple[float, float]]:
    # 40 m/s at 0.1587 rad/s: level radius 252 m, bank 32.9 deg; climbing at 7.95 m/s
    # (gamma 11.5 deg) the horizontal airspeed 39.2 m/s gives a radius of 247 m < 250 m
    tr, c, (_, t_top, t_end) = _climbing_turn(CLIMB3D, 40.0, 40.0 / 252.0, 7.95, 1.0)
    return tr, c, (t_top - 4.0, t_end + DT)


CASES_3D = {
    "flight_path": _steep_climb_case,
    "stall": _pull_up_stall_case,
    "radius": _climbing_radius_case,
}


@pytest.mark.parametrize("constraint", list(CASES_3D))
def test_injected_3d_violation_is_named_with_its_time(
    tmp_path: Path, capsys: pytest.CaptureFixture, constraint: str
) -> None:
    """A steep climb, a pull-up that stalls and a tight climbing turn are each caught, alone."""
    track, c, (t0, t1) = CASES_3D[constraint]()
    rc, rep = _report(tmp_path, _plan_of(CLIMB3D, track), capsys)
    assert rc == 1 and rep["compliant"] is False
    tr = rep["tracks"][0]
    failing = {k for k, w in tr["envelope"].items() if not w["ok"]}
    assert failing == {constraint}, tr["envelope"]
    worst = tr["envelope"][constraint]
    assert worst["margin"] < 0
    assert t0 - 1e-9 <= worst["t_s"] <= t1 + 1e-9, (worst, t0, t1)
    assert 2.0 - 1e-9 <= worst["first_violation_t_s"] <= worst["t_s"]
    assert all(k["ok"] for k in tr["consistency"].values()), tr["consistency"]
    # the planner's 3-D admissibility, fed the planned climb rates, agrees; its planar check
    # passes the same samples
    adm3 = admissibility_3d(CLIMB3D, track.t_s, track.airspeed_mps, track.turn_rate_rps, c)
    assert not adm3.all_ok
    assert admissibility(CLIMB3D, track.t_s, track.airspeed_mps, track.turn_rate_rps).all_ok
    if constraint != "flight_path":
        # the level-turn forms alone miss it: the same horizontal motion flown level passes
        assert verify_plan(_plan_of(CLIMB3D, _level(track))).ok
    path = tmp_path / "plan.json"
    capsys.readouterr()
    assert main(["verify", str(path)]) == 1
    text = capsys.readouterr().out
    assert any(
        ln.split()[:2] == ["a", constraint] and "VIOLATION" in ln for ln in text.splitlines()
    )


def test_spherical_example_plan_is_compliant(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """The spherical-formation planner's plan (tracks that climb and descend) passes the 3-D
    re-check."""
    plan = example_plan(ROOT / "examples" / "spherical_4.yaml")
    assert all(climbs(v.track) for v in plan.vehicles)  # the 3-D forms are the ones applied
    rc, rep = _report(tmp_path, plan, capsys)
    bad = {
        t["id"]: [k for k, w in {**t["envelope"], **t["consistency"]}.items() if not w["ok"]]
        for t in rep["tracks"]
        if not t["compliant"]
    }
    assert rc == 0 and rep["compliant"], bad
    # the 3-D floor is stricter than the level one somewhere (a pull-up or a climbing turn)
    v = plan.vehicles[0]
    level = envelope_margins(v.envelope, _level(v.track))
    assert np.any(envelope_margins(v.envelope, v.track)["stall"] < level["stall"] - 1e-6)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(env=envelopes, seed=st.integers(0, 2**32 - 1), n=st.integers(3, 60))
def test_verify_3d_agrees_with_admissibility_3d_on_random_samples(
    env: Envelope, seed: int, n: int
) -> None:
    """Random climbing samples at one period: the up_m profile is built so that its step
    climb rates are the samples' climb rates (c[0] = c[1], V[0] = V[1] so that the first
    pull-up is 0 in both); verify's 3-D margins must match admissibility_3d's."""
    rng = np.random.default_rng(seed)
    dt = float(rng.uniform(0.01, 1.0))
    t = np.arange(n) * dt
    v = rng.uniform(0.7 * env.v_min_mps, 1.2 * env.v_max_mps, n)
    v[0] = v[1]
    w_top = float(np.max(env.turn_rate_max(np.linspace(env.v_min_mps, env.v_max_mps, 64))))
    w = rng.uniform(-1.5, 1.5, n) * max(w_top, 1e-3)
    w[rng.random(n) < 0.2] = 0.0
    c_top = min(env.climb_rate_max_mps, env.v_min_mps * math.sin(env.flight_path_angle_max_rad))
    c = rng.uniform(-1.3, 1.3, n) * c_top
    c[rng.random(n) < 0.2] = 0.0  # level samples
    c[1] = c_top * 0.5  # the track climbs
    c[0] = c[1]
    up = 300.0 + np.concatenate([[0.0], np.cumsum(c[1:] * dt)])
    tr = Track(t, np.zeros(n), np.zeros(n), up, np.zeros(n), v, w)
    assert climbs(tr)
    mine = envelope_margins(env, tr)
    tol = tolerances(env)
    adm = admissibility_3d(env, t, v, w, c)
    at = 1e-6

    # stall floor at the 3-D load factor (and the level one), written independently
    np.testing.assert_allclose(
        np.minimum(mine["v_min"], mine["stall"]),
        np.minimum(adm.speed_low_mps, adm.planar.speed_low_mps),
        rtol=1e-9,
        atol=at,
    )
    # climb rate and vertical acceleration (the first sample has no step before it in verify)
    np.testing.assert_allclose(mine["climb"][1:], adm.climb_mps[1:], rtol=1e-9, atol=at)
    np.testing.assert_allclose(mine["vertical_accel"], adm.vertical_accel_mps2, rtol=1e-9, atol=at)
    # flight-path angle: verify divides by the larger airspeed of the step (never stricter);
    # where the sample's own airspeed is that larger one the two agree
    fp3 = np.degrees(adm.flight_path_rad)
    assert np.all(mine["flight_path"][1:] >= fp3[1:] - 1e-7)
    same = np.concatenate([[False], v[1:] >= v[:-1]])
    np.testing.assert_allclose(mine["flight_path"][same], fp3[same], rtol=1e-9, atol=1e-7)

    # horizontal turn radius (metres) against curvature: the verdicts agree off the boundary
    def clear(x: np.ndarray, scale: float) -> np.ndarray:
        return np.abs(x) > 1e-7 * scale

    radius_ok = mine["radius"] >= -tol["radius"]
    curv_ok = (adm.curvature_per_m >= 0) & (adm.planar.curvature_per_m >= 0)
    sel = clear(adm.curvature_per_m, 1 / env.r_min_m) & clear(mine["radius"], env.r_min_m)
    assert np.array_equal(radius_ok[sel], curv_ok[sel])

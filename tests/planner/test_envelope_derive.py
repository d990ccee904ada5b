"""Envelope derivation from JSBSim models (sim.envelope_derive, ``skyform envelope``).

Real JSBSim throughout: static alpha sweeps and turn ladders flown by the sim.vehicle inner loop.
The expected stall speeds are the project's reference notes (shared/reference/jsbsim.md):
c172p 24.0 m/s, J3Cub 16.2 m/s; the small-UAV model's comes from its own published coefficients.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from _cli import run_cli

from planner.core.envelope import G0_MPS2, Envelope
from planner.core.frames import LocalFrame
from planner.core.spec import InitialState
from sim import envelope_derive as ed

ROOT = Path(__file__).resolve().parents[2]
UAV = "skywalker_x8"


@pytest.fixture(scope="session")
def c172p() -> ed.DerivedEnvelope:
    return ed.derive("c172p")


@pytest.fixture(scope="session")
def uav() -> ed.DerivedEnvelope:
    return ed.derive(UAV)


def test_c172p_stall_speed_matches_reference(c172p: ed.DerivedEnvelope) -> None:
    assert abs(c172p.v_stall_mps - 24.0) / 24.0 < 0.05
    assert 840 < c172p.mass_kg < 870
    assert abs(c172p.wing_area_m2 - 16.17) < 0.05
    assert abs(c172p.cl_max - 1.47) < 0.05
    assert 14.0 <= c172p.alpha_clmax_deg <= 18.0
    assert c172p.stall_flag_property == "aero/stall-hyst-norm"


def test_j3cub_static_stall_speed_matches_reference() -> None:
    s = ed.alpha_sweep("J3Cub")
    assert abs(s.v_stall_mps() - 16.2) / 16.2 < 0.05
    assert abs(s.alpha_clmax_deg - 12.5) <= 1.5
    assert ed.stall_flag_property("J3Cub") == ""  # the Cub has no stall flag


def test_c172p_turns_and_recommendation(c172p: ed.DerivedEnvelope) -> None:
    assert len(c172p.turns) == 3
    for t in c172p.turns:
        assert t.bank_held_deg >= 20.0  # a C172 holds at least a 20 deg bank at 1.25 Vs
        # a held coordinated turn: omega = g tan(phi) / V within 10 %
        expect = math.degrees(G0_MPS2 * math.tan(math.radians(t.bank_held_deg)) / t.airspeed_mps)
        assert abs(t.turn_rate_dps - expect) / expect < 0.1
    env = c172p.as_envelope()  # consistent by construction (Envelope validates itself)
    assert env.v_min_mps >= 1.25 * c172p.v_stall_mps - 1e-9
    assert env.v_min_mps <= 1.25 * c172p.v_stall_mps + 0.5
    assert math.radians(10) <= env.bank_max_rad <= math.radians(35)
    # r_min is 1.1 x (rounded up) the tightest radius the envelope's bank and stall limits admit
    import numpy as np

    loose = env.with_overrides(r_min_m=1e-3)
    vs = np.linspace(env.v_min_mps, env.v_max_mps, 400)
    tightest = float(np.min(vs / loose.turn_rate_max(vs)))
    assert 1.1 * tightest - 1.0 <= env.r_min_m <= 1.1 * tightest + 5.0
    assert 100.0 < env.r_min_m < 400.0


def test_uav_model_is_small_and_stalls_observably() -> None:
    s = ed.alpha_sweep(UAV)
    assert 2.0 < s.mass_kg < 5.0
    assert 0.4 < s.wing_area_m2 < 1.2
    assert s.drops_after_max  # CL falls past CLmax: the stall is observable
    assert 8.0 < s.alpha_clmax_deg < 16.0
    assert 7.0 < s.v_stall_mps() < 14.0  # a few-kg UAV stalls at a few m/s, not airliner speeds
    assert ed.stall_flag_property(UAV) == "aero/stall-hyst-norm"
    assert ed.model_root(UAV) == str(ed.SIM_ROOT)  # the project's own model


@pytest.mark.sitl
def test_uav_trims_and_holds_cruise() -> None:
    from sim.vehicle import JsbsimVehicle

    v = JsbsimVehicle(
        UAV,
        InitialState(0.0, 0.0, 0.0, 0.0, 18.0),
        LocalFrame(47.0, 8.0, 300.0),
        root_dir=ed.model_root(UAV),
    )
    fdm = v.fdm
    thr = fdm["fcs/throttle-cmd-norm"]
    assert 0.05 < thr < 0.6  # trimmed with thrust, not gliding or at full power
    # the motor is on: thrust (the model's external force, lbf) balances the drag (~3 N at 18 m/s)
    assert 1.0 < fdm["forces/fbx-external-lbs"] * 4.448 < 10.0
    for _ in range(20):
        v.step(120)
        s = v.state()
        assert abs(s.airspeed_mps - 18.0) < 0.5
        assert abs(s.up_m) < 2.0
        assert s.stall_flag == 0.0


def test_uav_derivation(uav: ed.DerivedEnvelope) -> None:
    assert abs(uav.v_stall_mps - 9.41) < 0.2
    assert uav.model_root == "project"
    env = uav.as_envelope()
    assert env.v_min_mps >= 1.2 * uav.v_stall_mps
    assert any(t.bank_held_deg >= 35.0 for t in uav.turns)
    assert 10.0 < env.r_min_m < 80.0


def test_cache_round_trip_is_atomic(tmp_path: Path, uav: ed.DerivedEnvelope) -> None:
    p = tmp_path / "envelopes.json"
    ed.write_cache({UAV: uav}, p)
    doc = json.loads(p.read_text())
    assert doc["format"] == ed.CACHE_FORMAT
    back = ed.load_cache(p)[UAV]
    assert back.envelope == uav.envelope
    from dataclasses import astuple

    for a, b in zip(back.turns, uav.turns, strict=True):
        for x, y in zip(astuple(a), astuple(b), strict=True):
            assert x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y))
    assert [q.name for q in tmp_path.iterdir()] == ["envelopes.json"]  # no temp file left
    p.write_text('{"format": "other"}')
    with pytest.raises(ValueError, match="format"):
        ed.load_cache(p)


def test_shipped_cache_agrees_with_reference() -> None:
    cache = ed.load_cache(ed.CACHE_PATH)
    assert abs(cache["c172p"].v_stall_mps - 24.0) / 24.0 < 0.05
    assert abs(cache["J3Cub"].v_stall_mps - 16.2) / 16.2 < 0.05
    assert UAV in cache
    for d in cache.values():
        Envelope.from_dict(d.envelope)


def test_mission_validation_resolves_derived_airframes(
    tmp_path: Path, uav: ed.DerivedEnvelope, monkeypatch: pytest.MonkeyPatch
) -> None:
    from dataclasses import replace

    from mission.schema import known_airframes, resolve_airframe

    p = tmp_path / "envelopes.json"
    ed.write_cache({"x8_derived_only": replace(uav, name="x8_derived_only")}, p)
    monkeypatch.setenv("SKYFORM_ENVELOPES", str(p))
    af = resolve_airframe("x8_derived_only")
    assert af.envelope.v_stall_mps == pytest.approx(uav.v_stall_mps)
    assert "x8_derived_only" in known_airframes()
    assert resolve_airframe(UAV).envelope.v_stall_mps == 9.4  # the curated table wins
    with pytest.raises(KeyError, match="unknown airframe"):
        resolve_airframe("no_such_airframe")


_cli = run_cli


def test_cli_envelope_json() -> None:
    r = _cli("envelope", "c172p", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert abs(d["v_stall_mps"] - 24.0) / 24.0 < 0.05
    assert d["turns"] and d["envelope"]["v_min_mps"] >= 1.2 * d["v_stall_mps"]


def test_cli_unknown_airframe_exits_2() -> None:
    r = _cli("envelope", "no_such_airframe")
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "unknown airframe" in lines[0]
    assert "Traceback" not in r.stderr and r.stdout == ""

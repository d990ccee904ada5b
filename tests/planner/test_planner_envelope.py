"""planner.core.envelope: the admissibility function every plan is judged by (issue 3, item 1)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.core.airframes import AIRFRAMES
from planner.core.envelope import G0_MPS2, Envelope, admissibility

C172 = AIRFRAMES["c172p"].envelope


def _one(env: Envelope, v: float, w: float):
    return admissibility(env, [0.0], [v], [w])


def test_stall_floor_grows_with_load_factor():
    env = C172  # Vs 24, margin 1.2 -> 28.8 m/s wings level, v_min 30
    # a 60 deg level bank is n = 2: floor 1.2 * 24 * sqrt(2) = 40.73 m/s
    v = 45.0
    w = G0_MPS2 * math.tan(math.radians(60)) / v
    a = _one(env, v, w)
    floor = 1.2 * 24.0 * math.sqrt(2.0)
    assert a.speed_low_mps[0] == pytest.approx(v - floor, rel=1e-12)
    # the same speed wings level only sees v_min
    assert _one(env, v, 0.0).speed_low_mps[0] == pytest.approx(v - 30.0)
    # at 40 m/s the 2 g turn is below the stall floor: inadmissible although v > v_min
    w40 = G0_MPS2 * math.tan(math.radians(60)) / 40.0
    a40 = _one(env, 40.0, w40)
    assert a40.speed_low_mps[0] < 0 and not a40.all_ok


def test_speed_min_and_turn_rate_max_are_the_boundary():
    env = Envelope(
        v_stall_mps=20.0,
        v_min_mps=25.0,
        v_max_mps=60.0,
        bank_max_rad=math.radians(70),
        r_min_m=50.0,
        accel_max_mps2=1.0,
        turn_accel_max_rps2=1.0,
    )
    for w in (0.0, 0.2, 0.4, 0.6):
        vmin = float(env.speed_min(w))
        assert _one(env, vmin * (1 + 1e-9), w).all_ok
        assert not _one(env, vmin * (1 - 1e-6), w).all_ok
    for v in (26.0, 35.0, 50.0, 59.0):
        wmax = float(env.turn_rate_max(v))
        assert _one(env, v, wmax * (1 - 1e-9)).all_ok
        assert not _one(env, v, wmax * (1 + 1e-6)).all_ok
        assert not _one(env, v, -wmax * (1 + 1e-6)).all_ok  # symmetric


@settings(max_examples=200, deadline=None)
@given(
    v_max=st.floats(1.0, 100.0),
    w_max=st.floats(0.05, 3.0),
    v=st.floats(0.01, 120.0),
    w=st.floats(-4.0, 4.0),
)
def test_seed_special_case(v_max, w_max, v, w):
    """|omega| <= (omega_max/v_max) v  ==  r_min = v_max/omega_max, other limits inactive."""
    env = Envelope(
        v_stall_mps=0.0,
        v_min_mps=0.2 * v_max,
        v_max_mps=v_max,
        bank_max_rad=math.radians(84.9),
        r_min_m=v_max / w_max,
        accel_max_mps2=1e9,
        turn_accel_max_rps2=1e9,
    )
    inside_bank = abs(w) * v <= G0_MPS2 * math.tan(math.radians(84.9))
    expect = (0.2 * v_max <= v <= v_max) and abs(w) <= w_max / v_max * v and inside_bank
    got = admissibility(env, [0.0], [v], [w], tol=0.0).all_ok
    if abs(abs(w) - w_max / v_max * v) > 1e-9 and min(abs(v - 0.2 * v_max), abs(v - v_max)) > 1e-9:
        assert got == expect


def test_margin_signs_per_constraint():
    env = C172
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    v = np.array([40.0, 40.2, 56.0, 40.0, 40.0, 40.0, 40.0])  # step 2: too fast and too hard
    w = np.array([0.0, 0.01, 0.01, 0.01, 0.2, 0.01, 0.01])  # step 4: radius/bank and rate
    a = admissibility(env, t, v, w)
    assert a.speed_high_mps[2] < 0 and a.speed_high_mps[1] > 0
    assert a.accel_mps2[2] < 0 and a.accel_mps2[3] < 0 and a.accel_mps2[1] > 0
    assert a.curvature_per_m[4] < 0 and a.turn_rate_rps[4] < 0
    assert a.turn_accel_rps2[4] < 0 and a.turn_accel_rps2[5] < 0 and a.turn_accel_rps2[6] > 0
    assert list(np.flatnonzero(~a.ok)) == [2, 3, 4, 5]
    assert np.all(a.margin[~a.ok] < 0) and np.all(a.margin[a.ok] >= 0)
    # worst() names the sample of each smallest margin
    assert a.worst()["speed_high_mps"][1] == 2
    assert a.worst()["curvature_per_m"][1] == 4


def test_rates_are_finite_differences_on_uneven_times():
    env = C172
    t = np.array([0.0, 0.5, 2.5, 2.6])
    v = np.array([40.0, 40.2, 41.0, 41.04])
    w = np.array([0.0, 0.01, 0.02, 0.023])
    a = admissibility(env, t, v, w)
    dvdt = np.diff(v) / np.diff(t)
    dwdt = np.diff(w) / np.diff(t)
    np.testing.assert_allclose(a.accel_mps2[1:], env.accel_max_mps2 - np.abs(dvdt), rtol=1e-12)
    np.testing.assert_allclose(
        a.turn_accel_rps2[1:], env.turn_accel_max_rps2 - np.abs(dwdt), rtol=1e-12
    )
    # the first sample has no predecessor: its rate margins are the limits
    assert a.accel_mps2[0] == env.accel_max_mps2
    assert a.turn_accel_rps2[0] == env.turn_accel_max_rps2
    assert a.all_ok
    # 0.4 m/s^2 at the last pair is fine, 0.6 is not
    v2 = v.copy()
    v2[3] = 41.0 + 0.06
    assert not admissibility(env, t, v2, w).ok[3]


def test_inputs_checked():
    with pytest.raises(ValueError, match="strictly increasing"):
        admissibility(C172, [0.0, 0.0], [40.0, 40.0], [0.0, 0.0])
    with pytest.raises(ValueError, match="1-D"):
        admissibility(C172, [0.0, 1.0], [40.0], [0.0, 0.0])
    with pytest.raises(ValueError, match="stall_margin"):
        C172.with_overrides(v_min_mps=25.0)  # below 1.2 * 24
    with pytest.raises(ValueError, match="v_max"):
        C172.with_overrides(v_max_mps=20.0)


def test_omega_max_is_the_best_turn():
    env = C172
    v = np.linspace(env.v_min_mps, env.v_max_mps, 2001)
    assert env.omega_max_rps == pytest.approx(float(np.max(env.turn_rate_max(v))), rel=1e-3)
    # outside the band nothing is admissible
    assert float(env.turn_rate_max(env.v_max_mps + 1.0)) == 0.0

"""Track metrics (mission.verify.tracks): one line-of-sight geometry for verify and replay.

The radar-deception example is planned for real; its own vehicle tracks are then taken as the
"flown" ones, and a vehicle is displaced sideways off its line of sight by a known angle.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from _plans import example_plan

from mission.tasks.radar_deception import LOS_TOL_RAD
from mission.verify.tracks import (
    altitude_error,
    formation_error,
    line_of_sight,
    los_angle,
    los_residual,
)
from planner.core.plan import Plan, Track

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def radar_plan() -> Plan:
    return example_plan(ROOT / "examples" / "radar_deception_c172p_4.yaml")


def _radar(plan: Plan, i: int) -> np.ndarray:
    rd = plan.extras["radars"][i]
    return np.array([float(rd["north_m"]), float(rd["east_m"]), float(rd["up_m"])])


def _rotated_off_line(plan: Plan, i: int, angle_rad: float) -> Track:
    """Vehicle i's track turned about its radar's vertical axis by ``angle_rad``: every sample
    then sees the phantom ``angle_rad`` (about) off the line of sight."""
    tr = plan.vehicles[i].track
    r = _radar(plan, i)
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    dn, de = tr.north_m - r[0], tr.east_m - r[1]
    return dataclasses.replace(tr, north_m=r[0] + c * dn - s * de, east_m=r[1] + s * dn + c * de)


def test_los_angle_is_exact_for_known_geometry() -> None:
    r = np.array([[30_000.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
    q = np.array([[60_000.0, 60_000.0 * 5e-9, 0.0], [0.0, 2.0, 0.0], [1.0, 0.0, 0.0], [-1.0, 0, 0]])
    angle, dot = los_angle(r, q)
    np.testing.assert_allclose(angle, [5e-9, 0.0, math.pi / 4, math.pi], rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(dot, np.einsum("ij,ij->i", r, q))


def test_replay_and_verify_measure_the_same_line_of_sight(radar_plan: Plan) -> None:
    """On the plan's own tracks, replay's residual (interpolated on the common grid) is the plan
    verifier's angle at the same samples."""
    flown = {vp.id: vp.track for vp in radar_plan.vehicles}
    res = los_residual(radar_plan, flown)
    assert res is not None and res.t_s.size > 100
    phantom = Track.from_dict(radar_plan.extras["phantom"])
    for i, vp in enumerate(radar_plan.vehicles):
        t, ang, _lam = line_of_sight(tuple(_radar(radar_plan, i)), vp.track, phantom)
        on_grid = np.interp(res.t_s, t, ang)
        np.testing.assert_allclose(res.angle_rad[vp.id], on_grid, rtol=0, atol=1e-12)
    assert res.max_rad < LOS_TOL_RAD


@pytest.mark.parametrize("off_rad", [3e-9, 5e-9, 2e-8, 1e-6])
def test_los_residual_resolves_angles_below_the_tolerance(radar_plan: Plan, off_rad: float) -> None:
    """An arccos of the cosine reads 0 below ~2e-8 rad; the tolerance is 1e-8 rad."""
    flown = {vp.id: vp.track for vp in radar_plan.vehicles}
    vid = radar_plan.vehicles[1].id
    flown[vid] = _rotated_off_line(radar_plan, 1, off_rad)
    res = los_residual(radar_plan, flown)
    assert res is not None
    ang = res.angle_rad[vid]
    # a horizontal rotation by x about the radar moves the line of sight by at most x
    assert np.all(ang <= off_rad * (1 + 1e-6) + 1e-12)
    assert np.median(ang) > 0.5 * off_rad
    assert res.max_rad == pytest.approx(float(np.max(ang)))
    others = [v for k, v in res.angle_rad.items() if k != vid]
    assert max(float(np.max(a)) for a in others) < 1e-9


def test_formation_and_altitude_error_of_a_known_offset(radar_plan: Plan) -> None:
    flown = {vp.id: vp.track for vp in radar_plan.vehicles}
    assert formation_error(radar_plan, flown).max_abs_m < 1e-6
    a = radar_plan.vehicles[0]
    flown[a.id] = dataclasses.replace(a.track, up_m=a.track.up_m + 7.0)
    fe = formation_error(radar_plan, flown)
    assert fe.max_abs_m > 0.0 and len(fe.pairs) == 6
    ae = altitude_error(a.track, flown[a.id])
    assert ae is not None
    assert ae.rms_m == pytest.approx(7.0) and ae.max_abs_m == pytest.approx(7.0)

"""mission.plots: the plan figure is written, non-empty, atomically, for every kind of plan."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
from _verify_tracks import c172p_plan, integrate
from matplotlib.image import imread

from mission.plots import plot_plan, render_plan
from planner.core.airframes import airframe
from planner.core.envelope import Envelope
from planner.core.plan import Plan, VehiclePlan

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _image_ok(path: Path) -> np.ndarray:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC and len(data) > 10_000
    img = imread(path)
    assert img.shape[0] > 300 and img.shape[1] > 600
    # something is drawn: a good share of the pixels is not background white
    assert np.mean(img[..., :3] < 0.9) > 0.01
    return img


def test_formation_plan_png_is_written(tmp_path: Path) -> None:
    plan = c172p_plan(ids=("a", "b", "c"))
    slots = {"a": {"forward_m": 0.0, "right_m": 0.0}, "b": {"forward_m": 0.0, "right_m": 60.0}}
    slots["c"] = {"forward_m": 0.0, "right_m": 120.0}
    plan = Plan(
        plan.mission,
        plan.origin,
        plan.dt_s,
        plan.vehicles,
        {"offsets": [{"from_waypoint": 0, "offsets": slots}]},
    )
    out = tmp_path / "sub" / "plan.png"
    plot_plan(plan, out)
    _image_ok(out)
    assert [p.name for p in out.parent.iterdir()] == ["plan.png"]  # no temp file left behind


def test_radar_deception_plan_with_phantom_radars_and_flown(tmp_path: Path) -> None:
    base = c172p_plan(ids=("a", "b"))
    n = len(base.vehicles[0].track)
    ph = integrate(np.full(n, 400.0), np.zeros(n), base.dt_s, start=(8000.0, 0.0, 3000.0, 0.3))
    env = Envelope(0.0, 360.0, 440.0, math.radians(60), 5000.0, 20.0, 0.01)
    extras = {
        "phantom": {**ph.to_dict(), "envelope": env.to_dict()},
        "radars": [
            {"north_m": -4000.0, "east_m": 0.0, "up_m": 0.0},
            {"north_m": -4000.0, "east_m": 200.0, "up_m": 0.0},
        ],
    }
    plan = Plan(base.mission, base.origin, base.dt_s, base.vehicles, extras)
    fig = render_plan(plan)
    # tracks panel + (airspeed, turn rate) for 2 vehicles and the phantom
    assert len(fig.axes) == 1 + 2 * 3
    flown = {"a": base.vehicles[1].track}
    out = tmp_path / "rd.png"
    plot_plan(plan, out, flown=flown)
    _image_ok(out)


def test_rewrite_is_atomic_and_failures_leave_the_old_file(tmp_path: Path) -> None:
    plan = c172p_plan()
    out = tmp_path / "plan.png"
    plot_plan(plan, out)
    first = out.read_bytes()
    ino = os.stat(out).st_ino
    plot_plan(plan, out, title="again")
    assert os.stat(out).st_ino != ino  # replaced by rename, never rewritten in place
    again = out.read_bytes()
    with pytest.raises(ValueError):
        plot_plan(plan, tmp_path / "plan.notaformat")
    assert out.read_bytes() == again and again != first
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.png"]


def test_many_vehicles_and_other_formats(tmp_path: Path) -> None:
    env = airframe("c172p").envelope
    vs = []
    for j in range(40):
        v = np.full(200, 40.0)
        tr = integrate(v, np.zeros(200), 0.1, start=(0.0, 30.0 * j, 300.0, 0.0))
        vs.append(VehiclePlan(f"v{j}", j + 1, "c172p", env, tr))
    plan = Plan("big", {"lat_deg": 0.0, "lon_deg": 0.0, "alt_m": 0.0}, 0.1, vs)
    fig = render_plan(plan)
    assert len(fig.axes) == 1 + 2 * 8  # speed/turn panels capped, tracks show everyone
    out = tmp_path / "big.svg"
    plot_plan(plan, out)
    assert out.read_text().lstrip().startswith("<?xml")

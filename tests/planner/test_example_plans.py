"""tests/_plans.py: an example planned once per session is the plan ``plan_mission`` makes, and
every caller gets its own copy (issue 13 item 7)."""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
from _plans import CACHE_ENV, example_plan

from mission.schema import load_mission
from planner.core.plan import TRACK_ARRAYS
from planner.engine.registry import plan_mission

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "formation_ardupilot_plane_3.yaml"
_TIMING = re.compile(r"cpu|real_time_factor|wall")


def _without_timing(extras: dict) -> dict:
    """A plan's extras without its planning-time figures (they differ from run to run)."""
    out = dict(extras)
    out["planning"] = {k: v for k, v in extras["planning"].items() if not _TIMING.search(k)}
    return out


def test_the_session_has_a_plan_folder_and_uses_it() -> None:
    folder = Path(os.environ[CACHE_ENV])
    assert folder.is_dir()
    example_plan(EXAMPLE, distributed=False)
    assert list(folder.glob("*.pickle"))


def test_the_stored_plan_is_the_planned_one_for_each_engine() -> None:
    for distributed in (False, True):
        got = example_plan(EXAMPLE, distributed=distributed)
        want = plan_mission(load_mission(EXAMPLE), distributed=distributed)
        assert (got.mission, got.origin, got.dt_s) == (want.mission, want.origin, want.dt_s)
        assert _without_timing(got.extras) == _without_timing(want.extras)
        assert got.extras["planning"]["mode"] == ("distributed" if distributed else "centralised")
        for a, b in zip(got.vehicles, want.vehicles, strict=True):
            assert (a.id, a.sysid, a.airframe) == (b.id, b.sysid, b.airframe)
            assert a.envelope == b.envelope
            for k in TRACK_ARRAYS:
                assert np.array_equal(getattr(a.track, k), getattr(b.track, k)), (a.id, k)


def test_each_call_gets_its_own_copy() -> None:
    a = example_plan(EXAMPLE, distributed=False)
    a.vehicles[0].track.north_m[:] = 0.0
    a.extras["planning"]["mode"] = "changed"
    b = example_plan(EXAMPLE, distributed=False)
    assert b is not a
    assert b.extras["planning"]["mode"] == "centralised"
    assert np.any(b.vehicles[0].track.north_m != 0.0)

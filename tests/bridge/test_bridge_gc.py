"""The bridge keeps the cyclic collector's full passes off its hot path (issue 12, item 5)."""

from __future__ import annotations

import gc

from autopilot_bridge.bridge import Bridge, BridgeConfig
from planner.core.airframes import airframe
from planner.core.spec import InitialState, VehicleSpec

ORIGIN = {"lat_deg": 47.0, "lon_deg": 8.0, "alt_m": 500.0}


def _spec() -> VehicleSpec:
    env = airframe("c172p").envelope
    return VehicleSpec("a", 1, "c172p", env, InitialState(0, 0, 300, 0, 40), "udpout:127.0.0.1:9")


def test_start_freezes_what_is_alive() -> None:
    gc.unfreeze()
    gc.collect()
    b = Bridge([_spec()], ORIGIN, BridgeConfig()).start()
    try:
        # everything alive at start (numpy, pymavlink's dialect, the plan) is out of the
        # full passes' way; a full pass then walks only what was made since
        assert gc.get_freeze_count() > 10_000
    finally:
        b.close(loiter=False)
        gc.unfreeze()


def test_freeze_can_be_turned_off() -> None:
    gc.unfreeze()
    b = Bridge([_spec()], ORIGIN, BridgeConfig(freeze_gc=False)).start()
    try:
        assert gc.get_freeze_count() == 0
    finally:
        b.close(loiter=False)

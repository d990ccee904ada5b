"""Shared set-up for the bridge tests: a real SITL fleet (sim.fleet) on free UDP ports, run in a
background thread faster than real time, and a bridge whose time scale matches."""

from __future__ import annotations

import contextlib
import math
import socket
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from autopilot_bridge.bridge import Bridge, BridgeConfig
from autopilot_bridge.failsafe import FailsafeConfig
from autopilot_bridge.profile import ProfileConfig, Setpoint
from planner.core.airframes import airframe
from planner.core.envelope import G0_MPS2
from planner.core.spec import InitialState, MissionSpec, VehicleSpec
from sim.fleet import Fleet

SPEEDUP = 4.0
ORIGIN = {"lat_deg": 47.0, "lon_deg": 8.0, "alt_m": 500.0}


def free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def mission(n: int, keys: dict[int, str] | None = None, airspeed: float = 40.0) -> MissionSpec:
    """n c172p side by side (100 m apart) heading north at 300 m, each on a free port."""
    env = airframe("c172p").envelope
    vs = tuple(
        VehicleSpec(
            f"v{i}",
            i + 1,
            "c172p",
            env,
            InitialState(0.0, 100.0 * i, 300.0, 0.0, airspeed),
            f"udpout:127.0.0.1:{free_port()}",
            (keys or {}).get(i),
        )
        for i in range(n)
    )
    return MissionSpec("bridge_test", dict(ORIGIN), vs, None, {})


class RunningFleet:
    """The SITL fleet stepping in a thread at SPEEDUP x real time."""

    def __init__(
        self,
        spec: MissionSpec,
        speedup: float = SPEEDUP,
        personality: str = "ardupilot",
    ) -> None:
        self.fleet = Fleet(spec, personality=personality)
        self.stop = threading.Event()
        self.thread = threading.Thread(
            target=self.fleet.run,
            kwargs={"speedup": speedup, "should_stop": self.stop.is_set},
            daemon=True,
        )
        self.thread.start()

    def vehicle(self, vid: str):
        return next(sv for sv in self.fleet.vehicles if sv.spec.id == vid)

    def close(self) -> None:
        self.stop.set()
        self.thread.join(10)
        self.fleet.close()


def bridge_config(
    profile: str = "ardupilot",
    speedup: float = SPEEDUP,
    clock: Callable[[], float] | None = None,
    **fs: float,
) -> BridgeConfig:
    return BridgeConfig(
        profile=profile,
        profile_config=ProfileConfig(time_scale=speedup),
        failsafe=FailsafeConfig(**fs),
        vehicle_clock=clock,
    )


@contextlib.contextmanager
def flying(
    spec: MissionSpec,
    profile: str = "ardupilot",
    tlog: Path | None = None,
    personality: str = "ardupilot",
    prepare: bool = True,
    sim_clock: bool = True,
    **fs: float,
) -> Iterator[tuple[RunningFleet, Bridge]]:
    """A running fleet plus a started (and prepared) bridge; both closed afterwards.

    ``sim_clock``: the bridge's failsafe runs on the fleet's simulation clock (as ``skyform
    sim`` does), so a SITL that falls behind its speed-up on a loaded machine is not a lost
    link; False tests the wall-clock path (time_scale).
    """
    rf = RunningFleet(spec, personality=personality)
    clock = (lambda: rf.fleet.time_s) if sim_clock else None
    b = Bridge.from_mission(spec, bridge_config(profile, clock=clock, **fs), tlog_path=tlog)
    try:
        b.start()
        if prepare:
            b.prepare(timeout_s=10)
        yield rf, b
    finally:
        b.close()
        rf.close()


def fly_for(
    b: Bridge,
    sim_s: float,
    setpoints: Callable[[float], dict[str, Setpoint]],
    sample: Callable[[float], None] | None = None,
    period_sim_s: float = 0.1,
) -> None:
    """Feed setpoints(t_sim) every period for sim_s simulated seconds (on the bridge's
    vehicle clock when it has one, else wall time x SPEEDUP)."""
    clock = b.config.vehicle_clock or (lambda: time.monotonic() * SPEEDUP)
    t0 = clock()
    while True:
        t = clock() - t0
        if t >= sim_s:
            return
        b.submit(setpoints(t))
        if sample is not None:
            sample(t)
        time.sleep(period_sim_s / SPEEDUP)


def heading_rate(samples: list[tuple[float, float]]) -> float:
    """Least-squares slope (rad/s) of (vehicle time, heading) samples, heading unwrapped."""
    t = np.array([s[0] for s in samples])
    h = np.unwrap(np.array([s[1] for s in samples]))
    return float(np.polyfit(t, h, 1)[0])


def bank_deg(v: float, w: float) -> float:
    return math.degrees(math.atan(v * w / G0_MPS2))


def wait_sim(rf: RunningFleet, sim_s: float, cap_s: float = 30.0) -> None:
    """Sleep until the fleet's simulation clock advanced by ``sim_s``."""
    t_end = rf.fleet.time_s + sim_s
    deadline = time.monotonic() + cap_s
    while rf.fleet.time_s < t_end and time.monotonic() < deadline:
        time.sleep(0.005)

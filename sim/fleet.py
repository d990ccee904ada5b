"""A fleet of SITL vehicles: in-process lockstep stepping, or paced worker processes.

:class:`Fleet` holds :class:`SitlVehicle` (JSBSim aircraft + personality + MAVLink endpoint)
for some of a mission's vehicles and advances them together in fixed service periods of
``steps_per_service`` JSBSim steps (default 3, i.e. 25 ms at 120 Hz): step every aircraft, then
service every endpoint at the common simulation time. Simulation steps never depend on the wall
clock; the clock only paces the loop (:meth:`Fleet.run` with a speedup), so a run with the same
seed and the same incoming messages (at the same simulation times) is reproducible.
``skyform sim`` (closed loop) drives :meth:`Fleet.step_until` from its own lockstep clock.

:func:`run_sitl` spreads the vehicles over worker processes (the GIL limits one process to
about 20 c172p in real time) which pace against one shared wall-clock start and stop together
on a shared event (Ctrl-C or the duration).
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import queue
import select
import signal
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from planner.frames import LocalFrame
from planner.spec import MissionSpec, VehicleSpec, WindSpec
from sim.endpoint import MavlinkEndpoint, read_signing_key
from sim.personality import PERSONALITIES, Personality
from sim.vehicle import JsbsimVehicle

#: project JSBSim root (``sim/aircraft/<model>/<model>.xml`` models written for skyform)
PROJECT_ROOT = Path(__file__).resolve().parent


def model_root(model: str) -> str | None:
    """JSBSim root dir for ``model``: the project's folder if it has the model, else None."""
    if (PROJECT_ROOT / "aircraft" / model / f"{model}.xml").is_file():
        return str(PROJECT_ROOT)
    return None


def key_path(spec: MissionSpec, v: VehicleSpec) -> str | None:
    """A vehicle's signing key path, relative paths resolved against the mission's folder."""
    if not v.signing_key_file:
        return None
    p = Path(v.signing_key_file)
    if not p.is_absolute() and spec.source:
        p = Path(spec.source).resolve().parent / p
    return str(p)


@dataclass
class SitlVehicle:
    """One simulated vehicle and its MAVLink endpoint.

    Attributes:
        spec: the mission's vehicle entry.
        vehicle: the JSBSim aircraft.
        personality: autopilot semantics.
        endpoint: the MAVLink endpoint.
    """

    spec: VehicleSpec
    vehicle: JsbsimVehicle
    personality: Personality
    endpoint: MavlinkEndpoint


def build_vehicle(
    spec: MissionSpec,
    v: VehicleSpec,
    *,
    seed: int = 0,
    personality: str = "ardupilot",
    dt_s: float = 1 / 120,
    link: str | None = None,
    initial_mode: str | None = None,
) -> SitlVehicle:
    """Create one SITL vehicle from the mission (``link`` overrides the mission's address).

    ``initial_mode`` (e.g. ``"GUIDED"``, ``"LOITER"``) starts the vehicle in that mode instead of
    the personality's default (ArduPlane only).
    """
    origin = LocalFrame(**{k: float(spec.origin[k]) for k in ("lat_deg", "lon_deg", "alt_m")})
    wind: WindSpec | None = spec.wind
    veh = JsbsimVehicle(
        v.airframe,
        v.initial,
        origin,
        wind,
        dt_s=dt_s,
        root_dir=model_root(v.airframe),
        seed=seed * 1000 + v.sysid,  # independent gusts per vehicle, reproducible per seed
    )
    home = (origin.lat_deg, origin.lon_deg, origin.alt_m)
    cls = PERSONALITIES[personality]
    pers = cls(veh, v.sysid, v.envelope, v.initial.airspeed_mps, home)
    if initial_mode is not None:
        modes = {name: num for num, name in getattr(cls, "MODES", {}).items()}
        if initial_mode not in modes:
            raise ValueError(f"{cls.name} has no mode {initial_mode!r} (have {sorted(modes)})")
        pers.set_mode(modes[initial_mode], 0.0)  # type: ignore[attr-defined]
        pers.pop_statustexts()
    kp = key_path(spec, v)
    key = read_signing_key(kp) if kp else None
    ep = MavlinkEndpoint(veh, pers, link or v.link, v.sysid, signing_key=key)
    return SitlVehicle(v, veh, pers, ep)


class Fleet:
    """Vehicles advanced in lockstep (see the module docstring).

    Args:
        spec: the mission.
        only: ids of the vehicles to simulate (default all).
        seed: turbulence seed.
        personality: ``ardupilot`` or ``px4``.
        dt_s: JSBSim step, s.
        steps_per_service: JSBSim steps between endpoint services.
        links: per-vehicle-id link overrides (e.g. port 0 for tests).
        initial_mode: start every vehicle in this mode (ArduPlane mode name).
    """

    def __init__(
        self,
        spec: MissionSpec,
        *,
        only: Sequence[str] | None = None,
        seed: int = 0,
        personality: str = "ardupilot",
        dt_s: float = 1 / 120,
        steps_per_service: int = 3,
        links: dict[str, str] | None = None,
        initial_mode: str | None = None,
    ) -> None:
        if personality not in PERSONALITIES:
            raise ValueError(f"unknown personality {personality!r} (have {sorted(PERSONALITIES)})")
        self.spec = spec
        self.dt_s = dt_s
        self.steps = max(1, int(steps_per_service))
        self.vehicles: list[SitlVehicle] = []
        links = links or {}
        try:
            for v in spec.vehicles:
                if only is not None and v.id not in only:
                    continue
                self.vehicles.append(
                    build_vehicle(
                        spec,
                        v,
                        seed=seed,
                        personality=personality,
                        dt_s=dt_s,
                        link=links.get(v.id),
                        initial_mode=initial_mode,
                    )
                )
        except BaseException:
            self.close()
            raise
        self._endpoints = [sv.endpoint for sv in self.vehicles]
        self._n = 0

    @property
    def time_s(self) -> float:
        """Common simulation time, s."""
        return self._n * self.dt_s

    @property
    def period_s(self) -> float:
        """Simulation time advanced per service period, s."""
        return self.steps * self.dt_s

    def addresses(self) -> dict[str, tuple[str, int]]:
        """Where each vehicle's endpoint is bound (id -> (host, port))."""
        return {sv.spec.id: sv.endpoint.listen_address for sv in self.vehicles}

    def step_period(self) -> None:
        """Advance every vehicle by one service period, then service every endpoint."""
        for sv in self.vehicles:
            sv.vehicle.step(self.steps)
        self._n += self.steps
        now = self.time_s
        # a closed endpoint (a cut link) keeps its aircraft flying but leaves the select
        eps = [ep for ep in self._endpoints if not ep.closed]
        # one select for the whole fleet instead of a failing recvfrom per socket
        ready = select.select(eps, [], [], 0)[0] if eps else ()
        for ep in eps:
            ep.service(now, ep in ready)

    def step_until(self, t_s: float) -> None:
        """Advance in whole service periods until the simulation time reaches ``t_s``."""
        while self.time_s + 1e-9 < t_s:
            self.step_period()

    def run(
        self,
        speedup: float = 1.0,
        duration_s: float = math.inf,
        should_stop: Callable[[], bool] | None = None,
        wall_start: float | None = None,
    ) -> float:
        """Run paced at ``speedup`` x real time (<= 0 or inf: as fast as possible).

        Returns the simulation time reached.
        """
        start = time.monotonic() if wall_start is None else wall_start
        paced = math.isfinite(speedup) and speedup > 0
        check = 0
        while self.time_s + 1e-9 < duration_s:
            self.step_period()
            check += 1
            if should_stop is not None and check % 8 == 0 and should_stop():
                break
            if paced:
                lag = start + self.time_s / speedup - time.monotonic()
                if lag > 0:
                    time.sleep(lag)
        return self.time_s

    def close(self) -> None:
        """Close every endpoint."""
        for sv in self.vehicles:
            sv.endpoint.close()
        self._endpoints = []

    def summary(self) -> list[dict[str, object]]:
        """Per vehicle: id, endpoint status (mode, counters, signing counts)."""
        return [{"id": sv.spec.id, **sv.endpoint.status()} for sv in self.vehicles]


# ---------------------------------------------------------------------------------- processes
def _worker(
    spec: MissionSpec,
    ids: list[str],
    seed: int,
    personality: str,
    speedup: float,
    duration_s: float,
    ready: mp.Queue,
    stop: mp.Event,
    go: mp.Event,
    start_ref: mp.Value,
    mode: str | None = None,
) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and sets `stop`
    try:
        fleet = Fleet(spec, only=ids, seed=seed, personality=personality, initial_mode=mode)
    except Exception as e:  # report the failure to the parent instead of dying silently
        ready.put(("error", f"{type(e).__name__}: {e}"))
        return
    ready.put(("ok", fleet.addresses()))
    go.wait()
    try:
        t = fleet.run(speedup, duration_s, stop.is_set, wall_start=start_ref.value)
        ready.put(("done", (t, fleet.summary())))
    finally:
        fleet.close()


def run_sitl(
    spec: MissionSpec,
    *,
    speedup: float = 1.0,
    duration_s: float = math.inf,
    seed: int = 0,
    personality: str = "ardupilot",
    processes: int | None = None,
    on_ready: Callable[[dict[str, tuple[str, int]]], None] | None = None,
    initial_mode: str | None = None,
) -> tuple[float, list[dict[str, object]]]:
    """Run a mission's fleet in worker processes until ``duration_s`` or Ctrl-C.

    Returns (simulation time reached, per-vehicle summaries).

    Raises:
        RuntimeError: a worker failed to build its vehicles (message says why).
    """
    ids = [v.id for v in spec.vehicles]
    n = processes or min(len(ids), os.cpu_count() or 1)
    n = max(1, min(n, len(ids)))
    groups = [ids[i::n] for i in range(n)]
    ctx = mp.get_context("fork") if hasattr(os, "fork") else mp.get_context()
    ready: mp.Queue = ctx.Queue()
    stop = ctx.Event()
    go = ctx.Event()
    start_ref = ctx.Value("d", 0.0)
    procs = [
        ctx.Process(
            target=_worker,
            args=(
                spec,
                g,
                seed,
                personality,
                speedup,
                duration_s,
                ready,
                stop,
                go,
                start_ref,
                initial_mode,
            ),
            daemon=True,
        )
        for g in groups
    ]
    # Ctrl-C sets a flag instead of raising: a KeyboardInterrupt inside Queue.get can cut a
    # message in half and leave the pipe unreadable (suspected in a Ctrl-C hang seen under load)
    interrupted = threading.Event()
    old_handler = None
    if threading.current_thread() is threading.main_thread():
        old_handler = signal.signal(signal.SIGINT, lambda _s, _f: interrupted.set())
    addresses: dict[str, tuple[str, int]] = {}
    summaries: list[dict[str, object]] = []
    t_reached = 0.0

    def collect(deadline: float) -> None:
        nonlocal t_reached
        while len(summaries) < len(ids) and time.monotonic() < deadline:
            try:
                kind, payload = ready.get(timeout=0.2)
            except queue.Empty:
                if not any(p.is_alive() for p in procs):
                    return
                if interrupted.is_set() and not stop.is_set():
                    return  # stop the workers first, then collect what they report
                continue
            if kind == "done":
                t, summ = payload
                t_reached = max(t_reached, t)
                summaries.extend(summ)
            elif kind == "error":
                raise RuntimeError(str(payload))

    try:
        for p in procs:
            p.start()
        t_end = time.monotonic() + 120
        while len(addresses) < len(ids) and not interrupted.is_set():
            if time.monotonic() > t_end:
                raise RuntimeError("the SITL workers did not start within 120 s")
            try:
                kind, payload = ready.get(timeout=0.2)
            except queue.Empty:
                continue
            if kind == "error":
                raise RuntimeError(str(payload))
            addresses.update(payload)
        if not interrupted.is_set():
            if on_ready is not None:
                on_ready({i: addresses[i] for i in ids})
            start_ref.value = time.monotonic()
            go.set()
            collect(math.inf)
        if interrupted.is_set():
            stop.set()
            go.set()
            collect(time.monotonic() + 5.0)
    finally:
        stop.set()
        go.set()
        for p in procs:
            p.join(timeout=5)
            if p.is_alive():
                p.terminate()
                p.join(timeout=2)
        if old_handler is not None:
            signal.signal(signal.SIGINT, old_handler)
    order = {i: k for k, i in enumerate(ids)}
    summaries.sort(key=lambda s: order.get(str(s["id"]), 0))
    return t_reached, summaries

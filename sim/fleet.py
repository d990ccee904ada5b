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
on a shared event (Ctrl-C, SIGTERM or the duration). The parent owns its workers: SIGINT and
SIGTERM stop every one of them (their ports are free when :func:`run_sitl` returns), a worker
also stops when its parent disappears (``PR_SET_PDEATHSIG`` on Linux, and a parent-pid check),
and a worker that dies is reported by vehicle (:class:`VehicleDiedError`).
"""

from __future__ import annotations

import math
import multiprocessing as mp
import multiprocessing.connection as mp_connection
import os
import select
import signal
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from planner.core.frames import LocalFrame
from planner.core.spec import MissionSpec, VehicleSpec, WindSpec
from sim.endpoint import MavlinkEndpoint, read_signing_key
from sim.personality import PERSONALITIES, Personality
from sim.vehicle import JsbsimVehicle


class VehicleStepError(RuntimeError):
    """A vehicle's simulation step raised (a bug or a diverged flight model).

    Attributes:
        vehicle_id: the mission's id of the vehicle.
    """

    def __init__(self, vehicle_id: str, cause: BaseException) -> None:
        super().__init__(f"vehicle {vehicle_id}: {type(cause).__name__}: {cause}")
        self.vehicle_id = vehicle_id


class SitlLinkError(OSError):
    """A SITL worker could not open a vehicle's link (a port in use, a host that does not
    resolve): the mission's links are the cause, so it is the user's to fix."""


class VehicleDiedError(RuntimeError):
    """One or more SITL vehicles stopped before the fleet did (their worker died or raised).

    Attributes:
        lines: one line per dead worker, naming its vehicles and the cause.
        t_s: simulation time the surviving workers reached.
        summaries: per-vehicle summaries of the workers that finished.
    """

    def __init__(self, lines: list[str], t_s: float, summaries: list[dict[str, object]]) -> None:
        super().__init__("; ".join(lines))
        self.lines = lines
        self.t_s = t_s
        self.summaries = summaries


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
                try:
                    sv = build_vehicle(
                        spec,
                        v,
                        seed=seed,
                        personality=personality,
                        dt_s=dt_s,
                        link=links.get(v.id),
                        initial_mode=initial_mode,
                    )
                except OSError as e:  # a port in use: say which vehicle wanted it
                    raise OSError(e.errno, f"vehicle {v.id}: {e.strerror or e}") from None
                self.vehicles.append(sv)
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
            try:
                sv.vehicle.step(self.steps)
            except Exception as e:
                raise VehicleStepError(sv.spec.id, e) from e
        self._n += self.steps
        now = self.time_s
        # a closed endpoint (a cut link) keeps its aircraft flying but leaves the select
        eps = [ep for ep in self._endpoints if not ep.closed]
        # one select for the whole fleet instead of a failing recvfrom per socket
        ready = select.select(eps, [], [], 0)[0] if eps else ()
        for sv in self.vehicles:
            ep = sv.endpoint
            if ep.closed:
                continue
            try:
                ep.service(now, ep in ready)
            except Exception as e:
                raise VehicleStepError(sv.spec.id, e) from e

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
    conn: Connection,
    stop: Any,
    go: Any,
    start_ref: Any,
    mode: str | None = None,
) -> None:
    """One worker process: build ``ids``' vehicles, report ("ok", addresses) on ``conn``, wait
    for ``go``, fly until ``stop`` (or the duration, or the parent's death), report ("done",
    (t, summaries)); ("error", text) when building failed, ("died", (ids, text)) when flying
    raised. ``stop`` / ``go`` / ``start_ref`` are lock-free shared values and ``conn`` is this
    worker's own pipe: a worker killed at any instant cannot leave a lock held that would hang
    the parent or the other workers."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and sets `stop`
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    parent = os.getppid()
    _die_with_parent()
    if os.getppid() != parent:  # the parent is already gone
        return
    try:
        fleet = Fleet(spec, only=ids, seed=seed, personality=personality, initial_mode=mode)
    except Exception as e:  # report the failure to the parent instead of dying silently
        # an OSError is the mission's link (Fleet names the vehicle); anything else is a bug
        text = e.strerror if isinstance(e, OSError) and e.strerror else f"{type(e).__name__}: {e}"
        conn.send(("error", (isinstance(e, OSError), text)))
        return
    conn.send(("ok", fleet.addresses()))
    while not go.value:
        if os.getppid() != parent:
            fleet.close()
            return
        time.sleep(0.005)

    def should_stop() -> bool:
        return bool(stop.value) or os.getppid() != parent

    try:
        t = fleet.run(speedup, duration_s, should_stop, wall_start=start_ref.value)
        conn.send(("done", (t, fleet.summary())))
    except Exception as e:  # one line to the parent, which names the vehicle and exits 3
        conn.send(("died", (ids, str(e) if isinstance(e, VehicleStepError) else repr(e))))
        raise SystemExit(1) from None
    finally:
        fleet.close()


def _start_error(payload: object) -> Exception:
    """The parent's exception for a worker's ("error", (link_fault, text)) report."""
    link_fault, text = payload  # type: ignore[misc]
    return SitlLinkError(str(text)) if link_fault else RuntimeError(str(text))


def _die_with_parent() -> None:
    """Linux: SIGTERM this process when its parent dies (PR_SET_PDEATHSIG), so a killed
    ``skyform sitl`` never leaves workers holding its ports."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGTERM, 0, 0, 0)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):
        pass  # not Linux: the parent-pid check in the run loop still stops the worker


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
    """Run a mission's fleet in worker processes until ``duration_s``, Ctrl-C or SIGTERM.

    Returns (simulation time reached, per-vehicle summaries). Every worker has exited (and
    released its ports) when this returns or raises.

    Raises:
        SitlLinkError: a worker could not open a vehicle's link (message says why, e.g. the
            port in use).
        RuntimeError: a worker failed to build its vehicles otherwise, or died starting (a
            bug, not the mission's fault).
        VehicleDiedError: a worker died or raised while flying (the others are stopped first).
    """
    ids = [v.id for v in spec.vehicles]
    sysids = {v.id: v.sysid for v in spec.vehicles}
    n = processes or min(len(ids), os.cpu_count() or 1)
    n = max(1, min(n, len(ids)))
    groups = [ids[i::n] for i in range(n)]
    ctx = mp.get_context("fork") if hasattr(os, "fork") else mp.get_context()
    # lock-free flags and one pipe per worker (see _worker): SIGKILL-safe
    stop = ctx.RawValue("b", 0)
    go = ctx.RawValue("b", 0)
    start_ref = ctx.RawValue("d", 0.0)
    procs: list[Any] = []
    conns: list[Connection] = []
    # Ctrl-C and SIGTERM set a flag instead of raising: a KeyboardInterrupt inside Queue.get
    # can cut a message in half and leave the pipe unreadable (suspected in a Ctrl-C hang seen
    # under load in CI); SIGTERM's default would kill this process and orphan the workers
    interrupted = threading.Event()
    old_handlers: dict[int, object] = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            old_handlers[sig] = signal.signal(sig, lambda _s, _f: interrupted.set())
    addresses: dict[str, tuple[str, int]] = {}
    summaries: list[dict[str, object]] = []
    done_ids: set[str] = set()
    deaths: list[str] = []
    reported: set[str] = set()  # vehicles whose death was already described by their worker
    t_reached = 0.0

    def handle(kind: str, payload: object) -> None:
        nonlocal t_reached
        if kind == "done":
            t, summ = payload  # type: ignore[misc]
            t_reached = max(t_reached, t)
            summaries.extend(summ)
            done_ids.update(str(x["id"]) for x in summ)
        elif kind == "died":
            dead, why = payload  # type: ignore[misc]
            reported.update(dead)
            deaths.append(f"{_vehicles(dead, sysids)} stopped: {why}")
        elif kind == "error":
            raise _start_error(payload)

    def dead_workers() -> list[str]:
        out = []
        for p, g in zip(procs, groups, strict=True):
            if p.is_alive() or p.exitcode is None or set(g) <= done_ids | reported:
                continue
            code = p.exitcode
            how = f"killed by signal {-code}" if code < 0 else f"exit code {code}"
            out.append(f"{_vehicles(g, sysids)} stopped: SITL worker (pid {p.pid}) died, {how}")
            reported.update(g)
        return out

    def receive(timeout_s: float) -> list[tuple[str, object]]:
        """Messages from the workers within ``timeout_s``; a closed pipe is a worker gone."""
        live = [c for c in conns if not c.closed]
        out: list[tuple[str, object]] = []
        for c in mp_connection.wait(live, timeout_s) if live else ():
            try:
                out.append(c.recv())  # type: ignore[union-attr]
            except (EOFError, OSError):
                c.close()  # type: ignore[union-attr]
        if not live:
            time.sleep(timeout_s)
        return out

    def collect(deadline: float) -> None:
        while len(done_ids) < len(ids) and time.monotonic() < deadline:
            msgs = receive(0.2)
            for kind, payload in msgs:
                handle(kind, payload)
            deaths.extend(dead_workers())
            if deaths and not stop.value:
                return  # a vehicle is gone: stop the others, then report
            if not msgs:
                if not any(p.is_alive() for p in procs):
                    return
                if interrupted.is_set() and not stop.value:
                    return  # stop the workers first, then collect what they report

    try:
        for g in groups:
            r, w = ctx.Pipe(duplex=False)
            args = (spec, g, seed, personality, speedup, duration_s, w, stop, go, start_ref)
            p = ctx.Process(target=_worker, args=(*args, initial_mode), daemon=True)
            p.start()
            w.close()  # only the worker holds the writing end: its death closes the pipe
            procs.append(p)
            conns.append(r)
        t_end = time.monotonic() + 120
        # Workers start in parallel, so wait for every one before naming a failure: the error
        # reported is the first vehicle's in mission order, not whichever worker lost the race.
        started: dict[int, tuple[str, object]] = {}
        while len(started) < len(groups) and not interrupted.is_set():
            if time.monotonic() > t_end:
                raise RuntimeError("the SITL workers did not start within 120 s")
            pending = [conns[k] for k in range(len(groups)) if k not in started]
            for c in mp_connection.wait(pending, 0.2):
                k = conns.index(c)  # type: ignore[arg-type]
                try:
                    started[k] = c.recv()  # type: ignore[union-attr]
                except (EOFError, OSError):
                    p = procs[k]
                    p.join(timeout=1)
                    code = p.exitcode
                    how = f"killed by signal {-code}" if code and code < 0 else f"exit code {code}"
                    why = f"SITL worker (pid {p.pid}) died, {how}"
                    why = f"{_vehicles(groups[k], sysids)} stopped: {why}"
                    started[k] = ("error", (False, why))
        errors = [started[k][1] for k in sorted(started) if started[k][0] == "error"]
        if errors:
            raise _start_error(errors[0])
        for _kind, payload in started.values():
            addresses.update(payload)  # type: ignore[arg-type]
        if not interrupted.is_set():
            if on_ready is not None:
                on_ready({i: addresses[i] for i in ids})
            start_ref.value = time.monotonic()
            go.value = 1
            collect(math.inf)
        if interrupted.is_set() or deaths:
            stop.value = 1
            go.value = 1
            collect(time.monotonic() + 5.0)
    finally:
        stop.value = 1
        go.value = 1
        for c in conns:
            c.close()
        for p in procs:
            p.join(timeout=5)
            if p.is_alive():
                p.terminate()
                p.join(timeout=2)
            if p.is_alive():
                p.kill()
                p.join(timeout=2)
        for sig, h in old_handlers.items():
            signal.signal(sig, h)  # type: ignore[arg-type]
    deaths.extend(dead_workers())
    order = {i: k for k, i in enumerate(ids)}
    summaries.sort(key=lambda s: order.get(str(s["id"]), 0))
    if deaths:
        raise VehicleDiedError(deaths, t_reached, summaries)
    return t_reached, summaries


def _vehicles(ids: Sequence[str], sysids: dict[str, int]) -> str:
    names = ", ".join(f"{i} (sysid {sysids.get(i, '?')})" for i in ids)
    return f"vehicle{'s' if len(ids) > 1 else ''} {names}"

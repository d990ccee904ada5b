"""Closed-loop flight: plan -> SITL fleet in lock step -> bridge over UDP -> tracker per vehicle.

:func:`fly_sim` is what ``skyform sim`` runs.  The JSBSim fleet (:class:`sim.fleet.Fleet`,
in-process) starts every vehicle at its mission initial state at simulation time 0, which is
plan time 0: simulation and plan share one clock.  The bridge (:class:`autopilot_bridge.Bridge`)
talks to every vehicle over real UDP loopback with its failsafe on the fleet's clock
(``BridgeConfig(vehicle_clock=...)``), so a simulation running faster or slower than real time
never looks like a lost link.

1. Prepare: the fleet free-runs, paced at :data:`PREPARE_SPEEDUP` x real time, straight and
   level at the initial state, while the bridge says hello to every vehicle, requests
   telemetry and switches it to the guided mode.  This takes about one simulated second: the
   vehicle's 1 Hz HEARTBEAT confirming GUIDED is what it waits for.
2. Lock step, every control tick (default 10 Hz of simulation time): wait until the bridge has
   parsed the telemetry the fleet sent during the last tick, read ``bridge.states()``, let each
   vehicle's :class:`planner.tracking.Tracker` turn its reference and the measured state into a
   setpoint inside the envelope (a ``leader_follower`` mission: its control graph's laws on
   every vehicle's measured state instead, :mod:`mission.controllers`; links cut at the times
   of ``FlightOptions.cut_links`` / the mission's ``losses``), ``bridge.submit`` them and
   wait until the hub thread has sent them, then advance the fleet to the next tick.  Nothing
   depends on wall-clock time except the optional pacing (``speedup``), so a run is
   reproducible up to the hub's thread timing.
   With an impaired link (``FlightOptions.link``, ``skyform sim --link-*``) a
   :class:`sim.relay.UdpRelay` sits between the bridge and each vehicle, on the simulation
   clock (its random faults start with the guidance; its delay is on from the start): it is
   pumped before and after every fleet step, so its loss, fades, delay, jitter,
   duplication and reordering happen in simulated seconds, and instead of waiting for fresh
   telemetry (which may be lost or late) each tick waits until the bridge has parsed
   everything the relays delivered.  Failsafe losses the faults cause (telemetry silence) are
   expected ones: they are listed with the link cuts.
3. While stepping, every vehicle's :class:`sim.vehicle.FlownState` is sampled at ``sample_hz``
   (the simulator's own truth: what the flown-compliance verifier judges), and every setpoint
   sent is logged (what :func:`planner.core.envelope.admissibility` judges).

The result (:class:`FlightRecord`) goes to :mod:`mission.report`.
"""

from __future__ import annotations

import dataclasses
import math
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.core.plan import Plan, Track
from planner.core.spec import MissionSpec
from planner.tracking import AUTOPILOT_GAINS, Measured, Tracker, TrackingGains
from planner.tracking import Setpoint as TrackSetpoint
from sim.relay import LinkImpairment, RelayStats, UdpRelay

F = NDArray[np.float64]

#: pace of the fleet while the bridge prepares the vehicles (x real time)
PREPARE_SPEEDUP = 2.0


def personality_for_profile(profile: str) -> str:
    """The SITL personality that speaks bridge profile ``profile``'s protocol: the one whose
    HEARTBEAT names the profile's autopilot family (KeyError for an unknown profile)."""
    from autopilot_bridge.profiles import get_profile
    from sim.personality import personality_for

    return personality_for(get_profile(profile).family.mav_autopilot)


@dataclass(frozen=True)
class FlightOptions:
    """How a closed-loop SITL flight runs.

    Attributes:
        profile: autopilot profile ('ardupilot', 'ardupilot-heading', 'px4').
        speedup: pace the lock step at this multiple of real time; <= 0 or inf: as fast as
            possible.
        control_hz: planner (tracker) rate, Hz of simulation time.
        sample_hz: rate the simulator's flown states are recorded at, Hz of simulation time.
        seed: turbulence seed of the fleet.
        gains: tracker gains (None: :data:`planner.tracking.AUTOPILOT_GAINS`).
        mission_ports: use the mission's link strings as they are (default: same kind and
            host, a free port each, so concurrent runs and a running ``skyform sitl`` never
            share a socket).
        prepare_timeout_s: wall-clock limit for bringing every vehicle into guided flight, s.
        telemetry_wait_s: wall-clock limit for the telemetry of one tick to arrive, s.
        duration_s: stop after this much plan time (None: at the end of the plan).
        cut_links: vehicle id -> plan time (s) at which its downlink is cut (the bridge hears
            nothing more; its failsafe loiters the vehicle); None: the mission's scheduled
            ``losses`` (:func:`mission.controllers.link_cuts`).
        link: impair every vehicle's link with a relay on the simulation clock (None: direct
            links); each vehicle's relay draws from ``link.seed * 1000 + sysid``.
    """

    profile: str = "ardupilot"
    speedup: float = 0.0
    control_hz: float = 10.0
    sample_hz: float = 20.0
    seed: int = 0
    gains: TrackingGains | None = None
    mission_ports: bool = False
    prepare_timeout_s: float = 30.0
    telemetry_wait_s: float = 2.0
    duration_s: float | None = None
    cut_links: dict[str, float] | None = None
    link: LinkImpairment | None = None

    def __post_init__(self) -> None:
        from autopilot_bridge.profiles import PROFILES

        if self.profile not in PROFILES:
            known = ", ".join(sorted(PROFILES))
            raise ValueError(f"unknown profile {self.profile!r} (known: {known})")
        if not (1.0 <= self.control_hz <= 50.0):
            raise ValueError(f"control_hz must be within 1..50, got {self.control_hz:g}")
        if not (self.sample_hz > 0 and math.isfinite(self.sample_hz)):
            raise ValueError("sample_hz must be > 0")


@dataclass
class CommandLog:
    """Setpoints sent to one vehicle (append-only while flying).

    Attributes:
        t_s: plan time each setpoint was sent for, s.
        airspeed_mps: commanded true airspeed, m/s.
        turn_rate_rps: commanded turn rate, rad/s.
        up_m: commanded local altitude, m.
        along_m, cross_m: the tracker's along/cross-track errors, m.
    """

    t_s: list[float] = field(default_factory=list)
    airspeed_mps: list[float] = field(default_factory=list)
    turn_rate_rps: list[float] = field(default_factory=list)
    up_m: list[float] = field(default_factory=list)
    along_m: list[float] = field(default_factory=list)
    cross_m: list[float] = field(default_factory=list)

    def last(self) -> TrackSetpoint:
        """The latest setpoint recorded."""
        return TrackSetpoint(
            self.t_s[-1],
            self.airspeed_mps[-1],
            self.turn_rate_rps[-1],
            self.up_m[-1],
            self.along_m[-1],
            self.cross_m[-1],
        )

    def add(self, sp: TrackSetpoint) -> None:
        """Record one setpoint."""
        self.t_s.append(sp.t_s)
        self.airspeed_mps.append(sp.airspeed_mps)
        self.turn_rate_rps.append(sp.turn_rate_rps)
        self.up_m.append(sp.up_m)
        self.along_m.append(sp.along_error_m)
        self.cross_m.append(sp.cross_error_m)

    def arrays(self) -> dict[str, F]:
        """The log as numpy arrays, by attribute name."""
        return {k: np.asarray(v, dtype=float) for k, v in dataclasses.asdict(self).items()}


@dataclass(frozen=True)
class FlightRecord:
    """Everything a closed-loop flight produced (input of :mod:`mission.report`).

    Attributes:
        spec: the mission (links as flown).
        plan: the plan flown.
        options: how it ran.
        flown: vehicle id -> sampled :class:`sim.vehicle.FlownState` list (simulator truth).
        commands: vehicle id -> setpoints sent.
        t_guided_s: plan time at which the lock-step guidance began, s.
        t_end_s: plan time reached, s.
        wall_s: wall time of the lock-step phase, s.
        prepare_wall_s: wall time of the prepare phase, s.
        stale_ticks: ticks whose telemetry did not arrive within ``telemetry_wait_s``.
        bridge: per-vehicle :class:`autopilot_bridge.VehicleReport`.
        losses: failsafe events (:class:`autopilot_bridge.LossEvent`).
        prepare_errors: vehicle id -> why it could not be prepared.
        tlog: path of the flight log.
        link_cuts: vehicle id -> plan time its link was cut, s (expected losses; with an
            impaired link also the vehicles whose telemetry failsafe the faults triggered, at
            the failsafe's time).
        graphs: control graphs used (leader-follower: ``{"t_s", "root", "vehicles", ...}``).
    """

    spec: MissionSpec
    plan: Plan
    options: FlightOptions
    flown: dict[str, list[Any]]
    commands: dict[str, CommandLog]
    t_guided_s: float
    t_end_s: float
    wall_s: float
    prepare_wall_s: float
    stale_ticks: int
    bridge: list[Any]
    losses: list[Any]
    prepare_errors: dict[str, str]
    tlog: Path | None
    link_cuts: dict[str, float] = field(default_factory=dict)
    graphs: list[dict[str, Any]] = field(default_factory=list)
    relays: dict[str, RelayStats] = field(default_factory=dict)

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds of guided flight per wall second."""
        sim = self.t_end_s - self.t_guided_s
        return sim / self.wall_s if self.wall_s > 0 else math.inf

    def flown_track(self, vid: str) -> Track:
        """One vehicle's sampled flight as a planner :class:`Track` (plan time)."""
        return states_to_track(self.flown[vid])


def states_to_track(states: list[Any]) -> Track:
    """A :class:`Track` from :class:`sim.vehicle.FlownState` samples."""

    def col(name: str) -> F:
        return np.array([getattr(s, name) for s in states], dtype=float)

    return Track(
        col("t_s"),
        col("north_m"),
        col("east_m"),
        col("up_m"),
        col("heading_rad"),
        col("airspeed_mps"),
        col("turn_rate_rps"),
    )


def plan_end_s(plan: Plan) -> float:
    """Plan time of the last sample of any vehicle, s."""
    return max(float(vp.track.t_s[-1]) for vp in plan.vehicles)


def _free_port(host: str) -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind((host, 0))
        return int(s.getsockname()[1])
    finally:
        s.close()


def sim_links(spec: MissionSpec, mission_ports: bool = False) -> dict[str, str]:
    """Link string per vehicle id for an in-process SITL flight.

    Same kind and host as the mission's link; a free port each unless ``mission_ports``.
    """
    from sim.endpoint import parse_link

    out = {}
    for v in spec.vehicles:
        if mission_ports:
            out[v.id] = v.link
            continue
        kind, host, _ = parse_link(v.link)
        host = "127.0.0.1" if host in ("0.0.0.0", "localhost") else host
        out[v.id] = f"{kind}:{host}:{_free_port(host)}"
    return out


def measured_state(st: Any) -> Measured:
    """The tracker's :class:`Measured` from a bridge vehicle state (course and airspeed fall
    back to heading and ground speed where not finite)."""
    course = st.course_rad if math.isfinite(st.course_rad) else st.heading_rad
    v = st.airspeed_mps if math.isfinite(st.airspeed_mps) else st.groundspeed_mps
    return Measured(st.time_boot_s, st.north_m, st.east_m, course, st.heading_rad, v)


class _Stepper:
    """Advances the fleet one service period at a time, sampling flown states on the way."""

    def __init__(self, fleet: Any, sample_hz: float, relays: list[Any] | None = None) -> None:
        self.fleet = fleet
        self.relays = relays or []
        self.every = max(1, round(1.0 / (sample_hz * fleet.period_s)))
        self.k = 0
        self.flown: dict[str, list[Any]] = {sv.spec.id: [] for sv in fleet.vehicles}
        self.sample()

    def sample(self) -> None:
        for sv in self.fleet.vehicles:
            self.flown[sv.spec.id].append(sv.vehicle.state())

    def step(self) -> None:
        for r in self.relays:  # uplink due now reaches the vehicles before they step
            r.pump()
        self.fleet.step_period()
        for r in self.relays:  # the step's downlink, forwarded when due
            r.pump()
        self.k += 1
        if self.k % self.every == 0:
            self.sample()

    def until(self, t_s: float) -> None:
        while self.fleet.time_s + 1e-9 < t_s:
            self.step()


def fly_sim(
    spec: MissionSpec,
    plan: Plan,
    tlog_path: str | Path | None,
    options: FlightOptions | None = None,
    on_progress: Callable[[float, float], None] | None = None,
) -> FlightRecord:
    """Fly ``plan`` closed loop on a SITL fleet of ``spec`` (see the module docstring).

    ``on_progress(plan_time_s, plan_end_s)`` is called after every tick.

    Raises:
        autopilot_bridge.PrepareError: a vehicle could not be brought into guided flight.
        OSError: a link could not be bound.
    """
    from autopilot_bridge import Bridge, BridgeConfig, FailsafeConfig, ProfileConfig
    from autopilot_bridge import Setpoint as BridgeSetpoint
    from autopilot_bridge.link import LinkConfig
    from mission.controllers import flight_controller, link_cuts
    from sim.fleet import Fleet

    opt = options or FlightOptions()
    cuts = link_cuts(spec, opt.cut_links)  # vehicle id -> plan time of its link cut
    cut: set[str] = set()
    lf = None
    links = sim_links(spec, opt.mission_ports)
    relays: dict[str, UdpRelay] = {}
    fleet_links = links
    clock: list[Callable[[], float]] = [lambda: 0.0]  # the fleet's, once it exists
    if opt.link is not None:
        # bridge (udpin G) <- relay (binds V, sends from its own port) <- vehicle (udpin V)
        links, fleet_links, relays = _relayed_links(spec, opt.link, lambda: clock[0]())
    flown_spec = dataclasses.replace(
        spec, vehicles=tuple(dataclasses.replace(v, link=links[v.id]) for v in spec.vehicles)
    )
    paced = math.isfinite(opt.speedup) and opt.speedup > 0
    pc = ProfileConfig(
        rate_hz=max(5.0, min(50.0, opt.control_hz)),
        telemetry_hz=max(10.0, opt.control_hz),
        # the skyform SITL speaks equivalent airspeed, as ArduPlane does (PX4: the bridge
        # keeps true airspeed for that profile)
        airspeed_is_eas=True,
        time_scale=opt.speedup if paced else 1.0,
        prepare_timeout_s=opt.prepare_timeout_s,
    )
    try:
        fleet = Fleet(
            flown_spec,
            seed=opt.seed,
            personality=personality_for_profile(opt.profile),
            links=fleet_links,
        )
    except BaseException:
        for r in relays.values():
            r.close()
        raise
    clock[0] = lambda: fleet.time_s
    cfg = BridgeConfig(
        profile=opt.profile,
        profile_config=pc,
        # the vehicles are prepared in parallel and guidance starts when the last is ready:
        # the first ones wait in the profile's hold meanwhile, which is no planner failure
        failsafe=FailsafeConfig(start_grace_s=max(30.0, opt.prepare_timeout_s * PREPARE_SPEEDUP)),
        vehicle_clock=lambda: fleet.time_s,
        # a lossy radio: a GCS keeps asking (each try is one more chance through the loss)
        link=LinkConfig(retries=8) if relays else LinkConfig(),
    )
    try:
        bridge = Bridge.from_mission(flown_spec, cfg, tlog_path=tlog_path)
    except BaseException:
        fleet.close()
        for r in relays.values():
            r.close()
        raise
    stepper = _Stepper(fleet, opt.sample_hz, list(relays.values()))
    by_id = {vp.id: vp for vp in plan.vehicles}
    commands = {vp.id: CommandLog() for vp in plan.vehicles}
    t_end = plan_end_s(plan)
    if opt.duration_s is not None:
        t_end = min(t_end, opt.duration_s)
    dt = 1.0 / opt.control_hz
    stale = 0
    prepare_errors: dict[str, str] = {}
    t_guided = 0.0
    wall_lock = 0.0
    t = 0.0
    try:
        bridge.start()
        # the links stagger their first heartbeat over a second of wall time, and a vehicle is
        # silent until it hears from us: say hello to every one now (on the hub thread), so the
        # handshakes start at simulation time 0 instead of up to a second later
        for v in flown_spec.vehicles:
            link = bridge.link(v.id)
            bridge.hub.post(link.send_heartbeat)
        # --- prepare: the fleet free-runs (gently paced) while the handshakes complete ---
        w0 = time.monotonic()
        stop = threading.Event()

        def free_run() -> None:
            # paced at PREPARE_SPEEDUP: the handshakes take wall time (ACK round trips on the
            # hub thread), and every simulated second here is flown before guidance starts
            w_start, t_start = time.monotonic(), fleet.time_s
            while not stop.is_set():
                stepper.step()
                lag = w_start + (fleet.time_s - t_start) / PREPARE_SPEEDUP - time.monotonic()
                time.sleep(max(lag, 0.0005))

        th = threading.Thread(target=free_run, name="skyform-sim-prepare", daemon=True)
        th.start()
        try:
            prepare_errors = bridge.prepare(timeout_s=opt.prepare_timeout_s, require_all=True)
        finally:
            stop.set()
            th.join(10)
        prepare_wall = time.monotonic() - w0
        # plan t = 0 is vehicle (simulation) time 0: `skyform replay` aligns on this mark
        bridge.mark("skyform:plan_start vehicle_t=0")
        for r in relays.values():
            r.active = True
        # --- lock step ---
        trackers: dict[str, Tracker] = {}
        for vid in bridge.active():
            vp = by_id[vid]
            st = bridge.state(vid)
            env = vp.envelope
            v0 = st.airspeed_mps if st is not None and math.isfinite(st.airspeed_mps) else None
            v0 = float(
                np.clip(
                    v0 if v0 is not None else vp.track.airspeed_mps[0], env.v_min_mps, env.v_max_mps
                )
            )
            # the profile's hold (wings level at the measured speed) is the command before ours;
            # it went out when the vehicle's prepare ended, at least one tick before guidance
            hold = TrackSetpoint(fleet.time_s - dt, v0, 0.0, float(vp.track.up_m[0]), 0.0, 0.0)
            trackers[vid] = Tracker(env, vp.track, opt.gains or AUTOPILOT_GAINS, last=hold)
            commands[vid].add(hold)
        # leader-follower missions: the control graph's laws instead of the trackers
        lf = flight_controller(spec, plan)
        if lf is not None:
            lf.begin({vid: commands[vid].last() for vid in trackers}, dt)
        t = fleet.time_s
        t_guided = t
        w1 = time.monotonic()
        prev_t = -math.inf
        while t < t_end - 1e-9:
            if relays:  # what the relays delivered is parsed; lost or late is the link's
                _hub_pump(bridge)
            else:
                fresh = [vid for vid in trackers if vid not in cut]
                if not _wait_fresh(bridge, fresh, prev_t, opt.telemetry_wait_s):
                    stale += 1
            states = bridge.states()
            batch = {}
            if lf is not None:
                sps = lf.step(states, t, list(trackers))
            else:
                sps = {}
                for vid, trk in trackers.items():
                    st = states.get(vid)
                    if st is not None:
                        sps[vid] = trk.update(measured_state(st), t_cmd_s=t)
            for vid, sp in sps.items():
                commands[vid].add(sp)
                batch[vid] = BridgeSetpoint(sp.airspeed_mps, sp.turn_rate_rps, sp.up_m, None, t)
            if batch:
                bridge.submit(batch)
                _hub_barrier(bridge)
            prev_t = t
            t_next = min(t + dt, t_end) if t_end - t > 0.5 * dt else t + dt
            stepper.until(t_next)
            t = fleet.time_s
            for vid, t_cut in cuts.items():
                if vid not in cut and t >= t_cut - 1e-9:
                    bridge.link(vid).rx_enabled = False  # the downlink: commands still get in
                    cut.add(vid)
                    bridge.mark(f"skyform:link_cut {vid}")
            if relays:
                _hub_pump(bridge)  # the failsafe judges what has arrived by now
            bridge.check_failsafe()
            for ev in bridge.poll_losses():
                trackers.pop(ev.vehicle, None)
                if lf is not None:
                    lf.lose(ev.vehicle)
            if on_progress is not None:
                on_progress(t, t_end)
            if paced:
                lag = w1 + (t - t_guided) / opt.speedup - time.monotonic()
                if lag > 0:
                    time.sleep(lag)
        wall_lock = time.monotonic() - w1
    finally:
        # leaving: vehicles loiter (the fleet must run for the ACKs), links close, tlog renamed
        closer = threading.Thread(target=bridge.close, name="skyform-sim-close", daemon=True)
        closer.start()
        while closer.is_alive():
            stepper.step()
            time.sleep(0.001)
            closer.join(0.001)
        fleet.close()
        for r in relays.values():
            r.close()
    reports = bridge.report()
    expected = {vid: cuts[vid] for vid in cut}
    if relays:  # the failsafe loiters the faults caused were asked for, as a cut is
        for ev in bridge.losses():
            if ev.kind == "telemetry" and ev.loitered and ev.vehicle not in expected:
                expected[ev.vehicle] = ev.vehicle_t_s if ev.vehicle_t_s is not None else t
    return FlightRecord(
        spec=flown_spec,
        plan=plan,
        options=opt,
        flown=_trim(stepper.flown, t),
        commands=commands,
        t_guided_s=t_guided,
        t_end_s=t,
        wall_s=wall_lock,
        prepare_wall_s=prepare_wall,
        stale_ticks=stale,
        bridge=reports,
        losses=bridge.losses(),
        prepare_errors=prepare_errors,
        tlog=Path(tlog_path) if tlog_path is not None else None,
        link_cuts=expected,
        graphs=lf.graphs() if lf is not None else [],
        relays={vid: r.stats for vid, r in relays.items()},
    )


def _relayed_links(
    spec: MissionSpec, link: LinkImpairment, clock: Callable[[], float]
) -> tuple[dict[str, str], dict[str, str], dict[str, UdpRelay]]:
    """Bridge link, vehicle link and relay per vehicle id for an impaired-link flight."""
    bridge_links, fleet_links, relays = {}, {}, {}
    try:
        for v in spec.vehicles:
            g = _free_port("127.0.0.1")
            imp = dataclasses.replace(link, seed=link.seed * 1000 + v.sysid)
            # no random faults while the bridge prepares (the delay is the link's own: it
            # stays, so switching on cannot open a gap): they start with the guidance
            r = UdpRelay(g, impairment=imp, clock=clock, active=False)
            relays[v.id] = r
            bridge_links[v.id] = f"udpin:127.0.0.1:{g}"
            fleet_links[v.id] = f"udpin:127.0.0.1:{r.vehicle_port}"
    except BaseException:
        for r in relays.values():
            r.close()
        raise
    return bridge_links, fleet_links, relays


def _trim(flown: dict[str, list[Any]], t_end: float) -> dict[str, list[Any]]:
    """Drop the samples taken after the guided flight ended (the closing loiter)."""
    return {k: [s for s in v if s.t_s <= t_end + 1e-9] for k, v in flown.items()}


def _hub_barrier(bridge: Any, timeout_s: float = 2.0) -> None:
    """Return once the hub thread has run everything posted before (the submitted batch)."""
    done = threading.Event()
    bridge.hub.post(done.set)
    done.wait(timeout_s)


def _hub_pump(bridge: Any, timeout_s: float = 2.0) -> None:
    """Return once the hub thread has parsed every datagram waiting on the bridge's links."""
    done = threading.Event()

    def pump_all() -> None:
        try:
            for vid in bridge.status():
                bridge.link(vid).pump()
        finally:
            done.set()

    bridge.hub.post(pump_all)
    done.wait(timeout_s)


def _wait_fresh(bridge: Any, ids: list[str], after_s: float, timeout_s: float) -> bool:
    """Wait until every vehicle's position and attitude are newer than plan time ``after_s``
    (the telemetry the fleet sent during the last tick); False on timeout."""
    if not ids or not math.isfinite(after_s):
        return True
    need_ms = (after_s + 0.0125) * 1000.0  # sends happen on the 25 ms service grid
    trackers = [bridge.profile(vid).ctx.tracker for vid in ids]
    deadline = time.monotonic() + timeout_s
    while True:
        if all(
            tr.gpi is not None
            and tr.gpi.time_boot_ms >= need_ms
            and tr.att is not None
            and tr.att.time_boot_ms >= need_ms
            for tr in trackers
        ):
            return True
        if time.monotonic() > deadline:
            return False
        time.sleep(0.0001)

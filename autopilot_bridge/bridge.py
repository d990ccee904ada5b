"""The fleet bridge: N vehicles, one hub thread, one tlog, failsafe for each vehicle.

Closed loop, as ``skyform sim`` / ``skyform fly`` drive it::

    cfg = BridgeConfig(profile="ardupilot")
    bridge = Bridge.from_mission(spec, cfg, tlog_path=out / "flight.tlog")
    with bridge:                                   # opens links, starts the hub thread
        bridge.prepare()                           # heartbeat, GUIDED, arm: every vehicle
        while flying:
            states = bridge.states()               # {vehicle id: VehicleState}, local frame
            sps = planner_step(states)             # {vehicle id: Setpoint}
            bridge.submit(sps)                     # sent now; feeds the watchdog
            for ev in bridge.poll_losses(): ...    # vehicles the failsafe took out
    # leaving the block: active vehicles loiter, links close, flight.tlog renamed into place

Setpoints go out on the caller's thread at once (low latency); the hub re-streams the
attitude target at ``rate_hz`` between submissions, retries unacknowledged commands, sends our
heartbeats and runs the failsafe (:mod:`autopilot_bridge.failsafe`).
"""

from __future__ import annotations

import contextlib
import gc
import logging
import math
import sys
import threading
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot_bridge.failsafe import Failsafe, FailsafeConfig, LossEvent, VehicleStatus
from autopilot_bridge.link import Hub, LinkConfig, LinkError, MavLink
from autopilot_bridge.profile import (
    AutopilotProfile,
    PrepareError,
    ProfileConfig,
    Setpoint,
    VehicleContext,
)
from autopilot_bridge.profiles import get_profile
from autopilot_bridge.signing import TimestampStore, allow_radio_status, load_key
from autopilot_bridge.telemetry import TelemetryTracker, VehicleState
from autopilot_bridge.tlog import TlogWriter
from planner.core.frames import LocalFrame
from planner.core.plan import Plan
from planner.core.spec import MissionSpec, VehicleSpec

log = logging.getLogger(__name__)

#: a lost vehicle's pending loiter is redrawn once a position this much newer (vehicle ms) than
#: the one it was drawn from arrives (the link came back before the loiter got through)
LOITER_REDRAW_MS = 500


@dataclass(frozen=True)
class BridgeConfig:
    """How the bridge talks to the fleet.

    Attributes:
        profile: autopilot profile name for every vehicle ('ardupilot', 'ardupilot-heading',
            'px4'); ``profile_by_vehicle`` overrides it per vehicle id.
        profile_by_vehicle: vehicle id -> profile name.
        profile_config: profile tuning (stream rate, dead bands, time scale, ...).
        link: our MAVLink identity and ACK timing.
        failsafe: failsafe thresholds.
        tick_period_s: hub tick (keep-alive jitter), s.
        switch_interval_s: lower the interpreter's thread switch interval to this (s) while
            the bridge runs (None: leave it).  The hub thread parses the fleet's downlink while
            the planner's thread sends; with CPython's default 5 ms a send can wait that long
            for the GIL after each system call.  Restored on close.
        vehicle_clock: the vehicles' time source, s (e.g. the SITL fleet's simulation clock in
            a lock-step run).  When set, the failsafe measures telemetry and planner silence on
            that clock (positions by their GLOBAL_POSITION_INT.time_boot_ms, which must share
            it, as the skyform SITL's do), so a paused or slow simulation never looks like a
            lost link; ``time_scale`` then only paces streaming.
        freeze_gc: move every object alive at :meth:`Bridge.start` into the cyclic garbage
            collector's permanent generation (:func:`gc.freeze`).  Its full passes otherwise
            walk the whole interpreter (numpy, scipy, pymavlink's dialect, the plan) and stall
            every thread 20-50 ms about once in 10 s at 100 vehicles x 20 Hz (one or two
            whole batches late).  Frozen objects are still freed by reference counting.
        tlog_flush_s: flush the flight log at least this often, s (0: every record, so a
            ground process killed mid-flight loses nothing it had received or sent).
    """

    profile: str = "ardupilot"
    profile_by_vehicle: Mapping[str, str] = field(default_factory=dict)
    profile_config: ProfileConfig = field(default_factory=ProfileConfig)
    link: LinkConfig = field(default_factory=LinkConfig)
    failsafe: FailsafeConfig = field(default_factory=FailsafeConfig)
    tick_period_s: float = 0.005
    switch_interval_s: float | None = 0.0002
    vehicle_clock: Callable[[], float] | None = None
    freeze_gc: bool = True
    tlog_flush_s: float = 1.0


@dataclass
class _Vehicle:
    spec: VehicleSpec
    link: MavLink
    tracker: TelemetryTracker
    profile: AutopilotProfile
    status: VehicleStatus = VehicleStatus.IDLE
    active_since_s: float = 0.0
    loss: LossEvent | None = None
    loiter_future: Future[int] | None = None
    loiter_sent_s: float = -math.inf
    loiter_basis_ms: int | None = None
    error: str = ""
    submitted_s: float | None = None
    submitted_vs: float | None = None
    active_since_vs: float = 0.0
    pos_arrival_vs: float | None = None


@dataclass(frozen=True)
class VehicleReport:
    """End-of-flight summary of one vehicle.

    Attributes:
        id, sysid: identity.
        status: final status name.
        loss: the failsafe event, if any.
        loiter_acked: the loiter command was ACCEPTED (None when none was sent).
        sent, received, bad, retries, timeouts: link counters.
        invalid: CRC-correct messages dropped whole because a field was NaN, infinite or out
            of range (:func:`autopilot_bridge.telemetry.check_message`).
        rejections: commands refused while streaming (command id, MAV_RESULT).
        error: prepare failure message ('' when none).
        tracking: telemetry-confirmed following, weighted RMS of measured minus commanded
            ('roll_deg' against the commanded bank, 'airspeed_mps' against the target).
    """

    id: str
    sysid: int
    status: str
    loss: LossEvent | None
    loiter_acked: bool | None
    sent: int
    received: int
    bad: int
    retries: int
    timeouts: int
    rejections: tuple[tuple[int, int], ...]
    error: str
    tracking: dict[str, float]
    invalid: int = 0


class Bridge:
    """MAVLink guidance for a fleet (see the module docstring).

    Args:
        vehicles: the mission's vehicles (sysid, link, envelope, signing key).
        origin: the mission origin {'lat_deg', 'lon_deg', 'alt_m'}.
        config: bridge configuration.
        tlog_path: record every frame of every vehicle here (None: no log).
    """

    def __init__(
        self,
        vehicles: Sequence[VehicleSpec],
        origin: Mapping[str, float],
        config: BridgeConfig | None = None,
        tlog_path: str | Path | None = None,
        base_dir: str | Path | None = None,
    ) -> None:
        self.config = config or BridgeConfig()
        self.base_dir = Path(base_dir) if base_dir is not None else None
        self.frame = LocalFrame(
            float(origin["lat_deg"]), float(origin["lon_deg"]), float(origin["alt_m"])
        )
        self.specs = list(vehicles)
        ids = [v.id for v in self.specs]
        if len(set(ids)) != len(ids) or len({v.sysid for v in self.specs}) != len(ids):
            raise ValueError("vehicle ids and sysids must be unique")
        self.tlog = (
            TlogWriter(tlog_path, flush_period_s=self.config.tlog_flush_s)
            if tlog_path is not None
            else None
        )
        self.hub = Hub(self.config.tick_period_s)
        self.failsafe = Failsafe(self.config.failsafe, self.config.profile_config.time_scale)
        self._fs_vehicle = Failsafe(self.config.failsafe, 1.0)
        self.t0_s = time.monotonic()
        self._v: dict[str, _Vehicle] = {}
        self._losses: list[LossEvent] = []
        self._lock = threading.Lock()
        self._started = False
        self._closed = False
        self._next_fs = 0.0
        self._old_switch: float | None = None

    @classmethod
    def from_mission(
        cls,
        spec: MissionSpec,
        config: BridgeConfig | None = None,
        tlog_path: str | Path | None = None,
    ) -> Bridge:
        """A bridge for every vehicle of a validated mission (relative key paths are resolved
        against the mission file's folder, as the SITL does)."""
        base = Path(spec.source).resolve().parent if spec.source else None
        return cls(spec.vehicles, spec.origin, config, tlog_path, base)

    # --- life cycle ------------------------------------------------------------------------
    def start(self) -> Bridge:
        """Open every link and start the hub thread (idempotent)."""
        if self._started:
            return self
        cfg = self.config
        pc = cfg.profile_config
        lc = cfg.link
        if pc.time_scale != 1.0:
            lc = LinkConfig(
                **{**lc.__dict__, "heartbeat_period_s": lc.heartbeat_period_s / pc.time_scale}
            )
        try:
            for i, vs in enumerate(self.specs):
                link = MavLink(vs.link, vs.sysid, lc, recorder=self.tlog, name=vs.id)
                if vs.signing_key_file:
                    kp = Path(vs.signing_key_file)
                    if not kp.is_absolute() and self.base_dir is not None:
                        kp = self.base_dir / kp
                    store = TimestampStore.for_key(kp)
                    link.setup_signing(
                        load_key(kp),
                        link_id=(i + 1) & 0xFF,
                        initial_timestamp=store.initial(),
                        allow_unsigned=allow_radio_status,
                        store=store,
                    )
                pcls = get_profile(cfg.profile_by_vehicle.get(vs.id, cfg.profile))
                tracker = TelemetryTracker(vs.sysid, self.frame, pcls.speaks_eas(pc))
                link.add_handler(tracker.update)
                ctx = VehicleContext(
                    vs.id, vs.sysid, vs.envelope, self.frame, link, tracker, pc, self.t0_s
                )
                prof = pcls(ctx)
                prof.vehicle_clock = cfg.vehicle_clock  # dead reckoning of failsafe loiters
                self._v[vs.id] = _Vehicle(vs, link, tracker, prof)
                if cfg.vehicle_clock is not None:
                    link.add_handler(self._arrivals(self._v[vs.id], cfg.vehicle_clock))
                self.hub.add(link)
        except BaseException:
            for v in self._v.values():
                v.link.close()
            if self.tlog is not None:
                self.tlog.abort()
            raise
        self.hub.add_ticker(self._tick)
        si = cfg.switch_interval_s
        if si is not None and si < sys.getswitchinterval():
            self._old_switch = sys.getswitchinterval()
            sys.setswitchinterval(si)
        if cfg.freeze_gc:
            gc.collect()  # garbage frozen now would never be collected
            gc.freeze()
        self.hub.start()
        self._started = True
        return self

    @staticmethod
    def _arrivals(v: _Vehicle, clock: Callable[[], float]) -> Callable[[object, float], None]:
        """A link handler noting on ``clock`` when each position of ``v`` arrives."""
        sysid = v.spec.sysid

        def on_message(msg: object, _t: float) -> None:
            m: Any = msg
            if m.get_srcSystem() == sysid and m.get_type() == "GLOBAL_POSITION_INT":
                v.pos_arrival_vs = clock()

        return on_message

    def __enter__(self) -> Bridge:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def prepare(
        self,
        ids: Iterable[str] | None = None,
        timeout_s: float | None = None,
        require_all: bool = True,
    ) -> dict[str, str]:
        """Bring vehicles into guided flight, in parallel.

        Returns {vehicle id: error} for the vehicles that failed (their status is FAILED);
        with ``require_all`` any failure raises :class:`PrepareError` listing all of them.
        """
        self.start()
        todo = [self._v[i] for i in (ids if ids is not None else self._v)]
        errors: dict[str, str] = {}

        def one(v: _Vehicle) -> None:
            try:
                v.profile.prepare(timeout_s)
            except PrepareError as e:
                v.status = VehicleStatus.FAILED
                v.error = str(e)
                errors[v.spec.id] = str(e)
                return
            with self._lock:
                v.status = VehicleStatus.ACTIVE
                v.active_since_s = time.monotonic()
                if self.config.vehicle_clock is not None:
                    v.active_since_vs = self.config.vehicle_clock()

        with ThreadPoolExecutor(max_workers=max(1, min(32, len(todo)))) as ex:
            list(ex.map(one, todo))
        if errors and require_all:
            raise PrepareError("; ".join(errors[k] for k in sorted(errors)))
        return errors

    def close(self, loiter: bool = True, wait_s: float = 2.0) -> None:
        """Leave active vehicles loitering (optional), stop the hub, close links and the tlog."""
        if self._closed:
            return
        self._closed = True
        if self._started:
            futs = []
            if loiter:
                for v in self._v.values():
                    if v.status == VehicleStatus.ACTIVE:
                        v.status = VehicleStatus.DONE
                        v.loiter_future = v.profile.safe_loiter("bridge closed")
                        futs.append(v.loiter_future)
            deadline = time.monotonic() + wait_s
            for f in futs:
                with contextlib.suppress(Exception):
                    f.result(timeout=max(0.0, deadline - time.monotonic()))
            self.hub.stop()
        for v in self._v.values():
            v.profile.close()
            v.link.close()
        self.hub.close()
        if self.tlog is not None:
            self.tlog.close()
        if self._old_switch is not None:
            sys.setswitchinterval(self._old_switch)

    # --- the planner's side ----------------------------------------------------------------
    def submit(self, setpoints: Mapping[str, Setpoint]) -> None:
        """Send setpoints ({vehicle id: Setpoint}) now; lost/idle vehicles are skipped.

        Non-blocking: the batch is handed to the hub thread, which sends it before it parses
        anything else (all socket I/O on one thread; see :meth:`Hub.post`).
        """
        if self.hub.error is not None:
            raise LinkError(f"the MAVLink hub thread died: {self.hub.error!r}")
        batch = dict(setpoints)
        for vid in batch:
            if vid not in self._v:
                raise KeyError(f"unknown vehicle id {vid!r}")
        now = time.monotonic()
        vnow = self.config.vehicle_clock() if self.config.vehicle_clock is not None else None
        for vid in batch:  # the watchdog sees the planner at once, whatever the hub is doing
            self._v[vid].submitted_s = now
            self._v[vid].submitted_vs = vnow
        self.hub.post(lambda: self._send_batch(batch))

    def _send_batch(self, batch: Mapping[str, Setpoint]) -> None:
        # every vehicle's lateral command first (latency), the coalesced targets after
        live = [self._v[vid] for vid in batch if self._v[vid].status == VehicleStatus.ACTIVE]
        for v in live:
            v.profile.send_setpoint(batch[v.spec.id], targets=False)
        for v in live:
            v.profile.flush_targets()

    def states(self) -> dict[str, VehicleState]:
        """Latest telemetry of every vehicle that has reported a position."""
        out = {}
        for vid, v in self._v.items():
            st = v.tracker.state()
            if st is not None:
                out[vid] = st
        return out

    def state(self, vid: str) -> VehicleState | None:
        """Latest telemetry of one vehicle."""
        return self._v[vid].tracker.state()

    def status(self) -> dict[str, VehicleStatus]:
        """{vehicle id: status}."""
        return {vid: v.status for vid, v in self._v.items()}

    def active(self) -> list[str]:
        """Ids of the vehicles being guided."""
        return [vid for vid, v in self._v.items() if v.status == VehicleStatus.ACTIVE]

    def poll_losses(self) -> list[LossEvent]:
        """Failsafe events since the last call."""
        with self._lock:
            out, self._losses = self._losses, []
        return out

    def losses(self) -> list[LossEvent]:
        """Every failsafe event so far."""
        return [v.loss for v in self._v.values() if v.loss is not None]

    def link(self, vid: str) -> MavLink:
        """The MAVLink link of a vehicle (for tests and diagnostics)."""
        return self._v[vid].link

    def profile(self, vid: str) -> AutopilotProfile:
        """The profile object of a vehicle."""
        return self._v[vid].profile

    def mark(self, text: str = "skyform:plan_start", t_unix_s: float | None = None) -> None:
        """Record a STATUSTEXT from the bridge into the tlog only (never sent on any link).

        ``skyform:plan_start`` at plan t = 0 lets ``skyform replay`` align flown and planned
        time exactly; other marks annotate the log (max 50 characters).  ``t_unix_s`` stamps
        the record (s since the epoch; default now): a resumed flight's log starts with the
        original plan start, before anything else is recorded.
        """
        if self.tlog is None:
            return
        lc = self.config.link
        mav = mavlink.MAVLink(None, srcSystem=lc.source_system, srcComponent=lc.source_component)
        msg = mav.statustext_encode(mavlink.MAV_SEVERITY_INFO, text.encode("utf-8")[:50])
        self.tlog.record(bytes(msg.pack(mav)), t_unix_s)

    def lose(self, vid: str, reason: str, kind: str = "command") -> LossEvent | None:
        """Declare a vehicle lost now and loiter it (e.g. an operator's abort)."""
        return self._lose(self._v[vid], time.monotonic(), kind, reason)

    def check_envelopes(self, timeout_s: float = 3.0) -> dict[str, list[str]]:
        """Per vehicle, contradictions between autopilot parameters and the envelope."""
        return {vid: v.profile.check_envelope(timeout_s) for vid, v in self._v.items()}

    def report(self) -> list[VehicleReport]:
        """Per-vehicle summary for reports."""
        out = []
        for vid, v in self._v.items():
            f = v.loiter_future
            acked = None
            if f is not None:
                acked = f.done() and f.exception() is None and f.result() == 0
            s = v.link.stats
            out.append(
                VehicleReport(
                    vid,
                    v.spec.sysid,
                    v.status.value,
                    v.loss,
                    acked,
                    s.sent,
                    s.received,
                    s.bad,
                    s.retries,
                    s.timeouts,
                    tuple((c, r) for _, c, r in v.profile.rejections),
                    v.error,
                    v.profile.tracking.summary(),
                    s.invalid,
                )
            )
        return out

    # --- hub thread ------------------------------------------------------------------------
    def _tick(self, now: float) -> None:
        for v in self._v.values():
            if v.status == VehicleStatus.ACTIVE:
                v.profile.keepalive(now)
        if now < self._next_fs:
            return
        self._next_fs = now + 0.02
        self._check_failsafe(now)

    def check_failsafe(self) -> list[LossEvent]:
        """Run the failsafe checks now and return the vehicles lost by them.

        The hub runs them every 20 ms of wall time; a lock-step driver (``vehicle_clock``)
        calls this after each simulation step so detection is exact in simulated time.
        """
        before = {vid for vid, v in self._v.items() if v.loss is not None}
        self._check_failsafe(time.monotonic())
        return [v.loss for vid, v in self._v.items() if v.loss is not None and vid not in before]

    def _check_failsafe(self, now: float) -> None:
        for v in self._v.values():
            if v.status == VehicleStatus.ACTIVE:
                hb = v.tracker.hb
                in_guided = True if hb is None else v.profile.in_guided(hb)
                clock = self.config.vehicle_clock
                if clock is None:
                    verdict = self.failsafe.check(
                        now, v.tracker.t_pos, v.submitted_s, v.active_since_s, in_guided
                    )
                else:  # lock-step: silence measured on the vehicles' clock, not the wall's,
                    # between arrivals (as on the wall's): a slow link is not a silent one
                    verdict = self._fs_vehicle.check(
                        clock(),
                        v.pos_arrival_vs,
                        v.submitted_vs,
                        v.active_since_vs,
                        in_guided,
                    )
                if verdict is not None:
                    self._lose(v, now, *verdict)
            elif v.status == VehicleStatus.LOST and v.loss is not None and v.loss.loitered:
                f = v.loiter_future
                retry = f is None or (f.done() and (f.exception() is not None or f.result() != 0))
                period = self.config.failsafe.loiter_retry_s / self.failsafe.scale
                # the link is back before the loiter got through: the aircraft flew on (its
                # own fallback loiter, say) and the pending command's circle, drawn from the old
                # position, is now a hard turn away; a fresh one supersedes it
                g = v.tracker.gpi
                back = (
                    f is not None
                    and not f.done()
                    and g is not None
                    and v.loiter_basis_ms is not None
                    and g.time_boot_ms > v.loiter_basis_ms + LOITER_REDRAW_MS
                )
                if (retry and now - v.loiter_sent_s >= period) or back:
                    v.loiter_future = v.profile.safe_loiter(v.loss.reason)
                    v.loiter_sent_s = now
                    v.loiter_basis_ms = g.time_boot_ms if g is not None else None

    def _lose(self, v: _Vehicle, now: float, kind: str, reason: str) -> LossEvent | None:
        with self._lock:
            if v.status != VehicleStatus.ACTIVE:
                return None
            v.status = VehicleStatus.LOST
        st = v.tracker.state()
        pos = (st.north_m, st.east_m, st.up_m) if st is not None else None
        release = kind == "mode" and self.config.failsafe.release_on_mode_change
        if release:
            with v.profile.lock:
                v.profile.active = False
        else:
            v.loiter_future = v.profile.safe_loiter(reason)
            v.loiter_sent_s = now
            g = v.tracker.gpi
            v.loiter_basis_ms = g.time_boot_ms if g is not None else None
        clock = self.config.vehicle_clock
        ev = LossEvent(
            v.spec.id,
            v.spec.sysid,
            now,
            reason,
            kind,
            pos,
            not release,
            clock() if clock is not None else None,
        )
        v.loss = ev
        with self._lock:
            self._losses.append(ev)
        log.warning("vehicle %s (sysid %d) lost: %s", v.spec.id, v.spec.sysid, reason)
        return ev


def setpoints_from_plan(
    plan: Plan,
    t_s: float,
    ids: Iterable[str] | None = None,
) -> dict[str, Setpoint]:
    """Open-loop setpoints: each vehicle's reference interpolated at plan time ``t_s``."""
    want = set(ids) if ids is not None else None
    out = {}
    for vp in plan.vehicles:
        if want is not None and vp.id not in want:
            continue
        tr = vp.track
        t = float(np.clip(t_s, tr.t_s[0], tr.t_s[-1]))
        hd = np.unwrap(tr.heading_rad)
        out[vp.id] = Setpoint(
            airspeed_mps=float(np.interp(t, tr.t_s, tr.airspeed_mps)),
            turn_rate_rps=float(np.interp(t, tr.t_s, tr.turn_rate_rps)),
            altitude_m=float(np.interp(t, tr.t_s, tr.up_m)),
            heading_rad=float(np.interp(t, tr.t_s, hd)),
            t_s=t,
        )
    return out

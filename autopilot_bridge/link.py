"""MAVLink links: one pymavlink protocol object per vehicle, one I/O thread for all of them.

A :class:`MavLink` owns the socket to one vehicle (``udpout:HOST:PORT`` sends to the vehicle and
reads its answers on an ephemeral port, like MAVProxy's ``--out``; ``udpin:HOST:PORT`` binds
and answers the last sender; other pymavlink device strings (serial, tcp) are used as a raw
byte transport).  Framing and signing are pymavlink's (MAVLink 2, ``ardupilotmega`` dialect).
Every frame in both directions goes to the optional recorder (a :class:`TlogWriter`).

A :class:`Hub` runs one thread that ``select``s over every link's socket, parses what arrives,
and calls each link's ``tick`` (1 Hz heartbeats out, command ACK timeouts and retries) and any
registered tickers (the bridge's setpoint keep-alive and failsafe).  Sending is allowed from any
thread (a per-link lock serialises sequence numbers and signing timestamps), so the planner's
setpoints leave in the planner's own thread without waiting for the hub.

Commands (COMMAND_INT / COMMAND_LONG) return a :class:`concurrent.futures.Future` of the
COMMAND_ACK result; a missing ACK is retried a bounded number of times, then the future fails
with :class:`CommandTimeoutError`.  MAVLink ACKs carry only the command id, so one command id is
outstanding per vehicle at a time: a newer command with the same id supersedes the older one.
"""

from __future__ import annotations

import collections
import contextlib
import logging
import math
import os
import selectors
import socket
import struct
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Any, Protocol

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot_bridge.telemetry import check_message

log = logging.getLogger(__name__)
#: a ``udpin`` link answers a new sender only after the current peer has sent no valid frame
#: for this long (s): garbage, or a stranger talking while the vehicle talks, never redirects
PEER_SILENCE_S = 3.0

MAV = mavlink
#: COMMAND_ACK result names by value (MAV_RESULT).
RESULT_NAMES = {k: v.name for k, v in mavlink.enums["MAV_RESULT"].items()}
#: MAV_CMD names by value.
COMMAND_NAMES = {k: v.name for k, v in mavlink.enums["MAV_CMD"].items()}
MSG_ID_SETUP_SIGNING = mavlink.MAVLINK_MSG_ID_SETUP_SIGNING
_SAT_ID = mavlink.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET
_SAT_PAYLOAD = struct.Struct("<I4fffffBBB")  # wire order of SET_ATTITUDE_TARGET
_SAT_CRC_EXTRA = bytes([mavlink.MAVLink_set_attitude_target_message.crc_extra])
_HDR_V2 = struct.Struct("<BBBBBBBHB")


class LinkError(RuntimeError):
    """A link could not be opened or used."""


class CommandError(LinkError):
    """A command was answered with something other than ACCEPTED.

    Attributes:
        command: MAV_CMD id.
        result: MAV_RESULT code (-1 for no answer).
    """

    def __init__(self, message: str, command: int, result: int) -> None:
        super().__init__(message)
        self.command = command
        self.result = result


class CommandTimeoutError(CommandError):
    """No COMMAND_ACK arrived after the bounded retries."""


class CommandSupersededError(CommandError):
    """A newer command with the same id was sent before this one was acknowledged."""


#: the only non-finite value allowed out: DO_REPOSITION's yaw, where NaN means "keep the
#: current yaw" (the PX4 profile uses it; ArduPilot SITL would abort on it, so the ArduPlane
#: profile sends 0)
_NAN_ALLOWED = frozenset({(mavlink.MAV_CMD_DO_REPOSITION, "p4")})


def _check_finite(command: int, **values: float) -> None:
    for name, v in values.items():
        if not math.isfinite(v) and not (math.isnan(v) and (command, name) in _NAN_ALLOWED):
            raise ValueError(f"{command_name(command)}: {name} must be finite, got {v!r}")


def command_name(cmd: int) -> str:
    """Readable MAV_CMD name (falls back to the number)."""
    return COMMAND_NAMES.get(cmd, str(cmd))


@dataclass(frozen=True)
class LinkConfig:
    """Identity and timing of the bridge's side of every link.

    Attributes:
        source_system: our MAVLink system id (GCS convention 255; ArduPlane's SYSID_MYGCS).
        source_component: our component id (190 = MAV_COMP_ID_MISSIONPLANNER; 191 onboard).
        mav_type: our HEARTBEAT type (6 GCS or 18 ONBOARD_CONTROLLER).
        heartbeat_period_s: period of our HEARTBEATs, s.
        ack_timeout_s: wait for a COMMAND_ACK before resending, s.
        retries: resends after the first attempt before giving up.
        target_component: the autopilot's component id (1).
    """

    source_system: int = 255
    source_component: int = mavlink.MAV_COMP_ID_MISSIONPLANNER
    mav_type: int = mavlink.MAV_TYPE_GCS
    heartbeat_period_s: float = 1.0
    ack_timeout_s: float = 0.4
    retries: int = 3
    target_component: int = 1

    def __post_init__(self) -> None:
        if not 1 <= self.source_system <= 255:
            raise ValueError(f"source_system: must be 1..255, got {self.source_system}")
        if self.ack_timeout_s <= 0 or self.retries < 0:
            raise ValueError("ack_timeout_s must be > 0 and retries >= 0")


class Recorder(Protocol):
    """Anything that records raw frames (see :class:`autopilot_bridge.tlog.TlogWriter`)."""

    def record(self, frame: bytes, t_unix_s: float | None = None) -> None:
        """Record one raw MAVLink frame at ``t_unix_s`` (s since the Unix epoch; None = now)."""
        ...


# --- transports ----------------------------------------------------------------------------


def reset_parser(mav: Any) -> None:
    """Forget a pymavlink parser's partial frame (signing state is kept): each UDP datagram is
    parsed on its own, so one datagram's garbage never swallows the next one's frames."""
    mav.buf = bytearray()
    mav.buf_index = 0
    mav.expected_length = mavlink.HEADER_LEN_V1 + 2
    mav.have_prefix_error = False


class _UdpTransport:
    """A UDP socket: ``udpout`` sends to a fixed peer; ``udpin`` answers the first sender of a
    valid frame, and another one only after that peer's :data:`PEER_SILENCE_S` of silence."""

    datagrams = True  # each read is one datagram: the parser starts afresh for each

    def __init__(self, url: str) -> None:
        kind, _, rest = url.partition(":")
        host, _, port_s = rest.rpartition(":")
        try:
            port = int(port_s)
        except ValueError:
            raise LinkError(f"{url}: expected {kind}:HOST:PORT") from None
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        # room for bursts from many vehicles while the hub is busy
        with contextlib.suppress(OSError):
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.peer: tuple[str, int] | None
        try:
            if kind == "udpout":
                self.peer = (socket.gethostbyname(host or "127.0.0.1"), port)
                self.sock.bind(("0.0.0.0", 0))
            else:  # udpin / udp: listen, answer whoever spoke last
                self.peer = None
                self.sock.bind((host or "0.0.0.0", port))
        except OSError as e:
            self.sock.close()
            raise LinkError(f"{url}: {e}") from None
        self.fixed_peer = kind == "udpout"
        self._peer_valid_s = -math.inf  # monotonic s of the peer's last valid frame
        self.peer_changes = 0
        self.peer_silence_s = PEER_SILENCE_S

    def fileno(self) -> int:
        return self.sock.fileno()

    def note_valid(self, addr: Any, now: float) -> None:
        """A valid frame came from ``addr`` at ``now`` (monotonic s): apply the peer policy."""
        if self.fixed_peer or addr is None:
            return
        silent = now - self._peer_valid_s > self.peer_silence_s
        if addr != self.peer and (self.peer is None or silent):
            if self.peer is not None:
                self.peer_changes += 1
            self.peer = addr
        if addr == self.peer:
            self._peer_valid_s = now

    def send(self, buf: bytes) -> None:
        if self.peer is None:
            return  # udpin before the peer spoke: nowhere to send yet
        # ECONNREFUSED etc.: a vehicle that is not there is the failsafe's business, not ours
        with contextlib.suppress(OSError):
            self.sock.sendto(buf, self.peer)

    def recv_all(self) -> list[tuple[bytes, Any]]:
        out: list[tuple[bytes, Any]] = []
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return out
            except OSError:  # ECONNREFUSED from an earlier send: nothing to read
                return out
            out.append((data, addr))

    def close(self) -> None:
        self.sock.close()


class _MavutilTransport:
    """Any other pymavlink device string (serial port, tcp:...), used only as a byte pipe.

    A stream: the parser keeps its state across reads (a frame may span two), and pymavlink's
    robust parsing resynchronises on the next start byte after junk."""

    datagrams = False

    def __init__(self, url: str) -> None:
        from pymavlink import mavutil

        try:
            # pymavlink prints its connection retries on stdout, which is the CLI's output;
            # the error raised says the same once
            with open(os.devnull, "w") as quiet, contextlib.redirect_stdout(quiet):
                self.f = mavutil.mavlink_connection(url, autoreconnect=True)
        except Exception as e:  # pymavlink raises many types for bad devices
            raise LinkError(f"{url}: {e}") from None
        if getattr(self.f, "fd", None) is None:
            raise LinkError(f"{url}: transport has no selectable file descriptor")

    def fileno(self) -> int:
        return int(self.f.fd)

    def send(self, buf: bytes) -> None:
        with contextlib.suppress(OSError):
            self.f.write(buf)

    def recv_all(self) -> list[tuple[bytes, Any]]:
        data = self.f.recv(65535)
        return [(bytes(data), None)] if data else []

    def note_valid(self, addr: Any, now: float) -> None:
        """Streams have one peer: nothing to decide."""

    def close(self) -> None:
        self.f.close()


def open_transport(url: str) -> _UdpTransport | _MavutilTransport:
    """Open the byte transport for a connection string."""
    if url.startswith(("udpout:", "udpin:", "udp:")):
        return _UdpTransport(url)
    return _MavutilTransport(url)


# --- the link ------------------------------------------------------------------------------


@dataclass
class _Pending:
    future: Future[int]
    msg: Any
    deadline: float
    attempts: int
    retries: int
    timeout_s: float
    is_long: bool


@dataclass
class LinkStats:
    """Counters of one link (mutable, read them for reports).

    Attributes:
        sent: frames sent.
        received: frames parsed from the vehicle (any source).
        bad: frames dropped as bad data (CRC, signature, framing).
        invalid: valid frames dropped because a field the bridge reads is NaN, infinite or out
            of range (:func:`autopilot_bridge.telemetry.check_message`); never dispatched.
        acks: COMMAND_ACKs matched to a pending command.
        retries: commands resent after an ACK timeout.
        timeouts: commands that failed after all retries.
    """

    sent: int = 0
    received: int = 0
    bad: int = 0
    invalid: int = 0
    acks: int = 0
    retries: int = 0
    timeouts: int = 0
    last_ack_result: dict[int, int] = field(default_factory=dict)


class _Writer:
    """The ``file`` pymavlink's MAVLink object writes to: the transport plus the recorder."""

    def __init__(self, link: MavLink) -> None:
        self.link = link

    def write(self, buf: bytes) -> None:
        link = self.link
        link.transport.send(buf)
        link.stats.sent += 1
        rec = link.recorder
        if rec is not None and not _is_setup_signing(buf):
            rec.record(bytes(buf))


def _is_setup_signing(buf: bytes | bytearray) -> bool:
    """True for a SETUP_SIGNING frame (it carries the key: never logged)."""
    if not buf:
        return False
    if buf[0] == mavlink.PROTOCOL_MARKER_V2 and len(buf) >= 10:
        return (buf[7] | (buf[8] << 8) | (buf[9] << 16)) == MSG_ID_SETUP_SIGNING
    return False  # v1 cannot carry msgid 256


MessageHandler = Callable[[Any, float], None]


class MavLink:
    """The bridge's MAVLink link to one vehicle.

    Args:
        url: connection string (``udpout:HOST:PORT``, ``udpin:HOST:PORT``, or a pymavlink device).
        target_system: the vehicle's system id; every command names it explicitly.
        config: our identity and timing.
        recorder: receives every frame both ways (tlog); SETUP_SIGNING is never recorded.
        name: label for messages (defaults to the url).
    """

    def __init__(
        self,
        url: str,
        target_system: int,
        config: LinkConfig | None = None,
        recorder: Recorder | None = None,
        name: str = "",
    ) -> None:
        if not 1 <= target_system <= 254:
            raise LinkError(f"target_system must be 1..254, got {target_system}")
        self.url = url
        self.name = name or url
        self.config = config or LinkConfig()
        self.target_system = target_system
        self.target_component = self.config.target_component
        self.recorder = recorder
        self.stats = LinkStats()
        self.transport = open_transport(url)
        self._writer = _Writer(self)
        self.mav = mavlink.MAVLink(
            self._writer,
            srcSystem=self.config.source_system,
            srcComponent=self.config.source_component,
        )
        self.mav.robust_parsing = True
        self._send_lock = threading.Lock()
        self._pending: dict[int, _Pending] = {}
        self._pending_lock = threading.Lock()
        self._handlers: list[MessageHandler] = []
        # spread the fleet's heartbeats over the period instead of one burst per second
        self._next_heartbeat = time.monotonic() + (target_system * 0.618034) % 1.0 * (
            self.config.heartbeat_period_s
        )
        self.heartbeats_enabled = True
        #: monotonic time of the last frame from the vehicle (None before the first)
        self.last_rx_s: float | None = None
        #: the vehicle's last HEARTBEAT (None before the first)
        self.last_heartbeat: Any = None
        self.last_heartbeat_s: float | None = None
        self._heartbeat_event = threading.Event()
        self.closed = False
        #: when set, frames from the vehicle are dropped on arrival (tests cut links with it)
        self.rx_enabled = True
        self.tx_enabled = True
        self._signing_store: Any = None

    # --- identity / signing ----------------------------------------------------------------
    def setup_signing(
        self,
        key: bytes,
        link_id: int = 0,
        initial_timestamp: int | None = None,
        allow_unsigned: Callable[[Any, int], bool] | None = None,
        store: Any = None,
    ) -> None:
        """Sign every outgoing frame with ``key`` (32 bytes) and check incoming signatures.

        Unsigned incoming frames are rejected unless ``allow_unsigned(mav, msgid)`` says yes
        (RADIO_STATUS from a radio is the usual exception).
        """
        from autopilot_bridge.signing import apply_signing

        with self._send_lock:
            apply_signing(
                self.mav,
                key,
                link_id=link_id,
                initial_timestamp=initial_timestamp,
                allow_unsigned=allow_unsigned,
            )
        self._signing_store = store

    @property
    def signing_timestamp(self) -> int:
        """The next signing timestamp (10 us units since 2015-01-01), 0 when not signing."""
        return int(self.mav.signing.timestamp) if self.mav.signing.secret_key else 0

    # --- sending ---------------------------------------------------------------------------
    def send(self, msg: Any) -> None:
        """Send one message object (from ``link.mav.*_encode``); thread-safe."""
        if self.closed or not self.tx_enabled:
            return
        with self._send_lock:
            self.mav.send(msg)

    def send_attitude_target(
        self, time_boot_ms: int, type_mask: int, q: list[float], thrust: float = 0.0
    ) -> None:
        """SET_ATTITUDE_TARGET (zero body rates): the hot path of the roll stream.

        Unsigned links build the frame with one struct call (byte-identical to pymavlink's
        encoder, tested) instead of a message object: a third of the cost per vehicle, which
        is what a 100-vehicle batch waits for.  Signed links use pymavlink's encoder.

        Raises:
            ValueError: a non-finite quaternion component or thrust (nothing is sent).
        """
        if not (math.isfinite(q[0] + q[1] + q[2] + q[3]) and math.isfinite(thrust)):
            raise ValueError(f"SET_ATTITUDE_TARGET: q {q} and thrust {thrust} must be finite")
        if self.closed or not self.tx_enabled:
            return
        ts, tc = self.target_system, self.target_component
        mav = self.mav
        if mav.signing.sign_outgoing:
            self.send(
                mav.set_attitude_target_encode(
                    time_boot_ms, ts, tc, type_mask, q, 0.0, 0.0, 0.0, thrust
                )
            )
            return
        payload = (
            _SAT_PAYLOAD.pack(
                time_boot_ms, q[0], q[1], q[2], q[3], 0.0, 0.0, 0.0, thrust, ts, tc, type_mask
            ).rstrip(b"\x00")
            or b"\x00"
        )
        with self._send_lock:
            frame = bytearray(
                _HDR_V2.pack(
                    mavlink.PROTOCOL_MARKER_V2,
                    len(payload),
                    0,
                    0,
                    mav.seq,
                    mav.srcSystem,
                    mav.srcComponent,
                    _SAT_ID,
                    0,
                )
            )
            frame += payload
            frame += struct.pack("<H", mavlink.x25crc(bytes(frame[1:]) + _SAT_CRC_EXTRA).crc)
            mav.seq = (mav.seq + 1) % 256
            self._writer.write(bytes(frame))

    def send_heartbeat(self) -> None:
        """One HEARTBEAT as a GCS / companion (autopilot INVALID)."""
        self.send(
            self.mav.heartbeat_encode(
                self.config.mav_type, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE
            )
        )

    def command_int(
        self,
        command: int,
        *,
        frame: int = mavlink.MAV_FRAME_GLOBAL,
        p1: float = 0.0,
        p2: float = 0.0,
        p3: float = 0.0,
        p4: float = 0.0,
        x: int = 0,
        y: int = 0,
        z: float = 0.0,
        timeout_s: float | None = None,
        retries: int | None = None,
    ) -> Future[int]:
        """Send COMMAND_INT; the future resolves to the MAV_RESULT of its ACK.

        Raises:
            ValueError: a non-finite parameter (nothing is sent; DO_REPOSITION's p4 may be NaN).
        """
        _check_finite(command, p1=p1, p2=p2, p3=p3, p4=p4, z=z)
        msg = self.mav.command_int_encode(
            self.target_system,
            self.target_component,
            frame,
            command,
            0,
            0,
            p1,
            p2,
            p3,
            p4,
            int(x),
            int(y),
            float(z),
        )
        return self._start_command(command, msg, False, timeout_s, retries)

    def command_long(
        self,
        command: int,
        p1: float = 0.0,
        p2: float = 0.0,
        p3: float = 0.0,
        p4: float = 0.0,
        p5: float = 0.0,
        p6: float = 0.0,
        p7: float = 0.0,
        *,
        timeout_s: float | None = None,
        retries: int | None = None,
    ) -> Future[int]:
        """Send COMMAND_LONG; resends carry an incremented ``confirmation`` as the spec asks.

        Raises:
            ValueError: a non-finite parameter (nothing is sent).
        """
        _check_finite(command, p1=p1, p2=p2, p3=p3, p4=p4, p5=p5, p6=p6, p7=p7)
        msg = self.mav.command_long_encode(
            self.target_system, self.target_component, command, 0, p1, p2, p3, p4, p5, p6, p7
        )
        return self._start_command(command, msg, True, timeout_s, retries)

    def _start_command(
        self, command: int, msg: Any, is_long: bool, timeout_s: float | None, retries: int | None
    ) -> Future[int]:
        fut: Future[int] = Future()
        to = self.config.ack_timeout_s if timeout_s is None else timeout_s
        rt = self.config.retries if retries is None else retries
        p = _Pending(fut, msg, time.monotonic() + to, 1, rt, to, is_long)
        with self._pending_lock:
            old = self._pending.get(command)
            self._pending[command] = p
        if old is not None and not old.future.done():
            old.future.set_exception(
                CommandSupersededError(
                    f"{self.name}: {command_name(command)} superseded", command, -1
                )
            )
        self.send(msg)
        return fut

    def command_wait(self, fut: Future[int], command: int, what: str = "") -> None:
        """Block until ``fut`` resolves; raise :class:`CommandError` unless ACCEPTED."""
        cfg = self.config
        # the future always resolves within attempts * timeout; the margin covers scheduling
        res = fut.result(timeout=(cfg.retries + 2) * max(cfg.ack_timeout_s, 0.05) + 30.0)
        if res != mavlink.MAV_RESULT_ACCEPTED:
            raise CommandError(
                f"{self.name}: sysid {self.target_system}: {what or command_name(command)} "
                f"answered {RESULT_NAMES.get(res, res)}",
                command,
                res,
            )

    def pending_commands(self) -> list[int]:
        """Command ids still waiting for an ACK."""
        with self._pending_lock:
            return [c for c, p in self._pending.items() if not p.future.done()]

    # --- receiving -------------------------------------------------------------------------
    def add_handler(self, fn: MessageHandler) -> None:
        """Call ``fn(msg, t_monotonic_s)`` for every good frame from the vehicle (hub thread)."""
        self._handlers.append(fn)

    def pump(self, now: float | None = None) -> int:
        """Read and dispatch everything waiting on the socket; returns frames parsed."""
        if self.closed:
            return 0
        n = 0
        datagrams = self.transport.recv_all()
        if not datagrams:
            return 0
        t = time.monotonic() if now is None else now
        t_unix = time.time()
        per_datagram = self.transport.datagrams
        for data, addr in datagrams:
            if not self.rx_enabled:
                continue
            if per_datagram:
                reset_parser(self.mav)
            try:
                msgs = self.mav.parse_buffer(data) or []
            except Exception:  # pymavlink raises MAVError (and worse) on some garbage
                self.stats.bad += 1
                reset_parser(self.mav)
                continue
            finally:
                if per_datagram:
                    reset_parser(self.mav)  # a truncated frame ends with its datagram
            valid = False
            for msg in msgs:
                n += 1
                valid = self._dispatch(msg, t, t_unix) or valid
            if valid:
                self.transport.note_valid(addr, t)
        return n

    def _dispatch(self, msg: Any, t: float, t_unix: float) -> bool:
        """Check, record and hand one parsed message on; True when it was a valid frame from
        the vehicle (its sender may then be answered: :meth:`_UdpTransport.note_valid`)."""
        mid = msg.get_msgId()
        if mid == mavlink.MAVLINK_MSG_ID_BAD_DATA:
            self.stats.bad += 1
            return False
        if check_message(msg) is not None:
            self.stats.invalid += 1  # dropped whole: no handler, no tracker, no tlog
            # CRC-correct (and authenticated when signing): its sender is a real peer
            return bool(msg.get_srcSystem() == self.target_system)
        self.stats.received += 1
        if self.recorder is not None and mid != MSG_ID_SETUP_SIGNING:
            self.recorder.record(bytes(msg.get_msgbuf()), t_unix)
        if msg.get_srcSystem() != self.target_system:
            return False  # another system on a shared link: not ours to interpret
        self.last_rx_s = t
        if (
            mid == mavlink.MAVLINK_MSG_ID_HEARTBEAT
            and msg.get_srcComponent() == self.target_component
        ):
            self.last_heartbeat = msg
            self.last_heartbeat_s = t
            self._heartbeat_event.set()
        elif mid == mavlink.MAVLINK_MSG_ID_COMMAND_ACK:
            self._on_ack(msg, t)
        for fn in self._handlers:
            try:
                fn(msg, t)
            except Exception:  # a bad handler must not stop the link
                log.exception("%s: handler failed on %s", self.name, msg.get_type())
        return True

    def _on_ack(self, msg: Any, t: float) -> None:
        ts = getattr(msg, "target_system", 0)
        if ts not in (0, self.config.source_system):
            return  # an ACK for another GCS
        with self._pending_lock:
            p = self._pending.get(msg.command)
            if p is None or p.future.done():
                return
            if msg.result == mavlink.MAV_RESULT_IN_PROGRESS:
                p.deadline = t + p.timeout_s * 4  # still working: wait, do not resend
                return
            del self._pending[msg.command]
        self.stats.acks += 1
        self.stats.last_ack_result[msg.command] = msg.result
        p.future.set_result(int(msg.result))

    def wait_heartbeat(self, timeout_s: float) -> Any:
        """Block until a HEARTBEAT from the vehicle (needs a running :class:`Hub`)."""
        if self.last_heartbeat is not None:
            return self.last_heartbeat
        if not self._heartbeat_event.wait(timeout_s):
            raise LinkError(
                f"{self.name}: no HEARTBEAT from sysid {self.target_system} within {timeout_s:g} s"
            )
        return self.last_heartbeat

    # --- periodic --------------------------------------------------------------------------
    def tick(self, now: float) -> None:
        """Heartbeat out when due; resend or fail commands whose ACK is late (hub thread)."""
        if self.closed:
            return
        if self.heartbeats_enabled and now >= self._next_heartbeat:
            self._next_heartbeat = now + self.config.heartbeat_period_s
            self.send_heartbeat()
        if not self._pending:
            return
        resend: list[Any] = []
        failed: list[tuple[int, _Pending]] = []
        with self._pending_lock:
            for cmd, p in list(self._pending.items()):
                if p.future.done():
                    del self._pending[cmd]
                elif now >= p.deadline:
                    if p.attempts > p.retries:
                        del self._pending[cmd]
                        failed.append((cmd, p))
                    else:
                        p.attempts += 1
                        p.deadline = now + p.timeout_s
                        if p.is_long:
                            p.msg.confirmation = min(p.attempts - 1, 255)
                        resend.append(p.msg)
        for m in resend:
            self.stats.retries += 1
            self.send(m)
        for cmd, p in failed:
            self.stats.timeouts += 1
            p.future.set_exception(
                CommandTimeoutError(
                    f"{self.name}: sysid {self.target_system}: no COMMAND_ACK for "
                    f"{command_name(cmd)} after {p.attempts} attempts of {p.timeout_s:g} s",
                    cmd,
                    -1,
                )
            )

    def fileno(self) -> int:
        """The transport's descriptor (for ``select`` over many links)."""
        return self.transport.fileno()

    def close(self) -> None:
        """Fail pending commands, persist the signing timestamp, close the socket."""
        if self.closed:
            return
        self.closed = True
        with self._pending_lock:
            pend = list(self._pending.items())
            self._pending.clear()
        for cmd, p in pend:
            if not p.future.done():
                p.future.set_exception(
                    LinkError(f"{self.name}: closed before ACK of {command_name(cmd)}")
                )
        if self._signing_store is not None:
            with contextlib.suppress(OSError):
                self._signing_store.save(self.signing_timestamp)
        self.transport.close()


# --- the hub -------------------------------------------------------------------------------

Ticker = Callable[[float], None]


class Hub:
    """One I/O thread for many links: select, parse, dispatch, tick.

    Args:
        tick_period_s: how often links and tickers are ticked, s (sets the keep-alive jitter).
    """

    def __init__(self, tick_period_s: float = 0.005) -> None:
        self.tick_period_s = tick_period_s
        self._sel = selectors.DefaultSelector()
        self._links: list[MavLink] = []
        self._tickers: list[Ticker] = []
        self._ops: list[Callable[[], None]] = []
        self._ops_lock = threading.Lock()
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._sel.register(self._wake_r, selectors.EVENT_READ, None)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None
        self._posted: collections.deque[Callable[[], None]] = collections.deque()

    def post(self, fn: Callable[[], None]) -> None:
        """Run ``fn`` on the hub thread as soon as possible, before any further parsing.

        This is how the planner's setpoints leave: all socket I/O stays on one thread, so
        datagrams never wait for the GIL between system calls (with sends on the planner's
        thread, each ``sendto`` hands the GIL to the hub, which then parses the downlink for up
        to the interpreter's switch interval).  Without a running hub ``fn`` runs at once.
        """
        if self._thread is None or threading.current_thread() is self._thread:
            fn()
            return
        self._posted.append(fn)
        with contextlib.suppress(OSError):
            self._wake_w.send(b"p")

    def _run_posted(self) -> None:
        while self._posted:
            fn = self._posted.popleft()
            try:
                fn()
            except Exception:
                log.exception("posted hub call failed")

    def add(self, link: MavLink) -> MavLink:
        """Serve ``link`` from the hub thread (callable from any thread)."""

        def op() -> None:
            self._links.append(link)
            self._sel.register(link.fileno(), selectors.EVENT_READ, link)

        self._call(op)
        return link

    def remove(self, link: MavLink) -> None:
        """Stop serving ``link`` (does not close it)."""

        def op() -> None:
            if link in self._links:
                self._links.remove(link)
                with contextlib.suppress(KeyError, ValueError, OSError):
                    self._sel.unregister(link.fileno())

        self._call(op)

    def add_ticker(self, fn: Ticker) -> None:
        """Call ``fn(now_monotonic_s)`` every tick on the hub thread."""
        self._call(lambda: self._tickers.append(fn))

    def _call(self, op: Callable[[], None]) -> None:
        if self._thread is None or threading.current_thread() is self._thread:
            op()
            return
        done = threading.Event()

        def wrapped() -> None:
            try:
                op()
            finally:
                done.set()

        with self._ops_lock:
            self._ops.append(wrapped)
        with contextlib.suppress(OSError):
            self._wake_w.send(b"x")
        if not done.wait(5.0):
            raise LinkError("hub thread did not answer within 5 s")

    def start(self) -> Hub:
        """Start the I/O thread (idempotent)."""
        if self._thread is None:
            self._thread = threading.Thread(
                target=self._run, name="skyform-mavlink-hub", daemon=True
            )
            self._thread.start()
        return self

    def _run(self) -> None:
        next_tick = time.monotonic()
        try:
            while not self._stop.is_set():
                timeout = max(0.0, next_tick - time.monotonic())
                events = self._sel.select(timeout)
                self._run_posted()
                for key, _ in events:
                    if key.data is None:
                        with contextlib.suppress(OSError):
                            self._wake_r.recv(4096)
                        continue
                    key.data.pump()
                    if self._posted:  # a planner batch waits at most one link's datagrams
                        self._run_posted()
                if self._ops:
                    with self._ops_lock:
                        ops, self._ops = self._ops, []
                    for op in ops:
                        op()
                now = time.monotonic()
                if now >= next_tick:
                    next_tick = now + self.tick_period_s
                    for link in self._links:
                        link.tick(now)
                    for fn in self._tickers:
                        try:
                            fn(now)
                        except Exception:
                            log.exception("hub ticker failed")
        except BaseException as e:  # surfaced to the owner through .error
            self.error = e
            log.exception("MAVLink hub thread died")

    def stop(self) -> None:
        """Stop the thread (links stay open)."""
        self._stop.set()
        with contextlib.suppress(OSError):
            self._wake_w.send(b"x")
        if self._thread is not None:
            self._thread.join(5.0)
        self._thread = None

    def close(self) -> None:
        """Stop the thread and close the wake-up sockets."""
        self.stop()
        self._sel.close()
        self._wake_r.close()
        self._wake_w.close()


def all_of(futures: list[Future[int]]) -> Future[int]:
    """One future for several commands: ACCEPTED (0) when every one was, else the first other
    result in list order; the first exception (a timeout) when one raised."""
    out: Future[int] = Future()
    left = [len(futures)]
    lock = threading.Lock()

    def done(_f: Future[int]) -> None:
        with lock:
            left[0] -= 1
            if left[0]:
                return
        for f in futures:
            exc = f.exception() if not f.cancelled() else CommandError("cancelled", 0, -1)
            if exc is not None:
                out.set_exception(exc)
                return
        for f in futures:
            if f.result() != mavlink.MAV_RESULT_ACCEPTED:
                out.set_result(f.result())
                return
        out.set_result(mavlink.MAV_RESULT_ACCEPTED)

    if not futures:
        out.set_result(mavlink.MAV_RESULT_ACCEPTED)
    for f in futures:
        f.add_done_callback(done)
    return out


def deg_e7(x_deg: float) -> int:
    """Degrees -> degE7 integer (COMMAND_INT x/y)."""
    return round(x_deg * 1e7)

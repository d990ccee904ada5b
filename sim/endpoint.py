"""A vehicle's MAVLink 2 endpoint over UDP, like one ArduPilot SITL instance.

Transport: the mission's ``link`` is the bridge's connection string, so the vehicle takes the
other side. ``udpout:HOST:PORT`` (the bridge sends to HOST:PORT): the vehicle binds HOST:PORT
and answers the peer it last heard from; it is silent until the first datagram arrives (as a
bound ArduPilot SITL port is). ``udpin:HOST:PORT`` / ``udp:HOST:PORT`` (the bridge listens):
the vehicle sends to HOST:PORT from an ephemeral port and also answers whoever talks to it.

Frames produced in one service call are sent together, several per datagram (up to 1200
bytes), as ArduPilot's UDP ports do; pymavlink, MAVSDK and QGroundControl parse them all.

Everything runs on simulation time: the fleet calls :meth:`MavlinkEndpoint.service` with the
vehicle's clock between JSBSim steps; incoming messages apply at once (roll overrides reach the
inner loop within one service period), navigation runs at 10 Hz, telemetry is sent when due.

Telemetry (default Hz, changeable by SET_MESSAGE_INTERVAL / REQUEST_DATA_STREAM): HEARTBEAT 1
(fixed), SYS_STATUS 1, SYSTEM_TIME 1, GLOBAL_POSITION_INT 10, ATTITUDE 10, VFR_HUD 10,
NAV_CONTROLLER_OUTPUT 2, POSITION_TARGET_GLOBAL_INT 2, WIND 1, GPS_RAW_INT 1, and where the
personality has them MISSION_CURRENT 1 and EKF_STATUS_REPORT 1; HOME_POSITION,
EXTENDED_SYS_STATE and LOCAL_POSITION_NED on request; NAMED_VALUE_INT SIG_UNSG / SIG_BAD /
SIG_RPLY at 1 Hz when signing is on. Airspeeds on the wire are what the personality reports
(ArduPlane: equivalent airspeed, as its airspeed sensor; PX4: true airspeed). Requests handled here
for every personality: SET_MESSAGE_INTERVAL (511), GET_MESSAGE_INTERVAL (510), REQUEST_MESSAGE
(512), REQUEST_AUTOPILOT_CAPABILITIES (520), GET_HOME_POSITION (410), DO_SEND_BANNER (42428:
also reports the signing counters), TIMESYNC, MAVFTP (every request NAKed: no files),
PARAM_REQUEST_READ / _LIST / PARAM_SET, and the mission protocol where the personality stores
missions (MISSION_REQUEST_LIST, MISSION_COUNT, MISSION_REQUEST_INT / MISSION_REQUEST,
MISSION_ITEM_INT / MISSION_ITEM, MISSION_ACK, MISSION_CLEAR_ALL, MISSION_SET_CURRENT,
MISSION_ITEM_REACHED), answered as ArduPilot does (item 0 is home, uploads are requested with
MISSION_REQUEST). Everything else goes to the
:class:`~sim.personality.Personality`; commands it does not know are answered UNSUPPORTED.

Signing (MAVLink 2): with a 32-byte key, outgoing frames are signed and incoming frames must
carry a valid signature with a timestamp newer than the last one of their (link, system,
component) stream. Only RADIO_STATUS is accepted unsigned (as ArduPilot does: radios cannot
sign); unsigned HEARTBEATs are refused too, so a spoofer cannot keep a GCS failsafe quiet.
Rejected frames are counted as ``unsigned``, ``forged`` (bad signature) or ``replayed``
(valid signature, stale timestamp) and never reach the personality.
"""

from __future__ import annotations

import hashlib
import logging
import math
import socket
import struct
import time
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from planner.core.frames import wrap_pi
from sim.personality import (
    ACCEPTED,
    DENIED,
    FAILED,
    LOCATION_COMMANDS,
    UNSUPPORTED,
    Command,
    MissionItem,
    Personality,
    as_int,
    finite,
)
from sim.vehicle import FlownState, JsbsimVehicle

M = mavlink
log = logging.getLogger(__name__)
#: a ``udpout`` vehicle's telemetry peer changes only after it has been silent (no valid frame)
#: this long, simulation s, and another sender has sent a valid frame
PEER_SILENCE_S = 3.0
#: largest altitude (m, any frame) a command or mission item may carry
_MAX_ALT_M = 100_000.0
#: messages the endpoint can stream, with default rates (Hz)
DEFAULT_RATES_HZ: dict[int, float] = {
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 10.0,
    M.MAVLINK_MSG_ID_VFR_HUD: 10.0,
    M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: 2.0,
    M.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT: 2.0,
    M.MAVLINK_MSG_ID_WIND: 1.0,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    M.MAVLINK_MSG_ID_EKF_STATUS_REPORT: 1.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 0.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 0.0,
}
#: REQUEST_DATA_STREAM groups (ArduPilot's stream membership)
STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    M.MAV_DATA_STREAM_EXTENDED_STATUS: (
        M.MAVLINK_MSG_ID_SYS_STATUS,
        M.MAVLINK_MSG_ID_MISSION_CURRENT,
        M.MAVLINK_MSG_ID_GPS_RAW_INT,
        M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT,
        M.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT,
    ),
    M.MAV_DATA_STREAM_POSITION: (
        M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
        M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    ),
    M.MAV_DATA_STREAM_EXTRA1: (M.MAVLINK_MSG_ID_ATTITUDE,),
    M.MAV_DATA_STREAM_EXTRA2: (M.MAVLINK_MSG_ID_VFR_HUD,),
    M.MAV_DATA_STREAM_EXTRA3: (
        M.MAVLINK_MSG_ID_SYSTEM_TIME,
        M.MAVLINK_MSG_ID_WIND,
        M.MAVLINK_MSG_ID_EKF_STATUS_REPORT,
    ),
}
_MAX_DATAGRAM = 1200  # bytes of frames per datagram (well below a typical 1500-byte MTU)
UNSIGNED_OK = frozenset({M.MAVLINK_MSG_ID_RADIO_STATUS})
_SIGN_EPOCH = 1420070400  # 2015-01-01T00:00:00Z, the MAVLink signing epoch
#: ArduPilot's mission upload: re-request an item after this much silence, give up after
_MISSION_RETRY_S = 1.0
_MISSION_TIMEOUT_S = 8.0
_MISSION_MAX_ITEMS = 700  # about what ArduPilot's SITL storage holds
#: MAVFTP: the NAK opcode, OpenFileRO, and the error codes we answer with
_FTP_NAK, _FTP_OPEN_FILE_RO = 129, 4
_FTP_ERR_UNKNOWN_COMMAND, _FTP_ERR_FILE_NOT_FOUND = 7, 10
#: frames whose x/y are latitude/longitude (MISSION_ITEM carries those as float degrees)
_GLOBAL_FRAMES = frozenset({0, 3, 5, 6, 10, 11})


def reset_parser(mav: mavlink.MAVLink) -> None:
    """Forget a pymavlink parser's partial frame (UDP: every datagram is parsed on its own, so
    one datagram's garbage never swallows the next one's frames). Signing state is kept."""
    mav.buf = bytearray()
    mav.buf_index = 0
    mav.expected_length = mavlink.HEADER_LEN_V1 + 2
    mav.have_prefix_error = False


def parse_link(link: str) -> tuple[str, str, int]:
    """Split a pymavlink-style ``udpout:HOST:PORT`` into (kind, host, port).

    Raises:
        ValueError: not a UDP connection string.
    """
    kind, _, rest = link.partition(":")
    host, _, port = rest.rpartition(":")
    if kind not in ("udpout", "udpin", "udp") or not host or not port.isdigit():
        raise ValueError(f"unsupported link {link!r}: SITL serves udpout:/udpin:HOST:PORT")
    return ("udpout" if kind == "udpout" else "udpin"), host, int(port)


def read_signing_key(path: str) -> bytes:
    """Read a signing key file: 32 raw bytes, or 64 hex characters (whitespace ignored).

    Raises:
        ValueError: any other content.
    """
    with open(path, "rb") as fh:
        data = fh.read()
    text = data.strip()
    if len(text) == 64:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    if len(data) == 32:
        return data
    raise ValueError(f"{path}: a signing key is 32 raw bytes or 64 hex characters")


@dataclass
class SigningCounters:
    """Frames refused by signing, by cause (and accepted signed frames).

    Attributes:
        accepted: frames with a valid signature.
        unsigned: unsigned frames refused.
        forged: frames whose signature does not match the key.
        replayed: correctly signed frames with a stale timestamp.
        allowed_unsigned: unsigned frames let through (RADIO_STATUS).
    """

    accepted: int = 0
    unsigned: int = 0
    forged: int = 0
    replayed: int = 0
    allowed_unsigned: int = 0

    @property
    def rejected(self) -> int:
        """All refused frames."""
        return self.unsigned + self.forged + self.replayed


class _Sink:
    """File-like object pymavlink writes encoded frames to."""

    def __init__(self, endpoint: MavlinkEndpoint) -> None:
        self._ep = endpoint

    def write(self, buf: bytes) -> None:
        self._ep._send_raw(bytes(buf))


@dataclass
class _Upload:
    """A mission upload in progress: expected count, the sender, items so far, times (sim s)
    of the last progress and of the last MISSION_REQUEST."""

    count: int
    src: tuple[int, int]
    progress_t: float
    request_t: float
    items: list[MissionItem] = field(default_factory=list)


@dataclass
class _Schedule:
    interval_s: float
    next_s: float = 0.0
    default_interval_s: float = field(default=0.0)


class MavlinkEndpoint:
    """MAVLink 2 over UDP for one vehicle (see the module docstring).

    Args:
        vehicle: the simulated aircraft.
        personality: autopilot semantics.
        link: the mission's connection string for this vehicle.
        sysid: MAVLink system id (component 1, the autopilot).
        signing_key: 32-byte key to require and apply MAVLink 2 signing, or None.
        rates_hz: overrides of :data:`DEFAULT_RATES_HZ` (message id -> Hz, 0 = off).
        nav_rate_hz: navigation update rate, Hz of simulation time.
    """

    def __init__(
        self,
        vehicle: JsbsimVehicle,
        personality: Personality,
        link: str,
        sysid: int,
        signing_key: bytes | None = None,
        rates_hz: dict[int, float] | None = None,
        nav_rate_hz: float = 10.0,
    ) -> None:
        self.vehicle = vehicle
        self.personality = personality
        self.sysid = sysid
        self.link = link
        kind, host, port = parse_link(link)
        # no SO_REUSEADDR: on Linux it lets a second SITL bind the same UDP port and take the
        # traffic; a port in use must be an error naming it
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            if kind == "udpout":
                self._sock.bind((host, port))
                self._peer: tuple[str, int] | None = None
            else:
                self._sock.bind((host if host != "0.0.0.0" else "", 0))
                self._peer = (host, port)
        except OSError as e:
            self._sock.close()
            where = f"udp {host}:{port}" if kind == "udpout" else f"udp {host} (any port)"
            raise OSError(e.errno, f"cannot bind {where}: {e.strerror or e}") from None
        self._sock.setblocking(False)
        self.listen_address = self._sock.getsockname()
        self.kind = kind
        self.mav = mavlink.MAVLink(_Sink(self), srcSystem=sysid, srcComponent=1)
        self.mav.robust_parsing = True
        self.key = signing_key
        self.signing = SigningCounters()
        self._streams: dict[tuple[int, int, int], int] = {}
        if signing_key is not None:
            if len(signing_key) != 32:
                raise ValueError("signing key must be 32 bytes")
            s = self.mav.signing
            s.secret_key = signing_key
            s.sign_outgoing = True
            s.link_id = 0
            s.timestamp = int((time.time() - _SIGN_EPOCH) * 1e5)
            s.allow_unsigned_callback = lambda _mav, msg_id: msg_id in UNSIGNED_OK
        rates = dict(DEFAULT_RATES_HZ)
        rates.update(rates_hz or {})
        self._sched: dict[int, _Schedule] = {}
        for mid, hz in rates.items():
            iv = 1.0 / hz if hz > 0 else 0.0
            self._sched[mid] = _Schedule(iv, 0.0, iv)
        self._hb_next = 0.0
        self._sig_next = 0.0
        self._next_due = 0.0  # earliest of the telemetry deadlines
        self._nav_period = 1.0 / nav_rate_hz
        self._nav_next = 0.0
        self._state: FlownState | None = None
        self._state_t = -1.0
        self._param_list: list[str] | None = None
        self._param_index: dict[str, int] = {}
        self._param_queue: list[str] = []
        self._mis_rx: _Upload | None = None  # a mission upload in progress
        self.rx_count = 0
        self.tx_count = 0  # frames sent
        self.rx_datagrams = 0
        self.rx_bytes = 0
        self.bad_count = 0  # unparseable data (bad CRC, unknown id, truncated, junk)
        self.invalid_count = 0  # valid frames refused: a field NaN, infinite or out of range
        self.error_count = 0  # unexpected exceptions while handling a message (a bug)
        self.last_error = ""
        self.peer_changes = 0
        self._peer_heard_s = -math.inf  # sim time of the peer's last valid frame
        self._reply_to: tuple[str, int] | None = None
        self._batch: list[bytes] | None = None
        self._batch_len = 0
        self.closed = False
        self._t0_unix = time.time()

    # --- transport -------------------------------------------------------------------------------
    def _send_raw(self, buf: bytes) -> None:
        if self._peer is None and self._reply_to is None:
            return
        self.tx_count += 1
        if self._batch is not None:
            # inside service(): frames of one instant share datagrams (as ArduPilot's UDP
            # ports do); receivers parse every frame of a datagram
            if self._batch_len + len(buf) > _MAX_DATAGRAM:
                self._flush()
            self._batch.append(buf)
            self._batch_len += len(buf)
            return
        self._sendto(buf)

    def _sendto(self, data: bytes) -> None:
        dest = self._reply_to or self._peer
        try:
            self._sock.sendto(data, dest)  # type: ignore[arg-type]
        except OSError:
            pass  # peer gone (ICMP unreachable): keep flying, like a radio link

    def _flush(self) -> None:
        if self._batch:
            self._sendto(b"".join(self._batch))
            self._batch.clear()
        self._batch_len = 0

    def close(self) -> None:
        """Close the socket."""
        if not self.closed:
            self._sock.close()
            self.closed = True

    # --- signing ---------------------------------------------------------------------------------
    def _frames(self, data: bytes) -> list[bytes]:
        out: list[bytes] = []
        i = 0
        while i < len(data):
            magic = data[i]
            if magic == 0xFD and i + 10 <= len(data):
                n = 12 + data[i + 1] + (13 if data[i + 2] & 1 else 0)
            elif magic == 0xFE and i + 6 <= len(data):
                n = 8 + data[i + 1]
            else:
                break
            out.append(data[i : i + n])
            i += n
        return out

    def _signing_ok(self, frame: bytes) -> bool:
        """Classify and count one frame against the key (True: pass it to the parser)."""
        if frame[0] != 0xFD or not frame[2] & 1:
            msg_id = int.from_bytes(frame[7:10], "little") if frame[0] == 0xFD else frame[5]
            if msg_id in UNSIGNED_OK:
                self.signing.allowed_unsigned += 1
                return True
            self.signing.unsigned += 1
            return False
        if len(frame) < 25:
            self.signing.forged += 1
            return False
        sig = hashlib.sha256(self.key + frame[:-6]).digest()[:6]  # type: ignore[operator]
        if sig != frame[-6:]:
            self.signing.forged += 1
            return False
        link_id = frame[-13]
        ts = int.from_bytes(frame[-12:-6], "little")
        key = (link_id, frame[5], frame[6])
        last = self._streams.get(key)
        own = self.mav.signing.timestamp
        if (last is not None and ts <= last) or (last is None and ts + 6_000_000 < own):
            self.signing.replayed += 1
            return False
        self._streams[key] = ts
        self.signing.accepted += 1
        return True

    # --- service ---------------------------------------------------------------------------------
    def fileno(self) -> int:
        """The UDP socket's descriptor (for ``select`` over a whole fleet)."""
        return self._sock.fileno()

    def service(self, now: float, readable: bool = True) -> None:
        """Receive and handle pending datagrams, navigate and send due telemetry at ``now``.

        ``readable=False`` (the caller's ``select`` saw nothing) skips the receive attempt.
        """
        if self.closed:
            return
        if (
            not readable
            and now + 1e-6 < self._nav_next
            and now + 1e-6 < self._next_due
            and not self._param_queue
        ):
            return  # nothing due: the common case between telemetry instants
        self._batch = []
        try:
            if readable:
                self._receive(now)
            if now + 1e-6 >= self._nav_next:
                self._nav_next = max(self._nav_next + self._nav_period, now)
                self.personality.update(self._fresh_state(now), now)
                if self._peer is not None:
                    for seq in self.personality.pop_reached():
                        self.mav.mission_item_reached_send(seq)
                    self._texts()
                if self._mis_rx is not None:
                    self._mission_upload_timer(now)
            if now + 1e-6 >= self._next_due or self._param_queue:
                self._telemetry(now)
            self._flush()
        finally:
            self._batch = None

    def _fresh_state(self, now: float) -> FlownState:
        if self._state is None or self._state_t != now:
            self._state = self.vehicle.state()
            self._state_t = now
        return self._state

    def _receive(self, now: float) -> None:
        while True:
            try:
                data, addr = self._sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            self.rx_datagrams += 1
            self.rx_bytes += len(data)
            try:
                self._datagram(data, addr, now)
            except Exception as e:  # last resort: a message must never stop the aircraft
                self.error_count += 1
                self.last_error = f"{type(e).__name__}: {e}"
                log.warning(
                    "sysid %d: internal error on a message: %s", self.sysid, self.last_error
                )
            finally:
                self._reply_to = None

    def _parse(self, data: bytes) -> list[mavlink.MAVLink_message]:
        """The valid (CRC-correct, known, signature-checked) messages of one datagram, parsed
        with a fresh parser state; garbage is counted in ``bad_count``."""
        mav = self.mav
        reset_parser(mav)
        try:
            msgs = mav.parse_buffer(data) or []
        except Exception:  # pymavlink raises MAVError (and worse) for some garbage
            self.bad_count += 1
            msgs = []
        finally:
            reset_parser(mav)  # a truncated last frame dies with its datagram
        good = []
        for m in msgs:
            if m.get_type() == "BAD_DATA":
                self.bad_count += 1
            else:
                good.append(m)
        return good

    def _note_sender(self, addr: tuple[str, int], now: float) -> None:
        """Telemetry peer policy (udpout: the vehicle learns its peer). The first sender of a
        valid frame becomes the peer; another sender takes over only after the peer has been
        silent for :data:`PEER_SILENCE_S` (a GCS restarted on a new port). Garbage never
        counts. A udpin vehicle's configured peer never changes."""
        if self.kind != "udpout":
            return
        if addr != self._peer and (self._peer is None or now - self._peer_heard_s > PEER_SILENCE_S):
            if self._peer is not None:
                self.peer_changes += 1
            self._peer = addr
        if addr == self._peer:
            self._peer_heard_s = now

    def _datagram(self, data: bytes, addr: tuple[str, int], now: float) -> None:
        if self.key is not None:
            # only authenticated frames reach the parser (and may make their sender the peer)
            data = b"".join(f for f in self._frames(data) if self._signing_ok(f))
            if not data:
                return
        msgs = self._parse(data)
        if not msgs:
            return
        self._note_sender(addr, now)
        if addr != self._peer:  # answer a non-peer sender itself; telemetry stays with the peer
            self._flush()
            self._reply_to = addr
        for msg in msgs:
            self.rx_count += 1
            self._handle(msg, now)
        if self._reply_to is not None:
            self._flush()
            self._reply_to = None

    def _for_me(self, msg: mavlink.MAVLink_message) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.sysid) and tc in (0, 1)

    def _handle(self, msg: mavlink.MAVLink_message, now: float) -> None:
        t = msg.get_type()
        if t in ("COMMAND_LONG", "COMMAND_INT"):
            if not self._for_me(msg):
                return
            if t == "COMMAND_LONG":
                cmd = Command(
                    msg.command,
                    (msg.param1, msg.param2, msg.param3, msg.param4),
                    msg.param5,
                    msg.param6,
                    msg.param7,
                    -1,
                    False,
                )
            else:
                cmd = Command(
                    msg.command,
                    (msg.param1, msg.param2, msg.param3, msg.param4),
                    float(msg.x),
                    float(msg.y),
                    msg.z,
                    msg.frame,
                    True,
                )
            result = self._command(cmd, now)
            self.mav.command_ack_send(
                cmd.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            )
            self._texts()
        elif t == "SET_MODE":
            if msg.target_system not in (0, self.sysid):
                return
            result = self.personality.set_mode_message(msg, now)
            if result is not None:  # PX4-style COMMAND_ACK(command = 11, the message id)
                self.mav.command_ack_send(
                    M.MAVLINK_MSG_ID_SET_MODE,
                    result,
                    0,
                    0,
                    msg.get_srcSystem(),
                    msg.get_srcComponent(),
                )
            self._texts()
        elif t == "FILE_TRANSFER_PROTOCOL":
            if self._for_me(msg):
                self._ftp_nak(msg)
        elif t == "TIMESYNC":
            if msg.tc1 == 0:  # a request: answer with our clock (ns), echoing theirs
                self.mav.timesync_send(int(now * 1e9), msg.ts1)
        elif t.startswith("MISSION_") and self.personality.supports_mission:
            if self._for_me(msg):
                self._mission_message(msg, now)
                self._texts()
        elif t == "REQUEST_DATA_STREAM":
            if self._for_me(msg):
                self._data_stream(msg.req_stream_id, msg.req_message_rate, msg.start_stop, now)
        elif t == "PARAM_REQUEST_READ":
            if self._for_me(msg):
                name = self._param_name(msg.param_id, msg.param_index)
                if name is not None:
                    self._send_param(name, by_name=msg.param_index < 0)
        elif t == "PARAM_REQUEST_LIST":
            if self._for_me(msg):
                self._param_queue = list(self._params_sorted())
        elif t == "PARAM_SET":
            if self._for_me(msg):
                name = msg.param_id
                pers = self.personality
                if name in pers.params:
                    raw = msg.param_value
                    if not finite(raw):  # ignored without an answer, as ArduPlane 4.7 does
                        self.invalid_count += 1
                        return
                    value = pers.param_from_wire(name, raw, msg.param_type)
                    if pers.param_ok(name, value):
                        pers.set_param(name, value)
                    else:  # out of range: unchanged, and the answer says so
                        self.invalid_count += 1
                    self._send_param(name, by_name=True)
                    self._texts()
        else:
            if t in ("SET_ATTITUDE_TARGET", "SET_POSITION_TARGET_GLOBAL_INT") and not self._for_me(
                msg
            ):
                return
            self.personality.message(msg, now)
            self._texts()

    def _command(self, cmd: Command, now: float) -> int:
        c, p = cmd.command, cmd.params
        if c in (M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAV_CMD_GET_MESSAGE_INTERVAL):
            mid = as_int(p[0], 0, 2**24 - 1)
            if mid is None or (c == M.MAV_CMD_SET_MESSAGE_INTERVAL and not finite(p[1])):
                return DENIED  # a NaN interval must not stop (or flood) a stream
        if c == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_interval(mid, p[1], now)
        if c == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            sch = self._sched.get(mid)
            if sch is None and mid != M.MAVLINK_MSG_ID_HEARTBEAT:
                return DENIED
            us = 1_000_000 if sch is None else (int(sch.interval_s * 1e6) if sch.interval_s else -1)
            self.mav.message_interval_send(mid, max(-(2**31), min(2**31 - 1, us)))
            return ACCEPTED
        if c == M.MAV_CMD_REQUEST_MESSAGE:
            mid = as_int(p[0], 0, 2**24 - 1)
            if mid is None:
                return DENIED
            return ACCEPTED if self._send_one(mid, now) else FAILED
        if c == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._send_one(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, now)
            return ACCEPTED
        if c == M.MAV_CMD_GET_HOME_POSITION:  # the message first, then the ACK (as measured)
            self._send_one(M.MAVLINK_MSG_ID_HOME_POSITION, now)
            return ACCEPTED
        if c == M.MAV_CMD_DO_SEND_BANNER:
            self._banner()
            return ACCEPTED
        result = self.personality.command(cmd, now)
        return UNSUPPORTED if result is None else result

    def _set_interval(self, msg_id: int, interval_us: float, now: float) -> int:
        sch = self._sched.get(msg_id)
        if sch is None:
            return DENIED if msg_id != M.MAVLINK_MSG_ID_HEARTBEAT else UNSUPPORTED
        if interval_us == 0:
            sch.interval_s = sch.default_interval_s
        elif interval_us < 0:
            sch.interval_s = 0.0
        else:
            sch.interval_s = interval_us * 1e-6
        sch.next_s = now
        self._next_due = now
        return ACCEPTED

    def _data_stream(self, stream: int, rate_hz: int, start: int, now: float) -> None:
        groups = list(STREAM_GROUPS) if stream == M.MAV_DATA_STREAM_ALL else [stream]
        for g in groups:
            for mid in STREAM_GROUPS.get(g, ()):
                sch = self._sched[mid]
                sch.interval_s = 1.0 / rate_hz if (start and rate_hz > 0) else 0.0
                sch.next_s = now
        self._next_due = now

    # --- parameters ------------------------------------------------------------------------
    def _params_sorted(self) -> list[str]:
        """Parameter names in the personality's list order (cached with their indices)."""
        if self._param_list is None:
            self._param_list = list(self.personality.param_names())
            self._param_index = {n: i for i, n in enumerate(self._param_list)}
        return self._param_list

    def _param_name(self, pid: str, index: int) -> str | None:
        if index >= 0:
            names = self._params_sorted()
            return names[index] if index < len(names) else None
        return pid if pid in self.personality.params else None

    def _send_param(self, name: str, by_name: bool = False) -> None:
        names = self._params_sorted()
        p = self.personality
        self.mav.param_value_send(
            name.encode(),
            p.param_wire_value(name),
            p.param_type(name),
            len(names),
            p.param_reply_index(self._param_index.get(name, 65535), by_name),
        )

    def _ftp_nak(self, msg: mavlink.MAVLink_message) -> None:
        """Refuse every MAVFTP request (we have no files): a NAK answers at once where silence
        would make a client (MAVProxy's parameter download) wait for its timeout first."""
        req = bytes(msg.payload[:12])
        if len(req) < 12:
            return
        seq, session, opcode = struct.unpack_from("<HBB", req)
        err = _FTP_ERR_FILE_NOT_FOUND if opcode == _FTP_OPEN_FILE_RO else _FTP_ERR_UNKNOWN_COMMAND
        # header: seq + 1, session, NAK, size 1, the request's opcode, burst 0, pad, offset 0
        hdr = struct.pack("<HBBBBBBI", (seq + 1) & 0xFFFF, session, _FTP_NAK, 1, opcode, 0, 0, 0)
        payload = list(hdr + bytes([err])) + [0] * (251 - 13)
        self.mav.file_transfer_protocol_send(
            0, msg.get_srcSystem(), msg.get_srcComponent(), payload
        )

    # --- mission protocol (ArduPilot's MissionItemProtocol_Waypoints) -----------------------
    def _mission_message(self, msg: mavlink.MAVLink_message, now: float) -> None:
        t = msg.get_type()
        p = self.personality
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = getattr(msg, "mission_type", M.MAV_MISSION_TYPE_MISSION)
        if t == "MISSION_REQUEST_LIST":
            if mtype == M.MAV_MISSION_TYPE_MISSION:
                self.mav.mission_count_send(src[0], src[1], p.mission_count(), mtype)
            elif mtype in (M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_TYPE_RALLY):
                self.mav.mission_count_send(src[0], src[1], 0, mtype)  # ours are always empty
            else:
                self._mission_ack(src, M.MAV_MISSION_UNSUPPORTED, mtype)
        elif t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            # item 0 reads as home even while the store is empty (as ArduPilot answers)
            n = max(1, p.mission_count())
            if mtype != M.MAV_MISSION_TYPE_MISSION or not 0 <= msg.seq < n:
                self._mission_ack(src, M.MAV_MISSION_INVALID_SEQUENCE, mtype)
                return
            self._send_item(p.mission_item(msg.seq), src, as_int=t == "MISSION_REQUEST_INT")
        elif t == "MISSION_COUNT":
            if mtype != M.MAV_MISSION_TYPE_MISSION:
                self._mission_ack(src, M.MAV_MISSION_UNSUPPORTED, mtype)
            elif msg.count > _MISSION_MAX_ITEMS:
                self._mission_ack(src, M.MAV_MISSION_NO_SPACE, mtype)
            elif msg.count == 0:
                ok = p.mission_clear(now)
                self._mission_ack(src, M.MAV_MISSION_ACCEPTED if ok else M.MAV_MISSION_ERROR)
            else:
                self._mis_rx = _Upload(int(msg.count), src, now, now)
                # ArduPilot asks with the float MISSION_REQUEST; clients answer either way
                self.mav.mission_request_send(src[0], src[1], 0, mtype)
        elif t in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._mission_item_in(msg, src, now, is_int=t == "MISSION_ITEM_INT")
        elif t == "MISSION_CLEAR_ALL":
            if mtype in (M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_ALL):
                ok = p.mission_clear(now)
                self._mission_ack(src, M.MAV_MISSION_ACCEPTED if ok else M.MAV_MISSION_ERROR, mtype)
            else:
                self._mission_ack(src, M.MAV_MISSION_ACCEPTED, mtype)
        elif t == "MISSION_SET_CURRENT":
            # answered with MISSION_CURRENT (no MISSION_ACK), as ArduPilot does
            p.mission_set_current(int(msg.seq), now)
            self._send_one(M.MAVLINK_MSG_ID_MISSION_CURRENT, now)

    def _mission_item_in(
        self, msg: mavlink.MAVLink_message, src: tuple[int, int], now: float, is_int: bool
    ) -> None:
        p = self.personality
        bad = _item_problem(msg, is_int)
        if bad is not None:  # refused before use: the upload (or guided request) goes on
            self.invalid_count += 1
            self._mission_ack(src, bad)
            return
        if is_int or msg.command not in LOCATION_COMMANDS or msg.frame not in _GLOBAL_FRAMES:
            x, y = int(msg.x), int(msg.y)
        else:  # MISSION_ITEM carries degrees as floats
            x, y = round(msg.x * 1e7), round(msg.y * 1e7)
        item = MissionItem(
            int(msg.seq),
            int(msg.frame),
            int(msg.command),
            int(msg.current),
            int(msg.autocontinue),
            (float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4)),
            x,
            y,
            float(msg.z),
        )
        rx = self._mis_rx
        if rx is None:
            if item.current in (2, 3):  # a guided "go there" / altitude change request
                self._mission_ack(src, p.mission_guided_item(item, now))
            return
        items = rx.items
        if item.seq != len(items):
            if item.seq < len(items):  # a duplicate: ask again for the one we need
                self.mav.mission_request_send(src[0], src[1], len(items), 0)
            else:
                self._mission_ack(src, M.MAV_MISSION_INVALID_SEQUENCE)
            return
        items.append(item)
        rx.progress_t = rx.request_t = now
        if len(items) < rx.count:
            self.mav.mission_request_send(src[0], src[1], len(items), 0)
            return
        self._mis_rx = None
        p.mission_replace(items, now)
        self._mission_ack(src, M.MAV_MISSION_ACCEPTED)

    def _mission_upload_timer(self, now: float) -> None:
        """Re-request the next item after a silence; cancel a stalled upload."""
        rx = self._mis_rx
        assert rx is not None
        if now - rx.progress_t > _MISSION_TIMEOUT_S:
            self._mis_rx = None
            self._mission_ack(rx.src, M.MAV_MISSION_OPERATION_CANCELLED)
        elif now - rx.request_t > _MISSION_RETRY_S and self._peer is not None:
            self.mav.mission_request_send(rx.src[0], rx.src[1], len(rx.items), 0)
            rx.request_t = now

    def _mission_ack(self, src: tuple[int, int], result: int, mtype: int = 0) -> None:
        self.mav.mission_ack_send(src[0], src[1], result, mtype)

    def _send_item(self, it: MissionItem, src: tuple[int, int], as_int: bool) -> None:
        p1, p2, p3, p4 = it.params
        if as_int:
            self.mav.mission_item_int_send(
                src[0], src[1], it.seq, it.frame, it.command, it.current, it.autocontinue,
                p1, p2, p3, p4, it.x, it.y, it.z, 0,
            )  # fmt: skip
        else:
            positional = it.command in LOCATION_COMMANDS and it.frame in _GLOBAL_FRAMES
            x, y = (it.x * 1e-7, it.y * 1e-7) if positional else (float(it.x), float(it.y))
            self.mav.mission_item_send(
                src[0], src[1], it.seq, it.frame, it.command, it.current, it.autocontinue,
                p1, p2, p3, p4, x, y, it.z, 0,
            )  # fmt: skip

    # --- telemetry -------------------------------------------------------------------------
    def _texts(self) -> None:
        for sev, text in self.personality.pop_statustexts():
            self.mav.statustext_send(sev, text.encode())

    def _banner(self) -> None:
        s = self.signing
        p = self.personality
        self.mav.statustext_send(
            M.MAV_SEVERITY_INFO, f"skyform SITL {p.name} {self.vehicle.model}".encode()
        )
        if self.key is None:
            self.mav.statustext_send(M.MAV_SEVERITY_INFO, b"signing: off")
        else:
            txt = f"signing: rej unsigned {s.unsigned} forged {s.forged} replay {s.replayed}"
            self.mav.statustext_send(M.MAV_SEVERITY_INFO, txt[:50].encode())

    def _telemetry(self, now: float) -> None:
        if self._peer is None:
            self._next_due = now  # nobody to talk to yet: check again next time
            return
        if now + 1e-6 >= self._hb_next:
            self._hb_next = max(self._hb_next + 1.0, now)
            self._send_one(M.MAVLINK_MSG_ID_HEARTBEAT, now)
            self._texts()
        if self.key is not None and now + 1e-6 >= self._sig_next:
            self._sig_next = now + 1.0
            tb = int(now * 1000)
            self.mav.named_value_int_send(tb, b"SIG_UNSG", self.signing.unsigned)
            self.mav.named_value_int_send(tb, b"SIG_BAD", self.signing.forged)
            self.mav.named_value_int_send(tb, b"SIG_RPLY", self.signing.replayed)
        for mid, sch in self._sched.items():
            if sch.interval_s > 0 and now + 1e-6 >= sch.next_s:
                # fixed cadence in simulation time, re-anchored if we fell behind
                sch.next_s = max(sch.next_s + sch.interval_s, now)
                self._send_one(mid, now)
        if self._param_queue:
            for name in self._param_queue[:20]:
                self._send_param(name)
            del self._param_queue[:20]
        due = [self._hb_next] + [s.next_s for s in self._sched.values() if s.interval_s > 0]
        if self.key is not None:
            due.append(self._sig_next)
        self._next_due = min(due)

    def _send_one(self, mid: int, now: float) -> bool:
        mav = self.mav
        p = self.personality
        tb = int(now * 1000) & 0xFFFFFFFF
        if mid == M.MAVLINK_MSG_ID_HEARTBEAT:
            base, custom, status = p.heartbeat()
            mav.heartbeat_send(M.MAV_TYPE_FIXED_WING, p.autopilot, base, custom, status)
            return True
        if mid == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            av = p.autopilot_version()
            mav.autopilot_version_send(
                av.capabilities,
                av.flight_sw_version,
                0,
                0,
                0,
                av.flight_custom_version,
                bytes(8),
                bytes(8),
                0,
                0,
                0,
                av.uid2,
            )
            return True
        if mid == M.MAVLINK_MSG_ID_HOME_POSITION:
            lat, lon, alt = p.home
            # home is the mission origin, so its local x, y, z are 0; ArduPilot sends q as NaN
            # (no approach orientation), so do we
            mav.home_position_send(
                round(lat * 1e7),
                round(lon * 1e7),
                round(alt * 1000),
                0.0,
                0.0,
                0.0,
                [math.nan] * 4,
                0.0,
                0.0,
                0.0,
                int(now * 1e6),
            )
            return True
        if mid == M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            mav.extended_sys_state_send(M.MAV_VTOL_STATE_UNDEFINED, M.MAV_LANDED_STATE_IN_AIR)
            return True
        if mid == M.MAVLINK_MSG_ID_MISSION_CURRENT:
            if not p.supports_mission:
                return False
            ms = p.mission_status()
            mav.mission_current_send(ms.seq, ms.total, ms.state, ms.in_mission_mode)
            return True
        if mid == M.MAVLINK_MSG_ID_EKF_STATUS_REPORT:
            if not p.sends_ekf_status:
                return False
            # attitude, velocity, relative/absolute horizontal and absolute vertical position,
            # predicted positions: the real ArduPlane SITL's 831 in flight, small variances
            mav.ekf_status_report_send(831, 0.02, 0.02, 0.01, 0.01, 0.0, 0.0)
            return True
        s = self._fresh_state(now)
        if mid == M.MAVLINK_MSG_ID_GPS_RAW_INT:
            # what ArduPilot's simulated GPS reports (fix, eph/epv, 10 satellites, accuracies)
            mav.gps_raw_int_send(
                int(now * 1e6),
                p.gps_fix_type,
                round(s.lat_deg * 1e7),
                round(s.lon_deg * 1e7),
                round(s.alt_m * 1000),
                121,
                200,
                min(65535, round(s.groundspeed_mps * 100)),
                round(math.degrees(s.course_rad) * 100) % 36000,
                10,
                round(s.alt_m * 1000),
                300,
                300,
                0,
                0,
                0,
            )
            return True
        if mid == M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            vn = s.groundspeed_mps * math.cos(s.course_rad)
            ve = s.groundspeed_mps * math.sin(s.course_rad)
            mav.global_position_int_send(
                tb,
                round(s.lat_deg * 1e7),
                round(s.lon_deg * 1e7),
                round(s.alt_m * 1000),
                round((s.alt_m - p.home[2]) * 1000),
                _i16(vn * 100),
                _i16(ve * 100),
                _i16(-s.climb_rate_mps * 100),
                round(math.degrees(s.heading_rad) * 100) % 36000,
            )
        elif mid == M.MAVLINK_MSG_ID_ATTITUDE:
            pr, qr, rr = self.vehicle.body_rates()
            yaw = float(wrap_pi(s.heading_rad))
            mav.attitude_send(tb, s.roll_rad, s.pitch_rad, yaw, pr, qr, rr)
        elif mid == M.MAVLINK_MSG_ID_VFR_HUD:
            mav.vfr_hud_send(
                p.reported_airspeed(s),
                s.groundspeed_mps,
                round(math.degrees(s.heading_rad)) % 360,
                round(s.throttle_norm * 100),
                s.alt_m,
                s.climb_rate_mps,
            )
        elif mid == M.MAVLINK_MSG_ID_SYS_STATUS:
            present, enabled, health = p.sys_status_sensors()
            drop = self.signing.rejected
            mav.sys_status_send(
                present, enabled, health, 100, 12600, -1, 100, 0, min(drop, 65535), 0, 0, 0, 0
            )
        elif mid == M.MAVLINK_MSG_ID_SYSTEM_TIME:
            mav.system_time_send(int((self._t0_unix + now) * 1e6), tb)
        elif mid == M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT:
            n = p.nav()
            if n is None:  # e.g. ArduPlane in MANUAL: nothing to report (REQUEST still ACKed)
                return True
            mav.nav_controller_output_send(
                math.degrees(n.nav_roll_rad),
                math.degrees(n.nav_pitch_rad),
                _i16(_wrap_deg(math.degrees(n.nav_bearing_rad))),
                _i16(_wrap_deg(math.degrees(n.target_bearing_rad))),
                max(0, min(int(n.wp_dist_m), 65535)),
                n.alt_error_m,
                n.aspd_error_mps * p.aspd_error_scale,
                n.xtrack_error_m,
            )
        elif mid == M.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT:
            n = p.nav()
            if n is None:
                return True
            # ArduPilot's mask (position + altitude, AMSL in MAV_FRAME_GLOBAL)
            mask = 0xFDF8
            mav.position_target_global_int_send(
                tb,
                M.MAV_FRAME_GLOBAL,
                mask,
                round(n.target_lat_deg * 1e7),
                round(n.target_lon_deg * 1e7),
                n.target_alt_m,
                0,
                0,
                0,
                0,
                0,
                0,
                0,
                0,
            )
        elif mid == M.MAVLINK_MSG_ID_WIND:
            wn, we = s.wind_north_mps, s.wind_east_mps
            from_deg = (math.degrees(math.atan2(-we, -wn))) % 360.0  # where it blows from
            mav.wind_send(from_deg, math.hypot(wn, we), 0.0)
        elif mid == M.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            vn = s.groundspeed_mps * math.cos(s.course_rad)
            ve = s.groundspeed_mps * math.sin(s.course_rad)
            mav.local_position_ned_send(tb, s.north_m, s.east_m, -s.up_m, vn, ve, -s.climb_rate_mps)
        else:
            return False
        return True

    def status(self) -> dict[str, object]:
        """Counters and mode, for summaries and tests."""
        return {
            "sysid": self.sysid,
            "mode": self.personality.mode_name(),
            "rx": self.rx_count,
            "tx": self.tx_count,
            "bad": self.bad_count,
            "invalid": self.invalid_count,
            "errors": self.error_count,
            "signing": None
            if self.key is None
            else {
                "accepted": self.signing.accepted,
                "unsigned": self.signing.unsigned,
                "forged": self.signing.forged,
                "replayed": self.signing.replayed,
            },
        }


def _item_problem(msg: mavlink.MAVLink_message, is_int: bool) -> int | None:
    """MAV_MISSION_INVALID_PARAMn for the first field of a MISSION_ITEM(_INT) that is not
    usable (p1..p3, x, y, z must be finite; p4, the yaw, may be NaN: "unchanged"), else None."""
    if not finite(msg.param1):
        return M.MAV_MISSION_INVALID_PARAM1
    if not finite(msg.param2):
        return M.MAV_MISSION_INVALID_PARAM2
    if not finite(msg.param3):
        return M.MAV_MISSION_INVALID_PARAM3
    if math.isinf(msg.param4):
        return M.MAV_MISSION_INVALID_PARAM4
    located = msg.command in LOCATION_COMMANDS and msg.frame in _GLOBAL_FRAMES
    scale = 1e-7 if is_int else 1.0
    x, y = msg.x, msg.y
    if not finite(x) or (located and not -90 <= x * scale <= 90):
        return M.MAV_MISSION_INVALID_PARAM5_X
    if not finite(y) or (located and not -180 <= y * scale <= 180):
        return M.MAV_MISSION_INVALID_PARAM6_Y
    if not is_int and not located and max(abs(x), abs(y)) >= 2**31:
        return M.MAV_MISSION_INVALID_PARAM5_X  # stored as int32
    if not finite(msg.z) or abs(msg.z) > _MAX_ALT_M:
        return M.MAV_MISSION_INVALID_PARAM7
    return None


def _i16(x: float) -> int:
    return max(-32768, min(32767, round(x)))


def _wrap_deg(a: float) -> float:
    """Degrees in [-180, 180), as ArduPilot reports bearings."""
    return (a + 180.0) % 360.0 - 180.0

"""Seeded MAVLink fuzzing: hostile datagrams and the two targets they are thrown at.

Generator (:class:`Fuzzer`, one ``numpy`` generator per seed, so a batch is reproducible):

* :meth:`Fuzzer.junk`: random bytes, with MAVLink start bytes (0xFD / 0xFE) sprinkled in so the
  parser keeps starting frames that never end;
* :meth:`Fuzzer.corrupt`: a valid frame truncated, bit-flipped, with a wrong length byte, a
  wrong CRC, junk before it, or two frames glued with one cut short;
* :meth:`Fuzzer.message`: a message of one of the types a target handles, every field drawn
  from its pymavlink type (``float``: NaN, +-inf, +-1e38, -0, denormals, boundaries, normal
  values; integers: their extremes and random values; ``char``: random bytes), the ids that
  route it (target system / component, command ids, parameter names) mostly right so the
  message reaches the code under test.

Targets:

* :class:`SitlTarget`: a one-vehicle :class:`sim.fleet.Fleet` stepped in lock step in this
  process (what ``skyform sitl`` runs in a worker), fed from a UDP socket on 127.0.0.1;
  :meth:`SitlTarget.health` = the vehicle still heartbeats, ACCEPTs valid commands (and goes
  back to GUIDED, where it reads the most input), its flown state is finite and no handler
  raised.
* :class:`BridgeTarget`: the bridge's telemetry path, a real :class:`MavLink` on a running
  :class:`Hub` with a :class:`TelemetryTracker` on it (as :class:`Bridge` wires them), fed
  from a UDP socket playing the vehicle; :meth:`BridgeTarget.health` = the tracker's state has
  no unexplained NaN, it follows a valid telemetry set exactly, and a command still round-trips.

``benchmarks/bench_fuzz.py`` drives the same classes with big counts.
"""

from __future__ import annotations

import math
import os
import socket
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import numpy as np

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink

M = mavlink
SYSID = 7
GCS_SYSID = 255

#: commands the SITL endpoint or a personality reads (the fuzzer aims most commands here)
SITL_COMMANDS = (
    M.MAV_CMD_DO_SET_MODE,
    M.MAV_CMD_COMPONENT_ARM_DISARM,
    M.MAV_CMD_GUIDED_CHANGE_SPEED,
    M.MAV_CMD_GUIDED_CHANGE_ALTITUDE,
    M.MAV_CMD_GUIDED_CHANGE_HEADING,
    M.MAV_CMD_DO_REPOSITION,
    M.MAV_CMD_DO_CHANGE_SPEED,
    M.MAV_CMD_DO_CHANGE_ALTITUDE,
    M.MAV_CMD_NAV_LOITER_UNLIM,
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH,
    M.MAV_CMD_MISSION_START,
    M.MAV_CMD_DO_SET_MISSION_CURRENT,
    M.MAV_CMD_DO_LAND_START,
    M.MAV_CMD_DO_FLIGHTTERMINATION,
    M.MAV_CMD_SET_MESSAGE_INTERVAL,
    M.MAV_CMD_GET_MESSAGE_INTERVAL,
    M.MAV_CMD_REQUEST_MESSAGE,
    M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
    M.MAV_CMD_GET_HOME_POSITION,
    M.MAV_CMD_DO_SEND_BANNER,
)
#: messages the SITL endpoint handles (class names of the ardupilotmega dialect)
SITL_MESSAGES = (
    "COMMAND_LONG",
    "COMMAND_INT",
    "SET_MODE",
    "SET_ATTITUDE_TARGET",
    "SET_POSITION_TARGET_GLOBAL_INT",
    "HEARTBEAT",
    "RADIO_STATUS",
    "PARAM_SET",
    "PARAM_REQUEST_READ",
    "PARAM_REQUEST_LIST",
    "MISSION_REQUEST_LIST",
    "MISSION_COUNT",
    "MISSION_REQUEST_INT",
    "MISSION_REQUEST",
    "MISSION_ITEM_INT",
    "MISSION_ITEM",
    "MISSION_ACK",
    "MISSION_CLEAR_ALL",
    "MISSION_SET_CURRENT",
    "REQUEST_DATA_STREAM",
    "TIMESYNC",
    "FILE_TRANSFER_PROTOCOL",
)
#: messages the bridge reads from a vehicle (plus a few it only records)
BRIDGE_MESSAGES = (
    "HEARTBEAT",
    "GLOBAL_POSITION_INT",
    "ATTITUDE",
    "VFR_HUD",
    "AOA_SSA",
    "SYS_STATUS",
    "WIND",
    "COMMAND_ACK",
    "PARAM_VALUE",
    "STATUSTEXT",
    "HOME_POSITION",
    "NAV_CONTROLLER_OUTPUT",
)
#: ArduPlane parameters with an effect in the SITL, plus names that do not exist
PARAM_NAMES = (
    "AIRSPEED_MIN",
    "AIRSPEED_MAX",
    "AIRSPEED_CRUISE",
    "ROLL_LIMIT_DEG",
    "PTCH_LIM_MAX_DEG",
    "PTCH_LIM_MIN_DEG",
    "WP_LOITER_RAD",
    "WP_RADIUS",
    "RTL_ALTITUDE",
    "RTL_RADIUS",
    "TKOFF_ALT",
    "LEVEL_ROLL_LIMIT",
    "AUTOLAND_WP_ALT",
    "MIN_GROUNDSPEED",
    "TRIM_THROTTLE",
    "STICK_MIXING",
    "MIS_RESTART",
    "SCHED_LOOP_RATE",
    "MAV_GCS_SYSID",
    "FS_GCS_ENABL",
    "FS_LONG_ACTN",
    "FS_LONG_TIMEOUT",
    "FS_SHORT_ACTN",
    "FS_SHORT_TIMEOUT",
    "SIM_SPEEDUP",
    "NO_SUCH_PARAM",
)
_FLOAT_SPECIALS = (
    math.nan,
    math.inf,
    -math.inf,
    0.0,
    -0.0,
    1.0,
    -1.0,
    0.5,
    3.4e38,
    -3.4e38,
    1e-45,
    21196.0 + 1.0,  # next to the force-disarm magic, never on it
    65535.0,
    2.0**24,
    -2.0,
    360.0,
)
_INT_RANGES = {
    "uint8_t": (0, 255),
    "int8_t": (-128, 127),
    "uint16_t": (0, 65535),
    "int16_t": (-32768, 32767),
    "uint32_t": (0, 2**32 - 1),
    "int32_t": (-(2**31), 2**31 - 1),
    "uint64_t": (0, 2**64 - 1),
    "int64_t": (-(2**63), 2**63 - 1),
}


def reset_parser(mav: Any) -> None:
    """Start a (client-side) pymavlink parser afresh: each datagram is parsed on its own."""
    mav.buf = bytearray()
    mav.buf_index = 0
    mav.expected_length = mavlink.HEADER_LEN_V1 + 2
    mav.have_prefix_error = False


def message_class(name: str) -> type:
    """The pymavlink class of message ``name`` (e.g. ``"COMMAND_LONG"``)."""
    return getattr(mavlink, f"MAVLink_{name.lower()}_message")


class Fuzzer:
    """Seeded hostile input (see the module docstring).

    Args:
        seed: generator seed; the same seed gives the same sequence.
        sysid: the target system most messages name (the vehicle's, or the vehicle's own id
            as the source when fuzzing the bridge).
        src_system: the source system of the frames built.
    """

    def __init__(self, seed: int, sysid: int = SYSID, src_system: int = GCS_SYSID) -> None:
        self.rng = np.random.default_rng(seed)
        self.sysid = sysid
        self.mav = mavlink.MAVLink(None, srcSystem=src_system, srcComponent=190)
        self.counts: Counter[str] = Counter()

    # --- values ----------------------------------------------------------------------------
    def float_value(self) -> float:
        """A float32 value: a special (NaN, inf, extremes) 40 % of the time, else ordinary."""
        r = self.rng
        u = r.random()
        if u < 0.4:
            return float(_FLOAT_SPECIALS[r.integers(len(_FLOAT_SPECIALS))])
        if u < 0.7:
            return float(r.integers(-5, 300))
        return float(np.float32(r.normal(0.0, 10.0 ** r.integers(0, 7))))

    def int_value(self, ftype: str) -> int:
        """An integer of the MAVLink type ``ftype``: an extreme 30 % of the time."""
        lo, hi = _INT_RANGES[ftype]
        r = self.rng
        u = r.random()
        if u < 0.3:
            return (lo, hi, 0, 1)[r.integers(4)]
        if u < 0.6:
            return int(min(hi, max(lo, r.integers(-5, 300))))
        return int(lo + (hi - lo) * r.random())

    def _field(self, ftype: str, length: int) -> Any:
        if ftype == "char":
            n = int(self.rng.integers(0, length + 1))
            return bytes(self.rng.integers(0, 256, n, dtype=np.uint8))
        one = self.float_value if ftype in ("float", "double") else lambda: self.int_value(ftype)
        if length:
            return [one() for _ in range(length)]
        return one()

    # --- messages --------------------------------------------------------------------------
    def message(self, name: str) -> Any:
        """A message ``name`` with random field values (routing ids mostly right)."""
        cls = message_class(name)
        lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
        values = {
            f: self._field(t, lengths.get(f, 0))
            for f, t in zip(cls.fieldnames, cls.fieldtypes, strict=True)
        }
        r = self.rng
        if "target_system" in values and r.random() < 0.9:
            values["target_system"] = self.sysid
        if "target_component" in values and r.random() < 0.9:
            values["target_component"] = (1, 0)[r.integers(2)]
        if name in ("COMMAND_LONG", "COMMAND_INT") and r.random() < 0.9:
            values["command"] = int(SITL_COMMANDS[r.integers(len(SITL_COMMANDS))])
        if name in ("COMMAND_INT", "MISSION_ITEM_INT", "MISSION_ITEM") and r.random() < 0.7:
            values["frame"] = int((0, 3, 5, 6, 10, 11, 1)[r.integers(7)])
        if name == "COMMAND_LONG" and values["command"] == M.MAV_CMD_COMPONENT_ARM_DISARM:
            if values["param2"] == 21196.0:  # a valid forced disarm is no attack: keep flying
                values["param2"] = 0.0
        if name in ("PARAM_SET", "PARAM_REQUEST_READ") and r.random() < 0.8:
            values["param_id"] = PARAM_NAMES[r.integers(len(PARAM_NAMES))].encode()
        if name == "MISSION_COUNT" and r.random() < 0.8:
            values["count"] = int(r.integers(0, 8))
        if name in ("MISSION_ITEM_INT", "MISSION_ITEM") and r.random() < 0.8:
            values["seq"] = int(r.integers(0, 8))
            values["command"] = int((16, 17, 18, 19, 20, 22, 177, 178)[r.integers(8)])
        if name == "VFR_HUD" and r.random() < 0.5:
            values["throttle"] = int(r.integers(0, 101))
        msg = cls(**values)
        self.counts[name] += 1
        return msg

    def frame(self, msg: Any, src_system: int | None = None) -> bytes:
        """``msg`` packed as a MAVLink 2 frame (valid CRC)."""
        mav = self.mav
        if src_system is not None:
            mav.srcSystem = src_system
        return bytes(msg.pack(mav, force_mavlink1=False))

    # --- bytes -----------------------------------------------------------------------------
    def junk(self, n: int) -> bytes:
        """``n`` random bytes, about 1 in 30 a MAVLink start byte."""
        r = self.rng
        b = r.integers(0, 256, n, dtype=np.uint8)
        starts = r.random(n) < 1 / 30
        b[starts] = np.where(r.random(int(starts.sum())) < 0.5, 0xFD, 0xFE)
        return bytes(b)

    def corrupt(self, frame: bytes) -> bytes:
        """One way of breaking a valid frame (see the module docstring)."""
        r = self.rng
        b = bytearray(frame)
        kind = int(r.integers(7))
        self.counts[f"corrupt:{kind}"] += 1
        if kind == 0:  # truncated
            return bytes(b[: int(r.integers(1, max(2, len(b))))])
        if kind == 1:  # bit flips
            for _ in range(int(r.integers(1, 4))):
                i = int(r.integers(len(b)))
                b[i] ^= 1 << int(r.integers(8))
            return bytes(b)
        if kind == 2 and len(b) > 1:  # wrong length byte
            b[1] = int(r.integers(256))
            return bytes(b)
        if kind == 3:  # wrong CRC
            b[-1] ^= 0xFF
            return bytes(b)
        if kind == 4:  # junk before it
            return self.junk(int(r.integers(1, 40))) + bytes(b)
        if kind == 5:  # a cut-short frame then this one (same datagram)
            return bytes(b[: len(b) // 2]) + bytes(b)
        return bytes([0xFD, 0xFF, 0x00]) + self.junk(int(r.integers(0, 30)))  # an endless start

    def datagram(self, names: tuple[str, ...]) -> bytes:
        """One hostile datagram: junk, a corrupted frame, or 1-3 field-fuzzed messages."""
        r = self.rng
        u = r.random()
        if u < 0.15:
            self.counts["junk"] += 1
            return self.junk(int(r.integers(1, 300)))
        msg = self.message(names[r.integers(len(names))])
        if u < 0.45:
            return self.corrupt(self.frame(msg))
        out = self.frame(msg)
        for _ in range(int(r.integers(0, 3))):
            out += self.frame(self.message(names[r.integers(len(names))]))
        return out


# ------------------------------------------------------------------------------ the SITL target
@dataclass
class Health:
    """One health check of a target.

    Attributes:
        ok: everything held.
        problems: what did not.
        acks: COMMAND_ACK results seen since the last check (MAV_RESULT -> count).
    """

    ok: bool
    problems: list[str] = field(default_factory=list)
    acks: Counter[int] = field(default_factory=Counter)


class SitlTarget:
    """A one-vehicle SITL fleet in lock step, fed from a socket on 127.0.0.1 (see module doc).

    Args:
        personality: ``ardupilot`` or ``px4``.
        initial_mode: mode to start in when the personality flies it (GUIDED reaches the most
            code; a personality without it starts where it boots).
    """

    def __init__(self, personality: str = "ardupilot", initial_mode: str | None = "GUIDED") -> None:
        from sim.fleet import Fleet
        from sim.personality import PERSONALITIES
        from tests._sitl import one_vehicle_spec

        flies = initial_mode in PERSONALITIES[personality].mode_names()
        self.fleet = Fleet(
            one_vehicle_spec(),
            personality=personality,
            initial_mode=initial_mode if flies else None,
        )
        self.sv = self.fleet.vehicles[0]
        self.addr = self.fleet.addresses()["a"]
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.mav = mavlink.MAVLink(None, srcSystem=GCS_SYSID, srcComponent=190)
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.acks: Counter[int] = Counter()
        self.bytes_sent = 0
        self.datagrams_sent = 0
        self.send(self.mav.heartbeat_encode(6, 8, 0, 0, 0).pack(self.mav))
        self.step(0.1)

    def send(self, data: bytes) -> None:
        """One datagram to the vehicle."""
        self.sock.sendto(data, self.addr)
        self.bytes_sent += len(data)
        self.datagrams_sent += 1

    def step(self, sim_s: float) -> None:
        """Advance the simulation ``sim_s`` seconds (the endpoint reads what was sent)."""
        self.fleet.step_until(self.fleet.time_s + sim_s)

    def receive(self) -> list[Any]:
        """Everything the vehicle sent since the last call (COMMAND_ACKs are tallied)."""
        out = []
        while True:
            try:
                data = self.sock.recv(65536)
            except BlockingIOError:
                return out
            reset_parser(self.parser)
            for m in self.parser.parse_buffer(data) or []:
                if m.get_type() == "BAD_DATA":
                    continue
                if m.get_type() == "COMMAND_ACK":
                    self.acks[int(m.result)] += 1
                out.append(m)

    def command(self, command: int, *params: float) -> int | None:
        """A COMMAND_LONG from our GCS; the result of its ACK (None: no ACK)."""
        p = (list(params) + [0.0] * 7)[:7]
        self.receive()
        self.send(self.mav.command_long_encode(SYSID, 1, command, 0, *p).pack(self.mav))
        self.step(0.1)
        for m in self.receive():
            if m.get_type() == "COMMAND_ACK" and m.command == command:
                return int(m.result)
        return None

    def command_int(
        self,
        command: int,
        *params: float,
        x: int = 0,
        y: int = 0,
        z: float = 0.0,
        frame: int = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    ) -> int | None:
        """A COMMAND_INT from our GCS; the result of its ACK (None: no ACK)."""
        p = (list(params) + [0.0] * 4)[:4]
        self.receive()
        msg = self.mav.command_int_encode(SYSID, 1, frame, command, 0, 0, *p, x, y, z)
        self.send(msg.pack(self.mav))
        self.step(0.1)
        for m in self.receive():
            if m.get_type() == "COMMAND_ACK" and m.command == command:
                return int(m.result)
        return None

    def health(self) -> Health:
        """Heartbeat within 1.2 s, GET_HOME_POSITION and DO_SET_MODE ACCEPTED, finite state, no
        handler error."""
        probs: list[str] = []
        self.send(self.mav.heartbeat_encode(6, 8, 0, 0, 0).pack(self.mav))
        self.step(1.2)
        msgs = self.receive()
        if not any(m.get_type() == "HEARTBEAT" and m.get_srcSystem() == SYSID for m in msgs):
            probs.append("no HEARTBEAT for 1.2 s")
        res = self.command(M.MAV_CMD_GET_HOME_POSITION)
        if res != M.MAV_RESULT_ACCEPTED:
            probs.append(f"GET_HOME_POSITION answered {res}")
        # back to the mode that reads the most input (GUIDED; PX4: AUTO.LOITER): also a valid
        # command that must be ACCEPTED
        pers = self.sv.personality
        mode = pers.mode_params(pers.input_mode)
        res = self.command(M.MAV_CMD_DO_SET_MODE, *mode)
        if res != M.MAV_RESULT_ACCEPTED:
            probs.append(f"DO_SET_MODE {mode} answered {res}")
        st = self.sv.vehicle.state()
        bad = [k for k, v in vars(st).items() if isinstance(v, float) and not math.isfinite(v)]
        if bad:
            probs.append(f"flown state not finite: {bad}")
        ep = self.sv.endpoint
        if ep.error_count:
            probs.append(f"{ep.error_count} handler errors, last: {ep.last_error}")
        h = Health(not probs, probs, self.acks)
        self.acks = Counter()
        return h

    def close(self) -> None:
        """Close the fleet and our socket."""
        self.fleet.close()
        self.sock.close()


# ---------------------------------------------------------------------------- the bridge target
#: a valid telemetry set (sent after every batch): the tracker must then report exactly this
GOOD = {
    "lat": 470_010_000,
    "lon": 80_020_000,
    "alt_mm": 800_000,
    "vx": 3000,
    "vy": 400,
    "vz": -100,
    "roll": 0.1,
    "pitch": 0.05,
    "yaw": 1.0,
    "airspeed": 31.0,
    "throttle": 55,
    "aoa": 4.0,
}


class BridgeTarget:
    """The bridge's telemetry path fed by a socket playing the vehicle (see module doc).

    Args:
        kind: ``udpout`` (the bridge sends to our socket) or ``udpin`` (the bridge binds).
    """

    def __init__(self, kind: str = "udpout") -> None:
        from autopilot_bridge.link import Hub, MavLink
        from autopilot_bridge.telemetry import TelemetryTracker
        from planner.core.frames import LocalFrame

        self.vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.vehicle.bind(("127.0.0.1", 0))
        self.vehicle.settimeout(0.5)
        if kind == "udpout":
            url = f"udpout:127.0.0.1:{self.vehicle.getsockname()[1]}"
        else:
            probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            probe.bind(("127.0.0.1", 0))
            port = probe.getsockname()[1]
            probe.close()
            url = f"udpin:127.0.0.1:{port}"
        self.hub = Hub().start()
        self.link = MavLink(url, SYSID, name="fuzzed")
        self.frame = LocalFrame(47.0, 8.0, 500.0)
        self.tracker = TelemetryTracker(SYSID, self.frame, airspeed_is_eas=False)
        self.link.add_handler(self.tracker.update)
        self.hub.add(self.link)
        if kind == "udpout":
            self.bridge_addr: tuple[str, int] | None = None  # learnt from its heartbeat
            t_end = time.monotonic() + 5
            while self.bridge_addr is None and time.monotonic() < t_end:
                try:
                    _, self.bridge_addr = self.vehicle.recvfrom(65536)
                except TimeoutError:
                    pass
            assert self.bridge_addr is not None, "no heartbeat from the bridge"
        else:
            self.bridge_addr = ("127.0.0.1", port)
        self.mav = mavlink.MAVLink(None, srcSystem=SYSID, srcComponent=1)
        self.bytes_sent = 0
        self.datagrams_sent = 0

    def send(self, data: bytes) -> None:
        """One datagram to the bridge, from the vehicle's socket."""
        self.vehicle.sendto(data, self.bridge_addr)  # type: ignore[arg-type]
        self.bytes_sent += len(data)
        self.datagrams_sent += 1

    def settle(self, timeout_s: float = 2.0) -> None:
        """Wait until the hub has read everything sent (its socket queue drains)."""
        t_end = time.monotonic() + timeout_s
        seen = -1
        while time.monotonic() < t_end:
            st = self.link.stats
            n = st.received + st.bad + st.invalid
            if n == seen:
                return
            seen = n
            time.sleep(0.05)

    def send_good(self) -> None:
        """The valid telemetry set :data:`GOOD` (heartbeat, position, attitude, HUD, AOA)."""
        g, mav = GOOD, self.mav
        frames = [
            mav.heartbeat_encode(1, 3, 217, 15, 4),
            mav.global_position_int_encode(
                1000, g["lat"], g["lon"], g["alt_mm"], 300_000, g["vx"], g["vy"], g["vz"], 500
            ),
            mav.attitude_encode(1000, g["roll"], g["pitch"], g["yaw"], 0.0, 0.0, 0.02),
            mav.vfr_hud_encode(g["airspeed"], 30.0, 57, g["throttle"], 800.0, 1.0),
            mav.aoa_ssa_encode(1000, g["aoa"], 0.0),
        ]
        self.send(b"".join(bytes(f.pack(mav)) for f in frames))

    def nan_fields(self) -> list[str]:
        """State fields that are NaN without a documented reason (none of their message yet;
        course at a standstill), or not finite at all."""
        st = self.tracker.state()
        if st is None:
            return []
        tr = self.tracker
        allowed = set()
        if tr.hud is None:
            allowed |= {"airspeed_mps", "throttle"}
        if tr.att is None:
            allowed |= {"roll_rad", "pitch_rad", "turn_rate_rps"}
            if st.groundspeed_mps <= 0.1 and tr.gpi.hdg == 65535:
                allowed.add("heading_rad")
        if tr.aoa is None:
            allowed.add("alpha_rad")
        if st.groundspeed_mps <= 0.1:
            allowed.add("course_rad")
        out = []
        for k, v in vars(st).items():
            vals = v if isinstance(v, tuple) else (v,)
            for x in vals:
                if isinstance(x, float) and not math.isfinite(x) and k not in allowed:
                    out.append(k)
        return out

    def health(self) -> Health:
        """No unexplained NaN; after :meth:`send_good` the state is exactly it; a command sent
        by the bridge reaches the vehicle and its ACK resolves the future; hub alive."""
        probs: list[str] = []
        self.settle()
        bad = self.nan_fields()
        if bad:
            probs.append(f"NaN in bridge state: {bad}")
        self.send_good()
        self.settle()
        st = self.tracker.state()
        g = GOOD
        if st is None:
            probs.append("no state after a valid telemetry set")
        else:
            want = {
                "lat_deg": g["lat"] * 1e-7,
                "lon_deg": g["lon"] * 1e-7,
                "alt_m": g["alt_mm"] * 1e-3,
                "roll_rad": g["roll"],
                "airspeed_mps": g["airspeed"],
                "throttle": g["throttle"] * 0.01,
                "alpha_rad": math.radians(g["aoa"]),
            }
            for k, v in want.items():
                got = getattr(st, k)
                if not abs(got - v) <= 1e-5 * max(1.0, abs(v)):
                    probs.append(f"state.{k} = {got}, sent {v}")
            if st.mode != "GUIDED" or not st.armed:
                probs.append(f"state mode {st.mode} armed {st.armed}")
            bad = self.nan_fields()
            if bad:
                probs.append(f"NaN after a valid set: {bad}")
        fut = self.link.command_long(M.MAV_CMD_GET_HOME_POSITION, timeout_s=0.5, retries=4)
        got_cmd = False
        t_end = time.monotonic() + 3
        while time.monotonic() < t_end and not got_cmd:
            try:
                data = self.vehicle.recv(65536)
            except TimeoutError:
                continue
            p = mavlink.MAVLink(None)
            for m in p.parse_buffer(data) or []:
                if m.get_type() == "COMMAND_LONG" and m.command == M.MAV_CMD_GET_HOME_POSITION:
                    got_cmd = True
        if not got_cmd:
            probs.append("the bridge's command never reached the vehicle")
        else:
            ack = self.mav.command_ack_encode(M.MAV_CMD_GET_HOME_POSITION, 0, 0, 0, 255, 190)
            self.send(bytes(ack.pack(self.mav)))
            try:
                if fut.result(timeout=3) != 0:
                    probs.append("command answered other than ACCEPTED")
            except Exception as e:
                probs.append(f"command failed: {e}")
        if self.hub.error is not None:
            probs.append(f"hub died: {self.hub.error!r}")
        return Health(not probs, probs)

    def close(self) -> None:
        """Stop the hub, close the link and the vehicle socket."""
        self.hub.close()
        self.link.close()
        self.vehicle.close()

"""The real ArduPlane SITL as a reference vehicle: find it, start it, get it airborne.

skyform never depends on ArduPilot at run time; this module drives the real ``arduplane`` SITL
binary (ArduPilot's own autopilot with its built-in ``plane`` physics) the way a user of
``sim_vehicle.py`` would, so tests and benchmarks can fly the bridge against the real thing and
compare it with our own SITL (:mod:`sim.personality`).

* :func:`find_arduplane`: ``$SKYFORM_ARDUPLANE``, else ``shared/ardupilot/arduplane`` next to
  the repository (or any parent folder of it); None when absent (callers skip with the reason
  :data:`MISSING_REASON`).
* :class:`ArduPlaneSitl`: one process in its own temporary folder (it writes ``eeprom.bin``,
  ``logs/`` and ``terrain/`` into its working directory), loopback only, with a free instance
  number ``-I N`` (ArduPilot binds TCP 5760..5763 + 10 N and panics when one is taken; this
  retries with another N; N < 256, because ArduPilot keeps it in 8 bits: ``-I 376`` binds
  instance 120's ports).  SERIAL0 goes where the caller says (``udpclient`` to a bridge or
  relay, or a TCP server); SERIAL1 is the harness's own MAVLink channel
  (:attr:`ArduPlaneSitl.control`), used to get airborne and to record what the autopilot
  reports whatever happens to SERIAL0 (a cut link, for instance).
* :func:`takeoff_to_guided`: wait for the EKF to use GPS, TAKEOFF mode, arm, climb, GUIDED;
  several vehicles at once so their take-offs start within milliseconds of each other.

Everything here speaks plain pymavlink; nothing is mocked.
"""

from __future__ import annotations

import contextlib
import math
import os
import random
import shutil
import socket
import struct
import subprocess
import tempfile
import threading
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil

MAV = mavutil.mavlink
ENV_VAR = "SKYFORM_ARDUPLANE"
MISSING_REASON = (
    "real ArduPlane SITL not found: set SKYFORM_ARDUPLANE or put it at ../shared/ardupilot/"
    "arduplane"
)
#: ArduPlane custom modes used here
MODE = {"MANUAL": 0, "CIRCLE": 1, "FBWA": 5, "FBWB": 6, "AUTO": 10, "RTL": 11, "LOITER": 12}
MODE |= {"TAKEOFF": 13, "GUIDED": 15, "INITIALISING": 16}
FORCE_ARM_MAGIC = 21196.0


def find_arduplane() -> Path | None:
    """The ``arduplane`` binary: ``$SKYFORM_ARDUPLANE`` or ``shared/ardupilot/arduplane`` in a
    parent folder of this repository; None when neither exists and is executable."""
    env = os.environ.get(ENV_VAR)
    if env:
        p = Path(env)
        return p if p.is_file() and os.access(p, os.X_OK) else None
    here = Path(__file__).resolve().parent
    for d in here.parents:
        p = d / "shared" / "ardupilot" / "arduplane"
        if p.is_file() and os.access(p, os.X_OK):
            return p
    return None


def default_params_file(binary: Path) -> Path | None:
    """ArduPilot's ``plane.parm`` next to the binary (its defaults for the ``plane`` model)."""
    p = binary.parent / "plane.parm"
    return p if p.is_file() else None


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that is free right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _tcp_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind(("0.0.0.0", port))
        except OSError:
            return False
    return True


def _instance_free(n: int) -> bool:
    # every port ArduPilot SITL binds for instance n (TCP SERIAL0..3, the JSON/sim UDP port)
    return all(_tcp_free(p + 10 * n) for p in (5760, 5761, 5762, 5763))


@dataclass(frozen=True)
class Home:
    """Where a SITL vehicle starts (on the ground).

    Attributes:
        lat_deg, lon_deg: position, deg.
        alt_m: ground altitude AMSL, m.
        yaw_deg: heading, deg clockwise from north (the take-off direction).
    """

    lat_deg: float
    lon_deg: float
    alt_m: float
    yaw_deg: float = 0.0

    def arg(self) -> str:
        """The ``--home`` argument."""
        return f"{self.lat_deg:.8f},{self.lon_deg:.8f},{self.alt_m:.2f},{self.yaw_deg:.1f}"


class ArduPlaneSitl:
    """One real ArduPlane SITL process (see the module docstring).

    Args:
        sysid: MAV_SYSID.
        home: start point.
        serial0: SERIAL0 device as ArduPilot spells it, e.g. ``udpclient:127.0.0.1:14550`` or
            ``tcp:0`` (a TCP server on 5760 + 10 N; :attr:`tcp_port` then says which).
            None: ``udpclient`` to a fresh free port, :attr:`serial0_port`.
        speedup: initial ``--speedup`` (change it later with :meth:`set_speedup`).
        params: extra parameters (name -> value), written to a parameter file loaded after
            ArduPilot's ``plane.parm``.
        binary: the binary (default :func:`find_arduplane`).
        keep_dir: keep the working folder after :meth:`stop` (its ``logs/`` hold the
            autopilot's own DataFlash log).
    """

    def __init__(
        self,
        sysid: int,
        home: Home,
        serial0: str | None = None,
        speedup: float = 1.0,
        params: dict[str, float] | None = None,
        binary: Path | None = None,
        keep_dir: bool = False,
    ) -> None:
        b = binary or find_arduplane()
        if b is None:
            raise FileNotFoundError(MISSING_REASON)
        self.binary = b
        self.sysid = sysid
        self.home = home
        self.speedup = speedup
        self.params = dict(params or {})
        self.keep_dir = keep_dir
        self.serial0_port: int | None = None
        if serial0 is None:
            self.serial0_port = free_udp_port()
            serial0 = f"udpclient:127.0.0.1:{self.serial0_port}"
        self.serial0 = serial0
        self.instance = -1
        self.proc: subprocess.Popen[bytes] | None = None
        self.workdir: Path | None = None
        self.control: Any = None
        self._control_port = 0
        #: latest control-channel message of each type while recording
        self.latest: dict[str, Any] = {}
        self._rec: tuple[threading.Thread, threading.Event, Any] | None = None

    # --- process ---------------------------------------------------------------------------
    @property
    def tcp_port(self) -> int:
        """SERIAL0's TCP port when SERIAL0 is a TCP server (5760 + 10 N)."""
        return 5760 + 10 * self.instance

    def start(self, timeout_s: float = 30.0) -> ArduPlaneSitl:
        """Start the process and open the control channel (waits for its first HEARTBEAT)."""
        self.workdir = Path(tempfile.mkdtemp(prefix=f"arduplane{self.sysid}-"))
        defaults = [str(p) for p in [default_params_file(self.binary)] if p is not None]
        if self.params:
            extra = self.workdir / "skyform.parm"
            extra.write_text("".join(f"{k} {v:g}\n" for k, v in self.params.items()))
            defaults.append(str(extra))
        last = ""
        for _attempt in range(8):
            # ArduPilot keeps the instance in 8 bits: -I 376 binds instance 120's ports
            n = random.randint(20, 255)
            if not _instance_free(n):
                continue
            self.instance = n
            self._control_port = free_udp_port()
            self.control = mavutil.mavlink_connection(
                f"udpin:127.0.0.1:{self._control_port}",
                source_system=254,
                source_component=190,
            )
            cmd = [
                str(self.binary),
                "--model",
                "plane",
                "-I",
                str(n),
                "--sysid",
                str(self.sysid),
                "--speedup",
                f"{self.speedup:g}",
                "--home",
                self.home.arg(),
                "--serial0",
                self.serial0,
                "--serial1",
                f"udpclient:127.0.0.1:{self._control_port}",
            ]
            if defaults:
                cmd += ["--defaults", ",".join(defaults)]
            log = open(self.workdir / "arduplane.out", "wb")
            self.proc = subprocess.Popen(
                cmd,
                cwd=self.workdir,
                stdout=log,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
            )
            log.close()
            hb = self.control.wait_heartbeat(timeout=timeout_s)
            if hb is not None and self.proc.poll() is None:
                self.control.target_system = self.sysid
                self.control.target_component = 1
                return self
            last = (self.workdir / "arduplane.out").read_text(errors="replace")[-400:]
            self._kill()
        raise RuntimeError(f"arduplane did not start: {last.strip()}")

    def _kill(self) -> None:
        self.stop_recording()
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        if self.control is not None:
            with contextlib.suppress(Exception):
                self.control.close()
            self.control = None

    def stop(self) -> None:
        """Stop the process; remove its folder unless ``keep_dir``."""
        self._kill()
        if self.workdir is not None and not self.keep_dir:
            shutil.rmtree(self.workdir, ignore_errors=True)

    def __enter__(self) -> ArduPlaneSitl:
        return self.start() if self.proc is None else self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def alive(self) -> bool:
        """True while the process runs."""
        return self.proc is not None and self.proc.poll() is None

    # --- control channel -------------------------------------------------------------------
    def drain(self) -> list[Any]:
        """Every message waiting on the control channel."""
        out = []
        while True:
            m = self.control.recv_match(blocking=False)
            if m is None:
                return out
            out.append(m)

    def command(self, cmd: int, *params: float, timeout_s: float = 5.0) -> int | None:
        """COMMAND_LONG on the control channel; the ACK's result (None: no ACK)."""
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        if not all(math.isfinite(x) for x in p):
            raise ValueError("a non-finite command parameter would abort ArduPilot SITL")
        self.control.mav.command_long_send(self.sysid, 1, cmd, 0, *p)
        return self._ack(cmd, timeout_s)

    def _ack(self, cmd: int, timeout_s: float) -> int | None:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            m = self.control.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.2)
            if m is not None and m.command == cmd:
                return int(m.result)
        return None

    def request(self, name: str, hz: float) -> int | None:
        """SET_MESSAGE_INTERVAL for message ``name`` on the control channel."""
        mid = getattr(MAV, f"MAVLINK_MSG_ID_{name}")
        return self.command(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 1e6 / hz if hz > 0 else -1)

    def set_param(self, name: str, value: float, timeout_s: float = 5.0) -> float | None:
        """PARAM_SET; the value the autopilot reports back (None: no answer)."""
        self.control.mav.param_set_send(
            self.sysid, 1, name.encode(), float(value), MAV.MAV_PARAM_TYPE_REAL32
        )
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            m = self.control.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.2)
            if m is not None and m.param_id == name:
                return float(m.param_value)
        return None

    def set_speedup(self, speedup: float) -> None:
        """Change the simulation speed-up at run time (SIM_SPEEDUP)."""
        self.set_param("SIM_SPEEDUP", speedup)
        self.speedup = speedup

    def set_mode(self, mode: str | int, timeout_s: float = 5.0) -> int | None:
        """DO_SET_MODE to an ArduPlane mode name or number; the ACK's result."""
        num = MODE[mode] if isinstance(mode, str) else int(mode)
        return self.command(
            MAV.MAV_CMD_DO_SET_MODE, MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, num, timeout_s=timeout_s
        )

    def wait(self, cond: Any, timeout_s: float, types: Sequence[str] | None = None) -> Any:
        """The first message (of ``types``) for which ``cond(msg)`` holds; None on timeout."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            m = self.control.recv_match(type=types, blocking=True, timeout=0.2)
            if m is not None and m.get_srcSystem() == self.sysid and cond(m):
                return m
        return None

    def start_recording(self, path: str | os.PathLike[str]) -> None:
        """Log everything the control channel receives to a tlog at ``path`` (8-byte
        big-endian microseconds + the frame, as every tlog) from a reader thread, keeping
        :attr:`latest`; the other control-channel calls must not run until
        :meth:`stop_recording`."""
        fh = open(path, "wb")
        stop = threading.Event()

        def loop() -> None:
            while not stop.is_set():
                try:
                    m = self.control.recv_match(blocking=True, timeout=0.1)
                except (OSError, ValueError):  # the process or socket went away
                    return
                if m is None or m.get_type() == "BAD_DATA":
                    continue
                usec = int(getattr(m, "_timestamp", time.time()) * 1e6)
                fh.write(struct.pack(">Q", usec) + bytes(m.get_msgbuf()))
                if m.get_srcSystem() == self.sysid:
                    self.latest[m.get_type()] = m

        th = threading.Thread(target=loop, name=f"arduplane{self.sysid}-rec", daemon=True)
        th.start()
        self._rec = (th, stop, fh)

    def stop_recording(self) -> None:
        """Stop the reader thread and close the tlog."""
        if self._rec is None:
            return
        th, stop, fh = self._rec
        stop.set()
        th.join(2.0)
        self._rec = None
        fh.close()

    def position(self, timeout_s: float = 3.0) -> Any:
        """The next GLOBAL_POSITION_INT (None on timeout)."""
        return self.wait(lambda m: True, timeout_s, ["GLOBAL_POSITION_INT"])


def start_fleet(
    homes: Sequence[Home],
    *,
    sysids: Iterable[int] | None = None,
    serial0: Sequence[str | None] | None = None,
    speedup: float = 10.0,
    params: dict[str, float] | None = None,
    keep_dir: bool = False,
) -> list[ArduPlaneSitl]:
    """Start one :class:`ArduPlaneSitl` per home (sysids 1..N by default)."""
    ids = list(sysids) if sysids is not None else list(range(1, len(homes) + 1))
    s0 = list(serial0) if serial0 is not None else [None] * len(homes)
    out: list[ArduPlaneSitl] = []
    try:
        for h, sid, dev in zip(homes, ids, s0, strict=True):
            out.append(
                ArduPlaneSitl(sid, h, dev, speedup=speedup, params=params, keep_dir=keep_dir)
            )
            out[-1].start()
    except BaseException:
        for v in out:
            v.stop()
        raise
    return out


def takeoff_to_guided(
    fleet: Sequence[ArduPlaneSitl],
    *,
    climb_m: float = 40.0,
    flight_speedup: float = 1.0,
    course_deg: float | None = None,
    alt_rel_m: float | None = None,
    timeout_s: float = 120.0,
) -> None:
    """Get every vehicle airborne and into GUIDED, their take-offs started together.

    Waits (at the boot speed-up) until each EKF uses GPS, sets ``flight_speedup``, puts all in
    TAKEOFF and arms them back to back (the same take-off, started within milliseconds), waits
    until each has climbed ``climb_m`` above home, then switches each to GUIDED.  With
    ``course_deg`` each then holds that course over ground (GUIDED_CHANGE_HEADING, 3 m/s^2 of
    lateral acceleration) and, with ``alt_rel_m``, climbs to that height above home
    (GUIDED_CHANGE_ALTITUDE, p3 = 0).  The vehicles' telemetry on the control channel is
    requested at 10 Hz.

    Raises:
        RuntimeError: a vehicle refused a step or did not get there in time.
    """
    end = time.monotonic() + timeout_s
    for v in fleet:
        for name in ("GLOBAL_POSITION_INT", "ATTITUDE", "VFR_HUD", "GPS_RAW_INT", "SYS_STATUS"):
            v.request(name, 10.0)
    for v in fleet:  # EKF using GPS: GPS_RAW_INT fix >= 3 and a position that is not home-zero
        ok = v.wait(
            lambda m: m.get_type() == "STATUSTEXT" and "is using GPS" in m.text,
            max(1.0, end - time.monotonic()),
            ["STATUSTEXT"],
        )
        if ok is None:
            raise RuntimeError(f"sysid {v.sysid}: EKF never used GPS")
    for v in fleet:
        if v.speedup != flight_speedup:
            v.set_speedup(flight_speedup)
    for v in fleet:
        if v.set_mode("TAKEOFF") != MAV.MAV_RESULT_ACCEPTED:
            raise RuntimeError(f"sysid {v.sysid}: TAKEOFF mode refused")
    prearm = MAV.MAV_SYS_STATUS_PREARM_CHECK
    for v in fleet:  # pre-arm checks pass a few seconds after the EKF uses GPS
        ok = v.wait(
            lambda m: bool(m.onboard_control_sensors_health & prearm),
            max(1.0, end - time.monotonic()),
            ["SYS_STATUS"],
        )
        if ok is None:
            raise RuntimeError(f"sysid {v.sysid}: pre-arm checks never passed")
    pending = list(fleet)
    while pending and time.monotonic() < end:
        # all ARMs go out back to back (the take-offs start together), then the ACKs are read
        for v in pending:
            v.control.mav.command_long_send(
                v.sysid, 1, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0
            )
        pending = [
            v
            for v in pending
            if v._ack(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 3.0) != MAV.MAV_RESULT_ACCEPTED
        ]
        if pending:
            time.sleep(0.5)
    if pending:
        raise RuntimeError(f"sysid {pending[0].sysid}: arming refused")
    for v in fleet:
        got = v.wait(
            lambda m: m.relative_alt >= climb_m * 1000,
            max(1.0, end - time.monotonic()),
            ["GLOBAL_POSITION_INT"],
        )
        if got is None:
            raise RuntimeError(f"sysid {v.sysid}: did not climb {climb_m:g} m")
    for v in fleet:
        if v.set_mode("GUIDED") != MAV.MAV_RESULT_ACCEPTED:
            raise RuntimeError(f"sysid {v.sysid}: GUIDED refused")
        if course_deg is not None:
            v.control.mav.command_int_send(
                v.sysid, 1, MAV.MAV_FRAME_GLOBAL, MAV.MAV_CMD_GUIDED_CHANGE_HEADING, 0, 0,
                0.0, float(course_deg) % 360.0, 3.0, 0, 0, 0, 0,
            )  # fmt: skip
        if alt_rel_m is not None:
            v.control.mav.command_int_send(
                v.sysid, 1, MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV.MAV_CMD_GUIDED_CHANGE_ALTITUDE,
                0, 0, 0, 0, 0, 0, 0, 0, float(alt_rel_m),
            )  # fmt: skip


def herd_into_formation(
    fleet: Sequence[ArduPlaneSitl],
    slots: Sequence[tuple[float, float]],
    *,
    cruise_eas_mps: float,
    course_deg: float = 0.0,
    tol_m: float = 2.0,
    hold_s: float = 4.0,
    timeout_s: float = 90.0,
) -> float:
    """Bring recording vehicles into their slots behind the first one, as a pilot would in GUIDED.

    The first vehicle holds ``course_deg`` at ``cruise_eas_mps``; every other one gets an
    airspeed trim for its along-track error and a course offset for its cross-track error
    against its slot ((forward_m, right_m) relative to the first's), both small (+-4 m/s,
    +-8 deg) and sent at 2 Hz as GUIDED_CHANGE_SPEED / GUIDED_CHANGE_HEADING, until every error
    is under ``tol_m`` for ``hold_s``; then all fly cruise on the course again.  Reads positions
    from :attr:`ArduPlaneSitl.latest` (the vehicles must be recording).  Returns the largest
    slot error at the end, m.

    Raises:
        RuntimeError: not in formation within ``timeout_s``.
    """
    from planner.core.frames import LocalFrame

    def speed(v: ArduPlaneSitl, eas: float) -> None:
        v.control.mav.command_int_send(
            v.sysid, 1, MAV.MAV_FRAME_GLOBAL, MAV.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 0,
            0.0, float(eas), 0.0, 0, 0, 0, 0,
        )  # fmt: skip

    def course(v: ArduPlaneSitl, deg: float) -> None:
        v.control.mav.command_int_send(
            v.sysid, 1, MAV.MAV_FRAME_GLOBAL, MAV.MAV_CMD_GUIDED_CHANGE_HEADING, 0, 0,
            0.0, float(deg) % 360.0, 3.0, 0, 0, 0, 0,
        )  # fmt: skip

    chi = math.radians(course_deg)
    fwd = (math.cos(chi), math.sin(chi))
    right = (-math.sin(chi), math.cos(chi))
    end = time.monotonic() + timeout_s
    good_since: float | None = None
    worst = math.inf
    for v in fleet:
        speed(v, cruise_eas_mps)
        course(v, course_deg)
    while time.monotonic() < end:
        time.sleep(0.5)
        pos = [v.latest.get("GLOBAL_POSITION_INT") for v in fleet]
        if any(p is None for p in pos):
            continue
        lead = pos[0]
        frame = LocalFrame(lead.lat * 1e-7, lead.lon * 1e-7, lead.alt * 1e-3)
        worst = 0.0
        for v, p, (f0, r0) in zip(fleet[1:], pos[1:], slots[1:], strict=True):
            n, e, _ = frame.to_local(p.lat * 1e-7, p.lon * 1e-7, lead.alt * 1e-3)
            ef = f0 - (n * fwd[0] + e * fwd[1])  # > 0: behind its slot
            er = r0 - (n * right[0] + e * right[1])  # > 0: left of its slot
            worst = max(worst, math.hypot(ef, er))
            speed(v, cruise_eas_mps + max(-4.0, min(4.0, 0.15 * ef)))
            course(v, course_deg + max(-8.0, min(8.0, 0.4 * er)))
        now = time.monotonic()
        if worst < tol_m:
            good_since = good_since or now
            if now - good_since >= hold_s:
                break
        else:
            good_since = None
    else:
        raise RuntimeError(
            f"not in formation after {timeout_s:g} s (worst slot error {worst:.1f} m)"
        )
    for v in fleet:
        speed(v, cruise_eas_mps)
        course(v, course_deg)
    return worst

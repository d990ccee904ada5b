"""Connection strings, checked before anything is opened (pymavlink's spelling).

One parser for ``skyform validate`` (a mission's ``vehicles[].link``) and ``skyform fly`` (which
opens them), so a string that validates is one the bridge can open and a malformed one gets a
one-line reason.  Pure string work: no socket is opened and pymavlink is not imported.

Accepted, as :func:`pymavlink.mavutil.mavlink_connection` spells them:

* ``udpin:HOST:PORT`` (listen; answer whoever spoke), ``udpout:HOST:PORT`` (send to it),
  ``udp:HOST:PORT`` (legacy for udpin), ``udpbcast:HOST:PORT``;
* ``tcp:HOST:PORT`` (connect, as to ArduPilot SITL's default ``tcp:127.0.0.1:5760``),
  ``tcpin:HOST:PORT`` (listen);
* a serial device, ``/dev/ttyUSB0`` or ``/dev/ttyUSB0,57600`` (``COM3,57600`` on Windows): a
  telemetry radio.  Without a baud rate pymavlink's default, 115200, is used.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

#: schemes that take HOST:PORT
NET_SCHEMES = ("udp", "udpin", "udpout", "udpbcast", "tcp", "tcpin")
#: baud rates a telemetry radio or autopilot serial port is set to
BAUD_RATES = (
    1200,
    2400,
    4800,
    9600,
    19200,
    38400,
    57600,
    100000,
    111100,
    115200,
    230400,
    256000,
    460800,
    500000,
    921600,
    1000000,
    1500000,
    2000000,
)
DEFAULT_BAUD = 115200
_HOST = re.compile(r"^(?:[A-Za-z0-9_](?:[A-Za-z0-9_.-]{0,252})|\[[0-9A-Fa-f:.]+\])$")


@dataclass(frozen=True)
class Connection:
    """A parsed connection string.

    Attributes:
        text: the string as given (what pymavlink is handed).
        kind: ``udpin``, ``udpout``, ``udpbcast``, ``tcp``, ``tcpin`` or ``serial``
            (``udp:`` is reported as ``udpin``).
        host: host name or address (network kinds), else "".
        port: port 1-65535 (network kinds), else 0.
        device: serial device path (``serial``), else "".
        baud: serial baud rate (``serial``), else 0.
    """

    text: str
    kind: str
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0

    def describe(self) -> str:
        """Short human-readable form, e.g. ``TCP client to 127.0.0.1:5760``."""
        what = {
            "udpin": "UDP listener on",
            "udpout": "UDP sender to",
            "udpbcast": "UDP broadcast to",
            "tcp": "TCP client to",
            "tcpin": "TCP listener on",
        }
        if self.kind == "serial":
            return f"serial {self.device} at {self.baud} baud"
        return f"{what[self.kind]} {self.host}:{self.port}"


def _short(s: str, n: int = 60) -> str:
    return repr(s if len(s) <= n else s[: n - 3] + "...")


def parse_connection(text: str) -> Connection:
    """Parse a pymavlink connection string (see the module docstring).

    Raises:
        ValueError: one line saying what is wrong and what is expected.
    """
    if not isinstance(text, str) or not text:
        raise ValueError("connection string is empty")
    if any(c.isspace() for c in text) or not text.isprintable():
        raise ValueError(f"connection string must not contain spaces, got {_short(text)}")
    scheme, sep, rest = text.partition(":")
    if sep and scheme in NET_SCHEMES:
        host, sep2, port_s = rest.rpartition(":")
        if not sep2 or not host or not port_s.isdigit() or not 1 <= int(port_s) <= 65535:
            raise ValueError(f"expected {scheme}:HOST:PORT with PORT 1-65535, got {_short(text)}")
        if not _HOST.match(host):
            raise ValueError(f"{scheme}: host {_short(host)} is not a host name or address")
        kind = "udpin" if scheme == "udp" else scheme
        return Connection(text, kind, host=host, port=int(port_s))
    if text.startswith("/dev/") or re.match(r"^COM\d+(,|$)", text):
        device, sep3, baud_s = text.partition(",")
        if device in ("/dev/", "") or ":" in device:
            raise ValueError(
                f"serial device must be a path such as /dev/ttyUSB0[,BAUD], got {_short(text)}"
            )
        if not sep3:
            return Connection(text, "serial", device=device, baud=DEFAULT_BAUD)
        if not baud_s.isdigit() or int(baud_s) not in BAUD_RATES:
            raise ValueError(
                "serial baud rate must be a standard rate (57600, 115200, 921600, ...; "
                f"{BAUD_RATES[0]}-{BAUD_RATES[-1]}), got {_short(baud_s)}"
            )
        return Connection(text, "serial", device=device, baud=int(baud_s))
    if sep and scheme.isalpha():
        raise ValueError(
            f"unknown scheme {scheme!r}: expected one of {', '.join(NET_SCHEMES)} "
            f"(SCHEME:HOST:PORT) or a serial device /dev/...[,BAUD], got {_short(text)}"
        )
    raise ValueError(
        f"expected SCHEME:HOST:PORT ({', '.join(NET_SCHEMES)}) or a serial device "
        f"/dev/...[,BAUD], got {_short(text)}"
    )

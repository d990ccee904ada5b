"""A radio link between a vehicle and its ground station: UDP datagrams relayed on loopback,
with loss, delay and cuts.

Real telemetry radios lose packets and sometimes the whole link.  :class:`UdpRelay` sits between
a vehicle that sends to a UDP port (ArduPilot SITL's ``--serial0 udpclient:...``, or any
``udpin`` peer) and a ground station listening on another (the bridge's ``udpin:HOST:PORT``):

    vehicle --> [vehicle_port]  relay  (own port) --> ground_port
    vehicle <-- [vehicle_port]  relay  (own port) <-- ground station's replies

Each datagram is dropped with probability ``loss`` (per direction, seeded, so a run can be
repeated) and delivered after ``delay_s`` (plus uniform ``jitter_s``); :meth:`UdpRelay.cut`
drops everything in the directions given until :meth:`UdpRelay.restore`.  Datagrams carry
whole MAVLink frames, so a dropped datagram loses frames, as a radio packet would.
"""

from __future__ import annotations

import contextlib
import heapq
import random
import selectors
import socket
import threading
import time
from dataclasses import dataclass


@dataclass
class RelayStats:
    """Datagram counts per direction ("up": ground -> vehicle, "down": vehicle -> ground).

    Attributes:
        forwarded: datagrams delivered.
        dropped: datagrams lost to ``loss`` or a cut.
    """

    forwarded: dict[str, int]
    dropped: dict[str, int]


class UdpRelay:
    """Relay datagrams between a vehicle and a ground port (see the module docstring).

    Args:
        ground_port: the ground station's UDP port on ``host`` (it listens: ``udpin``).
        vehicle_port: the port the vehicle sends to (0: pick a free one; :attr:`vehicle_port`).
        loss: probability a datagram is dropped, each direction, 0..1.
        delay_s: one-way delay, s.
        jitter_s: extra uniform random delay 0..jitter_s, s (may reorder datagrams).
        seed: random seed for loss and jitter.
        host: loopback address for every socket.
    """

    def __init__(
        self,
        ground_port: int,
        vehicle_port: int = 0,
        loss: float = 0.0,
        delay_s: float = 0.0,
        jitter_s: float = 0.0,
        seed: int = 0,
        host: str = "127.0.0.1",
    ) -> None:
        if not 0.0 <= loss <= 1.0:
            raise ValueError(f"loss: must be within 0..1, got {loss}")
        if delay_s < 0 or jitter_s < 0:
            raise ValueError("delay_s and jitter_s must be >= 0")
        self.loss = loss
        self.delay_s = delay_s
        self.jitter_s = jitter_s
        self.rng = random.Random(seed)
        self.ground = (host, ground_port)
        self.vside = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.vside.bind((host, vehicle_port))
        self.vehicle_port = int(self.vside.getsockname()[1])
        self.gside = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.gside.bind((host, 0))
        for sock in (self.vside, self.gside):
            sock.setblocking(False)
            # room for bursts while the thread sleeps (a lost datagram must be ours to lose)
            with contextlib.suppress(OSError):
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)
        self.vehicle_addr: tuple[str, int] | None = None
        self._cut = {"up": False, "down": False}
        self.stats = RelayStats({"up": 0, "down": 0}, {"up": 0, "down": 0})
        self._queue: list[tuple[float, int, str, bytes]] = []
        self._n = 0
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, name="udp-relay", daemon=True)

    def start(self) -> UdpRelay:
        """Start relaying (a daemon thread)."""
        self._thread.start()
        return self

    def cut(self, up: bool = True, down: bool = True) -> None:
        """Drop everything from now on in the directions given (both by default)."""
        with self._lock:
            self._cut["up"] |= up
            self._cut["down"] |= down

    def restore(self) -> None:
        """End a cut."""
        with self._lock:
            self._cut = {"up": False, "down": False}

    def close(self) -> None:
        """Stop the thread and close the sockets."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2.0)
        self.vside.close()
        self.gside.close()

    def __enter__(self) -> UdpRelay:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _admit(self, direction: str, data: bytes) -> None:
        with self._lock:
            if self._cut[direction] or (self.loss > 0 and self.rng.random() < self.loss):
                self.stats.dropped[direction] += 1
                return
            due = time.monotonic() + self.delay_s
            if self.jitter_s:
                due += self.rng.uniform(0.0, self.jitter_s)
            self._n += 1
            heapq.heappush(self._queue, (due, self._n, direction, data))

    def _flush(self) -> float:
        """Send what is due; seconds until the next datagram is (0.05 when idle)."""
        now = time.monotonic()
        while True:
            with self._lock:
                if not self._queue or self._queue[0][0] > now:
                    return min(0.05, self._queue[0][0] - now) if self._queue else 0.05
                _due, _n, direction, data = heapq.heappop(self._queue)
            try:
                if direction == "down":
                    self.gside.sendto(data, self.ground)
                elif self.vehicle_addr is not None:
                    self.vside.sendto(data, self.vehicle_addr)
            except OSError:
                pass  # a closed port at the other end: as lost as on a radio
            self.stats.forwarded[direction] += 1

    def _run(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self.vside, selectors.EVENT_READ, "down")
        sel.register(self.gside, selectors.EVENT_READ, "up")
        while not self._stop.is_set():
            wait = self._flush()
            for key, _ in sel.select(max(0.0, wait)):
                sock: socket.socket = key.fileobj  # type: ignore[assignment]
                while True:
                    try:
                        data, addr = sock.recvfrom(65535)
                    except (BlockingIOError, InterruptedError):
                        break
                    except OSError:
                        break
                    if key.data == "down":
                        self.vehicle_addr = addr
                    self._admit(key.data, data)
        sel.close()

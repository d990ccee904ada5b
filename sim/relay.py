"""A radio link between a vehicle and its ground station: UDP datagrams relayed on loopback,
with loss, bursts, delay, jitter, duplication, reordering and cuts.

Real telemetry radios lose packets, sometimes many in a row (a fade), and sometimes the whole
link.  :class:`UdpRelay` sits between a vehicle that sends to a UDP port (ArduPilot SITL's
``--serial0 udpclient:...``, or any ``udpin`` peer) and a ground station listening on another
(the bridge's ``udpin:HOST:PORT``):

    vehicle --> [vehicle_port]  relay  (own port) --> ground_port
    vehicle <-- [vehicle_port]  relay  (own port) <-- ground station's replies

What happens to each datagram is described by a :class:`LinkImpairment` and drawn from one
seeded random generator, so a run can be repeated:

* **loss**: dropped with probability ``loss`` (each direction, independently);
* **bursts**: a Gilbert-Elliott channel in time: the link alternates between a good state
  (mean ``burst_every_s``, exponential) and a fade (mean ``burst_s``) in which every datagram
  in both directions is lost, as when a radio loses its line of sight;
* **delay**: delivered ``delay_s`` later, plus uniform ``jitter_s`` (which may reorder);
* **duplication**: with probability ``duplicate`` a second copy follows (its own jitter);
* **reordering**: with probability ``reorder`` a datagram is held back an extra ``reorder_s``,
  so the ones behind it overtake it.

:meth:`UdpRelay.cut` drops everything in the directions given until :meth:`UdpRelay.restore`.
Datagrams carry whole MAVLink frames, so a dropped datagram loses frames, as a radio packet
would.

Two ways to run it: :meth:`UdpRelay.start` relays on its own thread in wall-clock time (for
real autopilots), or a lock-step driver passes ``clock`` (e.g. the SITL fleet's simulation
time) and calls :meth:`UdpRelay.pump` around every simulation step, so every delay is in
simulated seconds and nothing depends on thread timing (``skyform sim --link-*``).
"""

from __future__ import annotations

import contextlib
import heapq
import math
import random
import selectors
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

#: the directions: "up" is ground -> vehicle, "down" vehicle -> ground
DIRECTIONS = ("up", "down")


@dataclass(frozen=True)
class LinkImpairment:
    """What a relayed link does to datagrams (see the module docstring).

    Attributes:
        loss: probability a datagram is dropped, each direction, in [0, 1].
        delay_s: one-way delay, s (>= 0).
        jitter_s: extra uniform random delay 0..jitter_s, s (>= 0).
        duplicate: probability a datagram is delivered twice, in [0, 1].
        reorder: probability a datagram is held back ``reorder_s``, in [0, 1].
        reorder_s: how long a reordered datagram is held back, s (> 0).
        burst_s: mean fade length, s (0: no fades).
        burst_every_s: mean time between fades, s (> 0).
        seed: random seed.
    """

    loss: float = 0.0
    delay_s: float = 0.0
    jitter_s: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    reorder_s: float = 0.05
    burst_s: float = 0.0
    burst_every_s: float = 30.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("loss", "duplicate", "reorder"):
            p = getattr(self, name)
            if not (isinstance(p, int | float) and 0.0 <= p <= 1.0):
                raise ValueError(f"{name}: must be within 0..1, got {p!r}")
        for name in ("delay_s", "jitter_s", "burst_s"):
            x = getattr(self, name)
            if not (isinstance(x, int | float) and math.isfinite(x) and x >= 0):
                raise ValueError(f"{name}: must be a finite number >= 0, got {x!r}")
        for name in ("reorder_s", "burst_every_s"):
            x = getattr(self, name)
            if not (isinstance(x, int | float) and math.isfinite(x) and x > 0):
                raise ValueError(f"{name}: must be a finite number > 0, got {x!r}")

    @property
    def mean_loss(self) -> float:
        """Long-run fraction of datagrams lost (independent loss and fades together)."""
        fade = self.burst_s / (self.burst_s + self.burst_every_s) if self.burst_s > 0 else 0.0
        return fade + (1.0 - fade) * self.loss

    def describe(self) -> str:
        """One line for logs and reports."""
        parts = [f"loss {self.loss:.0%}", f"delay {self.delay_s * 1e3:.0f} ms"]
        if self.jitter_s:
            parts.append(f"jitter {self.jitter_s * 1e3:.0f} ms")
        if self.duplicate:
            parts.append(f"dup {self.duplicate:.0%}")
        if self.reorder:
            parts.append(f"reorder {self.reorder:.0%} by {self.reorder_s * 1e3:.0f} ms")
        if self.burst_s:
            parts.append(f"fades {self.burst_s:g} s every {self.burst_every_s:g} s")
        return ", ".join(parts) + f" (seed {self.seed})"


@dataclass
class RelayStats:
    """Datagram counts per direction ("up": ground -> vehicle, "down": vehicle -> ground).

    Attributes:
        forwarded: datagrams delivered (duplicates included).
        dropped: datagrams lost to ``loss``, a fade or a cut.
        duplicated: extra copies delivered.
        reordered: datagrams held back to be overtaken.
        fades: (start, end) of every fade so far, on the relay's clock, s.
        gaps: (direction, start, end) of every stretch longer than ``gap_report_s`` in which
            nothing was delivered in that direction, on the relay's clock, s.
    """

    forwarded: dict[str, int]
    dropped: dict[str, int]
    duplicated: dict[str, int] = field(default_factory=lambda: {"up": 0, "down": 0})
    reordered: dict[str, int] = field(default_factory=lambda: {"up": 0, "down": 0})
    fades: list[tuple[float, float]] = field(default_factory=list)
    gaps: list[tuple[str, float, float]] = field(default_factory=list)


class UdpRelay:
    """Relay datagrams between a vehicle and a ground port (see the module docstring).

    Args:
        ground_port: the ground station's UDP port on ``host`` (it listens: ``udpin``).
        vehicle_port: the port the vehicle sends to (0: pick a free one; :attr:`vehicle_port`).
        loss: probability a datagram is dropped, each direction, 0..1.
        delay_s: one-way delay, s.
        jitter_s: extra uniform random delay 0..jitter_s, s (may reorder datagrams).
        seed: random seed for everything random.
        host: loopback address for every socket.
        impairment: the whole description (overrides ``loss``, ``delay_s``, ``jitter_s`` and
            ``seed`` when given).
        clock: time source, s (default ``time.monotonic``); with a clock other than the wall's,
            drive the relay with :meth:`pump` instead of :meth:`start`.
        gap_report_s: record delivery gaps longer than this in :attr:`stats`, s.
        active: impair from the start (False: only the fixed delay and cuts act until
            :attr:`active` is set, e.g. while a driver prepares the vehicles).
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
        impairment: LinkImpairment | None = None,
        clock: Callable[[], float] | None = None,
        gap_report_s: float = 1.0,
        active: bool = True,
    ) -> None:
        imp = impairment or LinkImpairment(loss=loss, delay_s=delay_s, jitter_s=jitter_s, seed=seed)
        self.impairment = imp
        self.loss = imp.loss
        self.delay_s = imp.delay_s
        self.jitter_s = imp.jitter_s
        self.rng = random.Random(imp.seed)
        self.clock = clock or time.monotonic
        self.gap_report_s = gap_report_s
        self.active = active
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
        self._lock = threading.RLock()
        self._thread = threading.Thread(target=self._run, name="udp-relay", daemon=True)
        # Gilbert-Elliott channel: start good, switch at exponential times (lazily advanced)
        self._fade = False
        self._switch_at = math.inf
        self._fade_start = 0.0
        self._chain_started = imp.burst_s <= 0
        self._last_delivery: dict[str, float | None] = {"up": None, "down": None}

    def start(self) -> UdpRelay:
        """Start relaying on a daemon thread (wall-clock time)."""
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

    def in_fade(self, now: float | None = None) -> bool:
        """Whether the channel is in a fade at ``now`` (default: the clock's now)."""
        with self._lock:
            self._advance(self.clock() if now is None else now)
            return self._fade

    def close(self) -> None:
        """Stop the thread and close the sockets (an open fade is recorded up to now)."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2.0)
        with self._lock:
            now = self.clock()
            if self.active:
                self._advance(now)
            if self._fade:
                self.stats.fades.append((self._fade_start, now))
                self._fade = False
        self.vside.close()
        self.gside.close()

    def __enter__(self) -> UdpRelay:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def pump(self) -> None:
        """Receive what is waiting on both sockets and send what is due, now (the lock-step
        driver's call; never blocks)."""
        self._receive(self.vside, "down")
        self._receive(self.gside, "up")
        self._flush()

    # --- internals -------------------------------------------------------------------------
    def _advance(self, now: float) -> None:
        """Move the fade chain up to ``now``, recording the fades it passes."""
        imp = self.impairment
        if not self._chain_started:  # the first good stretch starts with the faults
            self._chain_started = True
            self._switch_at = now + self.rng.expovariate(1.0 / imp.burst_every_s)
        while now >= self._switch_at:
            t = self._switch_at
            if self._fade:
                self.stats.fades.append((self._fade_start, t))
                self._fade = False
                self._switch_at = t + self.rng.expovariate(1.0 / imp.burst_every_s)
            else:
                self._fade = True
                self._fade_start = t
                self._switch_at = t + self.rng.expovariate(1.0 / imp.burst_s)

    def _admit(self, direction: str, data: bytes) -> None:
        imp = self.impairment
        with self._lock:
            now = self.clock()
            if not self.active:  # no random faults yet (and no draws: they start unchanged)
                if self._cut[direction]:
                    self.stats.dropped[direction] += 1
                    return
                self._n += 1
                heapq.heappush(self._queue, (now + imp.delay_s, self._n, direction, data))
                return
            self._advance(now)
            if (
                self._cut[direction]
                or self._fade
                or (imp.loss > 0 and self.rng.random() < imp.loss)
            ):
                self.stats.dropped[direction] += 1
                return
            copies = 1
            if imp.duplicate > 0 and self.rng.random() < imp.duplicate:
                copies = 2
                self.stats.duplicated[direction] += 1
            for _ in range(copies):
                due = now + imp.delay_s
                if imp.jitter_s:
                    due += self.rng.uniform(0.0, imp.jitter_s)
                if imp.reorder > 0 and self.rng.random() < imp.reorder:
                    due += imp.reorder_s
                    self.stats.reordered[direction] += 1
                self._n += 1
                heapq.heappush(self._queue, (due, self._n, direction, data))

    def _flush(self) -> float:
        """Send what is due; seconds until the next datagram is (0.05 when idle)."""
        now = self.clock()
        while True:
            with self._lock:
                if not self._queue or self._queue[0][0] > now:
                    return min(0.05, self._queue[0][0] - now) if self._queue else 0.05
                _due, _n, direction, data = heapq.heappop(self._queue)
                last = self._last_delivery[direction]
                if last is not None and now - last > self.gap_report_s:
                    self.stats.gaps.append((direction, last, now))
                self._last_delivery[direction] = now
            try:
                if direction == "down":
                    self.gside.sendto(data, self.ground)
                elif self.vehicle_addr is not None:
                    self.vside.sendto(data, self.vehicle_addr)
            except OSError:
                pass  # a closed port at the other end: as lost as on a radio
            self.stats.forwarded[direction] += 1

    def _receive(self, sock: socket.socket, direction: str) -> None:
        while True:
            try:
                data, addr = sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            if direction == "down":
                self.vehicle_addr = addr
            self._admit(direction, data)

    def _run(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self.vside, selectors.EVENT_READ, "down")
        sel.register(self.gside, selectors.EVENT_READ, "up")
        while not self._stop.is_set():
            wait = self._flush()
            for key, _ in sel.select(max(0.0, wait)):
                sock: socket.socket = key.fileobj  # type: ignore[assignment]
                self._receive(sock, key.data)
        sel.close()

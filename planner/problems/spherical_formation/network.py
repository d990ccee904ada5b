"""The spherical formation's communication: delayed directed links between the vehicles.

:class:`DelayModel` (per-edge time-varying delays, seed Assumption 2), :class:`StateMessage`
(what a vehicle broadcasts, as bytes), :class:`DelayedNetwork` (delivers the newest arrived
message per in-neighbour) and :func:`spanning_tree_problems` (seed Assumption 1: the leader
reaches every vehicle).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class DelayModel:
    """Per-edge time-varying delays ``tau_e(t) = lo + (hi - lo) (1 + sin(2 pi t / P_e +
    phi_e)) / 2`` with per-edge period ``P_e`` in ``[0.7, 1.3] period_s`` and phase ``phi_e``
    drawn from ``seed``.  Bounded (``lo <= tau <= hi``) with ``|tau'| <= pi (hi - lo) /
    (0.7 period_s)`` (seed Assumption 2).

    Attributes:
        min_s, max_s: delay bounds, s.
        period_s: nominal period of the variation, s.
        seed: random seed of the per-edge periods and phases.
    """

    min_s: float = 0.0
    max_s: float = 1.0
    period_s: float = 7.0
    seed: int = 0

    def edge_params(self, n_edges: int) -> tuple[FloatArray, FloatArray]:
        """(periods, phases) of ``n_edges`` edges (deterministic in ``seed``)."""
        rng = np.random.default_rng(self.seed)
        periods = self.period_s * rng.uniform(0.7, 1.3, n_edges)
        phases = rng.uniform(0.0, 2.0 * math.pi, n_edges)
        return periods, phases

    def delay(self, period: float, phase: float, t_s: float) -> float:
        """tau_e(t), s."""
        s = 0.5 * (1.0 + math.sin(2.0 * math.pi * t_s / period + phase))
        return self.min_s + (self.max_s - self.min_s) * s


@dataclass(frozen=True)
class StateMessage:
    """What a vehicle broadcasts to its out-neighbours each sample.

    Attributes:
        sender: agent index.
        step: sample index of the time stamp (``t = step * dt``).
        psi_ref: the sender's reference phase at the stamp, rad (unwrapped).
        theta: the sender's phase at the stamp, rad (unwrapped).
    """

    sender: int
    step: int
    psi_ref: float
    theta: float

    FORMAT = "<HIdd"

    def encode(self) -> bytes:
        """Wire form: uint16 sender, uint32 step, two float64."""
        return struct.pack(self.FORMAT, self.sender, self.step, self.psi_ref, self.theta)

    @classmethod
    def decode(cls, data: bytes) -> StateMessage:
        """Inverse of :meth:`encode`."""
        s, k, p, th = struct.unpack(cls.FORMAT, data)
        return cls(s, k, p, th)


@dataclass
class DelayedNetwork:
    """Delivers encoded :class:`StateMessage` bytes along the graph's edges with delays.

    A message posted at sample ``k`` on edge ``e`` arrives at sample
    ``k + ceil(tau_e(k dt) / dt)``; :meth:`receive` returns, per in-neighbour, the newest
    message (largest stamp) that has arrived by then.  Counts messages and bytes.
    """

    dt: float
    model: DelayModel
    out_edges: list[list[tuple[int, int]]]  # per sender: (receiver, edge index)
    n_agents: int
    messages: int = 0
    bytes: int = 0
    _queues: list[list[tuple[int, int, bytes]]] = field(default_factory=list)
    _latest: list[dict[int, tuple[int, bytes]]] = field(default_factory=list)
    _periods: FloatArray = field(default_factory=lambda: np.zeros(0))
    _phases: FloatArray = field(default_factory=lambda: np.zeros(0))
    max_age_steps: int = 0

    def __post_init__(self) -> None:
        n_e = sum(len(x) for x in self.out_edges)
        self._periods, self._phases = self.model.edge_params(n_e)
        self._queues = [[] for _ in range(self.n_agents)]
        self._latest = [{} for _ in range(self.n_agents)]

    def delay_steps(self, edge: int, step: int) -> int:
        """The delay of a message posted at ``step`` on ``edge``, in samples."""
        tau = self.model.delay(
            float(self._periods[edge]), float(self._phases[edge]), step * self.dt
        )
        return max(0, math.ceil(tau / self.dt - 1e-9))

    def post(self, sender: int, step: int, payload: bytes) -> None:
        """Send ``payload`` (stamped ``step``) from ``sender`` to each of its out-neighbours."""
        for recv, e in self.out_edges[sender]:
            self._queues[recv].append((step + self.delay_steps(e, step), step, payload))
            self.messages += 1
            self.bytes += len(payload)

    def receive(self, receiver: int, step: int) -> dict[int, StateMessage]:
        """Newest arrived message per in-neighbour of ``receiver`` at sample ``step``."""
        q = self._queues[receiver]
        latest = self._latest[receiver]
        keep = []
        for arr, stamp, payload in q:
            if arr <= step:
                msg = StateMessage.decode(payload)
                old = latest.get(msg.sender)
                if old is None or stamp > old[0]:
                    latest[msg.sender] = (stamp, payload)
            else:
                keep.append((arr, stamp, payload))
        self._queues[receiver] = keep
        out = {}
        for s, (stamp, payload) in latest.items():
            out[s] = StateMessage.decode(payload)
            self.max_age_steps = max(self.max_age_steps, step - stamp)
        return out


def spanning_tree_problems(n: int, edges: Sequence[tuple[int, int]]) -> list[int]:
    """Vehicles (indices) the leader (index -1) cannot reach along the directed ``edges``
    ``(from, to)``: empty when the graph contains a spanning tree rooted at the leader."""
    out: dict[int, list[int]] = {}
    for a, b in edges:
        out.setdefault(a, []).append(b)
    seen = {-1}
    todo = [-1]
    while todo:
        x = todo.pop()
        for y in out.get(x, []):
            if y not in seen:
                seen.add(y)
                todo.append(y)
    return [i for i in range(n) if i not in seen]

"""How agents and the team exchange their small messages: the team's :class:`Decision` (the
agents' :class:`~planner.engine.problem.AgentReply` is part of the problem contract), the
:class:`Transport` interface, the in-process transport and the traffic it counts.

A real network transport would implement :class:`Transport` over sockets; the planner itself
does no I/O, so the one shipped here delivers within the process and counts messages and bytes
as if they had crossed a network.
"""

from __future__ import annotations

import struct
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class Decision:
    """The team's choice for one step, broadcast to every agent.

    Attributes:
        index: chosen candidate index (0 = feasibility/backup control).
        control: the chosen shared control values (m,).
    """

    index: int
    control: NDArray[np.float64]

    def encode(self) -> bytes:
        """Wire form: uint16 index, uint8 m, then m float64 values."""
        return (
            struct.pack("<HB", self.index, self.control.size) + self.control.astype("<f8").tobytes()
        )

    @classmethod
    def decode(cls, data: bytes) -> Decision:
        """Inverse of :meth:`encode`."""
        index, m = struct.unpack_from("<HB", data)
        control = np.frombuffer(data[3 : 3 + 8 * m], dtype="<f8").astype(float)
        return cls(index, control)


@dataclass
class TrafficStats:
    """Messages and bytes moved by a transport.

    Attributes:
        steps: planning steps run.
        messages: messages sent (replies and decisions).
        bytes: payload bytes sent.
    """

    steps: int = 0
    messages: int = 0
    bytes: int = 0

    def per_step(self) -> dict[str, float]:
        """Average messages and bytes per planning step."""
        s = max(self.steps, 1)
        return {"messages_per_step": self.messages / s, "bytes_per_step": self.bytes / s}


class Transport(ABC):
    """How agents and the team exchange their small messages."""

    stats: TrafficStats

    @abstractmethod
    def gather(self, replies: Sequence[bytes]) -> list[bytes]:
        """Carry every agent's encoded reply to the team; return what arrived."""

    @abstractmethod
    def broadcast(self, decision: bytes, n_agents: int) -> bytes:
        """Carry the team's decision to every agent; return what they received."""


class InProcessTransport(Transport):
    """Delivers messages within one process, counting them as if they crossed a network.

    A broadcast counts one message per receiving agent.
    """

    def __init__(self) -> None:
        self.stats = TrafficStats()

    def gather(self, replies: Sequence[bytes]) -> list[bytes]:
        """Deliver replies (copied, as a network would) and count them."""
        self.stats.messages += len(replies)
        self.stats.bytes += sum(len(r) for r in replies)
        return [bytes(r) for r in replies]

    def broadcast(self, decision: bytes, n_agents: int) -> bytes:
        """Deliver one decision to ``n_agents`` agents and count it."""
        self.stats.messages += n_agents
        self.stats.bytes += n_agents * len(decision)
        return bytes(decision)

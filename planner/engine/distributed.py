"""The distributed engine: one agent object per vehicle, every reply and decision encoded and
carried through a :class:`~planner.engine.transport.Transport` (the default counts them)."""

from __future__ import annotations

from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from planner.engine.loop import drive
from planner.engine.problem import AgentReply, Problem, RunResult
from planner.engine.transport import Decision, InProcessTransport, Transport

S = TypeVar("S")  # shared virtual state


def run(
    problem: Problem[S], transport: Transport | None = None, max_steps: int = 1_000_000
) -> RunResult[S]:
    """Plan distributedly: one agent object per vehicle, messages through ``transport``."""
    tr = transport or InProcessTransport()
    agents = problem.make_agents()

    def vote(shared: S, cands: NDArray[np.float64]) -> NDArray[np.bool_]:
        wire = tr.gather([a.evaluate(shared, cands).encode() for a in agents])
        accept = np.ones(cands.shape[0], dtype=bool)
        for msg in wire:
            accept &= AgentReply.decode(msg).accept
        return accept

    def apply(shared: S, k: int, cands: NDArray[np.float64]) -> NDArray[np.float64]:
        dec = Decision.decode(tr.broadcast(Decision(k, cands[k]).encode(), len(agents)))
        for a in agents:
            a.commit(shared, dec.control)
        tr.stats.steps += 1
        return dec.control

    states, choices, fallback = drive(problem, vote, apply, max_steps)
    return RunResult(states, choices, fallback, agents, tr.stats)

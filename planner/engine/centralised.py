"""The centralised engine: the same computation as :mod:`planner.engine.distributed` with every
agent evaluated at once through the problem's (possibly vectorised) ``evaluate_all`` and
``commit_all``; no messages.  Identical choices and samples (tested)."""

from __future__ import annotations

from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from planner.engine.loop import drive
from planner.engine.problem import Problem, RunResult
from planner.engine.transport import TrafficStats

S = TypeVar("S")  # shared virtual state


def run_centralised(problem: Problem[S], max_steps: int = 1_000_000) -> RunResult[S]:
    """The same computation with every agent evaluated at once (no messages)."""
    agents = problem.make_agents()

    def vote(shared: S, cands: NDArray[np.float64]) -> NDArray[np.bool_]:
        return np.all(problem.evaluate_all(agents, shared, cands), axis=0)

    def apply(shared: S, k: int, cands: NDArray[np.float64]) -> NDArray[np.float64]:
        problem.commit_all(agents, shared, cands[k])
        return cands[k]

    states, choices, fallback = drive(problem, vote, apply, max_steps)
    return RunResult(states, choices, fallback, agents, TrafficStats(steps=len(choices)))

"""The receding-horizon loop both engines share (:mod:`planner.engine.distributed`,
:mod:`planner.engine.centralised`): each step the problem proposes candidates, the team votes,
the cheapest accepted candidate is chosen and committed.  Why the vote is never empty: the
contract in :mod:`planner.engine.problem`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from planner.engine.problem import Problem

S = TypeVar("S")  # shared virtual state


def choose(cost: NDArray[np.float64], accept: NDArray[np.bool_]) -> int:
    """The index of the cheapest accepted candidate.

    Args:
        cost: team-goal cost per candidate (K,), lower is better.
        accept: the team's acceptance mask (K,), the AND of every agent's.

    Raises:
        AssertionError: the backup law (row 0) was rejected, i.e. the problem broke the
            contract (recursive feasibility).
    """
    if not accept[0]:
        # Cannot happen when the problem keeps the backup law in row 0 (see planner.engine.problem).
        raise AssertionError("feasibility control rejected: recursive feasibility broken")
    masked = np.where(accept, cost, np.inf)
    return int(np.argmin(masked))


def drive(
    problem: Problem[S],
    vote: Callable[[S, NDArray[np.float64]], NDArray[np.bool_]],
    apply: Callable[[S, int, NDArray[np.float64]], NDArray[np.float64]],
    max_steps: int,
) -> tuple[list[S], list[int], int]:
    """The receding-horizon loop both execution modes share: each step the problem proposes
    candidates, ``vote`` returns the team's acceptance mask, the cheapest accepted candidate is
    chosen and ``apply`` commits it (returning the control the agents committed).  Returns
    (shared states, choices, fallback steps)."""
    shared = problem.initial_shared()
    states = [shared]
    choices: list[int] = []
    fallback = 0
    step = 0
    while not problem.finished(shared, step) and step < max_steps:
        cands = problem.candidates(shared)
        accept = vote(shared, cands)
        k = choose(problem.team_cost(shared, cands), accept)
        fallback += int(k == 0 and accept.sum() == 1)
        control = apply(shared, k, cands)
        shared = problem.advance(shared, control)
        states.append(shared)
        choices.append(k)
        step += 1
    return states, choices, fallback

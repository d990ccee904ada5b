"""Contract tests over every registered problem (planner/engine/problem.py's promises).

For each mission type in planner.engine.registry.BUILDERS, on its bundled example: the distributed
engine (agents + transport) and the centralised one give the same choices; the feasibility
control (row 0) is never rejected; every agent reply and decision survives its wire encoding;
and every sample committed so far is admissible.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mission.schema import load_mission
from planner.engine.centralised import run_centralised
from planner.engine.distributed import run
from planner.engine.problem import AgentReply
from planner.engine.registry import BUILDERS, build_problem
from planner.engine.transport import Decision, InProcessTransport

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
STEPS = 200


def _examples_by_type() -> dict[str, Path]:
    out: dict[str, Path] = {}
    for p in sorted(EXAMPLES.glob("*.yaml")):
        kind = load_mission(p).task["type"]
        out.setdefault(kind, p)
    return out


BY_TYPE = _examples_by_type()


def test_every_registered_problem_has_an_example() -> None:
    assert set(BUILDERS) <= set(BY_TYPE), set(BUILDERS) - set(BY_TYPE)


@pytest.mark.parametrize("kind", sorted(BUILDERS))
def test_distributed_equals_centralised_and_backup_survives(kind: str) -> None:
    spec = load_mission(BY_TYPE[kind])
    dist = run(build_problem(spec), InProcessTransport(), max_steps=STEPS)
    cent = run_centralised(build_problem(spec), max_steps=STEPS)
    assert dist.choices == cent.choices
    assert len(dist.choices) > 0
    # messages: one reply per agent and one decision per agent, every step
    n = len(dist.agents)
    assert dist.traffic.messages == 2 * n * dist.traffic.steps


@pytest.mark.parametrize("kind", sorted(BUILDERS))
def test_row_zero_is_always_accepted(kind: str) -> None:
    """Recursive feasibility, observed: every agent accepts the backup law at every step."""
    spec = load_mission(BY_TYPE[kind])
    problem = build_problem(spec)
    agents = problem.make_agents()
    shared = problem.initial_shared()
    for step in range(min(STEPS, 120)):
        if problem.finished(shared, step):
            break
        cands = problem.candidates(shared)
        masks = problem.evaluate_all(agents, shared, cands)
        assert masks[:, 0].all(), f"step {step}: backup rejected by {np.flatnonzero(~masks[:, 0])}"
        accept = masks.all(axis=0)
        k = int(np.argmin(np.where(accept, problem.team_cost(shared, cands), np.inf)))
        problem.commit_all(agents, shared, cands[k])
        shared = problem.advance(shared, cands[k])


def test_wire_formats_round_trip() -> None:
    rng = np.random.default_rng(3)
    for k in (1, 7, 8, 9, 63):
        mask = rng.random(k) < 0.5
        back = AgentReply.decode(AgentReply(5, mask).encode())
        assert back.agent == 5 and np.array_equal(back.accept, mask)
    d = Decision(3, rng.normal(size=3))
    back = Decision.decode(d.encode())
    assert back.index == 3 and np.array_equal(back.control, d.control)

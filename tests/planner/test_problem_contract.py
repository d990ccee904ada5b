"""Contract tests over the whole registry (planner/engine/problem.py's promises).

For each mission type in planner.engine.registry.BUILDERS, leader-follower included, on its
bundled example: the builder returns one of the contract's shapes; the problem the engine votes
on (a closed-loop planner's reference problem) gives the same choices through the distributed
engine (agents + transport) and the centralised one, and its feasibility control (row 0) is never
rejected; the whole plan is identical from both engines, and every sample of it is admissible and
consistent (``skyform verify``'s checks).  Every agent reply and decision survives its wire
encoding.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _plans import example_plan

from mission.schema import load_mission
from mission.verify.plan import verify_plan
from planner.core.plan import TRACK_ARRAYS
from planner.engine.centralised import run_centralised
from planner.engine.distributed import run
from planner.engine.problem import AgentReply, ClosedLoopPlanner, Problem
from planner.engine.registry import BUILDERS, build_problem
from planner.engine.transport import Decision, InProcessTransport

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
STEPS = 200


def _examples_by_type() -> dict[str, Path]:
    out: dict[str, Path] = {}
    for p in sorted(EXAMPLES.glob("*.yaml")):
        kind = load_mission(p).task["type"]
        out.setdefault(kind, p)
    return out


BY_TYPE = _examples_by_type()


def _engine_problem(spec) -> Problem:
    """The problem the engine votes on: the built one, or a closed-loop planner's reference."""
    built = build_problem(spec)
    return built.reference() if isinstance(built, ClosedLoopPlanner) else built


def test_every_registered_problem_has_an_example() -> None:
    assert set(BUILDERS) <= set(BY_TYPE), set(BUILDERS) - set(BY_TYPE)


def test_leader_follower_is_registered() -> None:
    """The registry is the whole list: no mission type is planned outside it."""
    assert "leader_follower" in BUILDERS


@pytest.mark.parametrize("kind", sorted(BUILDERS))
def test_builder_returns_a_shape_of_the_contract(kind: str) -> None:
    built = build_problem(load_mission(BY_TYPE[kind]))
    assert isinstance(built, Problem | ClosedLoopPlanner), type(built)
    # a Problem the registry plans must build its plan itself (the base raises)
    assert type(built).to_plan is not Problem.to_plan


@pytest.mark.parametrize("kind", sorted(BUILDERS))
def test_plans_its_example_identically_from_both_engines_every_sample_admissible(
    kind: str,
) -> None:
    spec = load_mission(BY_TYPE[kind])
    dist = example_plan(BY_TYPE[kind], distributed=True)
    cent = example_plan(BY_TYPE[kind], distributed=False)
    assert [v.id for v in dist.vehicles] == [v.id for v in spec.vehicles]
    for a, b in zip(dist.vehicles, cent.vehicles, strict=True):
        for k in TRACK_ARRAYS:
            assert np.array_equal(getattr(a.track, k), getattr(b.track, k)), (a.id, k)
    # everything else identical too, but the statistics that say how it was run
    how = ("planning", "traffic")
    same = {k: v for k, v in dist.extras.items() if k not in how}
    assert same == {k: v for k, v in cent.extras.items() if k not in how}
    assert dist.extras["planning"]["mode"] == "distributed"
    assert cent.extras["planning"]["mode"] == "centralised"
    for plan in (dist, cent):
        verdict = verify_plan(plan)
        assert verdict.ok, verdict.table()
        assert all(t.bad_samples == 0 for t in verdict.tracks)
        assert all(t.samples > 1 for t in verdict.tracks)


@pytest.mark.parametrize("kind", sorted(BUILDERS))
def test_distributed_equals_centralised_and_backup_survives(kind: str) -> None:
    spec = load_mission(BY_TYPE[kind])
    dist = run(_engine_problem(spec), InProcessTransport(), max_steps=STEPS)
    cent = run_centralised(_engine_problem(spec), max_steps=STEPS)
    assert dist.choices == cent.choices
    assert len(dist.choices) > 0
    # messages: one reply per agent and one decision per agent, every step
    n = len(dist.agents)
    assert dist.traffic.messages == 2 * n * dist.traffic.steps


@pytest.mark.parametrize("kind", sorted(BUILDERS))
def test_row_zero_is_always_accepted(kind: str) -> None:
    """Recursive feasibility, observed: every agent accepts the backup law at every step."""
    spec = load_mission(BY_TYPE[kind])
    problem = _engine_problem(spec)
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

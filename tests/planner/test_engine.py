"""The engines (planner.engine.distributed, .centralised, .loop, .transport) and the template
problem (planner.engine._template): agents, messages, recursive feasibility."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mission.schema import load_mission
from planner.core.airframes import airframe
from planner.core.plan import TRACK_ARRAYS
from planner.engine import _template
from planner.engine.centralised import run_centralised
from planner.engine.distributed import run
from planner.engine.problem import Agent, AgentReply, InfeasibleStartError, Problem
from planner.engine.registry import build_problem
from planner.engine.transport import Decision, InProcessTransport
from planner.problems.rigid_formation.problem import FormationProblem
from tests._formation import AdversarialFormation, random_formation, violations

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _same_plans(p1, p2) -> None:
    assert len(p1.vehicles) == len(p2.vehicles)
    for a, b in zip(p1.vehicles, p2.vehicles, strict=True):
        for k in TRACK_ARRAYS:
            assert np.array_equal(getattr(a.track, k), getattr(b.track, k)), (a.id, k)


@pytest.mark.parametrize("name", ["formation_6", "reconfiguration_6"])
def test_distributed_equals_centralised(name):
    spec = load_mission(EXAMPLES / f"{name}.yaml")
    p1 = build_problem(spec)
    r1 = run(p1, InProcessTransport())
    p2 = build_problem(spec)
    r2 = run_centralised(p2)
    assert r1.choices == r2.choices
    _same_plans(p1.to_plan(r1), p2.to_plan(r2))
    # traffic: one reply per agent and one decision per agent per step
    n = len(spec.vehicles)
    k = p1.candidates(r1.shared[0]).shape[0]
    m = 3 if name.startswith("reconf") else 2
    per = r1.traffic.per_step()
    assert per["messages_per_step"] == 2 * n
    assert per["bytes_per_step"] == n * (4 + math.ceil(k / 8)) + n * (3 + 8 * m)


@settings(max_examples=6, deadline=None, suppress_health_check=list(HealthCheck))
@given(spec=random_formation(n_max=8))
def test_distributed_equals_centralised_random(spec):
    p1, p2 = build_problem(spec), build_problem(spec)
    r1, r2 = run(p1), run_centralised(p2)
    _same_plans(p1.to_plan(r1), p2.to_plan(r2))


def test_messages_round_trip():
    rng = np.random.default_rng(0)
    for k in (1, 7, 8, 13, 64):
        mask = rng.random(k) < 0.5
        r = AgentReply.decode(AgentReply(1023, mask).encode())
        assert r.agent == 1023 and np.array_equal(r.accept, mask)
        assert len(AgentReply(3, mask).encode()) == 4 + math.ceil(k / 8)
    c = rng.normal(size=3)
    d = Decision.decode(Decision(5, c).encode())
    assert d.index == 5 and np.array_equal(d.control, c)


def test_backup_is_row_zero_and_always_accepted():
    """Candidate 0 is exactly the backup law, and every agent accepts it at every step."""
    spec = load_mission(EXAMPLES / "formation_c172p_4.yaml")
    prob = build_problem(spec)
    assert isinstance(prob, FormationProblem)
    agents = prob.make_agents()
    shared = prob.initial_shared()
    steps = 0
    while not prob.finished(shared, steps):
        cands = prob.candidates(shared)
        assert np.array_equal(cands[0], prob.kernel.backup(shared))
        masks = prob.evaluate_all(agents, shared, cands)
        assert masks[:, 0].all()
        accept = masks.all(axis=0)
        k = int(np.argmin(np.where(accept, prob.team_cost(shared, cands), np.inf)))
        prob.commit_all(agents, shared, cands[k])
        shared = prob.advance(shared, cands[k])
        steps += 1
    assert steps > 100


@settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck))
@given(spec=random_formation(n_max=10), seed=st.integers(0, 1000))
def test_adversarial_team_goal_never_breaks_feasibility(spec, seed):
    """The guarantee does not depend on the team goal being sensible: the masks alone keep
    every sample admissible and the backup always available."""
    prob = AdversarialFormation(build_problem(spec).setup, seed)
    res = run_centralised(prob)
    assert len(res.choices) > 10
    assert violations(prob.to_plan(res)) == 0
    # the random goal really was filtered (otherwise this test proves nothing)
    assert prob.rejected > 0


class _Broken(Problem[int]):
    """Row 0 is not a safe backup: the engine must refuse to continue, not plan on."""

    dt_s = 1.0

    def initial_shared(self) -> int:
        return 0

    def make_agents(self):
        class A(Agent[int]):
            index = 0

            def evaluate(self, shared, candidates):
                return AgentReply(0, np.array([shared < 2, True]))

            def commit(self, shared, control):
                pass

        return [A()]

    def candidates(self, shared):
        return np.zeros((2, 1))

    def team_cost(self, shared, candidates):
        return np.array([0.0, 1.0])

    def advance(self, shared, control):
        return shared + 1

    def finished(self, shared, step):
        return step >= 5


def test_engine_refuses_a_rejected_backup():
    with pytest.raises(AssertionError, match="recursive feasibility"):
        run(_Broken())
    with pytest.raises(AssertionError, match="recursive feasibility"):
        run_centralised(_Broken())


@pytest.mark.parametrize("name", ["formation_c172p_4", "reconfiguration_6"])
def test_plan_arrays_are_the_checked_values(name):
    """Every sample's airspeed and turn rate equal, bit for bit, column 0 of the agents' check
    for the control the team chose (nothing is recomputed differently or smoothed)."""
    spec = load_mission(EXAMPLES / f"{name}.yaml")
    prob = build_problem(spec)
    res = run_centralised(prob)
    plan = prob.to_plan(res)
    table = prob.make_agents()[0].table  # fresh table: same slots and limits
    m = 3 if prob.setup.reconfigurable else 2
    rows = slice(0, prob.n)
    for k in range(0, len(res.choices), 7):
        st = res.shared[k]
        ctrl = np.array(res.shared[k + 1].last[:m])[None, :]
        seq = prob.kernel.sequences(st, ctrl)
        _, _, vi, w, _, _ = prob.kernel.motion(table, rows, st, seq)
        for i, v in enumerate(plan.vehicles):
            assert v.track.airspeed_mps[k] == vi[i, 0, 0]
            assert v.track.turn_rate_rps[k] == w[i, 0, 0]


# --- the template problem (planner/engine/_template.py) -------------------------------------


def _template_setup(v0: float = 40.0) -> _template.TemplateSetup:
    """Two c172p and one whose speed band ends below the goal: a mixed fleet whose vote is
    real (the goal, 54 m/s, is inside the others' band)."""
    env = airframe("c172p").envelope
    capped = replace(env, v_max_mps=50.0)
    return _template.TemplateSetup(
        name="template",
        origin={"lat_deg": 47.0, "lon_deg": 8.0, "alt_m": 500.0},
        ids=("a", "b", "c"),
        sysids=(1, 2, 3),
        airframes=("c172p", "c172p", "c172p"),
        envelopes=(env, env, capped),
        up_m=np.full(3, 300.0),
        east_m=np.array([-40.0, 0.0, 40.0]),
        v0_mps=v0,
        v_goal_mps=54.0,
        accel_mps2=0.8 * env.accel_max_mps2,
        dt_s=0.5,
        steps=80,
    )


def test_template_states_exactly_the_abstract_methods():
    """The template cannot drift from the contract: what it calls required is what the ABCs
    declare abstract, and it implements every one of them (plus to_plan, which the registry
    needs) in its own classes."""
    assert _template.REQUIRED_PROBLEM_METHODS == Problem.__abstractmethods__
    assert _template.REQUIRED_AGENT_METHODS == Agent.__abstractmethods__
    for name in _template.REQUIRED_PROBLEM_METHODS | {"to_plan"}:
        assert name in vars(_template.TemplateProblem), name
    for name in _template.REQUIRED_AGENT_METHODS:
        assert name in vars(_template.TemplateAgent), name
    assert not _template.TemplateProblem.__abstractmethods__
    assert not _template.TemplateAgent.__abstractmethods__


def test_template_plans_through_both_engines_and_verifies():
    """The template runs: identical plans from both engines, the goal reached, the slow vehicle
    really vetoed the faster candidates, every sample admissible and the plan consistent."""
    from mission.verify.plan import verify_plan

    p1 = _template.TemplateProblem(_template_setup())
    r1 = run(p1, InProcessTransport())
    p2 = _template.TemplateProblem(_template_setup())
    r2 = run_centralised(p2)
    assert r1.choices == r2.choices
    plan1, plan2 = p1.to_plan(r1), p2.to_plan(r2)
    _same_plans(plan1, plan2)
    # the vote mattered: vehicle c's band stopped the team below the goal, at its edge
    dv = p1.setup.accel_mps2 * p1.dt_s
    v_end = r1.shared[-1].v_mps
    assert 50.0 - dv < v_end <= 50.0
    assert max(s.v_mps for s in r1.shared) <= 50.0
    verdict = verify_plan(plan1)
    assert verdict.ok, verdict.table()
    assert all(t.bad_samples == 0 for t in verdict.tracks)


def test_template_refuses_an_infeasible_start():
    env = airframe("c172p").envelope
    with pytest.raises(InfeasibleStartError, match="'a': start airspeed"):
        _template.TemplateProblem(_template_setup(v0=env.v_max_mps + 1.0))

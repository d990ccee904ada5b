"""Mission task modules (``mission/tasks/<type>.py``): the flight code asks the task registry
for a type's per-step controller instead of naming the type."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
from _plans import example_plan

from mission.controllers import flight_controller, link_cuts
from mission.schema import load_mission
from mission.tasks import TASKS
from mission.tasks.base import MissionTask
from mission.tasks.leader_follower import LeaderFollower, LeaderFollowerFlight
from mission.verify.mission_rows import mission_rows
from planner.core.plan import Track

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def test_leader_follower_is_flown_by_its_task_modules_controller():
    spec = load_mission(EXAMPLES / "leader_follower_c172p_5.yaml")
    plan = example_plan(EXAMPLES / "leader_follower_c172p_5.yaml", distributed=False)
    assert TASKS["leader_follower"] is LeaderFollower
    ctl = flight_controller(spec, plan)
    assert isinstance(ctl, LeaderFollowerFlight)
    assert ctl.ids == [v.id for v in spec.vehicles]
    # a plan without the virtual leader and slots is flown by trackers
    bare = dataclasses.replace(
        plan, extras={k: v for k, v in plan.extras.items() if k != "leader_follower"}
    )
    assert flight_controller(spec, bare) is None


def test_other_types_are_flown_by_trackers():
    spec = load_mission(EXAMPLES / "formation_c172p_4.yaml")
    plan = example_plan(EXAMPLES / "formation_c172p_4.yaml", distributed=False)
    assert flight_controller(spec, plan) is None
    # only leader_follower overrides the hook; the rest keep the base's (trackers)
    own = [k for k, t in TASKS.items() if "flight_controller" in vars(t)]
    assert own == ["leader_follower"]
    assert all(issubclass(t, MissionTask) for t in TASKS.values())
    # a type the registry does not know (a plan read from elsewhere): trackers, no crash
    other = dataclasses.replace(spec, task={**spec.task, "type": "not_a_type"})
    assert flight_controller(other, plan) is None


@pytest.mark.parametrize(
    ("example", "rows"),
    [
        ("formation_c172p_4.yaml", {"slot_spacing", "slot_distance"}),
        ("reconfiguration_6.yaml", {"slot_spacing"}),
        ("leader_follower_c172p_5.yaml", {"slot_spacing"}),
        ("corridor_c172p_4.yaml", {"corridor", "spacing"}),
        ("radar_deception_4.yaml", {"los", "between"}),
        ("circular_c172p_6.yaml", set()),
    ],
)
def test_verifier_takes_each_types_rows_from_its_task_module(example, rows):
    """``skyform verify``'s mission rows of a plan are its type's ``plan_rows`` (the task
    module recognises its plans), and no type ranked before it claims the plan."""
    spec = load_mission(EXAMPLES / example)
    plan = example_plan(EXAMPLES / example, distributed=False)
    phantom = Track.from_dict(plan.extras["phantom"]) if "phantom" in plan.extras else None
    task = TASKS[spec.task["type"]]
    got = mission_rows(plan, phantom)
    assert {w.name for ws in got.values() for w in ws} == rows
    if rows:
        assert task.plan_rows(plan, phantom) == got
        assert set(got) <= {v.id for v in plan.vehicles} and got
    else:
        assert task.plan_rows(plan, phantom) is None
    before = [t for t in TASKS.values() if t.plan_rows_rank < task.plan_rows_rank]
    assert all(t.plan_rows(plan, phantom) is None for t in before)


def test_scheduled_link_cuts_come_from_the_task_module():
    """``link_cuts`` without ``--cut-link``: the cuts the mission's type schedules (the
    leader-follower example's ``losses``), none for a type without them."""
    lf = load_mission(EXAMPLES / "leader_follower_c172p_5.yaml")
    want = {str(x["vehicle"]): float(x["at_s"]) for x in lf.task["losses"]}
    assert want, "the example schedules a loss"
    assert LeaderFollower.scheduled_link_cuts(lf.task) == want
    assert link_cuts(lf, None) == want
    assert link_cuts(lf, {}) == {}  # given cuts replace the scheduled ones
    rigid = load_mission(EXAMPLES / "formation_c172p_4.yaml")
    assert link_cuts(rigid, None) == {}
    assert link_cuts(rigid, {"b": 12.5}) == {"b": 12.5}

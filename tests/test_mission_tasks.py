"""Mission task modules (``mission/tasks/<type>.py``): the flight code asks the task registry
for a type's per-step controller instead of naming the type."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from mission.controllers import flight_controller
from mission.schema import load_mission
from mission.tasks import TASKS
from mission.tasks.base import MissionTask
from mission.tasks.leader_follower import LeaderFollower, LeaderFollowerFlight
from planner.engine.registry import plan_mission

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def test_leader_follower_is_flown_by_its_task_modules_controller():
    spec = load_mission(EXAMPLES / "leader_follower_c172p_5.yaml")
    plan = plan_mission(spec, distributed=False)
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
    plan = plan_mission(spec, distributed=False)
    assert flight_controller(spec, plan) is None
    # only leader_follower overrides the hook; the rest keep the base's (trackers)
    own = [k for k, t in TASKS.items() if "flight_controller" in vars(t)]
    assert own == ["leader_follower"]
    assert all(issubclass(t, MissionTask) for t in TASKS.values())
    # a type the registry does not know (a plan read from elsewhere): trackers, no crash
    other = dataclasses.replace(spec, task={**spec.task, "type": "not_a_type"})
    assert flight_controller(other, plan) is None

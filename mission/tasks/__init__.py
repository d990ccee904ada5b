"""One task module per mission type (``mission/tasks/<type>.py``) and their registry.

A task module holds the pydantic model of its ``mission:`` block (a
:class:`~mission.tasks.base.MissionTask`), its planner-free checks, its conversion to the
planner's task dict, its verifier rows, its flight-controller hook and its drawing hooks, if
any. :data:`TASKS` is the one list of them: :mod:`mission.schema` derives the ``mission:``
union, the known types, the checks and the SI task dict from it, :func:`plan_task` the type of
a plan.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from mission.tasks.base import MissionTask
from mission.tasks.circular_formation import CircularFormation
from mission.tasks.constraint_corridor import ConstraintCorridor
from mission.tasks.leader_follower import LeaderFollower
from mission.tasks.radar_deception import RadarDeception
from mission.tasks.reconfiguration import Reconfiguration
from mission.tasks.rigid_formation import RigidFormation
from mission.tasks.spherical_formation import SphericalFormation

if TYPE_CHECKING:
    from planner.core.plan import Plan

#: ``mission.type`` -> its task model, one line per type, in the order messages list them.
TASKS: dict[str, type[MissionTask]] = {
    t.type_name(): t
    for t in (
        RigidFormation,
        Reconfiguration,
        RadarDeception,
        ConstraintCorridor,
        LeaderFollower,
        SphericalFormation,
        CircularFormation,
    )
}


def plan_task(plan: Plan) -> type[MissionTask] | None:
    """The task model of the type ``plan`` is of: the first (in ``plan_rows_rank`` order) whose
    own extras keys (:attr:`MissionTask.plan_extras`) the plan carries; None when it carries
    none (the formation types, whose extras are shared, and hand-made plans).

    Args:
        plan: the plan.
    """
    for task in sorted(TASKS.values(), key=lambda t: t.plan_rows_rank):
        if any(k in plan.extras for k in task.plan_extras):
            return task
    return None

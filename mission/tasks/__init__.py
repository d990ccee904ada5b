"""One task module per mission type (``mission/tasks/<type>.py``) and their registry.

A task module holds the pydantic model of its ``mission:`` block (a
:class:`~mission.tasks.base.MissionTask`), its planner-free checks, its conversion to the
planner's task dict and its flight-controller hook, if any. :data:`TASKS` is the one list of
them: :mod:`mission.schema` derives the ``mission:`` union, the known types, the checks and the
SI task dict from it.
"""

from __future__ import annotations

from mission.tasks.base import MissionTask
from mission.tasks.circular_formation import CircularFormation
from mission.tasks.constraint_corridor import ConstraintCorridor
from mission.tasks.leader_follower import LeaderFollower
from mission.tasks.radar_deception import RadarDeception
from mission.tasks.reconfiguration import Reconfiguration
from mission.tasks.rigid_formation import RigidFormation
from mission.tasks.spherical_formation import SphericalFormation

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

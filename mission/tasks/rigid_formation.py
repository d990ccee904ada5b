"""Mission task ``rigid_formation``: the vehicles fly as one rigid virtual structure through
waypoints (planner: :mod:`planner.problems.rigid_formation`), after an assembly when they do not
start in their slots or the mission asks for one (``assembly:``,
:mod:`planner.problems.rigid_formation.assembly_phase`)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Literal

from mission.errors import InputError, Problem
from mission.tasks.base import (
    Finite,
    FormationTask,
    Found,
    Point2,
    Positive,
    Slot,
    StrictModel,
    check_offsets,
)

if TYPE_CHECKING:
    from planner.core.spec import MissionSpec


class AssemblyIn(StrictModel):
    """The ``assembly:`` block: where and when the vehicles join the formation (all optional).

    ``mode: asap`` (the default) joins as soon as every vehicle can; ``at_s`` at that plan time;
    ``point`` is the formation's reference point at the entry (default: the centroid of the
    initial positions); ``heading_deg`` its heading there (default: towards the first
    waypoint); ``up_m`` its altitude (default: the mean initial altitude); ``separation_m`` the
    smallest distance between any two vehicles during the assembly (default: half the slots'
    smallest spacing; at most the spacing).
    """

    mode: Literal["asap"] | None = None
    at_s: Positive | None = None
    point: Point2 | None = None
    heading_deg: Finite | None = None
    up_m: Finite | None = None
    separation_m: Positive | None = None


class RigidFormation(FormationTask):
    """Fly the vehicles as a rigid virtual structure through waypoints."""

    type: Literal["rigid_formation"]
    offsets: dict[str, Slot]
    assembly: AssemblyIn | None = None

    def check(self, ids: list[str] | None, n_vehicles: int | None) -> Found:
        """One slot per vehicle, slots apart (:func:`mission.tasks.base.check_offsets`); an
        assembly asks for ``mode: asap`` or ``at_s``, not both.

        Args:
            ids: the vehicle ids in mission order, None when a vehicle failed validation.
            n_vehicles: number of vehicle entries (unused).
        """
        found: Found = []
        a = self.assembly
        if a is not None and a.mode is not None and a.at_s is not None:
            found.append((("mission", "assembly", "at_s"), "give mode: asap or at_s, not both"))
        if ids is None:
            return found
        return found + check_offsets(("mission", "offsets"), self.offsets, ids)

    def task_dict(self) -> dict[str, Any]:
        """The block in SI: ``assembly.heading_deg`` becomes ``heading_rad``; no ``assembly``
        key when the block is absent."""
        out = self.model_dump()
        a = out.pop("assembly")
        if a is not None:
            h = a.pop("heading_deg")
            a["heading_rad"] = None if h is None else math.radians(h)
            out["assembly"] = a
        return out

    @classmethod
    def plan_notes(cls, spec: MissionSpec) -> list[str]:
        """What the planner will do beyond the formation: the assembly, when there is one.

        Args:
            spec: the mission (SI).

        Raises:
            InputError: the assembly cannot be planned (one line naming the field).
        """
        from planner.problems.rigid_formation.assembly_phase import (
            AssemblyRefusedError,
            describe_assembly,
        )

        try:
            note = describe_assembly(spec)
        except AssemblyRefusedError as e:
            field, _, msg = str(e).partition(": ")
            raise InputError(Problem(spec.source, 0, field, msg)) from None
        return [] if note is None else [note]

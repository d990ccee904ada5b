"""Mission task ``rigid_formation``: the vehicles fly as one rigid virtual structure through
waypoints (planner: :mod:`planner.problems.rigid_formation`)."""

from __future__ import annotations

from typing import Literal

from mission.tasks.base import FormationTask, Found, Slot, check_offsets


class RigidFormation(FormationTask):
    """Fly the vehicles as a rigid virtual structure through waypoints."""

    type: Literal["rigid_formation"]
    offsets: dict[str, Slot]

    def check(self, ids: list[str] | None, n_vehicles: int | None) -> Found:
        """One slot per vehicle, slots apart (:func:`mission.tasks.base.check_offsets`).

        Args:
            ids: the vehicle ids in mission order, None when a vehicle failed validation.
            n_vehicles: number of vehicle entries (unused).
        """
        if ids is None:
            return []
        return check_offsets(("mission", "offsets"), self.offsets, ids)

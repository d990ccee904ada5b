"""Mission task ``reconfiguration``: a formation that changes shape at given waypoints
(planner: :mod:`planner.problems.reconfiguration`)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field

from mission.tasks.base import FormationTask, Found, Slot, StrictModel, check_offsets


class Shape(StrictModel):
    """A formation shape, the target from waypoint ``from_waypoint`` on."""

    from_waypoint: Annotated[int, Field(ge=0)]
    offsets: dict[str, Slot]


class Reconfiguration(FormationTask):
    """A formation that changes shape at given waypoints."""

    type: Literal["reconfiguration"]
    shapes: Annotated[list[Shape], Field(min_length=2)]

    def check(self, ids: list[str] | None, n_vehicles: int | None) -> Found:
        """Shapes start at waypoint 0, in increasing waypoint order, each with one slot per
        vehicle.

        Args:
            ids: the vehicle ids in mission order, None when a vehicle failed validation.
            n_vehicles: number of vehicle entries (unused).
        """
        at = ("mission",)
        found: Found = []
        prev = -1
        for j, s in enumerate(self.shapes):
            loc = (*at, "shapes", j, "from_waypoint")
            k, n_wp = s.from_waypoint, len(self.waypoints)
            if j == 0 and k != 0:
                found.append((loc, f"the first shape must start at waypoint 0, got {k}"))
            elif j > 0 and k <= prev:
                found.append((loc, f"must be greater than the previous shape's ({prev}), got {k}"))
            if k >= n_wp:
                found.append((loc, f"there are only {n_wp} waypoints (0..{n_wp - 1})"))
            prev = k
            if ids is not None:
                found += check_offsets((*at, "shapes", j, "offsets"), s.offsets, ids)
        return found

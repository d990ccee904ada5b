"""Mission task ``constraint_corridor`` (seed 002): each vehicle follows its own path within
path-dependent bounds (planner: :mod:`planner.problems.constraint_corridor`)."""

from __future__ import annotations

from typing import Annotated, Any, ClassVar, Literal

from pydantic import Field

from mission.tasks.base import Found, MissionTask, Point2, Positive, StrictModel


class CorridorKnot(StrictModel):
    """A knot of the distance-to-path bound (piecewise linear in the path parameter)."""

    s_m: Annotated[float, Field(ge=0)]
    half_width_m: Positive


class CorridorPath(StrictModel):
    """One vehicle's own path (a polyline) and the turn radius its corners are flown with."""

    waypoints: Annotated[list[Point2], Field(min_length=2)]
    turn_radius_m: Positive | None = None
    corridor: Annotated[list[CorridorKnot], Field(min_length=1)] | None = None


class SpacingKnot(StrictModel):
    """A knot of a neighbour-distance band (piecewise linear in the path parameter)."""

    s_m: Annotated[float, Field(ge=0)]
    min_m: Annotated[float, Field(ge=0)]
    max_m: Positive


class SpacingBound(StrictModel):
    """Lower and upper bounds on the distance between two vehicles."""

    between: Annotated[list[str], Field(min_length=2, max_length=2)]
    bounds: Annotated[list[SpacingKnot], Field(min_length=1)]


def _check_knots(loc: tuple[Any, ...], knots: list[Any]) -> Found:
    """Knots of a path-dependent bound: s_m strictly increasing (and min below max)."""
    found: Found = []
    for j in range(1, len(knots)):
        if knots[j].s_m <= knots[j - 1].s_m:
            found.append(
                ((*loc, j, "s_m"), f"must be greater than the previous knot's {knots[j - 1].s_m:g}")
            )
    for j, k in enumerate(knots):
        if isinstance(k, SpacingKnot) and k.min_m >= k.max_m:
            found.append(((*loc, j, "min_m"), f"{k.min_m:g} must be below max_m {k.max_m:g}"))
    return found


class ConstraintCorridor(MissionTask):
    """Each vehicle follows its own path within path-dependent bounds (seed 002)."""

    formation: ClassVar[bool] = True

    type: Literal["constraint_corridor"]
    cruise_mps: Positive
    paths: dict[str, CorridorPath]
    corridor: Annotated[list[CorridorKnot], Field(min_length=1)]
    spacing: list[SpacingBound] = Field(default_factory=list)

    def check(self, ids: list[str] | None, n_vehicles: int | None) -> Found:
        """Paths name the vehicles, same waypoint count, knots increasing, spacing pairs are
        distinct vehicles.

        Args:
            ids: the vehicle ids in mission order, None when a vehicle failed validation.
            n_vehicles: number of vehicle entries (unused).
        """
        at = ("mission",)
        found: Found = []
        if ids is not None:
            missing = [i for i in ids if i not in self.paths]
            if missing:
                found.append(((*at, "paths"), f"no path for vehicle(s) {', '.join(missing)}"))
            for k in self.paths:
                if k not in ids:
                    msg = f"not a vehicle id (vehicles: {', '.join(ids)})"
                    found.append(((*at, "paths", k), msg))
        counts = {k: len(p.waypoints) for k, p in self.paths.items()}
        if len(set(counts.values())) > 1:
            first = next(iter(counts))
            for k, c in counts.items():
                if c != counts[first]:
                    found.append(
                        (
                            (*at, "paths", k, "waypoints"),
                            f"has {c} waypoints, the path of {first} has {counts[first]} "
                            "(every path needs the same number: they are flown abreast)",
                        )
                    )
        found += _check_knots((*at, "corridor"), self.corridor)
        for k, p in self.paths.items():
            if p.corridor is not None:
                found += _check_knots((*at, "paths", k, "corridor"), p.corridor)
        for j, sp in enumerate(self.spacing):
            loc = (*at, "spacing", j)
            a, b = sp.between
            if a == b:
                found.append(((*loc, "between"), f"needs two different vehicles, got {a!r} twice"))
            elif ids is not None:
                for v in (a, b):
                    if v not in ids:
                        msg = f"{v!r} is not a vehicle id (vehicles: {', '.join(ids)})"
                        found.append(((*loc, "between"), msg))
            found += _check_knots((*loc, "bounds"), sp.bounds)
        return found

"""Mission task ``radar_deception``: steer a phantom seen by one radar per vehicle to a goal
(planner: :mod:`planner.problems.radar_deception`)."""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import Field

from mission.tasks.base import (
    EnvelopeIn,
    Finite,
    Found,
    MissionTask,
    Point3,
    Positive,
    StrictModel,
    check_envelope,
    si_envelope,
)
from planner.core.envelope import Envelope


class Phantom(StrictModel):
    """The virtual aircraft the radars see (its own envelope, all fields required)."""

    north_m: Finite
    east_m: Finite
    up_m: Finite
    heading_deg: Annotated[float, Field(ge=-360, le=360)]
    airspeed_mps: Positive
    envelope: EnvelopeIn


class Goal(StrictModel):
    """Where the phantom must go."""

    north_m: Finite
    east_m: Finite
    radius_m: Positive


class RadarDeception(MissionTask):
    """Steer a phantom seen by one radar per vehicle to a goal."""

    type: Literal["radar_deception"]
    phantom: Phantom
    goal: Goal
    radars: Annotated[list[Point3], Field(min_length=1)]

    def check(self, ids: list[str] | None, n_vehicles: int | None) -> Found:
        """The phantom's envelope complete and consistent, its airspeed inside it, one radar
        per vehicle.

        Args:
            ids: the vehicle ids (unused).
            n_vehicles: number of vehicle entries, None when ``vehicles`` is not a list.
        """
        at = ("mission",)
        ph = self.phantom
        found = check_envelope((*at, "phantom", "envelope"), ph.envelope.given(), None)
        # the airspeed is judged only when nothing of the block is wrong so far (the step
        # limits included: a block rejected for its size is not checked further)
        if not found and not self.step_problems(n_vehicles):
            env = Envelope(**si_envelope(ph.envelope.given()))
            a = ph.airspeed_mps
            if not env.v_min_mps <= a <= env.v_max_mps:
                found.append(
                    (
                        (*at, "phantom", "airspeed_mps"),
                        f"{a:g} m/s is outside the phantom envelope's band "
                        f"[{env.v_min_mps:g}, {env.v_max_mps:g}] m/s",
                    )
                )
        n_radars = len(self.radars)
        if n_vehicles is not None and n_radars != n_vehicles:
            found.append(
                (
                    (*at, "radars"),
                    f"needs one radar per vehicle: {n_vehicles} vehicles, {n_radars} radars",
                )
            )
        return found

    def task_dict(self) -> dict[str, Any]:
        """The block in SI: the phantom's ``heading_rad`` and its
        :class:`~planner.core.envelope.Envelope`."""
        d = self.model_dump()
        ph = d["phantom"]
        ph["heading_rad"] = math.radians(ph.pop("heading_deg"))
        ph["envelope"] = Envelope(**si_envelope(self.phantom.envelope.given()))
        return d

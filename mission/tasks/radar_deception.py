"""Mission task ``radar_deception``: steer a phantom seen by one radar per vehicle to a goal
(planner: :mod:`planner.problems.radar_deception`)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Annotated, Any, ClassVar, Literal

import numpy as np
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
from mission.verify.mission_rows import residual_row
from mission.verify.tracks import line_of_sight
from mission.verify.verdict import Worst
from planner.core.envelope import Envelope
from planner.core.plan import Plan, Track

if TYPE_CHECKING:
    from mission.plots import TrackPanel

#: Line-of-sight tolerance of ``skyform verify``: angle between radar->vehicle and
#: radar->phantom (0.3 mm at 30 km), rad.
LOS_TOL_RAD = 1e-8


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

    plan_rows_rank: ClassVar[int] = 0
    plan_extras: ClassVar[tuple[str, ...]] = (
        "phantom",
        "radars",
        "goal",
        "los_residual_rad",
        "range_ratio",
    )
    plot_snapshots: ClassVar[bool] = False  # no formation: each vehicle flies its own line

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

    @classmethod
    def plan_rows(cls, plan: Plan, phantom: Track | None) -> dict[str, list[Worst]] | None:
        """Line of sight and ``between`` per vehicle for a plan with a phantom or radars
        (skipped rows, not ok, when it lacks either), else None.

        Args:
            plan: the plan.
            phantom: its phantom track, None when it has none.
        """
        if phantom is not None or "radars" in plan.extras:
            return _radar_rows(plan, phantom)
        return None

    @classmethod
    def plot_extent(cls, plan: Plan) -> list[tuple[np.ndarray, np.ndarray]]:
        """The phantom's track and the radars: the tracks panel spans them.

        Args:
            plan: the plan.
        """
        out = []
        ph = _phantom_track(plan)
        if ph is not None:
            out.append((ph.north_m, ph.east_m))
        radars = _radars(plan)
        if radars:
            out.append((np.array([r[0] for r in radars]), np.array([r[1] for r in radars])))
        return out

    @classmethod
    def draw_over_tracks(cls, panel: TrackPanel, plan: Plan) -> None:
        """The phantom's track with marks and heading arrows, the lines of sight radar ->
        phantom at the marks (each passes through its vehicle) and the radars.

        Args:
            panel: the tracks panel.
            plan: the plan (its ``phantom`` and ``radars`` extras).
        """
        ax = panel.ax
        ph = _phantom_track(plan)
        radars = _radars(plan)
        if ph is not None:
            s = panel.stride(len(ph))
            ax.plot(
                ph.east_m[::s],
                ph.north_m[::s],
                color="k",
                lw=1.6,
                ls="--",
                label="phantom",
                zorder=2,
            )
            k = panel.marks(ph.t_s)
            ax.plot(ph.east_m[k], ph.north_m[k], "D", color="k", ms=4, zorder=3)
            panel.draw_headings(ph, k, "k")
            for j, (rn, re) in enumerate(radars):
                c = panel.color(j)
                for kk in k:
                    if kk < len(ph):
                        ax.plot(
                            [re, ph.east_m[kk]],
                            [rn, ph.north_m[kk]],
                            color=c,
                            lw=0.5,
                            alpha=0.5,
                            zorder=1,
                        )
        if radars:
            ax.plot(
                [r[1] for r in radars],
                [r[0] for r in radars],
                "^",
                color="k",
                ms=8,
                label="radars",
                zorder=4,
            )
            for j, (rn, re) in enumerate(radars):
                ax.annotate(
                    f"R{j + 1}", (re, rn), textcoords="offset points", xytext=(4, -10), fontsize=7
                )

    @classmethod
    def plot_series(cls, plan: Plan) -> list[tuple[str, Envelope, Track]]:
        """The phantom's airspeed and turn rate against its own envelope (when it has one).

        Args:
            plan: the plan.
        """
        ph = plan.extras.get("phantom")
        if isinstance(ph, dict) and "t_s" in ph:
            try:
                track = Track.from_dict(ph)
                env = Envelope.from_dict(ph["envelope"]) if "envelope" in ph else None
            except (KeyError, TypeError, ValueError):
                return []
            if env is not None:
                return [("phantom", env, track)]
        return []


def _phantom_track(plan: Plan) -> Track | None:
    """The plan's phantom track, None when it has none (or not a drawable one)."""
    ph = plan.extras.get("phantom")
    if isinstance(ph, dict):
        try:
            return Track.from_dict(ph)
        except (KeyError, TypeError, ValueError):
            return None
    return None


def _radars(plan: Plan) -> list[tuple[float, float]]:
    """(north_m, east_m) of every radar of the plan that has both."""
    out = []
    for r in plan.extras.get("radars") or []:
        try:
            out.append((float(r["north_m"]), float(r["east_m"])))
        except (KeyError, TypeError, ValueError):
            continue
    return out


def _radar_rows(plan: Plan, phantom: Track | None) -> dict[str, list[Worst]]:
    """Per vehicle: ``los`` (angle between radar->vehicle and radar->phantom within
    :data:`LOS_TOL_RAD`) and ``between`` (strictly between its radar and the phantom)."""
    radars = plan.extras.get("radars")
    why = ""
    if phantom is None:
        why = "the plan has radars but no phantom track"
    elif radars is None:
        why = "the plan has a phantom but no radars block"
    elif not isinstance(radars, list) or len(radars) != len(plan.vehicles):
        why = "the plan's radars block is not one {north_m, east_m, up_m} per vehicle"
    if why:
        return {
            v.id: [Worst.skipped("los", "rad", why), Worst.skipped("between", "1", why)]
            for v in plan.vehicles
        }
    assert phantom is not None and isinstance(radars, list)
    out: dict[str, list[Worst]] = {}
    for v, rd in zip(plan.vehicles, radars, strict=True):
        try:
            radar = (float(rd["north_m"]), float(rd["east_m"]), float(rd["up_m"]))
        except (KeyError, TypeError, ValueError):
            why = "its radar is not {north_m, east_m, up_m}"
            out[v.id] = [Worst.skipped("los", "rad", why), Worst.skipped("between", "1", why)]
            continue
        t, ang, lam = line_of_sight(radar, v.track, phantom)
        if t.size == 0:
            why = "no sample time in common with the phantom"
            out[v.id] = [Worst.skipped("los", "rad", why), Worst.skipped("between", "1", why)]
            continue
        out[v.id] = [
            residual_row("los", "rad", t, ang, LOS_TOL_RAD),
            # margin min(lam, 1 - lam) > 0: strictly between the radar and the phantom
            residual_row(
                "between", "1", t, np.maximum(-lam, lam - 1.0), 0.0, strict=True, as_margin=True
            ),
        ]
    return out

"""Mission task ``circular_formation`` (seed 003): vehicles on concentric orbits about a fixed
or moving centre with guaranteed separation
(planner: :mod:`planner.problems.circular_formation`)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Annotated, Any, ClassVar, Literal

import numpy as np
from pydantic import Field

from mission.tasks.base import Found, MissionTask, Point2, Positive, StrictModel
from planner.core.envelope import Envelope
from planner.core.frames import wrap_2pi

if TYPE_CHECKING:
    from mission.plots import TrackPanel
    from planner.core.plan import Plan


class CircularOrbit(StrictModel):
    """One orbit of a circular formation: radius, speed, direction and its vehicles' slots."""

    radius_m: Positive
    airspeed_mps: Positive
    direction: Literal["cw", "ccw"] = "cw"
    phase_deg: Annotated[float, Field(ge=-360, le=360)] = 0.0
    vehicles: Annotated[list[str], Field(min_length=1)]
    phases_deg: dict[str, Annotated[float, Field(ge=-360, le=360)]] | None = None


class CircularHolding(StrictModel):
    """The holding circles vehicles wait on before joining (chosen when not given)."""

    radius_m: Positive | None = None
    airspeed_mps: Positive | None = None


class CircularFormation(MissionTask):
    """Vehicles on concentric orbits about a fixed or moving centre with guaranteed separation
    (seed 003)."""

    varying_wind: ClassVar[bool] = True
    plan_extras: ClassVar[tuple[str, ...]] = ("circular",)
    plot_snapshots: ClassVar[bool] = False  # the orbits themselves are drawn

    type: Literal["circular_formation"]
    min_separation_m: Positive
    centre: Point2
    centre_waypoints: list[Point2] = Field(default_factory=list)
    centre_speed_mps: Annotated[float, Field(ge=0, le=30)] = 0.0
    centre_blend_s: Positive | None = None
    orbits: Annotated[list[CircularOrbit], Field(min_length=1)]
    holding: CircularHolding | None = None
    join_time_max_s: Annotated[float, Field(ge=60, le=7200)] = 900.0
    settle_s: Annotated[float, Field(ge=0, le=7200)] = 60.0

    def check(self, ids: list[str] | None, n_vehicles: int | None) -> Found:
        """Every vehicle on exactly one orbit, phases naming exactly an orbit's vehicles, orbits
        radially and slots along an orbit at least ``min_separation_m`` apart, a moving centre
        has a speed.

        Args:
            ids: the vehicle ids in mission order, None when a vehicle failed validation.
            n_vehicles: number of vehicle entries (unused).
        """
        at = ("mission",)
        found: Found = []
        d = self.min_separation_m
        if self.centre_waypoints and self.centre_speed_mps <= 0:
            found.append(((*at, "centre_speed_mps"), "must be > 0 when centre_waypoints are given"))
        seen: dict[str, int] = {}
        for j, o in enumerate(self.orbits):
            loc = (*at, "orbits", j)
            for v in o.vehicles:
                if ids is not None and v not in ids:
                    msg = f"{v!r} is not a vehicle id ({', '.join(ids)})"
                    found.append(((*loc, "vehicles"), msg))
                if v in seen:
                    found.append(((*loc, "vehicles"), f"vehicle {v!r} is also on orbit {seen[v]}"))
                seen.setdefault(v, j)
            if o.phases_deg is not None:
                missing = [v for v in o.vehicles if v not in o.phases_deg]
                extra = [k for k in o.phases_deg if k not in o.vehicles]
                if missing:
                    found.append(((*loc, "phases_deg"), f"no phase for {', '.join(missing)}"))
                for k in extra:
                    found.append(((*loc, "phases_deg", k), "not a vehicle of this orbit"))
                ph = sorted(
                    float(wrap_2pi(math.radians(o.phases_deg[v])))
                    for v in o.vehicles
                    if v in o.phases_deg
                )
                gaps = [ph[q + 1] - ph[q] for q in range(len(ph) - 1)]
                if len(ph) > 1:
                    gaps.append(2 * math.pi - (ph[-1] - ph[0]))
                if gaps and 2 * o.radius_m * math.sin(0.5 * min(gaps)) < d:
                    found.append(
                        (
                            (*loc, "phases_deg"),
                            f"two slots are {2 * o.radius_m * math.sin(0.5 * min(gaps)):.4g} m "
                            f"apart, less than min_separation_m {d:g}",
                        )
                    )
            elif len(o.vehicles) > 1:
                chord = 2 * o.radius_m * math.sin(math.pi / len(o.vehicles))
                if chord < d:
                    found.append(
                        (
                            (*loc, "vehicles"),
                            f"{len(o.vehicles)} evenly spaced slots on radius {o.radius_m:g} m "
                            f"are {chord:.4g} m apart, less than min_separation_m {d:g}",
                        )
                    )
            for k, p in enumerate(self.orbits[:j]):
                if abs(p.radius_m - o.radius_m) < d:
                    found.append(
                        (
                            (*loc, "radius_m"),
                            f"{o.radius_m:g} m is within min_separation_m {d:g} of orbit {k} "
                            f"({p.radius_m:g} m)",
                        )
                    )
        if ids is not None:
            missing = [v for v in ids if v not in seen]
            if missing:
                found.append(((*at, "orbits"), f"no orbit for vehicle(s) {', '.join(missing)}"))
        return found

    def check_envelopes(self, envelopes: Mapping[str, Envelope]) -> Found:
        """Every orbit airspeed inside its vehicles' bands and every radius at least their
        minimum turn radius at that airspeed.

        Args:
            envelopes: vehicle id -> envelope, for the vehicles whose envelope resolves.
        """
        found: Found = []
        for j, o in enumerate(self.orbits):
            for vid in o.vehicles:
                env = envelopes.get(vid)
                if env is None:
                    continue
                w = float(env.turn_rate_max(o.airspeed_mps))
                if not env.v_min_mps <= o.airspeed_mps <= env.v_max_mps:
                    found.append(
                        (
                            ("mission", "orbits", j, "airspeed_mps"),
                            f"{o.airspeed_mps:g} m/s is outside the band of vehicle {vid!r} "
                            f"[{env.v_min_mps:g}, {env.v_max_mps:g}] m/s",
                        )
                    )
                elif o.radius_m < o.airspeed_mps / w:
                    found.append(
                        (
                            ("mission", "orbits", j, "radius_m"),
                            f"{o.radius_m:g} m is below the minimum turn radius of vehicle "
                            f"{vid!r}, {o.airspeed_mps / w:.4g} m at the orbit airspeed "
                            f"{o.airspeed_mps:g} m/s",
                        )
                    )
        return found

    def task_dict(self) -> dict[str, Any]:
        """The block in SI: every orbit's ``phase_rad`` and ``phases_rad``."""
        d = self.model_dump()
        for o in d["orbits"]:
            o["phase_rad"] = math.radians(o.pop("phase_deg"))
            given = o.pop("phases_deg")
            o["phases_rad"] = (
                None if given is None else {k: math.radians(x) for k, x in given.items()}
            )
        return d

    @classmethod
    def draw_under_tracks(cls, panel: TrackPanel, plan: Plan) -> None:
        """The orbits (about the centre's final position) and the centre's path, when it moves.

        Args:
            panel: the tracks panel.
            plan: the plan (its ``circular`` extras).
        """
        circ = plan.extras.get("circular")
        if not isinstance(circ, dict):
            return
        try:
            cn = np.asarray(circ["centre"]["north_m"], dtype=float)
            ce = np.asarray(circ["centre"]["east_m"], dtype=float)
            radii = [float(o["radius_m"]) for o in circ["orbits"]]
        except (KeyError, TypeError, ValueError):
            return  # not drawable; the tracks still are
        if cn.size == 0:
            return
        ax = panel.ax
        a = np.linspace(0.0, 2.0 * np.pi, 361)
        for k, r in enumerate(radii):
            ax.plot(
                ce[-1] + r * np.sin(a),
                cn[-1] + r * np.cos(a),
                color="k",
                lw=0.8,
                ls=":",
                zorder=1,
                label="orbits" if k == 0 else None,
            )
        if np.ptp(cn) > 0 or np.ptp(ce) > 0:
            ax.plot(ce, cn, color="k", lw=1.0, ls="--", zorder=1, label="centre")
        ax.plot([ce[-1]], [cn[-1]], "k+", ms=8, zorder=3)

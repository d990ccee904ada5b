"""Mission task ``spherical_formation`` (seed 001): vehicles on circles of a sphere in a phase
formation with a virtual leader (planner: :mod:`planner.problems.spherical_formation`)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Annotated, Any, ClassVar, Literal

import numpy as np
from pydantic import Field

from mission.tasks.base import Finite, Found, MissionTask, Positive, StrictModel

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from mission.plots import TrackPanel
    from planner.core.plan import Plan


class Sphere(StrictModel):
    """The target sphere: centre (local frame) and radius."""

    north_m: Finite
    east_m: Finite
    up_m: Finite
    radius_m: Positive


class SphereOrbit(StrictModel):
    """A vehicle's orbit on the sphere (polar angle = latitude) and its formation phase."""

    polar_deg: Annotated[float, Field(gt=-89, lt=89)]
    phase_deg: Annotated[float, Field(ge=-360, le=360)] = 0.0


class SphereLeader(StrictModel):
    """The virtual leader: initial phase and angular rate (positive = clockwise from above)."""

    phase_deg: Annotated[float, Field(ge=-360, le=360)] = 0.0
    rate_dps: Annotated[float, Field(ge=-30, le=30)]


class DelaySpec(StrictModel):
    """Time-varying communication delays (per edge, sinusoidal in [min_s, max_s])."""

    min_s: Annotated[float, Field(ge=0, le=10)] = 0.0
    max_s: Annotated[float, Field(ge=0, le=10)] = 1.0
    period_s: Annotated[float, Field(gt=0, le=3600)] = 7.0
    seed: Annotated[int, Field(ge=0)] = 0


class Communication(StrictModel):
    """Directed communication graph: ``[from, to]`` edges (``to`` hears ``from``)."""

    edges: Annotated[
        list[Annotated[list[str], Field(min_length=2, max_length=2)]], Field(min_length=1)
    ]
    delay: DelaySpec = Field(default_factory=DelaySpec)


class SphereGains(StrictModel):
    """Formation and guidance gains (1/s); defaults in
    planner.problems.spherical_formation.setup.Gains."""

    k: Positive | None = None
    k_theta: Positive | None = None
    k_radial: Positive | None = None
    k_heading: Positive | None = None
    k_up: Positive | None = None
    rate_band: Annotated[float, Field(gt=0, lt=1)] | None = None


class SphericalFormation(MissionTask):
    """Vehicles on circles of a sphere in a phase formation with a virtual leader (seed 001)."""

    varying_wind: ClassVar[bool] = True
    plan_extras: ClassVar[tuple[str, ...]] = ("spherical",)

    type: Literal["spherical_formation"]
    sphere: Sphere
    leader: SphereLeader
    orbits: dict[str, SphereOrbit]
    communication: Communication
    controller: Literal["delay_aware", "delay_free"] = "delay_aware"
    gains: SphereGains = Field(default_factory=SphereGains)
    min_separation_m: Annotated[float, Field(ge=0)] = 0.0

    def check(self, ids: list[str] | None, n_vehicles: int | None) -> Found:
        """Orbits name exactly the vehicles, edges name the leader or vehicles (no self-loops,
        no duplicates, nothing into the leader), the graph contains a spanning tree rooted at
        the leader, delay bounds ordered.

        Args:
            ids: the vehicle ids in mission order, None when a vehicle failed validation.
            n_vehicles: number of vehicle entries (unused).
        """
        at = ("mission",)
        found: Found = []
        d = self.communication.delay
        if d.min_s > d.max_s:
            found.append(((*at, "communication", "delay", "min_s"), f"{d.min_s:g} exceeds max_s"))
        if ids is None:
            return found
        known = f"(vehicles: {', '.join(ids)}, or 'leader')"
        missing = [i for i in ids if i not in self.orbits]
        if missing:
            found.append(((*at, "orbits"), f"no orbit for vehicle(s) {', '.join(missing)}"))
        for k in self.orbits:
            if k not in ids:
                found.append(((*at, "orbits", k), f"not a vehicle id (vehicles: {', '.join(ids)})"))
        seen: set[tuple[str, str]] = set()
        good: list[tuple[int, int]] = []
        index = {v: i for i, v in enumerate(ids)}
        index["leader"] = -1
        for j, (a, b) in enumerate(self.communication.edges):
            loc = (*at, "communication", "edges", j)
            bad = [v for v in (a, b) if v not in index]
            for v in bad:
                found.append((loc, f"{v!r} is not a vehicle id {known}"))
            if bad:
                continue
            if a == b:
                found.append((loc, f"a vehicle cannot hear itself ({a!r})"))
            elif b == "leader":
                found.append((loc, "the virtual leader has no in-neighbours (it hears nobody)"))
            elif (a, b) in seen:
                found.append((loc, f"duplicate edge {a!r} -> {b!r}"))
            else:
                good.append((index[a], index[b]))
            seen.add((a, b))
        from planner.problems.spherical_formation.network import spanning_tree_problems

        cut = spanning_tree_problems(len(ids), good)
        if cut and not missing:
            names = ", ".join(ids[i] for i in cut)
            found.append(
                (
                    (*at, "communication", "edges"),
                    f"the leader has no directed path to {names}: the graph must contain a "
                    "spanning tree rooted at 'leader'",
                )
            )
        return found

    def task_dict(self) -> dict[str, Any]:
        """The block in SI: orbits' ``polar_rad`` / ``phase_rad``, the leader's ``phase_rad``
        and ``rate_rps``, only the gains given."""
        d = self.model_dump()
        for o in d["orbits"].values():
            o["polar_rad"] = math.radians(o.pop("polar_deg"))
            o["phase_rad"] = math.radians(o.pop("phase_deg"))
        d["leader"] = {
            "phase_rad": math.radians(self.leader.phase_deg),
            "rate_rps": math.radians(self.leader.rate_dps),
        }
        d["gains"] = {k: v for k, v in d["gains"].items() if v is not None}
        return d

    @classmethod
    def plot_rows(cls, plan: Plan) -> int:
        """One row (altitudes, phase errors) for a plan with the formation's errors.

        Args:
            plan: the plan.
        """
        sph = plan.extras.get("spherical")
        return 1 if isinstance(sph, dict) and "errors" in sph else 0

    @classmethod
    def draw_plot_rows(
        cls, panel: TrackPanel, plan: Plan, rows: Sequence[tuple[Axes, Axes]]
    ) -> None:
        """Seed 001's figures: the orbit circles on the tracks panel; altitude against each
        orbit's (the sphere's circle); formation and leader phase errors (log scale).

        Args:
            panel: the tracks panel.
            plan: the plan (its ``spherical`` extras).
            rows: the row's two axes.
        """
        sph = plan.extras["spherical"]
        (ax_a, ax_f), *_ = rows
        c = sph["centre"]
        ang = np.linspace(0.0, 2.0 * np.pi, 361)
        for j, v in enumerate(plan.vehicles):
            o = sph["orbits"].get(v.id)
            if not o:
                continue
            col = panel.color(j)
            r = o["radius_m"]
            panel.ax.plot(
                c["east_m"] + r * np.sin(ang),
                c["north_m"] + r * np.cos(ang),
                color=col,
                lw=0.6,
                ls="--",
                alpha=0.6,
            )
            ax_a.plot(v.track.t_s, v.track.up_m, color=col, lw=1.0, label=v.id)
            ax_a.axhline(o["up_m"], color=col, lw=0.6, ls="--")
        ax_a.set_title("altitude and the sphere's circles (--)", fontsize=8)
        ax_a.set_ylabel("up [m]", fontsize=8)
        e = sph["errors"]
        t = np.asarray(e["t_s"], dtype=float)
        for key, col in (("formation_error_rad", "k"), ("leader_error_rad", "tab:blue")):
            y = np.maximum(np.asarray(e[key], dtype=float), 1e-6)
            ax_f.semilogy(t, np.degrees(y), color=col, lw=1.0, label=key.replace("_rad", ""))
        ax_f.set_title(
            f"phase errors, {sph.get('controller', '')}, delays <= "
            f"{sph.get('delay', {}).get('max_s', 0):g} s",
            fontsize=8,
        )
        ax_f.set_ylabel("[deg]", fontsize=8)
        for ax in (ax_a, ax_f):
            ax.set_xlabel("t [s]", fontsize=8)
            ax.grid(True, lw=0.3)
            ax.tick_params(labelsize=7)
            ax.legend(fontsize=6)

"""Mission task ``constraint_corridor`` (seed 002): each vehicle follows its own path within
path-dependent bounds (planner: :mod:`planner.problems.constraint_corridor`)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Annotated, Any, ClassVar, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from mission.tasks.base import Found, MissionTask, Point2, Positive, StrictModel
from mission.verify.mission_rows import residual_row
from mission.verify.verdict import Worst
from planner.core.plan import Plan, Track

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from mission.plots import TrackPanel

FloatArray = NDArray[np.float64]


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
    plan_rows_rank: ClassVar[int] = 1
    plan_extras: ClassVar[tuple[str, ...]] = ("corridor",)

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

    @classmethod
    def plan_rows(cls, plan: Plan, phantom: Track | None) -> dict[str, list[Worst]] | None:
        """``corridor`` and ``spacing`` rows for a plan with a ``corridor`` block, else None.

        Args:
            plan: the plan.
            phantom: its phantom track (unused).
        """
        if isinstance(plan.extras.get("corridor"), dict):
            return _corridor_rows(plan)
        return None

    @classmethod
    def plot_rows(cls, plan: Plan) -> int:
        """One row (distance to path, neighbour distances) for a plan with the corridor's
        reference.

        Args:
            plan: the plan.
        """
        cor = plan.extras.get("corridor")
        return 1 if isinstance(cor, dict) and "reference" in cor else 0

    @classmethod
    def draw_plot_rows(
        cls, panel: TrackPanel, plan: Plan, rows: Sequence[tuple[Axes, Axes]]
    ) -> None:
        """Seed 002's figures: the mission paths on the tracks panel; distance to path and
        neighbour distances against their path-dependent bounds, over the path parameter s.

        Args:
            panel: the tracks panel.
            plan: the plan (its ``corridor`` extras).
            rows: the row's two axes.
        """
        cor = plan.extras["corridor"]
        (ax_d, ax_s), *_ = rows
        ref = cor["reference"]
        s = np.asarray(ref["s_m"], dtype=float)
        for j, pts in enumerate(cor.get("paths", {}).values()):
            n = [p["north_m"] for p in pts]
            e = [p["east_m"] for p in pts]
            panel.ax.plot(e, n, color=panel.color(j), lw=0.7, ls="--", alpha=0.7)
        for j, (vid, d) in enumerate(ref.get("distance_to_path_m", {}).items()):
            ax_d.plot(s, d, color=panel.color(j), lw=1.0, label=vid)
        ax_d.plot(s, ref["corridor_m"], color="r", lw=0.9, ls="--", label="bound")
        ax_d.set_title("distance to own path (--: path, bound)", fontsize=8)
        ax_d.set_ylabel("d_e [m]", fontsize=8)
        for j, sp in enumerate(ref.get("spacing", [])):
            c = panel.color(j)
            ax_s.plot(s, sp["distance_m"], color=c, lw=1.0, label="-".join(sp["between"]))
            ax_s.plot(s, sp["min_m"], color=c, lw=0.7, ls="--")
            ax_s.plot(s, sp["max_m"], color=c, lw=0.7, ls="--")
        ax_s.set_title("neighbour distances and their bands (--)", fontsize=8)
        ax_s.set_ylabel("d_ij [m]", fontsize=8)
        for ax in (ax_d, ax_s):
            ax.set_xlabel("path parameter s [m]", fontsize=8)
            ax.grid(True, lw=0.3)
            ax.tick_params(labelsize=7)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=6, ncol=2)


def _polyline_distance(n: FloatArray, e: FloatArray, pts: FloatArray) -> FloatArray:
    """Distance from points to a polyline whose last leg continues straight beyond its end."""
    best = np.full(n.shape, np.inf)
    for k in range(len(pts) - 1):
        a, d = pts[k], pts[k + 1] - pts[k]
        t = ((n - a[0]) * d[0] + (e - a[1]) * d[1]) / max(float(d @ d), 1e-300)
        t = np.maximum(t, 0.0) if k == len(pts) - 2 else np.clip(t, 0.0, 1.0)
        best = np.minimum(best, np.hypot(n - a[0] - t * d[0], e - a[1] - t * d[1]))
    return best


def _corridor_rows(plan: Plan) -> dict[str, list[Worst]]:
    """Constraint corridor (seed 002): each vehicle's distance to its own path against the
    path-dependent bound, and each bounded neighbour distance (reported on the pair's first
    vehicle) inside its band, at the path parameter of every sample (``corridor.reference``)."""
    cor = plan.extras.get("corridor")
    try:
        s = np.asarray(cor["reference"]["s_m"], dtype=float)
        t_ref = np.asarray(cor["reference"]["t_s"], dtype=float)
        by_vehicle = cor["bounds"].get("corridor_by_vehicle") or {}
        widths = {
            vid: np.interp(s, [k["s_m"] for k in kn], [k["half_width_m"] for k in kn])
            for vid, kn in {
                v.id: by_vehicle.get(v.id, cor["bounds"]["corridor"]) for v in plan.vehicles
            }.items()
        }
        paths = {
            vid: np.array([[p["north_m"], p["east_m"]] for p in pts], dtype=float)
            for vid, pts in cor["paths"].items()
        }
        spacing = [
            (
                str(sp["between"][0]),
                str(sp["between"][1]),
                np.interp(s, [k["s_m"] for k in sp["knots"]], [k["min_m"] for k in sp["knots"]]),
                np.interp(s, [k["s_m"] for k in sp["knots"]], [k["max_m"] for k in sp["knots"]]),
            )
            for sp in cor["bounds"]["spacing"]
        ]
    except (KeyError, TypeError, ValueError, IndexError):
        return {}
    tracks = {v.id: v.track for v in plan.vehicles}
    out: dict[str, list[Worst]] = {}
    for vid, tr in tracks.items():
        if vid not in paths or tr.t_s.shape != t_ref.shape or len(paths[vid]) < 2:
            continue
        d = _polyline_distance(tr.north_m, tr.east_m, paths[vid])
        out[vid] = [residual_row("corridor", "m", tr.t_s, d, widths[vid] + 1e-9, as_margin=True)]
    for a, b, lo, hi in spacing:
        if a not in tracks or b not in tracks or tracks[a].t_s.shape != t_ref.shape:
            continue
        ta, tb = tracks[a], tracks[b]
        d = np.hypot(ta.north_m - tb.north_m, ta.east_m - tb.east_m)
        row = residual_row("spacing", "m", ta.t_s, np.maximum(lo - d, d - hi), 1e-9, as_margin=True)
        out.setdefault(a, []).append(row)
    return out

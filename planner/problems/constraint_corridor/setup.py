"""The corridor problem's setup: the mission's paths, bounds and team, SI, from a MissionSpec."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.core.fleet import no_common_speed
from planner.core.spec import MissionSpec
from planner.engine.problem import TeamSetup, team_fields
from planner.problems.constraint_corridor.paths import (
    MIN_RAMP_M,
    CorridorError,
    FlyablePath,
    SyncMap,
)

FloatArray = NDArray[np.float64]

#: Default corner radius as a multiple of the vehicle's r_min (when the path gives none).
DEFAULT_RADIUS_FACTOR = 1.25


@dataclass(frozen=True)
class SpacingSpec:
    """Bounds on one neighbour distance as functions of the shared path parameter.

    Attributes:
        i, j: vehicle indices.
        s_m, min_m, max_m: knots (piecewise linear in s, constant beyond the ends), m.
    """

    i: int
    j: int
    s_m: FloatArray
    min_m: FloatArray
    max_m: FloatArray


@dataclass(frozen=True)
class CorridorSetup(TeamSetup):
    """Everything the corridor problem needs, SI units.

    Attributes (besides :class:`~planner.engine.problem.TeamSetup`'s team):
        paths: the flyable paths.
        sync: the shared path parameter map.
        corridor_s, corridor_m: knots of the team's distance-to-path bound Omega_H(s), m.
        corridor_by_vehicle: per vehicle (s knots, half widths): its own bound (the team's
            unless its path gives one).
        spacing: neighbour-distance bounds.
        dt, duration_max, cruise: sample period (s), time limit (s), desired path speed (m/s).
        grid: the s grid of the checks, m.
        initial: per vehicle (north_m, east_m, heading_rad, airspeed_mps) at t = 0.
    """

    paths: tuple[FlyablePath, ...]
    sync: SyncMap
    corridor_s: FloatArray
    corridor_m: FloatArray
    corridor_by_vehicle: tuple[tuple[FloatArray, FloatArray], ...]
    spacing: tuple[SpacingSpec, ...]
    dt: float
    duration_max: float
    cruise: float
    grid: FloatArray
    initial: tuple[tuple[float, float, float, float], ...]


def _knots(items: Sequence[dict[str, Any]], *keys: str) -> tuple[FloatArray, ...]:
    return tuple(np.array([float(it[k]) for it in items]) for k in keys)


def setup_from_spec(spec: MissionSpec, grid_step_m: float = 1.0) -> CorridorSetup:
    """MissionSpec (type ``constraint_corridor``) -> setup (flyable paths, sync, bounds).

    Raises:
        CorridorError / InfeasibleStartError: the mission cannot be flown within its bounds.
    """
    task = spec.task
    if spec.wind is not None and (spec.wind.north_mps or spec.wind.east_mps):
        raise CorridorError("constraint_corridor does not support wind yet (set it to zero)")
    vs = spec.vehicles
    ids = tuple(v.id for v in vs)
    envs = tuple(v.envelope for v in vs)
    msg = no_common_speed(ids, [v.airframe for v in vs], envs)
    if msg:
        raise CorridorError(msg)
    cruise = float(task["cruise_mps"])
    paths = []
    for v in vs:
        pd = task["paths"][v.id]
        pts = np.array([[w["north_m"], w["east_m"]] for w in pd["waypoints"]], dtype=float)
        r = pd.get("turn_radius_m")
        env = v.envelope
        if r is None:
            r = DEFAULT_RADIUS_FACTOR * env.r_min_m
        elif r < env.r_min_m:
            raise CorridorError(
                f"vehicle {v.id!r}: turn_radius_m {r:g} m is below its r_min {env.r_min_m:g} m"
            )
        ramp_v = min(env.v_max_mps, 1.15 * cruise)
        paths.append(FlyablePath(v.id, pts, float(r), ramp_v, env.turn_accel_max_rps2))
    n_wp = {len(p.pts) for p in paths}
    if len(n_wp) != 1:
        raise CorridorError("every vehicle's path needs the same number of waypoints")
    sync = SyncMap.build(paths)
    cs, cm = _knots(task["corridor"], "s_m", "half_width_m")
    spacing = []
    for sp in task.get("spacing") or []:
        a, b = sp["between"]
        s_m, lo, hi = _knots(sp["bounds"], "s_m", "min_m", "max_m")
        spacing.append(SpacingSpec(ids.index(a), ids.index(b), s_m, lo, hi))
    dt = float(task["dt_s"])
    vmax = max(e.v_max_mps for e in envs)
    end = sync.end + 2.0 * vmax * dt + 10.0
    if not 0 < grid_step_m <= MIN_RAMP_M / 4:
        raise ValueError(f"grid_step_m must be in (0, {MIN_RAMP_M / 4:g}] m, got {grid_step_m:g}")
    m = max(2, math.ceil(end / grid_step_m) + 1)
    extra = [cs, *[sp.s_m for sp in spacing], sync.knots]
    knots = np.unique(np.concatenate([x[x < end] for x in extra]))
    base = np.linspace(0.0, end, m)
    # drop the uniform points next to a knot, so no cell is much shorter than grid_step_m (the
    # timing kernel sizes its one-step windows by the shortest cell)
    near = np.min(np.abs(base[:, None] - knots[None, :]), axis=1) < 0.25 * (end / (m - 1))
    near[[0, -1]] = False
    grid = np.unique(np.concatenate([base[~near], knots]))
    return CorridorSetup(
        **team_fields(spec),
        paths=tuple(paths),
        sync=sync,
        corridor_s=cs,
        corridor_m=cm,
        corridor_by_vehicle=tuple(
            _knots(task["paths"][v.id]["corridor"], "s_m", "half_width_m")
            if task["paths"][v.id].get("corridor")
            else (cs, cm)
            for v in vs
        ),
        spacing=tuple(spacing),
        dt=dt,
        duration_max=float(task["duration_max_s"]),
        cruise=cruise,
        grid=grid,
        initial=tuple(
            (v.initial.north_m, v.initial.east_m, v.initial.heading_rad, v.initial.airspeed_mps)
            for v in vs
        ),
    )

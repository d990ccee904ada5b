"""The rigid formation's assembly phase (issue 14): vehicles that do not start in their slots
first join the formation (:mod:`planner.core.assembly`), then the rigid formation flies from the
entry states exactly as before.

Plan time starts at the assembly.  The assembly's tracks end at ``T`` in the entry states (the
slots around the assembly point, the formation's heading and start speed, flying straight); the
formation's start is those states (so its structure fit is exact), its planner runs unchanged
from there, and its samples follow at ``T + t``.  The entry sample is both the assembly's last
and the formation's first (one sample, no seam: the accel and turn-rate-change checks see the
same straight flight on both sides).  The plan's ``assembly`` extras say what was done.

A mission that starts in its slots and asks for no assembly takes the unchanged path
(:func:`planner.problems.rigid_formation.problem.build_rigid_formation`): its plan is
bit-identical to before.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from planner.core.assembly import (
    Assembly,
    AssemblyError,
    JoinState,
    plan_assembly,
    team_run_in_s,
)
from planner.core.fleet import common_speed_band
from planner.core.plan import Plan, Track
from planner.core.spec import InitialState, MissionSpec
from planner.core.virtual_structure import VSState
from planner.engine.problem import InfeasibleStartError, RunResult
from planner.problems.rigid_formation.problem import FormationProblem, build_rigid_formation
from planner.problems.rigid_formation.setup import fit_start, min_spacing, slots_array

#: The field every assembly refusal names.
FIELD = "mission.assembly"


class AssemblyRefusedError(InfeasibleStartError):
    """The assembly asked for (or needed) cannot be planned; the message names the field."""


@dataclass(frozen=True)
class AssemblyRequest:
    """What the mission asks of the assembly, resolved (SI).

    Attributes:
        mode: ``asap`` or ``at`` (``at_s`` given).
        at_s: the entry time asked for, s (None for ``asap``).
        point: (north, east) of the formation's reference point at the entry, m (default: one
            run-in ahead of the vehicles' centroid, on the heading).
        heading_rad: the formation's heading at the entry, rad.
        speed_mps: the formation's start speed, m/s.
        up_m: the formation's altitude at the entry, m.
        separation_m: the smallest distance between any two vehicles during the assembly, m
            (default: half the slots' smallest spacing, as a reconfiguration's).
        explicit: the mission has an ``assembly`` block (else: the vehicles are not in their
            slots).
    """

    mode: str
    at_s: float | None
    point: tuple[float, float]
    heading_rad: float
    speed_mps: float
    up_m: float
    separation_m: float
    explicit: bool


def assembly_request(spec: MissionSpec) -> AssemblyRequest | None:
    """The assembly ``spec`` needs, None when its vehicles start in their slots and it asks for
    none (the unchanged path).

    Args:
        spec: a ``rigid_formation`` mission.

    Raises:
        AssemblyRefusedError: a request that cannot be met as written (naming its field).
    """
    task = spec.task
    block = task.get("assembly")
    ids = [v.id for v in spec.vehicles]
    slots = slots_array(ids, task["offsets"])
    if block is None:
        try:
            fit_start(spec, slots)
            return None
        except InfeasibleStartError:
            block = {}
    vs = spec.vehicles
    envs = [v.envelope for v in vs]
    spacing = min_spacing(slots)
    sep = block.get("separation_m")
    if sep is None:
        sep = 0.5 * spacing  # as a reconfiguration's min_separation_m
    elif sep > spacing:
        raise AssemblyRefusedError(
            f"{FIELD}.separation_m: {sep:g} m is more than the slots' smallest spacing "
            f"{spacing:g} m (the run-in's separation is the slots' spacing)"
        )
    lo, hi = common_speed_band(envs)
    guard = 0.02 * (hi - lo)
    speed = min(max(float(task["cruise_mps"]), lo + guard), hi - guard)
    centroid = np.array([[v.initial.north_m, v.initial.east_m] for v in vs]).mean(axis=0)
    pt = block.get("point")
    heading = block.get("heading_rad")
    if heading is None:
        base = (float(pt["north_m"]), float(pt["east_m"])) if pt else centroid
        wp = task["waypoints"][0]
        dn, de = wp["north_m"] - base[0], wp["east_m"] - base[1]
        if math.hypot(dn, de) > 1.0:
            heading = math.atan2(de, dn)
        else:
            h = np.array([v.initial.heading_rad for v in vs])
            heading = math.atan2(float(np.mean(np.sin(h))), float(np.mean(np.cos(h))))
    if pt:
        point = (float(pt["north_m"]), float(pt["east_m"]))
    else:
        # the run-in starts at the vehicles' centroid: the point is one run-in ahead of it
        ahead = speed * team_run_in_s(envs, float(sep), float(task["dt_s"]))
        point = (
            float(centroid[0]) + ahead * math.cos(heading),
            float(centroid[1]) + ahead * math.sin(heading),
        )
    up = block.get("up_m")
    up_m = float(np.mean([v.initial.up_m for v in vs])) if up is None else float(up)
    at_s = block.get("at_s")
    return AssemblyRequest(
        mode="asap" if at_s is None else "at",
        at_s=None if at_s is None else float(at_s),
        point=(float(point[0]), float(point[1])),
        heading_rad=float(heading),
        speed_mps=speed,
        up_m=up_m,
        separation_m=float(sep),
        explicit=bool(task.get("assembly") is not None),
    )


def entry_states(spec: MissionSpec, req: AssemblyRequest) -> list[JoinState]:
    """Each vehicle's entry state: its slot around the assembly point, the formation's heading,
    speed and altitude.

    Args:
        spec: the mission; req: its resolved assembly request.
    """
    ids = [v.id for v in spec.vehicles]
    slots = slots_array(ids, spec.task["offsets"])
    c, s = math.cos(req.heading_rad), math.sin(req.heading_rad)
    return [
        JoinState(
            req.point[0] + f * c - r * s,
            req.point[1] + f * s + r * c,
            req.up_m,
            req.heading_rad,
            req.speed_mps,
        )
        for f, r in slots
    ]


def plan_assembly_for(spec: MissionSpec, req: AssemblyRequest) -> Assembly:
    """The assembly of ``spec`` as ``req`` asks.

    Args:
        spec: the mission; req: its resolved assembly request.

    Raises:
        AssemblyRefusedError: starts closer than the separation, or no assembly meets the request.
    """
    vs = spec.vehicles
    starts = [
        JoinState(
            v.initial.north_m,
            v.initial.east_m,
            v.initial.up_m,
            v.initial.heading_rad,
            v.initial.airspeed_mps,
        )
        for v in vs
    ]
    for i in range(len(vs)):
        for j in range(i + 1, len(vs)):
            a, b = starts[i], starts[j]
            d = math.dist((a.north_m, a.east_m, a.up_m), (b.north_m, b.east_m, b.up_m))
            if d < req.separation_m:
                raise AssemblyRefusedError(
                    f"{FIELD}: vehicle {vs[j].id!r} starts {d:.3g} m from vehicle "
                    f"{vs[i].id!r}, closer than the separation {req.separation_m:g} m"
                )
    wind = (spec.wind.north_mps, spec.wind.east_mps) if spec.wind else (0.0, 0.0)
    try:
        return plan_assembly(
            [v.envelope for v in vs],
            starts,
            entry_states(spec, req),
            float(spec.task["dt_s"]),
            req.separation_m,
            at_s=req.at_s,
            wind=wind,
        )
    except AssemblyError as e:
        msg = str(e)
        for i, v in enumerate(vs):  # name the vehicles, not their indices
            msg = msg.replace(f"vehicle {i}:", f"vehicle {v.id!r}:")
        field = f"{FIELD}.at_s" if msg.startswith("at_s: ") else FIELD
        msg = msg.removeprefix("at_s: ")
        raise AssemblyRefusedError(f"{field}: {msg}") from None


def describe_assembly(spec: MissionSpec) -> str | None:
    """One phrase saying what the assembly will do ("assembly: 4 vehicles join at t=87.5 s
    ..."), None when the mission needs none.

    Args:
        spec: a ``rigid_formation`` mission.

    Raises:
        AssemblyRefusedError: the request cannot be met (naming its field).
    """
    req = assembly_request(spec)
    if req is None:
        return None
    a = plan_assembly_for(spec, req)
    n = len(spec.vehicles)
    why = "as asked" if req.explicit else "the vehicles do not start in their slots"
    when = "as soon as possible" if req.mode == "asap" else "at the time asked"
    return (
        f"assembly ({why}): {n} vehicles join at t={a.t_end_s:g} s ({when}; lower bound "
        f"{a.lower_bound_s:.1f} s), at ({req.point[0]:.0f}, {req.point[1]:.0f}) m heading "
        f"{math.degrees(req.heading_rad) % 360:.1f} deg at {req.speed_mps:g} m/s, "
        f"separation >= {req.separation_m:g} m (closest {a.min_separation_m:.1f} m)"
    )


class AssembledFormationProblem(FormationProblem):
    """A rigid formation whose plan starts with the assembly that brings the vehicles to its
    start (the formation itself is planned exactly as :class:`FormationProblem`)."""

    def __init__(self, spec: MissionSpec, assembly: Assembly, req: AssemblyRequest) -> None:
        """Build the formation from the assembly's entry states.

        Args:
            spec: the mission (its vehicles' initial states are the assembly's starts).
            assembly: the planned assembly; req: what it was asked.
        """
        vs = []
        for v, tr in zip(spec.vehicles, assembly.tracks, strict=True):
            init = InitialState(
                north_m=float(tr.north_m[-1]),
                east_m=float(tr.east_m[-1]),
                up_m=float(tr.up_m[-1]),
                heading_rad=float(tr.heading_rad[-1]),
                airspeed_mps=float(tr.airspeed_mps[-1]),
            )
            vs.append(replace(v, initial=init))
        inner = build_rigid_formation(replace(spec, vehicles=tuple(vs)))
        super().__init__(inner.setup)
        self.assembly = assembly
        self.request = req

    def to_plan(self, result: RunResult[VSState], planning: dict[str, Any] | None = None) -> Plan:
        """The assembly's samples, then the formation's at ``T + t`` (the entry sample once)."""
        plan = super().to_plan(result, planning)
        a = self.assembly
        t_end = a.t_end_s
        vehicles = []
        for vp, at in zip(plan.vehicles, a.tracks, strict=True):
            ft = vp.track
            arrays = {
                name: np.concatenate((getattr(at, name)[:-1], getattr(ft, name)))
                for name in ("north_m", "east_m", "up_m", "heading_rad", "airspeed_mps")
            }
            tr = Track(
                t_s=np.concatenate((at.t_s[:-1], ft.t_s + t_end)),
                turn_rate_rps=np.concatenate((at.turn_rate_rps[:-1], ft.turn_rate_rps)),
                **arrays,
            )
            vehicles.append(replace(vp, track=tr))
        extras = dict(plan.extras)
        form = dict(extras["formation"])
        ref = dict(form["reference"])
        ref["t_s"] = [t + t_end for t in ref["t_s"]]
        form["reference"] = ref
        extras["formation"] = form
        req = self.request
        extras["assembly"] = {
            "t_start_s": 0.0,
            "t_end_s": t_end,
            "mode": req.mode,
            "explicit": req.explicit,
            "lower_bound_s": a.lower_bound_s,
            "lower_bound_vmax_s": a.lower_bound_vmax_s,
            "point": {"north_m": req.point[0], "east_m": req.point[1]},
            "heading_rad": req.heading_rad,
            "speed_mps": req.speed_mps,
            "up_m": req.up_m,
            "run_in_s": a.run_in_s,
            "separation_m": req.separation_m,
            "min_separation_m": a.min_separation_m,
            "vehicles": {
                v.id: {
                    "layer_up_m": a.layers_up_m[i],
                    "loiters": a.loiters[i],
                    "extension_s": a.extension_s[i],
                    "straight_speed_mps": a.straight_speed_mps[i],
                    "word": a.words[i],
                }
                for i, v in enumerate(plan.vehicles)
            },
        }
        return replace(plan, vehicles=vehicles, extras=extras)


def build_rigid_formation_assembling(spec: MissionSpec) -> FormationProblem:
    """The registry's builder of ``rigid_formation``: the unchanged problem when the vehicles
    start in their slots and no assembly is asked for, else the formation after its assembly.

    Args:
        spec: a ``rigid_formation`` mission.

    Raises:
        AssemblyRefusedError: the assembly cannot be planned (naming the field).
    """
    req = assembly_request(spec)
    if req is None:
        return build_rigid_formation(spec)
    return AssembledFormationProblem(spec, plan_assembly_for(spec, req), req)

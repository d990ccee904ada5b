"""Formation slots in a plan: the verifier's rows of the formation types (``rigid_formation``,
``reconfiguration``, ``leader_follower``; :meth:`mission.tasks.base.FormationTask.plan_rows`).

``slot_spacing``: each vehicle's slot at least :data:`mission.tasks.base.MIN_SLOT_SPACING_M`
from every other slot of the same shape; ``slot_distance`` (a rigid formation, one shape):
each vehicle's distances to three anchor members equal to the slot geometry within
:data:`SLOT_TOL_M`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from mission.tasks.base import MIN_SLOT_SPACING_M
from mission.verify.mission_rows import residual_row
from mission.verify.tracks import shared_samples
from mission.verify.verdict import Worst
from planner.core.plan import Plan

FloatArray = NDArray[np.float64]

#: Rigid-formation tolerance on every checked distance (plus 1e-12 of the coordinates), m.
SLOT_TOL_M = 1e-6


def rigid_slots(plan: Plan) -> dict[str, tuple[float, float]] | None:
    """The slots of a rigid formation ({id: (forward, right)}, m) from the plan's ``offsets``,
    None when it is not one shape for every vehicle."""
    shapes = plan.extras.get("offsets")
    if not isinstance(shapes, list) or not shapes:
        return None
    try:
        parsed = [
            {k: (float(o["forward_m"]), float(o["right_m"])) for k, o in sh["offsets"].items()}
            for sh in shapes
        ]
    except (KeyError, TypeError, ValueError, AttributeError):
        return None
    if any(p != parsed[0] for p in parsed[1:]):
        return None  # the shape changes: a reconfiguration, not rigid
    ids = [v.id for v in plan.vehicles]
    return parsed[0] if all(i in parsed[0] for i in ids) else None


def _anchors(slots: FloatArray) -> list[int]:
    """Up to three members whose slots span the plane (distances to them fix a rigid body)."""
    a0 = 0
    d = np.hypot(*(slots - slots[a0]).T)
    a1 = int(np.argmax(d))
    if d[a1] == 0:
        return [a0]
    e = slots[a1] - slots[a0]
    area = np.abs(e[0] * (slots[:, 1] - slots[a0, 1]) - e[1] * (slots[:, 0] - slots[a0, 0]))
    a2 = int(np.argmax(area))
    return [a0, a1, a2] if area[a2] > 1e-9 * d[a1] ** 2 else [a0, a1]


def _slot_distance_rows(
    plan: Plan, slots: dict[str, tuple[float, float]]
) -> dict[str, list[Worst]]:
    """Per vehicle: the largest error of its distances to the anchor members, m.

    Distances to three non-collinear members determine a point of a rigid planar body, so all
    of them matching the slot geometry means the whole formation keeps its shape (O(N), not
    O(N^2) pairs).
    """
    vs = plan.vehicles
    if len(vs) < 2:
        return {}
    sl = np.array([slots[v.id] for v in vs])  # (forward, right): a rigid planar frame
    anchors = _anchors(sl)
    out: dict[str, list[Worst]] = {}
    for i, v in enumerate(vs):
        worst_t: FloatArray | None = None
        err: FloatArray | None = None
        scale = 0.0
        for j in anchors:
            if j == i:
                continue
            t, ii, jj = shared_samples(v.track.t_s, vs[j].track.t_s)
            dn = v.track.north_m[ii] - vs[j].track.north_m[jj]
            de = v.track.east_m[ii] - vs[j].track.east_m[jj]
            want = math.hypot(*(sl[i] - sl[j]))
            e = np.abs(np.hypot(dn, de) - want)
            scale = max(
                scale, float(np.max(np.abs(v.track.north_m))), float(np.max(np.abs(v.track.east_m)))
            )
            if err is None or e.shape != err.shape:
                err, worst_t = e, t
            else:
                err = np.maximum(err, e)
        if err is not None and worst_t is not None and err.size:
            out[v.id] = [
                residual_row("slot_distance", "m", worst_t, err, SLOT_TOL_M + 1e-12 * scale)
            ]
    return out


def plan_shapes(plan: Plan) -> list[dict[str, tuple[float, float]]] | None:
    """Every formation shape of the plan (``offsets``, else ``shapes``; {id: (forward, right)},
    m), None when it has none or they are unreadable."""
    shapes = plan.extras.get("offsets", plan.extras.get("shapes"))
    if not isinstance(shapes, list) or not shapes:
        return None
    try:
        return [
            {k: (float(o["forward_m"]), float(o["right_m"])) for k, o in sh["offsets"].items()}
            for sh in shapes
        ]
    except (KeyError, TypeError, ValueError, AttributeError):
        return None


def _spacing_rows(plan: Plan, shapes: list[dict[str, tuple[float, float]]]) -> dict[str, Worst]:
    """Per vehicle: its slot's smallest distance to another slot of the same shape, against
    :data:`mission.tasks.base.MIN_SLOT_SPACING_M` (the mission format's minimum)."""
    t0 = (
        float(plan.vehicles[0].track.t_s[0])
        if plan.vehicles and len(plan.vehicles[0].track)
        else 0.0
    )
    out: dict[str, Worst] = {}
    for v in plan.vehicles:
        best, bad = math.inf, 0
        for sh in shapes:
            if v.id not in sh:
                continue
            d = min(
                (
                    math.hypot(sh[v.id][0] - p[0], sh[v.id][1] - p[1])
                    for k, p in sh.items()
                    if k != v.id
                ),
                default=math.inf,
            )
            best = min(best, d)
            bad += d < MIN_SLOT_SPACING_M
        if math.isfinite(best):
            out[v.id] = Worst(
                "slot_spacing",
                best - MIN_SLOT_SPACING_M,
                "m",
                t0,
                0.0,
                bad,
                first_t_s=t0 if bad else math.nan,
            )
    return out


def slot_rows(plan: Plan) -> dict[str, list[Worst]] | None:
    """Slot rows per vehicle id of a formation plan: slot spacing of every shape, and the rigid
    slot distances when the plan keeps one shape; None when the plan has no formation block
    and no shapes (not a formation plan).

    Args:
        plan: the plan.
    """
    out: dict[str, list[Worst]] = {}
    shapes = plan_shapes(plan)
    if shapes is None:
        if "formation" in plan.extras:  # a rigid formation or reconfiguration without its slots
            why = "the plan has a formation block but no readable offsets (its slots)"
            return {v.id: [Worst.skipped("slot_spacing", "m", why)] for v in plan.vehicles}
        return None
    for vid, row in _spacing_rows(plan, shapes).items():
        out.setdefault(vid, []).append(row)
    slots = rigid_slots(plan)
    if slots is not None:
        for vid, rows in _slot_distance_rows(plan, slots).items():
            out.setdefault(vid, []).extend(rows)
    return out

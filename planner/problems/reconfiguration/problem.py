"""Formation reconfiguration (seed 000, ch. VII): shapes change per waypoint, feasibly and safely.

Design: the slots move along a **shared progress variable** ``s`` (one per shape change):
``o_i(s) = o_i^from + sigma(s) (o_i^to - o_i^from)`` with the C2 quintic blend ``sigma`` of
:func:`planner.core.virtual_structure.blend`.  ``s'' = C`` is a third shared control, held
constant over a step like the structure's rates; its backup ramps ``s'`` to zero (the shape
freezes), so the recursive-feasibility argument of :mod:`planner.problems.rigid_formation.problem`
covers shape changes too (the frozen shape is a rigid structure flying straight).

Separation: every member moves on the straight segment between its two slots and ``sigma`` is
monotone (``s' >= 0``), so the distance of two members during a change is the distance of a
point on a segment to the origin: its minimum is computed **exactly** at planning time.  If the
direct change would bring two vehicles closer than the minimum separation, the change is
sequenced through an intermediate shape (forward offsets first, or right offsets first), else
through the always-safe lane sequence of
:func:`planner.problems.reconfiguration.shapes.lane_sequence` (spread forward, move into
lanes, reorder, move out, contract); a shape that itself violates the minimum raises
:class:`~planner.problems.reconfiguration.shapes.ShapeChangeError` naming the pair.  The
minimum is the task's ``min_separation_m`` when given, else half the smallest slot spacing of
all shapes.

Shape changes run one at a time, in order: the change to shape ``q`` starts once the waypoint
before ``shapes[q].from_waypoint`` is reached and the previous change has completed.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from planner.core.spec import MissionSpec
from planner.problems.reconfiguration.shapes import plan_phases
from planner.problems.rigid_formation.problem import FormationProblem
from planner.problems.rigid_formation.setup import min_spacing, setup_from_spec, slots_array


def build_reconfiguration(spec: MissionSpec) -> FormationProblem:
    """MissionSpec (type ``reconfiguration``) -> problem."""
    ids = [v.id for v in spec.vehicles]
    task = spec.task
    shapes_in: list[dict[str, Any]] = list(task["shapes"])
    shapes = [slots_array(ids, s["offsets"]) for s in shapes_in]
    spacing = min(min_spacing(s) for s in shapes)
    min_sep = float(task.get("min_separation_m", 0.5 * spacing if np.isfinite(spacing) else 0.0))
    phases, index = plan_phases(shapes, ids, min_sep)
    given = [
        {
            "from_waypoint": int(s["from_waypoint"]),
            "offsets": {k: dict(s["offsets"][k]) for k in ids},
        }
        for s in shapes_in
    ]
    setup = setup_from_spec(
        spec,
        np.stack(phases),
        index,
        [int(s["from_waypoint"]) for s in shapes_in],
        given,
        True,
        min_sep,
    )
    return FormationProblem(setup)

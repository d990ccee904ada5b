"""Mission-constraint rows of a plan, dispatched through the mission task registry.

Each mission type's task module (``mission/tasks/<type>.py``) checks its own constraints on a
plan (:meth:`mission.tasks.base.MissionTask.plan_rows`): line of sight for radar deception,
the corridor bounds for a constraint corridor, the slot spacing and rigid slot distances for
the formations (:mod:`mission.tasks.slots`).  Plans do not name their mission type; a type's
hook recognises its plans by their extras, and :func:`mission_rows` asks the types in
``plan_rows_rank`` order (a hand-edited plan may carry the extras of several). This module also
builds a row from residuals (:func:`residual_row`) for them.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from mission.verify.verdict import Worst
from planner.core.plan import Plan, Track

FloatArray = NDArray[np.float64]


def residual_row(
    name: str,
    unit: str,
    t: FloatArray,
    r: FloatArray,
    tol: FloatArray | float,
    strict: bool = False,
    as_margin: bool = False,
) -> Worst:
    """Worst of residuals ``r`` (in ``unit``, per sample at times ``t``, s) against ``tol``
    (same unit, per sample or one number): the mission-constraint row ``name``; ``strict``:
    ``r == tol`` fails too; ``as_margin``: report it as the margin ``tol - r`` only, like an
    envelope constraint."""
    tol_a = np.broadcast_to(np.asarray(tol, dtype=float), r.shape)
    slack = tol_a - r
    fails = slack <= 0 if strict else slack < 0
    i = int(np.argmin(slack))
    first = float(t[int(np.argmax(fails))]) if fails.any() else math.nan
    return Worst(
        name,
        float(slack[i]),
        unit,
        float(t[i]),
        float(tol_a[i]),
        int(np.count_nonzero(fails)),
        residual=math.nan if as_margin else float(r[i]),
        first_t_s=first,
    )


def mission_rows(plan: Plan, phantom: Track | None) -> dict[str, list[Worst]]:
    """Mission-constraint rows per vehicle id, from the first mission type (in
    ``plan_rows_rank`` order) whose task module recognises the plan; none when no type does.
    A check the plan's kind requires but whose data the plan lacks (radars, phantom, offsets)
    is a :meth:`Worst.skipped` row: not ok.

    Args:
        plan: the plan.
        phantom: the plan's phantom track (radar deception), None when it has none.
    """
    from mission.tasks import TASKS  # here: the task modules import this module's helpers

    for task in sorted(TASKS.values(), key=lambda t: t.plan_rows_rank):
        rows = task.plan_rows(plan, phantom)
        if rows is not None:
            return rows
    return {}

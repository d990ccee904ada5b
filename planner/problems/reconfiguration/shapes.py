"""Separation-safe shape sequencing for formation reconfiguration (pure geometry).

During a change every member moves on the straight segment between its two slots with the same
monotone blend, so the smallest distance of two members during the change is the distance of a
point on a segment to the origin, computed exactly (:func:`segment_min_distance`).  A change
that would bring two vehicles closer than the minimum separation is sequenced through
intermediate shapes (:func:`plan_phases`): forward offsets first or right offsets first, else
the always-safe lane sequence (:func:`lane_sequence`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from planner.engine.problem import InfeasibleStartError

FloatArray = NDArray[np.float64]


class ShapeChangeError(InfeasibleStartError):
    """A shape (or a change between shapes) would bring two vehicles too close: the mission
    cannot be planned safely (a typed planning refusal, like every
    :class:`~planner.engine.problem.InfeasibleStartError`)."""


def segment_min_distance(p: FloatArray, q: FloatArray) -> tuple[float, int, int]:
    """Smallest distance between any two members while all move linearly (same blend) from
    slots ``p`` (N, 2) to ``q`` (N, 2); returns (distance, i, j) of the closest pair."""
    n = p.shape[0]
    if n < 2:
        return float("inf"), -1, -1
    i, j = np.triu_indices(n, 1)
    d0 = p[i] - p[j]
    e = (q[i] - q[j]) - d0
    ee = np.einsum("ij,ij->i", e, e)
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = np.where(ee > 0, -np.einsum("ij,ij->i", d0, e) / ee, 0.0)
    lam = np.clip(lam, 0.0, 1.0)
    d = np.hypot(*(d0 + lam[:, None] * e).T)
    k = int(np.argmin(d))
    return float(d[k]), int(i[k]), int(j[k])


def lane_sequence(p: FloatArray, q: FloatArray, min_sep: float) -> list[FloatArray]:
    """Intermediate shapes that change slots ``p`` (N, 2) into ``q`` (N, 2), m, without any pair
    closer than ``min_sep`` (m).

    1. spread the forward offsets to ranks * D keeping their order (D >= every forward
       difference, so no forward gap ever shrinks); 2. with every pair now >= D apart forward,
       move sideways into distinct lanes ``min_sep`` apart; 3. in lanes, reorder forward to
       ``q``'s ranks; 4. sideways to ``q``'s right offsets; 5. (the final phase) the forward
       offsets contract to ``q``'s, order kept.  Each phase is safe by construction.
    """
    n = p.shape[0]
    span = max(float(np.ptp(p[:, 0])), float(np.ptp(q[:, 0])), min_sep)
    d = span * (1.0 + 1e-9)

    def ranks(x: FloatArray, tie: FloatArray) -> FloatArray:
        order = np.lexsort((tie, x))
        r = np.empty(n)
        r[order] = np.arange(n)
        return (r - 0.5 * (n - 1)) * d

    a_p = ranks(p[:, 0], p[:, 1]) + float(np.mean(p[:, 0]))
    a_q = ranks(q[:, 0], q[:, 1]) + float(np.mean(q[:, 0]))
    order = np.argsort(q[:, 1], kind="stable")
    lanes = np.empty(n)
    lanes[order] = (np.arange(n) - 0.5 * (n - 1)) * min_sep * (1.0 + 1e-9)
    return [
        np.stack([a_p, p[:, 1]], 1),
        np.stack([a_p, lanes], 1),
        np.stack([a_q, lanes], 1),
        np.stack([a_q, q[:, 1]], 1),
    ]


def plan_phases(
    shapes: list[FloatArray], ids: list[str], min_sep: float
) -> tuple[list[FloatArray], list[int]]:
    """Phase shapes (mission shapes plus any intermediate ones) and each shape's phase index.

    Raises:
        ShapeChangeError: a shape, or every sequence of a change, violates ``min_sep``.
    """
    for q, sh in enumerate(shapes):
        d, i, j = segment_min_distance(sh, sh)
        if d < min_sep:
            raise ShapeChangeError(
                f"shapes[{q}]: vehicles {ids[i]!r} and {ids[j]!r} are {d:.3g} m apart, below "
                f"the minimum separation {min_sep:.3g} m"
            )
    phases = [shapes[0]]
    index = [0]
    for q in range(1, len(shapes)):
        p, r = shapes[q - 1], shapes[q]
        d, i, j = segment_min_distance(p, r)
        if d >= min_sep:
            phases.append(r)
        else:
            done = False
            for mid in (np.stack([r[:, 0], p[:, 1]], 1), np.stack([p[:, 0], r[:, 1]], 1)):
                d1 = segment_min_distance(p, mid)[0]
                d2 = segment_min_distance(mid, r)[0]
                if min(d1, d2) >= min_sep:
                    phases += [mid, r]
                    done = True
                    break
            if not done:
                seq = lane_sequence(p, r, min_sep)
                if all(
                    segment_min_distance(x, y)[0] >= min_sep
                    for x, y in zip([p, *seq], [*seq, r], strict=True)
                ):
                    phases += [*seq, r]
                    done = True
            if not done:  # cannot happen for shapes that respect min_sep (kept as a guard)
                raise ShapeChangeError(
                    f"shapes[{q}]: changing from shapes[{q - 1}] brings vehicles {ids[i]!r} and "
                    f"{ids[j]!r} to {d:.3g} m (minimum separation {min_sep:.3g} m), and no "
                    "forward-first or right-first sequence avoids it"
                )
        index.append(len(phases) - 1)
    return phases, index

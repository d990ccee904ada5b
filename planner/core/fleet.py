"""Heterogeneous fleets: the team's common speed band from every member's envelope.

A formation flies at one structure speed, so its members must share a straight-and-level
airspeed that is admissible for each of them.  Member ``i`` can fly straight at any speed in
``[max(v_min, stall_margin * Vs), v_max]`` (:meth:`planner.core.envelope.Envelope.speed_min` at zero
turn rate); the team's band is the intersection.  An empty intersection means no formation of
these airframes exists: the mission is rejected (mission validation and the planners) with one
line naming the two members whose bands do not overlap and every member's band.
"""

from __future__ import annotations

from collections.abc import Sequence

from planner.core.envelope import Envelope


def straight_band(env: Envelope) -> tuple[float, float]:
    """Airspeeds (m/s) at which ``env`` may fly straight and level: (low, high)."""
    return float(env.speed_min(0.0)), float(env.v_max_mps)


def common_speed_band(envs: Sequence[Envelope]) -> tuple[float, float]:
    """The team's straight-flight band (low, high), m/s; empty when low > high."""
    bands = [straight_band(e) for e in envs]
    return max(b[0] for b in bands), min(b[1] for b in bands)


def no_common_speed(
    ids: Sequence[str], airframes: Sequence[str], envs: Sequence[Envelope], min_width: float = 0.0
) -> str | None:
    """One-line message when the members share no feasible speed band (None when they do).

    Args:
        ids: vehicle ids; airframes: their airframe names; envs: their envelopes (same order).
        min_width: smallest band width (m/s) that counts as shared (0: any overlap).
    """
    bands = [straight_band(e) for e in envs]
    if not bands:
        return None  # no members: nothing to share (the mission checks report it)
    lo_i = max(range(len(bands)), key=lambda i: bands[i][0])
    hi_i = min(range(len(bands)), key=lambda i: bands[i][1])
    lo, hi = bands[lo_i][0], bands[hi_i][1]
    if hi - lo >= min_width and hi >= lo:
        return None
    listing = ", ".join(
        f"{v} ({a}) [{b[0]:.3g}, {b[1]:.3g}]" for v, a, b in zip(ids, airframes, bands, strict=True)
    )
    return (
        f"vehicles {ids[lo_i]!r} ({airframes[lo_i]}, >= {lo:.3g} m/s) and {ids[hi_i]!r} "
        f"({airframes[hi_i]}, <= {hi:.3g} m/s) share no common feasible speed; "
        f"straight-flight bands: {listing} m/s"
    )

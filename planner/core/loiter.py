"""The failsafe loiter: a circle the envelope admits, joined on a tangent.

One implementation for the bridge (which commands it when a vehicle's link or planner fails)
and for the planner's model of a lost vehicle (leader-follower reassignment), so both describe
the same circle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from planner.core.envelope import Envelope


@dataclass(frozen=True)
class LoiterPlan:
    """A loiter the envelope admits.

    Attributes:
        radius_m: loiter radius, m.
        airspeed_mps: true airspeed to loiter at, m/s.
        bank_rad: the coordinated bank of that circle, rad.
    """

    radius_m: float
    airspeed_mps: float
    bank_rad: float


def safe_loiter_plan(env: Envelope, airspeed_mps: float, factor: float = 1.3) -> LoiterPlan:
    """A loiter circle for ``env`` near ``airspeed_mps``: radius at ``factor`` times the
    smallest admissible one (turn radius limit, bank limit and stall in the turn all hold)."""
    v = min(max(airspeed_mps, env.v_min_mps), env.v_max_mps)
    g = env.g_mps2
    r = factor * max(env.r_min_m, v * v / (g * math.tan(env.bank_max_rad)))
    # raise the speed until the stall-in-turn floor admits it (speed_min grows with omega)
    for _ in range(50):
        vmin = float(env.speed_min(v / r))
        if v >= vmin:
            break
        v = min(vmin * 1.02, env.v_max_mps)
        r = factor * max(env.r_min_m, v * v / (g * math.tan(env.bank_max_rad)))
    return LoiterPlan(r, v, math.atan(v * v / (g * r)))


def loiter_radius_at(env: Envelope, airspeed_mps: float, factor: float = 1.3) -> float:
    """Radius (m) of a loiter the envelope admits flown at exactly ``airspeed_mps`` (which the
    caller cannot change: a fallback the autopilot flies on its own at its last speed target).

    ``factor`` x the smallest radius the turn-radius and bank limits allow, widened until the
    stall-in-turn floor admits the speed (at most 8x; a speed at the bare stall-margin floor is
    admissible only on a straight line, so the widest circle is returned then).
    """
    v = min(max(airspeed_mps, env.v_min_mps), env.v_max_mps)
    r = factor * max(env.r_min_m, v * v / (env.g_mps2 * math.tan(env.bank_max_rad)))
    for _ in range(24):
        if v >= float(env.speed_min(v / r)):
            break
        r *= 1.1
    return r


def tangent_loiter_centre(
    north_m: float,
    east_m: float,
    course_rad: float,
    groundspeed_mps: float,
    turn_rate_rps: float,
    radius_m: float,
    ahead_s: float,
    ccw: bool = False,
) -> tuple[float, float]:
    """Centre (north, east) of a loiter of ``radius_m`` that the vehicle joins on a tangent: its
    position and course dead-reckoned ``ahead_s`` past the last telemetry (a steady turn at
    ``turn_rate_rps``), the centre ``radius_m`` to the right of that course (clockwise loiter),
    or to the left when ``ccw``.

    Why: a circle centred on the vehicle makes the autopilot turn out of it from the centre at
    its roll limit, which at cruise can be tighter than r_min (the c172p: 35 deg at 40 m/s is
    a 233 m circle, r_min 250 m); joined on a tangent, the loiter's own turn rate (radius
    ``factor`` x the smallest admissible) is about all it asks for.
    """
    dt = min(max(ahead_s, 0.0), 15.0)
    w = turn_rate_rps if math.isfinite(turn_rate_rps) else 0.0
    v = groundspeed_mps if math.isfinite(groundspeed_mps) else 0.0
    chi = course_rad + w * dt
    if abs(w) * dt < 1e-6:
        dn, de = v * dt * math.cos(course_rad), v * dt * math.sin(course_rad)
    else:  # the arc of a steady turn
        dn = v / w * (math.sin(chi) - math.sin(course_rad))
        de = v / w * (math.cos(course_rad) - math.cos(chi))
    side = -1.0 if ccw else 1.0
    return (
        north_m + dn - side * radius_m * math.sin(chi),
        east_m + de + side * radius_m * math.cos(chi),
    )


#: the bank (rad) below which a turn is "straight" for :func:`loiter_direction_ccw`
STRAIGHT_BANK_RAD = math.radians(3.0)


def loiter_direction_ccw(
    turn_rate_rps: float, airspeed_mps: float, g_mps2: float, previous_ccw: bool
) -> bool:
    """Whether a loiter joined from a turn at ``turn_rate_rps`` (rad/s, clockwise positive) and
    ``airspeed_mps`` should circle counter-clockwise: the way the aircraft already turns.

    Why: an autopilot taking over a left turn to fly a clockwise circle reverses its bank while
    the heading still swings left, leaves the tangent and captures the circle with a hard bank
    (real ArduPlane: -13 deg, then +29 deg, a turn inside r_min); joined the way it turns, the
    hand-over only eases the bank.  Below :data:`STRAIGHT_BANK_RAD` the direction does not matter
    and ``previous_ccw`` is kept, so the choice does not flip on noise.
    """
    if not (math.isfinite(turn_rate_rps) and math.isfinite(airspeed_mps)):
        return previous_ccw
    if abs(airspeed_mps * turn_rate_rps) < g_mps2 * math.tan(STRAIGHT_BANK_RAD):
        return previous_ccw
    return turn_rate_rps < 0

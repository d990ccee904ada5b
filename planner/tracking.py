"""Tracking a reference from measured state, with every setpoint inside the envelope.

The reference generators give each vehicle a feasible reference (position, heading, airspeed,
turn rate per sample). A real aircraft drifts off it (wind, model error, delays), so the
closed loop adds feedback: along-track error trims the airspeed, cross-track and course
errors trim the turn rate.  Errors are taken along the reference's **ground course** (the
plans carry the air heading; :func:`reference_crab` adds the wind correction angle the plan
flies), so a vehicle on the path in wind gets no correction.  The correction is then
projected back into the envelope, in this order, so the promise "every setpoint sent is
feasible" holds for the corrected command too:

1. airspeed rate-limited by ``accel_max`` from the previous command, then clipped to
   ``[v_min, v_max]``;
2. turn rate rate-limited by ``turn_accel_max``, then clipped to ``turn_rate_max(V)``
   (bank, radius and the stall load factor at the commanded speed);
3. if the clipped turn rate still needs more speed than commanded (stall with load factor),
   the turn rate is reduced further, never the stall floor.

Because of the projection, :func:`planner.core.envelope.admissibility` on the stream of commands
finds no violation (a test checks this over random errors).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.core.envelope import Envelope
from planner.core.frames import wrap_pi
from planner.core.plan import Track


@dataclass(frozen=True)
class TrackingGains:
    """Feedback gains of the reference tracker.

    Attributes:
        k_along_per_s: airspeed correction per metre of along-track error, (m/s)/m.
        k_heading_per_s: turn-rate correction per radian of heading error, 1/s.
        max_speed_trim_mps: largest airspeed correction, m/s.
        max_cross_angle_rad: largest intercept angle used against cross-track error, rad.
        cross_track_distance_m: cross-track error at which the intercept angle is ~76 % of
            its maximum (tanh scale), m.
        speed_lead_s, turn_lead_s, altitude_lead_s: feed-forward preview: the reference's
            airspeed, turn rate and altitude are taken this far after the command time, to
            make up for the autopilot's lag in following them (0: none), s.
        limit_fraction: the feedback may take the turn rate only to this fraction of the
            envelope's limit at the commanded speed (the reference itself keeps its full
            value): an autopilot overshoots a command by a few percent, and a command right
            at the limit then flies a turn tighter than r_min (seen in JSBSim closed loop).
    """

    k_along_per_s: float = 0.08
    k_heading_per_s: float = 0.35
    max_speed_trim_mps: float = 6.0
    max_cross_angle_rad: float = math.radians(25.0)
    cross_track_distance_m: float = 120.0
    limit_fraction: float = 0.9
    speed_margin_mps: float = 0.0
    speed_lead_s: float = 0.0
    turn_lead_s: float = 0.0
    altitude_lead_s: float = 0.0


#: Gains for flying real autopilots closed loop (``skyform sim`` / ``skyform fly``), tuned in
#: JSBSim lock-step flights of the c172p examples through the ArduPlane SITL: the speed and
#: altitude loops behind GUIDED_CHANGE_SPEED / _ALTITUDE lag their targets by ~2 s and ~5 s
#: (throttle PI; TECS-like altitude loop at 0.15 1/s), so the reference is previewed by that
#: much (pairwise-distance RMS of the formation example 1.6 -> 1.1 m, altitude error RMS of the
#: radar example 2-3 -> 0.8 m); the feedback is kept to 80 % of the turn-rate limit because
#: the c172p's lightly damped Dutch roll overshoots a commanded turn by ~10 % (with 90 % the
#: flown radius came within 3 m of r_min).  The bare defaults suit an ideal follower.
AUTOPILOT_GAINS = TrackingGains(
    speed_lead_s=2.0, altitude_lead_s=5.0, limit_fraction=0.8, speed_margin_mps=1.0
)


@dataclass(frozen=True)
class Measured:
    """Measured vehicle state used for feedback (local frame, SI).

    Attributes:
        t_s: time of the measurement, s (mission clock).
        north_m, east_m: position, m.
        course_rad: ground-track course, clockwise from north, rad.
        heading_rad: heading, rad (used when ground speed is too low for a course).
        airspeed_mps: true airspeed, m/s.
    """

    t_s: float
    north_m: float
    east_m: float
    course_rad: float
    heading_rad: float
    airspeed_mps: float


@dataclass(frozen=True)
class Setpoint:
    """One command for the autopilot.

    Attributes:
        t_s: time the setpoint is for, s.
        airspeed_mps: commanded true airspeed, m/s.
        turn_rate_rps: commanded turn rate, rad/s (positive = right).
        up_m: commanded altitude in the local frame, m.
        along_error_m: reference minus measured, along the reference's ground course, m.
        cross_error_m: measured minus reference, to the right of the reference's ground
            course, m.
    """

    t_s: float
    airspeed_mps: float
    turn_rate_rps: float
    up_m: float
    along_error_m: float
    cross_error_m: float


def reference_at(track: Track, t_s: float) -> tuple[float, float, float, float, float, float]:
    """Interpolate (north, east, up, heading, airspeed, turn_rate) of ``track`` at ``t_s``.

    Times outside the track hold the end samples; headings are interpolated on the circle.
    """
    t = track.t_s
    if t_s <= t[0]:
        i, f = 0, 0.0
    elif t_s >= t[-1]:
        i, f = len(t) - 2, 1.0
    else:
        i = int(np.searchsorted(t, t_s, side="right") - 1)
        f = float((t_s - t[i]) / (t[i + 1] - t[i]))
    i = max(i, 0)
    j = min(i + 1, len(t) - 1)

    def lerp(a: np.ndarray) -> float:
        return float(a[i] + f * (a[j] - a[i]))

    dh = float(wrap_pi(track.heading_rad[j] - track.heading_rad[i]))
    heading = float(track.heading_rad[i] + f * dh)
    return (
        lerp(track.north_m),
        lerp(track.east_m),
        lerp(track.up_m),
        heading,
        lerp(track.airspeed_mps),
        lerp(track.turn_rate_rps),
    )


def reference_crab(track: Track, t_s: float) -> float:
    """Ground course minus air heading of ``track`` near ``t_s`` (the wind correction angle the
    plan flies), rad: the direction of the interval's chord minus its mid heading (0 for a
    stationary interval).  Plans carry the air heading; the tracker steers the ground course."""
    t = track.t_s
    i = int(np.clip(np.searchsorted(t, t_s, side="right") - 1, 0, len(t) - 2))
    j = i + 1
    dn = float(track.north_m[j] - track.north_m[i])
    de = float(track.east_m[j] - track.east_m[i])
    if math.hypot(dn, de) < 1e-9:
        return 0.0
    h0 = float(track.heading_rad[i])
    mid = h0 + 0.5 * float(wrap_pi(track.heading_rad[j] - h0))
    return float(wrap_pi(math.atan2(de, dn) - mid))


class Tracker:
    """Per-vehicle reference tracker producing envelope-feasible setpoints.

    Keeps the previous command so rate limits hold between consecutive setpoints.
    """

    def __init__(
        self,
        envelope: Envelope,
        track: Track,
        gains: TrackingGains | None = None,
        last: Setpoint | None = None,
    ) -> None:
        self.env = envelope
        self.track = track
        self.gains = gains or TrackingGains()
        # ``last``: the command the vehicle flies before the first update (e.g. the bridge's
        # hold at the current speed), so the rate limits also hold across the hand-over
        self._last: Setpoint | None = last

    @property
    def last(self) -> Setpoint | None:
        """The previous setpoint, or None before the first."""
        return self._last

    def update(self, m: Measured, t_cmd_s: float | None = None) -> Setpoint:
        """Setpoint for time ``t_cmd_s`` (default ``m.t_s``) from the measurement ``m``."""
        g = self.gains
        t = m.t_s if t_cmd_s is None else t_cmd_s
        n_ref, e_ref, up_ref, h_ref, v_ref, w_ref = reference_at(self.track, m.t_s)
        # errors and steering along the reference's ground course (its heading is through the
        # air: in wind, steering the measured course onto the heading would fly off the path)
        chi_ref = h_ref + reference_crab(self.track, m.t_s)
        dn, de = n_ref - m.north_m, e_ref - m.east_m
        ch, sh = math.cos(chi_ref), math.sin(chi_ref)
        along = dn * ch + de * sh  # > 0: the reference is ahead of us
        cross = -(-dn * sh + de * ch)  # > 0: we are right of the reference line

        # feed-forward at the command time plus the preview (position errors at the
        # measurement's time, so a late measurement is not mistaken for a tracking error)
        if g.speed_lead_s or t != m.t_s:
            v_ref = reference_at(self.track, t + g.speed_lead_s)[4]
        if g.turn_lead_s or t != m.t_s:
            w_ref = reference_at(self.track, t + g.turn_lead_s)[5]
        if g.altitude_lead_s or t != m.t_s:
            up_ref = reference_at(self.track, t + g.altitude_lead_s)[2]
        v_cmd = v_ref + float(
            np.clip(g.k_along_per_s * along, -g.max_speed_trim_mps, g.max_speed_trim_mps)
        )
        if g.speed_margin_mps:
            lo = min(self.env.v_min_mps + g.speed_margin_mps, v_ref)
            hi = max(self.env.v_max_mps - g.speed_margin_mps, v_ref)
            v_cmd = min(max(v_cmd, lo), hi)
        # Intercept: steer towards a course that closes the cross-track error smoothly.
        intercept = -g.max_cross_angle_rad * math.tanh(cross / g.cross_track_distance_m)
        course_err = float(wrap_pi(chi_ref + intercept - m.course_rad))
        w_cmd = w_ref + g.k_heading_per_s * course_err
        w_cap = max(g.limit_fraction * float(self.env.turn_rate_max(v_cmd)), abs(w_ref))
        # the autopilot banks for the turn rate at the speed it flies (measured), so a turn
        # rate admissible at the commanded speed flies tighter than r_min while the aircraft
        # is still slower (seen rejoining a plan after a bridge restart): cap it there too
        v_meas = m.airspeed_mps
        if math.isfinite(v_meas) and v_meas > 0.0:
            env = self.env
            w_flown = min(v_meas / env.r_min_m, env.g_mps2 * math.tan(env.bank_max_rad) / v_meas)
            w_cap = min(w_cap, w_flown)
        w_cmd = float(np.clip(w_cmd, -w_cap, w_cap))

        v_cmd, w_cmd = self._project(t, v_cmd, w_cmd)
        sp = Setpoint(t, v_cmd, w_cmd, up_ref, along, cross)
        self._last = sp
        return sp

    def _project(self, t: float, v: float, w: float) -> tuple[float, float]:
        """Project (V, omega) into the envelope and the rate limits from the last command."""
        return project_setpoint(self.env, self._last, t, v, w)


def project_setpoint(
    env: Envelope, last: Setpoint | None, t: float, v: float, w: float
) -> tuple[float, float]:
    """Project a wanted (airspeed m/s, turn rate rad/s) at time ``t`` (s) into ``env``.

    ``last`` is the previous command (None for the first): its rate limits hold between the two
    (the steps of the module docstring). Shared by :class:`Tracker` and the leader-follower
    laws (:mod:`planner.problems.leader_follower.controller`), so every closed-loop command goes
    through one
    projection.
    """
    # Keep a sliver inside the limits so float rounding never crosses them.
    shrink = 1.0 - 1e-6
    if last is not None:
        dt = t - last.t_s
        if dt > 0:
            dv = env.accel_max_mps2 * dt * shrink
            dw = env.turn_accel_max_rps2 * dt * shrink
            v = float(np.clip(v, last.airspeed_mps - dv, last.airspeed_mps + dv))
            w = float(np.clip(w, last.turn_rate_rps - dw, last.turn_rate_rps + dw))
        else:
            return last.airspeed_mps, last.turn_rate_rps
    v = float(np.clip(v, env.v_min_mps, env.v_max_mps))
    if last is not None:
        # A slower speed lowers the turn-rate limit; if that limit would force the turn rate
        # down faster than turn_accel_max allows, give up part of the speed change instead.
        # The previous speed always works (its turn rate was inside its limit).
        w_floor = abs(last.turn_rate_rps) - env.turn_accel_max_rps2 * (t - last.t_s)
        for v_try in np.linspace(v, last.airspeed_mps, 17):
            if float(env.turn_rate_max(v_try)) * shrink >= w_floor:
                v = float(v_try)
                break
        else:
            v = last.airspeed_mps
    w_max = float(env.turn_rate_max(v)) * shrink
    w = float(np.clip(w, -w_max, w_max))
    return v, w

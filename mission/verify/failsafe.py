"""Did the failsafe loiter every vehicle whose link went down, and only those?  From the tlog.

The bridge's failsafe (:mod:`autopilot_bridge.failsafe`) declares a vehicle lost and loiters it
when no position (GLOBAL_POSITION_INT) has *arrived* for ``telemetry_timeout_s`` (1.5 s).  A
flight log records every frame the bridge received, in arrival order, and each position carries
the vehicle's clock (``time_boot_ms``; in a ``skyform sim`` flight that is plan time).  A frame
sent at ``t`` arrives at ``t + delay + u`` with ``0 <= u <= spread`` (jitter, plus the hold of a
reordered datagram), so between two consecutive arrivals of positions stamped ``t_k`` and
``t_k+1`` the bridge heard nothing for ``t_k+1 - t_k`` +- ``spread``.  The failsafe must therefore

* have fired (kind ``telemetry``) for every gap longer than ``timeout + spread + slack``, at a
  time within ``[t_k + delay + timeout, t_k + delay + spread + timeout + slack]``, unless it had
  fired already or the guidance ended first;
* never have fired on telemetry without a gap longer than ``timeout - spread - slack``;

(``slack``: the lock step's control tick and the simulation's service period).  The check
judges the log only (the arrival order and clock of every position), plus the failsafe events
of the report; :mod:`mission.linkcheck` reads both from a ``skyform sim`` output folder.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

#: the lock step checks the failsafe once per control tick, after a 25 ms service period, s
DEFAULT_SLACK_S = 0.15


@dataclass(frozen=True)
class Gap:
    """A stretch without an arriving position.

    Attributes:
        vehicle: vehicle id.
        start_s: vehicle time of the last position before the gap, s.
        length_s: vehicle-time difference to the next position that arrived (to the end of
            the guidance when none did), s.
        closed: a position arrived after it during the guidance.
    """

    vehicle: str
    start_s: float
    length_s: float
    closed: bool


@dataclass
class FailsafeCheck:
    """The verdict of :func:`check_failsafe`.

    Attributes:
        gaps: every gap longer than ``timeout - spread - slack`` before each vehicle's loss.
        required: gaps the failsafe had to act on (per the module docstring).
        fired: vehicle id -> vehicle time of its telemetry failsafe, s.
        problems: one line per missed, late, early or unexplained failsafe (empty: all good).
        longest_s: vehicle id -> longest gap between arriving positions during its guided
            flight (up to its loss), s.
    """

    gaps: list[Gap] = field(default_factory=list)
    required: list[Gap] = field(default_factory=list)
    fired: dict[str, float] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)
    longest_s: dict[str, float] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """True when the failsafe acted exactly when it had to."""
        return not self.problems


def check_failsafe(
    positions: Mapping[str, Sequence[float]],
    losses: list[Any],
    t_guided_s: float,
    t_end_s: float,
    delay_s: float = 0.0,
    spread_s: float = 0.0,
    timeout_s: float = 1.5,
    slack_s: float = DEFAULT_SLACK_S,
) -> FailsafeCheck:
    """Judge the telemetry failsafe of a flight against its log (see the module docstring).

    Args:
        positions: vehicle id -> vehicle time (``time_boot_ms``), s, of every position the log
            received from it, in arrival order (:func:`mission.linkcheck.position_times`).
        losses: the failsafe events (:class:`autopilot_bridge.LossEvent`, with
            ``vehicle_t_s``; or dicts with ``vehicle``, ``kind``, ``t_s``).
        t_guided_s, t_end_s: vehicle time the guidance began and ended, s.
        delay_s: the link's one-way delay, s.
        spread_s: extra delay a datagram may get (jitter, plus the reorder hold), s.
        timeout_s: the failsafe's telemetry timeout, s.
        slack_s: detection granularity, s.
    """
    res = FailsafeCheck()
    fired: dict[str, float] = {}
    for ev in losses:
        vid, kind, t = (
            (ev["vehicle"], ev["kind"], ev["t_s"])
            if isinstance(ev, dict)
            else (ev.vehicle, ev.kind, ev.vehicle_t_s)
        )
        if kind == "telemetry" and t is not None:
            fired[vid] = float(t)
        elif kind != "telemetry":
            res.problems.append(f"vehicle {vid}: {kind} failsafe (a link fault explains none)")
    res.fired = dict(fired)
    low = timeout_s - spread_s - slack_s
    high = timeout_s + spread_s + slack_s
    for vid, times in positions.items():
        t_lost = fired.get(vid, math.inf)
        horizon = min(t_end_s, t_lost)
        # arrivals during the guidance (a position sent before it may arrive in it)
        arr = [t for t in times if t >= t_guided_s - delay_s - spread_s - 1.0]
        gaps: list[Gap] = []
        longest = 0.0
        prev = None
        closed = False
        for t in arr:
            if prev is not None:
                if prev > horizon + 1e-9:
                    closed = True
                    break
                # the gap that ends after the horizon is the one the failsafe acted on
                longest = max(longest, t - prev)
                if t - prev > low:
                    gaps.append(Gap(vid, prev, t - prev, True))
            prev = t if prev is None else max(prev, t)
        if prev is not None and not closed and t_end_s - prev > low:
            gaps.append(Gap(vid, prev, t_end_s - prev, False))  # open at the end of guidance
        res.longest_s[vid] = longest
        res.gaps.extend(gaps)
        for g in gaps:
            fire_lo = g.start_s + delay_s + timeout_s
            fire_hi = fire_lo + spread_s + slack_s
            must = g.length_s > high and fire_hi < t_end_s
            if must:
                res.required.append(g)
            if vid in fired and fire_lo - slack_s <= fired[vid] <= fire_hi:
                break  # this gap explains the failsafe
            if must:
                res.problems.append(
                    f"vehicle {vid}: no telemetry from t = {g.start_s:.2f} s for "
                    f"{g.length_s:.2f} s, but no failsafe by t = {fire_hi:.2f} s"
                )
                break
        else:
            if vid in fired:
                res.problems.append(
                    f"vehicle {vid}: telemetry failsafe at t = {fired[vid]:.2f} s without a "
                    f"gap of more than {low:.2f} s before it (longest {longest:.2f} s)"
                )
    return res

"""Deterministic wind fields for planning (the seed-001 "spatiotemporal flowfield", horizontal).

``w(up, t) = w0 + G (up - up_ref) + sum_k A_k sin(2 pi t / T_k + phi_k)``: a steady part, a
linear altitude shear and sinusoidal gusts in time, all horizontal (north, east), m/s.  The
planner knows the field exactly (it is part of the mission), so vehicles plan in airspeed:
air velocity = ground velocity - w.  :meth:`WindField.bound` gives the largest wind speed over an
altitude band (``f_M`` of the seed), used for feasibility checks at build time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planner.core.spec import WindSpec

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class WindField:
    """A horizontal wind field of altitude and time.

    Attributes:
        north_mps, east_mps: steady part, m/s.
        variation: ``(north_mps, east_mps, period_s, phase_rad)`` sinusoidal terms.
        gradient: ``(north_per_s, east_per_s, ref_up_m)`` linear shear with altitude, or None.
    """

    north_mps: float = 0.0
    east_mps: float = 0.0
    variation: tuple[tuple[float, float, float, float], ...] = ()
    gradient: tuple[float, float, float] | None = None

    @classmethod
    def from_spec(cls, spec: WindSpec | None) -> WindField:
        """The field of a mission's wind (calm for None)."""
        if spec is None:
            return cls()
        return cls(
            float(spec.north_mps),
            float(spec.east_mps),
            tuple(tuple(float(x) for x in v) for v in spec.variation),  # type: ignore[misc]
            None if spec.gradient is None else tuple(float(x) for x in spec.gradient),  # type: ignore[arg-type]
        )

    @property
    def steady(self) -> bool:
        """True when the wind is constant in space and time."""
        return not self.variation and self.gradient is None

    def at(self, up_m: float, t_s: float) -> tuple[float, float]:
        """Wind (north, east), m/s, at altitude ``up_m`` and time ``t_s`` (scalar, fast)."""
        n, e = self.north_mps, self.east_mps
        if self.gradient is not None:
            gn, ge, ref = self.gradient
            n += gn * (up_m - ref)
            e += ge * (up_m - ref)
        for an, ae, period, ph in self.variation:
            s = math.sin(2.0 * math.pi * t_s / period + ph)
            n += an * s
            e += ae * s
        return n, e

    def sample(self, up_m: ArrayLike, t_s: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Vectorised :meth:`at` (broadcasting), m/s."""
        up = np.asarray(up_m, dtype=float)
        t = np.asarray(t_s, dtype=float)
        n = np.full(np.broadcast(up, t).shape, self.north_mps)
        e = np.full_like(n, self.east_mps)
        if self.gradient is not None:
            gn, ge, ref = self.gradient
            n = n + gn * (up - ref)
            e = e + ge * (up - ref)
        for an, ae, period, ph in self.variation:
            s = np.sin(2.0 * math.pi * t / period + ph)
            n = n + an * s
            e = e + ae * s
        return n, e

    def bound(self, up_lo_m: float, up_hi_m: float) -> float:
        """An upper bound of |w| (m/s) over altitudes [up_lo_m, up_hi_m] and all times."""
        best = 0.0
        for up in (up_lo_m, up_hi_m):  # |w| is convex in up: the ends bound it
            n, e = self.north_mps, self.east_mps
            if self.gradient is not None:
                gn, ge, ref = self.gradient
                n += gn * (up - ref)
                e += ge * (up - ref)
            amp = sum(math.hypot(an, ae) for an, ae, _, _ in self.variation)
            best = max(best, math.hypot(n, e) + amp)
        return best

    def max_rate(self) -> float:
        """An upper bound of |dw/dt| at a fixed altitude, m/s^2."""
        return sum(
            2.0 * math.pi / period * math.hypot(an, ae) for an, ae, period, _ in self.variation
        )

    def plan_extras(self) -> dict[str, Any] | None:
        """The plan's ``wind`` extras (docs/plan-format.md), or None when calm: the steady part
        (m/s) and, for a field varying with time or altitude (which ``skyform verify``
        evaluates at every sample), its ``variation`` and ``gradient`` too."""
        if not self.steady:
            return {
                "north_mps": self.north_mps,
                "east_mps": self.east_mps,
                "variation": [list(v) for v in self.variation],
                "gradient": None if self.gradient is None else list(self.gradient),
            }
        if self.north_mps or self.east_mps:
            return {"north_mps": self.north_mps, "east_mps": self.east_mps}
        return None

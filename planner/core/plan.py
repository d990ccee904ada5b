"""The plan: what the planner hands to the bridge, the verifier and replay (``skyform.plan/1``).

Pure data, no I/O: reading and writing the JSON file lives in :mod:`mission.planfile`.
Arrays are SI with units in the names; heading is clockwise from true north, turn rate is
d(heading)/dt (positive = right turn); positions are in the local tangent plane at ``origin``
(north, east, up).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.core.envelope import Envelope, admissibility

SCHEMA = "skyform.plan/1"

#: The per-sample arrays every track carries, in file order.
TRACK_ARRAYS = (
    "t_s",
    "north_m",
    "east_m",
    "up_m",
    "heading_rad",
    "airspeed_mps",
    "turn_rate_rps",
)


@dataclass(frozen=True)
class Track:
    """Equal-length sample arrays of one vehicle (or of a virtual agent such as the phantom).

    Attributes:
        t_s: sample times, s, strictly increasing.
        north_m, east_m, up_m: position in the local tangent plane, m.
        heading_rad: heading clockwise from true north, rad.
        airspeed_mps: true airspeed, m/s.
        turn_rate_rps: d heading / dt, rad/s, positive = right turn.
    """

    t_s: NDArray[np.float64]
    north_m: NDArray[np.float64]
    east_m: NDArray[np.float64]
    up_m: NDArray[np.float64]
    heading_rad: NDArray[np.float64]
    airspeed_mps: NDArray[np.float64]
    turn_rate_rps: NDArray[np.float64]

    def __post_init__(self) -> None:
        n = None
        for name in TRACK_ARRAYS:
            arr = np.asarray(getattr(self, name), dtype=float)
            object.__setattr__(self, name, arr)
            if arr.ndim != 1:
                raise ValueError(f"{name}: must be a 1-D array")
            if n is None:
                n = arr.size
            elif arr.size != n:
                raise ValueError(f"{name}: length {arr.size} differs from t_s length {n}")

    def __len__(self) -> int:
        return int(self.t_s.size)

    def to_dict(self) -> dict[str, list[float]]:
        """JSON-ready dict of the arrays."""
        return {name: getattr(self, name).tolist() for name in TRACK_ARRAYS}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Track:
        """Build from a dict holding at least :data:`TRACK_ARRAYS`."""
        return cls(**{name: np.asarray(d[name], dtype=float) for name in TRACK_ARRAYS})


@dataclass(frozen=True)
class VehiclePlan:
    """One vehicle's reference.

    Attributes:
        id: mission vehicle id.
        sysid: MAVLink system id (1-254).
        airframe: airframe name (or "custom").
        envelope: the limits the planner used.
        track: the reference samples.
    """

    id: str
    sysid: int
    airframe: str
    envelope: Envelope
    track: Track


@dataclass(frozen=True)
class Plan:
    """A whole plan.

    Attributes:
        mission: mission name.
        origin: {"lat_deg", "lon_deg", "alt_m"} of the local tangent plane.
        dt_s: sample period, s.
        vehicles: per-vehicle references, in mission order.
        extras: problem-specific blocks (e.g. ``phantom``, ``radars``, ``offsets``), JSON-ready.
    """

    mission: str
    origin: dict[str, float]
    dt_s: float
    vehicles: list[VehiclePlan]
    extras: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict in the ``skyform.plan/1`` layout."""
        out: dict[str, Any] = {
            "schema": SCHEMA,
            "mission": self.mission,
            "origin": dict(self.origin),
            "dt_s": float(self.dt_s),
            "vehicles": [
                {
                    "id": v.id,
                    "sysid": int(v.sysid),
                    "airframe": v.airframe,
                    "envelope": v.envelope.to_dict(),
                    **v.track.to_dict(),
                }
                for v in self.vehicles
            ],
        }
        for k, val in self.extras.items():
            if k in out:
                raise ValueError(f"extras key {k!r} collides with a required plan field")
            out[k] = val
        return out


def inadmissible_samples(plan: Plan) -> int:
    """Samples of ``plan`` that :func:`planner.core.envelope.admissibility` rejects, over all
    vehicles (0 for a plan that keeps skyform's promise)."""
    bad = 0
    for v in plan.vehicles:
        tr = v.track
        a = admissibility(v.envelope, tr.t_s, tr.airspeed_mps, tr.turn_rate_rps)
        bad += int(np.count_nonzero(~a.ok))
    return bad


@dataclass(frozen=True)
class Approach:
    """The closest approach of any two vehicles sampled on one time grid.

    Attributes:
        distance_m: smallest 3-D distance at a sample, m (inf with fewer than two vehicles).
        between: indices of the two vehicles, ``(-1, -1)`` with fewer than two.
        t_s: time of that sample, s.
        lower_bound_m: a bound below the distance between samples too: the relative position
            moves along a chord between samples, so each interval stays above
            ``min(d_k, d_k+1) - |chord| / 2``, m.
        bound_between: the two vehicles whose interval sets ``lower_bound_m``.
    """

    distance_m: float
    between: tuple[int, int]
    t_s: float
    lower_bound_m: float
    bound_between: tuple[int, int]


def closest_approach(
    t_s: NDArray[np.float64],
    north_m: NDArray[np.float64],
    east_m: NDArray[np.float64],
    up_m: NDArray[np.float64],
) -> Approach:
    """Closest approach over ``(K, N)`` position arrays (K samples at ``t_s``, N vehicles), m;
    vectorised over the samples and the partners of each vehicle."""
    p = np.stack([north_m, east_m, up_m], axis=-1)
    n = p.shape[1]
    dist, pair, t_at = np.inf, (-1, -1), 0.0
    lb, lb_pair = np.inf, (-1, -1)
    for i in range(n - 1):
        rel = p[:, i + 1 :, :] - p[:, i : i + 1, :]  # (K, N-i-1, 3)
        d = np.linalg.norm(rel, axis=-1)
        k, j = np.unravel_index(int(np.argmin(d)), d.shape)
        if d[k, j] < dist:
            dist, pair, t_at = float(d[k, j]), (i, i + 1 + int(j)), float(t_s[k])
        if d.shape[0] > 1:
            chord = np.linalg.norm(np.diff(rel, axis=0), axis=-1)
            low = np.minimum(d[:-1], d[1:]) - 0.5 * chord
        else:
            low = d
        m = int(np.argmin(low))
        if low.flat[m] < lb:
            lb, lb_pair = float(low.flat[m]), (i, i + 1 + m % low.shape[1])
    return Approach(dist, pair, t_at, lb, lb_pair)

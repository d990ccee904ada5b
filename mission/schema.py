"""The mission file schema (YAML) and its conversion to :class:`planner.core.spec.MissionSpec`.

Layout and every constraint are documented in ``docs/mission-format.md``. Validation runs in
two phases, and every problem of both phases is reported at once:

1. structure (pydantic v2, strict types, unknown keys forbidden, finite numbers only);
2. meaning (airframe known, envelope consistent, ids/sysids unique, offsets naming exactly the
   vehicles, ...), run on every part that passed phase 1.

Each problem becomes one ``FILE:LINE: path.to.field: message`` line (:mod:`mission.errors`).
Units at this boundary carry their names (``heading_deg``, ``bank_max_deg``); the
:class:`~planner.core.spec.MissionSpec` produced is SI (rad).
"""

from __future__ import annotations

import difflib
import math
import os
import stat
from dataclasses import fields as dc_fields
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from autopilot_bridge.connection import parse_connection
from mission.errors import InputError, Problem
from mission.loader import NodePath, YamlDocument, field_path, line_of, load_yaml, parse_yaml
from planner.core.airframes import AIRFRAMES, Airframe
from planner.core.envelope import Envelope
from planner.core.spec import InitialState, MissionSpec, VehicleSpec, WindSpec

#: The airframe name that means "the envelope block gives every limit".
CUSTOM = "custom"

#: Envelope fields a ``custom`` airframe (and the radar phantom) must give.
ENVELOPE_REQUIRED = (
    "v_stall_mps",
    "v_min_mps",
    "v_max_mps",
    "bank_max_deg",
    "r_min_m",
    "accel_max_mps2",
    "turn_accel_max_rps2",
)


def resolve_airframe(name: str) -> Airframe:
    """The airframe called ``name`` (default envelope and its source).

    Raises:
        KeyError: unknown name; the message lists the known airframes.
    """
    try:
        return AIRFRAMES[name]
    except KeyError:
        pass
    derived = _derived_airframes()
    if name in derived:
        return derived[name]
    known = ", ".join(known_airframes())
    raise KeyError(f"unknown airframe {name!r} (known: {known}, or {CUSTOM!r})") from None


def _derived_airframes() -> dict[str, Airframe]:
    """Airframes from the envelope cache of ``skyform envelope`` (sim/data/envelopes.json).

    The curated table (planner.core.airframes) wins for names in both; an unreadable cache counts as
    empty here (``skyform envelope --cached`` reports what is wrong with it).
    """
    from sim.envelope_derive import load_cache

    try:
        cache = load_cache()
    except ValueError:
        return {}
    out: dict[str, Airframe] = {}
    for n, d in cache.items():
        try:
            out[n] = Airframe(n, d.as_envelope(), d.cruise_mps, d.source)
        except (TypeError, ValueError):
            continue  # an inconsistent cached entry is not an airframe
    return out


def known_airframes() -> list[str]:
    """Names accepted in ``vehicles[].airframe`` (besides ``custom``)."""
    return sorted(set(AIRFRAMES) | set(_derived_airframes()))


# --- structure (phase 1) --------------------------------------------------------------------


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False, frozen=True)


Finite = float
Positive = Annotated[float, Field(gt=0)]


class Origin(_Model):
    """Geodetic origin of the local tangent plane (north/east/up)."""

    lat_deg: Annotated[float, Field(ge=-90, le=90)]
    lon_deg: Annotated[float, Field(ge=-180, le=180)]
    alt_m: Annotated[float, Field(ge=-500, le=20000)]


class EnvelopeIn(_Model):
    """Envelope limits as written in a mission file (all optional: overrides)."""

    v_stall_mps: Finite | None = None
    v_min_mps: Finite | None = None
    v_max_mps: Finite | None = None
    bank_max_deg: Finite | None = None
    r_min_m: Finite | None = None
    accel_max_mps2: Finite | None = None
    turn_accel_max_rps2: Finite | None = None
    stall_margin: Finite | None = None
    climb_rate_max_mps: Finite | None = None
    flight_path_angle_max_deg: Finite | None = None
    vertical_accel_max_mps2: Finite | None = None

    def given(self) -> dict[str, float]:
        """The fields actually given (not None)."""
        return {k: v for k, v in self.model_dump().items() if v is not None}


class Initial(_Model):
    """A vehicle's state at t = 0 (local frame, heading in degrees)."""

    north_m: Finite
    east_m: Finite
    up_m: Finite
    heading_deg: Annotated[float, Field(ge=-360, le=360)]
    airspeed_mps: Positive


class Vehicle(_Model):
    """One vehicle of the team."""

    id: Annotated[str, Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_-]{0,31}$")]
    sysid: Annotated[int, Field(ge=1, le=254)]
    airframe: Annotated[str, Field(min_length=1)]
    envelope: EnvelopeIn | None = None
    initial: Initial
    link: Annotated[str, Field(min_length=1, max_length=256)]
    signing_key_file: Annotated[str, Field(min_length=1, max_length=4095)] | None = None


class Turbulence(_Model):
    """Turbulence of the simulator (``sim.vehicle``); unset keys take the simulator's defaults.

    An empty block means no turbulence, as does ``sigma_mps: 0``.
    """

    sigma_mps: Annotated[float, Field(ge=0, le=30)] | None = None
    sigma_w_mps: Annotated[float, Field(ge=0, le=30)] | None = None
    length_m: Annotated[float, Field(gt=0, le=10000)] | None = None

    def given(self) -> dict[str, float]:
        """The fields actually given (not None)."""
        return {k: v for k, v in self.model_dump().items() if v is not None}


class WindVariation(_Model):
    """A sinusoidal gust added to the steady wind: ``(north, east) sin(2 pi t/period + phase)``."""

    north_mps: Annotated[float, Field(ge=-50, le=50)] = 0.0
    east_mps: Annotated[float, Field(ge=-50, le=50)] = 0.0
    period_s: Annotated[float, Field(ge=1, le=86400)]
    phase_deg: Annotated[float, Field(ge=-360, le=360)] = 0.0


class WindGradient(_Model):
    """Linear wind shear with altitude: the wind changes by ``(north, east) * (up - ref_up_m)``."""

    north_per_s: Annotated[float, Field(ge=-0.1, le=0.1)] = 0.0
    east_per_s: Annotated[float, Field(ge=-0.1, le=0.1)] = 0.0
    ref_up_m: Finite = 0.0


class Wind(_Model):
    """Steady wind (the direction it blows towards) and turbulence settings, optionally with a
    deterministic time-varying part (``variation``) and altitude shear (``gradient``)."""

    north_mps: Annotated[float, Field(ge=-100, le=100)] = 0.0
    east_mps: Annotated[float, Field(ge=-100, le=100)] = 0.0
    turbulence: Turbulence = Field(default_factory=Turbulence)
    variation: list[WindVariation] = Field(default_factory=list)
    gradient: WindGradient | None = None


class Point2(_Model):
    """A horizontal point of the local frame."""

    north_m: Finite
    east_m: Finite


class FormationWaypoint(_Model):
    """A waypoint of a formation: horizontal position, optionally the altitude to fly to."""

    north_m: Finite
    east_m: Finite
    up_m: Finite | None = None


class Point3(_Model):
    """A point of the local frame."""

    north_m: Finite
    east_m: Finite
    up_m: Finite


class Slot(_Model):
    """A vehicle's slot in the formation's structure frame (forward along its heading)."""

    forward_m: Finite
    right_m: Finite


class Shape(_Model):
    """A formation shape, the target from waypoint ``from_waypoint`` on."""

    from_waypoint: Annotated[int, Field(ge=0)]
    offsets: dict[str, Slot]


#: Smallest planning step, s: 20 Hz is finer than any autopilot's guidance loop needs (plans are
#: resampled for the trackers); below it planning time and plan size only grow.
DT_MIN_S = 0.05
#: Most planning steps a mission may ask for (``duration_max_s / dt_s``): an hour at 0.1 s.
#: Planning runs ~1-3 ms per step, so this bounds ``skyform plan`` to a minute or two and the
#: plan file to well under :data:`mission.planfile.MAX_PLAN_BYTES` for any fleet size validate
#: accepts.
MAX_STEPS = 36_000
#: Most vehicle-samples (vehicles x planning steps) a mission may ask for: its plan file stays
#: under :data:`mission.planfile.MAX_PLAN_BYTES` (32 MiB at ~200 bytes per vehicle-sample).
MAX_VEHICLE_SAMPLES = 150_000


class _Timed(_Model):
    dt_s: Annotated[float, Field(ge=DT_MIN_S, le=2.0)]
    duration_max_s: Annotated[float, Field(gt=0, le=86400)]


class _Formation(_Timed):
    cruise_mps: Positive
    acceptance_radius_m: Positive
    waypoints: Annotated[list[FormationWaypoint], Field(min_length=1)]


class RigidFormation(_Formation):
    """Fly the vehicles as a rigid virtual structure through waypoints."""

    type: Literal["rigid_formation"]
    offsets: dict[str, Slot]


class Reconfiguration(_Formation):
    """A formation that changes shape at given waypoints."""

    type: Literal["reconfiguration"]
    shapes: Annotated[list[Shape], Field(min_length=2)]


class Phantom(_Model):
    """The virtual aircraft the radars see (its own envelope, all fields required)."""

    north_m: Finite
    east_m: Finite
    up_m: Finite
    heading_deg: Annotated[float, Field(ge=-360, le=360)]
    airspeed_mps: Positive
    envelope: EnvelopeIn


class Goal(_Model):
    """Where the phantom must go."""

    north_m: Finite
    east_m: Finite
    radius_m: Positive


class RadarDeception(_Timed):
    """Steer a phantom seen by one radar per vehicle to a goal."""

    type: Literal["radar_deception"]
    phantom: Phantom
    goal: Goal
    radars: Annotated[list[Point3], Field(min_length=1)]


class CorridorKnot(_Model):
    """A knot of the distance-to-path bound (piecewise linear in the path parameter)."""

    s_m: Annotated[float, Field(ge=0)]
    half_width_m: Positive


class CorridorPath(_Model):
    """One vehicle's own path (a polyline) and the turn radius its corners are flown with."""

    waypoints: Annotated[list[Point2], Field(min_length=2)]
    turn_radius_m: Positive | None = None
    corridor: Annotated[list[CorridorKnot], Field(min_length=1)] | None = None


class SpacingKnot(_Model):
    """A knot of a neighbour-distance band (piecewise linear in the path parameter)."""

    s_m: Annotated[float, Field(ge=0)]
    min_m: Annotated[float, Field(ge=0)]
    max_m: Positive


class SpacingBound(_Model):
    """Lower and upper bounds on the distance between two vehicles."""

    between: Annotated[list[str], Field(min_length=2, max_length=2)]
    bounds: Annotated[list[SpacingKnot], Field(min_length=1)]


class ConstraintCorridor(_Timed):
    """Each vehicle follows its own path within path-dependent bounds (seed 002)."""

    type: Literal["constraint_corridor"]
    cruise_mps: Positive
    paths: dict[str, CorridorPath]
    corridor: Annotated[list[CorridorKnot], Field(min_length=1)]
    spacing: list[SpacingBound] = Field(default_factory=list)


class Sensing(_Model):
    """Relative-sensing model of a leader-follower team: who can measure whom."""

    range_m: Positive
    half_fov_deg: Annotated[float, Field(gt=0, le=180)] = 180.0


class LinkLoss(_Model):
    """A scheduled link cut (planning and tests): from ``at_s`` on, the vehicle is lost."""

    vehicle: Annotated[str, Field(min_length=1)]
    at_s: Annotated[float, Field(ge=0)]


class LeaderFollower(_Formation):
    """Leader-follower formation (seed 004): SB/SS followers on a control graph assigned
    from the visibility and communication graphs, reassigned when a vehicle is lost."""

    type: Literal["leader_follower"]
    offsets: dict[str, Slot]
    leader: Annotated[str, Field(min_length=1)] | None = None
    sensing: Sensing | None = None
    comm_range_m: Positive | None = None
    visibility: dict[str, list[str]] | None = None
    communication: list[Annotated[list[str], Field(min_length=2, max_length=2)]] | None = None
    losses: list[LinkLoss] = Field(default_factory=list)
    min_separation_m: Annotated[float, Field(ge=0)] = 0.0


class Sphere(_Model):
    """The target sphere: centre (local frame) and radius."""

    north_m: Finite
    east_m: Finite
    up_m: Finite
    radius_m: Positive


class SphereOrbit(_Model):
    """A vehicle's orbit on the sphere (polar angle = latitude) and its formation phase."""

    polar_deg: Annotated[float, Field(gt=-89, lt=89)]
    phase_deg: Annotated[float, Field(ge=-360, le=360)] = 0.0


class SphereLeader(_Model):
    """The virtual leader: initial phase and angular rate (positive = clockwise from above)."""

    phase_deg: Annotated[float, Field(ge=-360, le=360)] = 0.0
    rate_dps: Annotated[float, Field(ge=-30, le=30)]


class DelaySpec(_Model):
    """Time-varying communication delays (per edge, sinusoidal in [min_s, max_s])."""

    min_s: Annotated[float, Field(ge=0, le=10)] = 0.0
    max_s: Annotated[float, Field(ge=0, le=10)] = 1.0
    period_s: Annotated[float, Field(gt=0, le=3600)] = 7.0
    seed: Annotated[int, Field(ge=0)] = 0


class Communication(_Model):
    """Directed communication graph: ``[from, to]`` edges (``to`` hears ``from``)."""

    edges: Annotated[
        list[Annotated[list[str], Field(min_length=2, max_length=2)]], Field(min_length=1)
    ]
    delay: DelaySpec = Field(default_factory=DelaySpec)


class SphereGains(_Model):
    """Formation and guidance gains (1/s); defaults in
    planner.problems.spherical_formation.problem.Gains."""

    k: Positive | None = None
    k_theta: Positive | None = None
    k_radial: Positive | None = None
    k_heading: Positive | None = None
    k_up: Positive | None = None
    rate_band: Annotated[float, Field(gt=0, lt=1)] | None = None


class SphericalFormation(_Timed):
    """Vehicles on circles of a sphere in a phase formation with a virtual leader (seed 001)."""

    type: Literal["spherical_formation"]
    sphere: Sphere
    leader: SphereLeader
    orbits: dict[str, SphereOrbit]
    communication: Communication
    controller: Literal["delay_aware", "delay_free"] = "delay_aware"
    gains: SphereGains = Field(default_factory=SphereGains)
    min_separation_m: Annotated[float, Field(ge=0)] = 0.0


class CircularOrbit(_Model):
    """One orbit of a circular formation: radius, speed, direction and its vehicles' slots."""

    radius_m: Positive
    airspeed_mps: Positive
    direction: Literal["cw", "ccw"] = "cw"
    phase_deg: Annotated[float, Field(ge=-360, le=360)] = 0.0
    vehicles: Annotated[list[str], Field(min_length=1)]
    phases_deg: dict[str, Annotated[float, Field(ge=-360, le=360)]] | None = None


class CircularHolding(_Model):
    """The holding circles vehicles wait on before joining (chosen when not given)."""

    radius_m: Positive | None = None
    airspeed_mps: Positive | None = None


class CircularFormation(_Timed):
    """Vehicles on concentric orbits about a fixed or moving centre with guaranteed separation
    (seed 003)."""

    type: Literal["circular_formation"]
    min_separation_m: Positive
    centre: Point2
    centre_waypoints: list[Point2] = Field(default_factory=list)
    centre_speed_mps: Annotated[float, Field(ge=0, le=30)] = 0.0
    centre_blend_s: Positive | None = None
    orbits: Annotated[list[CircularOrbit], Field(min_length=1)]
    holding: CircularHolding | None = None
    join_time_max_s: Annotated[float, Field(ge=60, le=7200)] = 900.0
    settle_s: Annotated[float, Field(ge=0, le=7200)] = 60.0


MissionBlock = Annotated[
    RigidFormation
    | Reconfiguration
    | RadarDeception
    | ConstraintCorridor
    | LeaderFollower
    | SphericalFormation
    | CircularFormation,
    Field(discriminator="type"),
]

#: The ``mission.type`` values this schema knows.
MISSION_TYPES = (
    "rigid_formation",
    "reconfiguration",
    "radar_deception",
    "constraint_corridor",
    "leader_follower",
    "spherical_formation",
    "circular_formation",
)


class MissionFile(_Model):
    """A whole mission file (the top-level mapping)."""

    # the name becomes a folder name (./out/<name>): no separators, no "..", no control bytes
    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9._-]{0,127}$")]
    origin: Origin
    vehicles: Annotated[list[Vehicle], Field(min_length=1, max_length=254)]
    wind: Wind | None = None
    mission: MissionBlock


# --- error formatting ------------------------------------------------------------------------


def _allowed_keys(model: type[BaseModel] | None) -> list[str]:
    return list(model.model_fields) if model is not None else []


def _inner_model(tp: Any) -> Any:
    """The model class inside ``X``, ``X | None``, ``list[X]``, ``dict[str, X]``, ``Annotated``."""
    from typing import get_args, get_origin

    origin = get_origin(tp)
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        return tp
    if origin is dict:
        return _DictOf(_inner_model(get_args(tp)[1]))
    for arg in get_args(tp):
        got = _inner_model(arg)
        if got is not None:
            return got
    return None


class _DictOf:
    """Marker: a mapping from free keys (vehicle ids) to ``model``."""

    def __init__(self, model: Any) -> None:
        self.model = model


def _clean_loc(loc: tuple[Any, ...]) -> tuple[Any, ...]:
    """Drop pydantic's union-tag and ``[key]`` parts, leaving the file's node path."""
    out = list(loc)
    if len(out) >= 2 and out[0] == "mission" and out[1] in MISSION_TYPES:
        del out[1]
    return tuple(p for p in out if p != "[key]")


def _short(x: Any) -> str:
    s = repr(x)
    return s if len(s) <= 40 else s[:37] + "..."


def _message(err: dict[str, Any], data: Any) -> tuple[tuple[Any, ...], str]:
    loc = _clean_loc(tuple(err["loc"]))
    kind = err["type"]
    if kind == "missing":
        return loc, "required field missing"
    if kind == "extra_forbidden":
        allowed = _allowed_keys(_model_for(loc[:-1], data))
        msg = "unknown key"
        close = difflib.get_close_matches(str(loc[-1]), allowed, n=1)
        if close:
            msg += f" (did you mean {close[0]!r}?)"
        if allowed:
            msg += f"; allowed: {', '.join(allowed)}"
        return loc, msg
    if kind == "union_tag_invalid":
        return (*loc, "type"), (
            f"unknown mission type {_short(err['ctx']['tag'])}; known: {', '.join(MISSION_TYPES)}"
        )
    if kind == "union_tag_not_found":
        return (*loc, "type"), f"required field missing (one of {', '.join(MISSION_TYPES)})"
    if kind == "string_type" and err["loc"] and err["loc"][-1] == "[key]":
        return loc, f"keys must be strings, got {_short(err['input'])}"
    msg = err["msg"]
    if kind.startswith(("value_error", "assertion_error")):
        msg = msg.split(", ", 1)[-1]
    if kind in ("model_type", "model_attributes_type", "dict_type"):
        keys = _allowed_keys(_model_for(loc, data))
        msg = "expected a mapping" + (f" with keys {', '.join(keys)}" if keys else "")
        return loc, f"{msg}, got {type(err.get('input')).__name__} {_short(err.get('input'))}"
    if kind == "string_pattern_mismatch" and loc[-1:] == ("id",):
        return loc, (
            "must be 1-32 characters of A-Z a-z 0-9 _ -, starting with a letter or digit, "
            f"got {_short(err.get('input'))}"
        )
    if kind == "string_pattern_mismatch" and loc == ("name",):
        return loc, (
            "must be 1-128 characters of A-Z a-z 0-9 . _ -, starting with a letter or digit "
            f"(it names the output folder ./out/<name>), got {_short(err.get('input'))}"
        )
    if kind == "too_short":
        ctx = err.get("ctx", {})
        what = "vehicle" if loc == ("vehicles",) else "item"
        return loc, f"needs at least {ctx.get('min_length')} {what}, got {ctx.get('actual_length')}"
    if kind == "list_type":
        return (
            loc,
            f"expected a list, got {type(err.get('input')).__name__} {_short(err.get('input'))}",
        )
    if "input" in err:
        msg += f", got {_short(err['input'])}"
    return loc, msg


def _model_for(loc: tuple[Any, ...], data: Any) -> Any:
    """Model validating the mapping at ``loc`` (walks dict-of-model levels too)."""
    model: Any = MissionFile
    node = data
    for part in loc:
        if isinstance(model, _DictOf):
            model = model.model
            node = node.get(part) if isinstance(node, dict) else None
            continue
        if model is None or not hasattr(model, "model_fields"):
            return None
        if isinstance(node, list):
            i = int(part) if str(part).isdigit() else -1
            node = node[i] if 0 <= i < len(node) else None
            continue
        if model is MissionFile and part == "mission":
            node = node.get("mission") if isinstance(node, dict) else None
            tag = node.get("type") if isinstance(node, dict) else None
            model = _BY_TYPE.get(tag) if isinstance(tag, str) else None
            continue
        info = model.model_fields.get(str(part))
        node = node.get(part) if isinstance(node, dict) else None
        model = _inner_model(info.annotation) if info is not None else None
    if isinstance(model, _DictOf):
        return None
    return model


_BY_TYPE: dict[str, type[BaseModel]] = {
    "rigid_formation": RigidFormation,
    "reconfiguration": Reconfiguration,
    "radar_deception": RadarDeception,
    "constraint_corridor": ConstraintCorridor,
    "leader_follower": LeaderFollower,
    "spherical_formation": SphericalFormation,
    "circular_formation": CircularFormation,
}


# --- meaning (phase 2) -----------------------------------------------------------------------

Found = list[tuple[tuple[Any, ...], str]]


def _envelope_problems(values: dict[str, float]) -> list[tuple[str, str]]:
    """(field as written in the file, message) for each inconsistency of an envelope."""
    env = object.__new__(Envelope)  # unchecked instance: Envelope() would raise on the first
    for f in dc_fields(Envelope):
        object.__setattr__(env, f.name, values.get(f.name, f.default))
    out = []
    for text in env.problems():
        name, _, msg = text.partition(": ")
        if name == "bank_max_rad":
            name = "bank_max_deg"
        if name == "flight_path_angle_max_rad":
            name = "flight_path_angle_max_deg"
        out.append((name, msg))
    return out


def _si_envelope(given: dict[str, float]) -> dict[str, float]:
    out = dict(given)
    if "bank_max_deg" in out:
        out["bank_max_rad"] = math.radians(out.pop("bank_max_deg"))
    if "flight_path_angle_max_deg" in out:
        out["flight_path_angle_max_rad"] = math.radians(out.pop("flight_path_angle_max_deg"))
    return out


def vehicle_envelope(v: Vehicle) -> Envelope:
    """The vehicle's envelope: the airframe default with overrides, or the custom one.

    Raises:
        KeyError: unknown airframe.  ValueError: inconsistent limits or missing custom fields.
    """
    given = v.envelope.given() if v.envelope else {}
    if v.airframe == CUSTOM:
        missing = [k for k in ENVELOPE_REQUIRED if k not in given]
        if missing:
            raise ValueError(f"custom envelope lacks {', '.join(missing)}")
        return Envelope(**_si_envelope(given))
    base = resolve_airframe(v.airframe).envelope
    return base.with_overrides(**_si_envelope(given)) if given else base


def _check_envelope(
    loc: tuple[Any, ...], given: dict[str, float], base: dict[str, float] | None
) -> Found:
    """Problems of an envelope block at ``loc`` (``base``: airframe defaults, None for custom)."""
    found: Found = []
    if base is None:
        missing = [k for k in ENVELOPE_REQUIRED if k not in given]
        for k in missing:
            found.append(((*loc, k), "required field missing (the envelope is custom)"))
        if missing:
            return found
        values = _si_envelope(given)
    else:
        values = {**base, **_si_envelope(given)}
    for name, msg in _envelope_problems(values):
        if name in given:
            found.append(((*loc, name), msg))
        else:
            found.append((loc, f"{name} (airframe default): {msg}"))
    return found


def _check_vehicle(i: int, v: Vehicle, base_dir: Path) -> Found:
    found: Found = []
    at = ("vehicles", i)
    given = v.envelope.given() if v.envelope else {}
    base: dict[str, float] | None = None
    if v.airframe != CUSTOM:
        try:
            base = resolve_airframe(v.airframe).envelope.to_dict()
        except KeyError as e:
            found.append(((*at, "airframe"), str(e.args[0])))
            return found
    elif v.envelope is None:
        found.append(((*at, "envelope"), "required for airframe 'custom'"))
        return found
    env_found = _check_envelope((*at, "envelope"), given, base)
    found += env_found
    if not env_found:
        env = vehicle_envelope(v)
        a = v.initial.airspeed_mps
        if not env.v_min_mps <= a <= env.v_max_mps:
            found.append(
                (
                    (*at, "initial", "airspeed_mps"),
                    f"{a:g} m/s is outside the envelope's band "
                    f"[{env.v_min_mps:g}, {env.v_max_mps:g}] m/s",
                )
            )
    found += _check_link((*at, "link"), v.link)
    if v.signing_key_file is not None:
        msg = _key_file_problem(base_dir, v.signing_key_file)
        if msg:
            found.append(((*at, "signing_key_file"), msg))
    return found


#: Largest signing key file read, bytes (a key is 32 raw bytes or 64 hex characters).
MAX_KEY_BYTES = 4096


def _key_file_problem(base_dir: Path, name: str) -> str | None:
    """Why ``name`` (relative to ``base_dir``) is not a usable signing key file, or None.

    The key is read here, as the bridge and the SITL will read it, so that a bad key is bad
    input before anything is planned, flown or written.
    """
    from autopilot_bridge.signing import SigningKeyError, load_key

    shown = name if len(name) <= 60 else name[:57] + "..."
    if "\0" in name:
        return f"{shown!r}: path contains a NUL byte"
    key = base_dir / name
    try:
        st = key.stat()
    except FileNotFoundError:
        return f"no such file: {key if len(str(key)) <= 200 else shown}"
    except OSError as e:  # e.g. a name longer than the OS allows
        return f"{shown!r}: cannot use this path: {e.strerror or e}"
    if stat.S_ISDIR(st.st_mode):
        return f"{key} is a directory, expected a key file"
    if not stat.S_ISREG(st.st_mode):
        return f"{key} is not a regular file (a FIFO or device), expected a key file"
    if st.st_size > MAX_KEY_BYTES:
        return f"{key} is {st.st_size} bytes: a signing key is 32 raw bytes or 64 hex characters"
    try:
        load_key(key)
    except SigningKeyError as e:
        return str(e)
    return None


def _check_vehicle_parts(i: int, rv: Any) -> Found:
    """Airframe and envelope checks of a vehicle whose other fields failed phase 1."""
    if not isinstance(rv, dict) or not isinstance(rv.get("airframe"), str):
        return []
    at = ("vehicles", i)
    af = rv["airframe"]
    base: dict[str, float] | None = None
    if af != CUSTOM:
        try:
            base = resolve_airframe(af).envelope.to_dict()
        except KeyError as e:
            return [((*at, "airframe"), str(e.args[0]))]
    try:
        env = EnvelopeIn.model_validate(rv.get("envelope") or {})
    except ValidationError:
        return []
    if base is None and rv.get("envelope") is None:
        return [((*at, "envelope"), "required for airframe 'custom'")]
    return _check_envelope((*at, "envelope"), env.given(), base)


#: host spellings that all mean this machine (a listener on 0.0.0.0 takes 127.0.0.1's port too)
_LOCAL_HOSTS = {"", "localhost", "127.0.0.1", "0.0.0.0", "::1", "[::1]", "::", "[::]"}


def _link_key(link: str) -> tuple[str, str, int] | None:
    """What a link occupies: (transport, host, port) or ("serial", device, 0); None if bad."""
    try:
        c = parse_connection(link)
    except ValueError:
        return None
    if c.kind == "serial":
        return ("serial", c.device, 0)
    host = c.host.lower()
    host = "local" if host in _LOCAL_HOSTS or host.startswith("127.") else host
    return ("tcp" if c.kind.startswith("tcp") else "udp", host, c.port)


def _check_shared_links(vehicles: list[Vehicle | None]) -> Found:
    """Two vehicles on one connection (same port or serial device) would share one socket."""
    found: Found = []
    first: dict[tuple[str, str, int], int] = {}
    for i, v in enumerate(vehicles):
        key = _link_key(v.link) if v is not None else None
        if key is None or v is None:
            continue
        j = first.setdefault(key, i)
        if j != i:
            other = vehicles[j]
            assert other is not None
            what = f"device {key[1]}" if key[0] == "serial" else f"{key[0].upper()} port {key[2]}"
            found.append(
                (
                    ("vehicles", i, "link"),
                    f"vehicles {other.id!r} (vehicles.{j}.link) and {v.id!r} share {what} "
                    f"({other.link} / {v.link}): each vehicle needs its own link",
                )
            )
    return found


def _check_link(loc: tuple[Any, ...], link: str) -> Found:
    try:
        parse_connection(link)
    except ValueError as e:
        return [(loc, str(e))]
    return []


#: Smallest distance between two slots of a formation shape, m (docs/mission-format.md;
#: ``skyform verify`` checks the plan's slots against the same number).
MIN_SLOT_SPACING_M = 1.0


def _check_offsets(loc: tuple[Any, ...], offsets: dict[str, Slot], ids: list[str]) -> Found:
    found: Found = []
    missing = [i for i in ids if i not in offsets]
    extra = [k for k in offsets if k not in ids]
    if missing:
        found.append((loc, f"no slot for vehicle(s) {', '.join(missing)}"))
    for k in extra:
        found.append(((*loc, k), f"not a vehicle id (vehicles: {', '.join(ids)})"))
    slots = [(k, s) for k, s in offsets.items() if k in ids]
    for j, (ka, a) in enumerate(slots):
        for kb, b in slots[j + 1 :]:
            # the documented minimum (docs/mission-format.md); the planner enforces the real
            # separation during shape changes (planner.problems.reconfiguration.problem)
            d = math.hypot(a.forward_m - b.forward_m, a.right_m - b.right_m)
            if d < MIN_SLOT_SPACING_M:
                found.append(
                    (
                        (*loc, kb),
                        f"slot {d:g} m from vehicle {ka}'s: slots must be at least "
                        f"{MIN_SLOT_SPACING_M:g} m apart",
                    )
                )
    return found


def _check_mission(m: Any, ids: list[str] | None, n_vehicles: int | None) -> Found:
    found: Found = []
    at = ("mission",)
    if isinstance(m, _Timed) and m.duration_max_s / m.dt_s > MAX_STEPS:
        found.append(
            (
                (*at, "duration_max_s"),
                f"{m.duration_max_s:g} s at dt_s {m.dt_s:g} s is "
                f"{m.duration_max_s / m.dt_s:.0f} planning steps, more than the {MAX_STEPS} "
                "allowed: shorten duration_max_s or raise dt_s",
            )
        )
    elif (
        isinstance(m, _Timed)
        and n_vehicles
        and n_vehicles * m.duration_max_s / m.dt_s > (MAX_VEHICLE_SAMPLES)
    ):
        steps = m.duration_max_s / m.dt_s
        found.append(
            (
                (*at, "duration_max_s"),
                f"{n_vehicles} vehicles x {steps:.0f} planning steps is "
                f"{n_vehicles * steps:.0f} vehicle-samples, more than the {MAX_VEHICLE_SAMPLES} "
                "a plan file may hold (32 MiB): shorten duration_max_s or raise dt_s",
            )
        )
    if isinstance(m, RigidFormation) and ids is not None:
        found += _check_offsets((*at, "offsets"), m.offsets, ids)
    elif isinstance(m, Reconfiguration):
        prev = -1
        for j, s in enumerate(m.shapes):
            loc = (*at, "shapes", j, "from_waypoint")
            k, n_wp = s.from_waypoint, len(m.waypoints)
            if j == 0 and k != 0:
                found.append((loc, f"the first shape must start at waypoint 0, got {k}"))
            elif j > 0 and k <= prev:
                found.append((loc, f"must be greater than the previous shape's ({prev}), got {k}"))
            if k >= n_wp:
                found.append((loc, f"there are only {n_wp} waypoints (0..{n_wp - 1})"))
            prev = k
            if ids is not None:
                found += _check_offsets((*at, "shapes", j, "offsets"), s.offsets, ids)
    elif isinstance(m, RadarDeception):
        found += _check_envelope((*at, "phantom", "envelope"), m.phantom.envelope.given(), None)
        if not found:
            env = Envelope(**_si_envelope(m.phantom.envelope.given()))
            a = m.phantom.airspeed_mps
            if not env.v_min_mps <= a <= env.v_max_mps:
                found.append(
                    (
                        (*at, "phantom", "airspeed_mps"),
                        f"{a:g} m/s is outside the phantom envelope's band "
                        f"[{env.v_min_mps:g}, {env.v_max_mps:g}] m/s",
                    )
                )
        if n_vehicles is not None and len(m.radars) != n_vehicles:
            found.append(
                (
                    (*at, "radars"),
                    f"needs one radar per vehicle: {n_vehicles} vehicles, {len(m.radars)} radars",
                )
            )
    if isinstance(m, ConstraintCorridor):
        found += _check_corridor(m, ids)
    if isinstance(m, LeaderFollower):
        found += _check_leader_follower(m, ids)
        for k, w in enumerate(m.waypoints):
            if w.up_m is not None:  # its laws are planar: an altitude would be ignored
                found.append(
                    (
                        (*at, "waypoints", k, "up_m"),
                        "leader_follower flies level (rigid_formation and reconfiguration "
                        "take an altitude per waypoint)",
                    )
                )
    if isinstance(m, SphericalFormation):
        found += _check_spherical(m, ids)
    if isinstance(m, CircularFormation):
        found += _check_circular(m, ids)
    return found


def _check_circular(m: CircularFormation, ids: list[str] | None) -> Found:
    """Planner-free checks of a circular formation: every vehicle on exactly one orbit, phases
    naming exactly an orbit's vehicles, orbits radially and slots along an orbit at least
    ``min_separation_m`` apart, a moving centre has a speed."""
    at = ("mission",)
    found: Found = []
    d = m.min_separation_m
    if m.centre_waypoints and m.centre_speed_mps <= 0:
        found.append(((*at, "centre_speed_mps"), "must be > 0 when centre_waypoints are given"))
    seen: dict[str, int] = {}
    for j, o in enumerate(m.orbits):
        loc = (*at, "orbits", j)
        for v in o.vehicles:
            if ids is not None and v not in ids:
                found.append(((*loc, "vehicles"), f"{v!r} is not a vehicle id ({', '.join(ids)})"))
            if v in seen:
                found.append(((*loc, "vehicles"), f"vehicle {v!r} is also on orbit {seen[v]}"))
            seen.setdefault(v, j)
        if o.phases_deg is not None:
            missing = [v for v in o.vehicles if v not in o.phases_deg]
            extra = [k for k in o.phases_deg if k not in o.vehicles]
            if missing:
                found.append(((*loc, "phases_deg"), f"no phase for {', '.join(missing)}"))
            for k in extra:
                found.append(((*loc, "phases_deg", k), "not a vehicle of this orbit"))
            ph = sorted(
                math.radians(o.phases_deg[v]) % (2 * math.pi)
                for v in o.vehicles
                if v in o.phases_deg
            )
            gaps = [ph[q + 1] - ph[q] for q in range(len(ph) - 1)]
            if len(ph) > 1:
                gaps.append(2 * math.pi - (ph[-1] - ph[0]))
            if gaps and 2 * o.radius_m * math.sin(0.5 * min(gaps)) < d:
                found.append(
                    (
                        (*loc, "phases_deg"),
                        f"two slots are {2 * o.radius_m * math.sin(0.5 * min(gaps)):.4g} m apart, "
                        f"less than min_separation_m {d:g}",
                    )
                )
        elif len(o.vehicles) > 1:
            chord = 2 * o.radius_m * math.sin(math.pi / len(o.vehicles))
            if chord < d:
                found.append(
                    (
                        (*loc, "vehicles"),
                        f"{len(o.vehicles)} evenly spaced slots on radius {o.radius_m:g} m are "
                        f"{chord:.4g} m apart, less than min_separation_m {d:g}",
                    )
                )
        for k, p in enumerate(m.orbits[:j]):
            if abs(p.radius_m - o.radius_m) < d:
                found.append(
                    (
                        (*loc, "radius_m"),
                        f"{o.radius_m:g} m is within min_separation_m {d:g} of orbit {k} "
                        f"({p.radius_m:g} m)",
                    )
                )
    if ids is not None:
        missing = [v for v in ids if v not in seen]
        if missing:
            found.append(((*at, "orbits"), f"no orbit for vehicle(s) {', '.join(missing)}"))
    return found


def _check_circular_radii(vehicles: list[Vehicle | None], m: Any) -> Found:
    """Every orbit radius at least its vehicles' minimum turn radius at the orbit airspeed."""
    if not isinstance(m, CircularFormation):
        return []
    found: Found = []
    by_id = {v.id: v for v in vehicles if v is not None}
    for j, o in enumerate(m.orbits):
        for vid in o.vehicles:
            v = by_id.get(vid)
            if v is None:
                continue
            try:
                env = vehicle_envelope(v)
            except (KeyError, ValueError, TypeError):
                continue  # reported by the vehicle checks
            w = float(env.turn_rate_max(o.airspeed_mps))
            if not env.v_min_mps <= o.airspeed_mps <= env.v_max_mps:
                found.append(
                    (
                        ("mission", "orbits", j, "airspeed_mps"),
                        f"{o.airspeed_mps:g} m/s is outside the band of vehicle {vid!r} "
                        f"[{env.v_min_mps:g}, {env.v_max_mps:g}] m/s",
                    )
                )
            elif o.radius_m < o.airspeed_mps / w:
                found.append(
                    (
                        ("mission", "orbits", j, "radius_m"),
                        f"{o.radius_m:g} m is below the minimum turn radius of vehicle {vid!r}, "
                        f"{o.airspeed_mps / w:.4g} m at the orbit airspeed {o.airspeed_mps:g} m/s",
                    )
                )
    return found


def _check_spherical(m: SphericalFormation, ids: list[str] | None) -> Found:
    """Planner-free checks of a spherical formation: orbits name exactly the vehicles, edges
    name the leader or vehicles (no self-loops, no duplicates, nothing into the leader), the
    graph contains a spanning tree rooted at the leader, delay bounds ordered."""
    at = ("mission",)
    found: Found = []
    d = m.communication.delay
    if d.min_s > d.max_s:
        found.append(((*at, "communication", "delay", "min_s"), f"{d.min_s:g} exceeds max_s"))
    if ids is None:
        return found
    known = f"(vehicles: {', '.join(ids)}, or 'leader')"
    missing = [i for i in ids if i not in m.orbits]
    if missing:
        found.append(((*at, "orbits"), f"no orbit for vehicle(s) {', '.join(missing)}"))
    for k in m.orbits:
        if k not in ids:
            found.append(((*at, "orbits", k), f"not a vehicle id (vehicles: {', '.join(ids)})"))
    seen: set[tuple[str, str]] = set()
    good: list[tuple[int, int]] = []
    index = {v: i for i, v in enumerate(ids)}
    index["leader"] = -1
    for j, (a, b) in enumerate(m.communication.edges):
        loc = (*at, "communication", "edges", j)
        bad = [v for v in (a, b) if v not in index]
        for v in bad:
            found.append((loc, f"{v!r} is not a vehicle id {known}"))
        if bad:
            continue
        if a == b:
            found.append((loc, f"a vehicle cannot hear itself ({a!r})"))
        elif b == "leader":
            found.append((loc, "the virtual leader has no in-neighbours (it hears nobody)"))
        elif (a, b) in seen:
            found.append((loc, f"duplicate edge {a!r} -> {b!r}"))
        else:
            good.append((index[a], index[b]))
        seen.add((a, b))
    from planner.problems.spherical_formation.problem import spanning_tree_problems

    cut = spanning_tree_problems(len(ids), good)
    if cut and not missing:
        names = ", ".join(ids[i] for i in cut)
        found.append(
            (
                (*at, "communication", "edges"),
                f"the leader has no directed path to {names}: the graph must contain a "
                "spanning tree rooted at 'leader'",
            )
        )
    return found


def _check_leader_follower(m: LeaderFollower, ids: list[str] | None) -> Found:
    """Planner-free checks of a leader-follower block: every name is a vehicle id, losses
    inside the mission time, explicit graphs and a sensing model not both."""
    at = ("mission",)
    found: Found = []
    if ids is None:
        return found
    found += _check_offsets((*at, "offsets"), m.offsets, ids)
    known = f"(vehicles: {', '.join(ids)})"
    if m.leader is not None and m.leader not in ids:
        found.append(((*at, "leader"), f"{m.leader!r} is not a vehicle id {known}"))
    if m.visibility is not None:
        if m.sensing is not None:
            found.append(((*at, "visibility"), "give either visibility or sensing, not both"))
        for k, seen in m.visibility.items():
            if k not in ids:
                found.append(((*at, "visibility", k), f"not a vehicle id {known}"))
            for j, i in enumerate(seen):
                if i not in ids or i == k:
                    why = "a vehicle cannot list itself" if i == k else f"not a vehicle id {known}"
                    found.append(((*at, "visibility", k, j), f"{i!r}: {why}"))
    if m.communication is not None:
        if m.comm_range_m is not None:
            found.append(
                ((*at, "communication"), "give either communication or comm_range_m, not both")
            )
        for j, (a, b) in enumerate(m.communication):
            for v in (a, b):
                if v not in ids:
                    found.append(((*at, "communication", j), f"{v!r} is not a vehicle id {known}"))
            if a == b:
                found.append(((*at, "communication", j), f"a link needs two vehicles, got {a!r}"))
    for j, loss in enumerate(m.losses):
        if loss.vehicle not in ids:
            msg = f"{loss.vehicle!r} is not a vehicle id {known}"
            found.append(((*at, "losses", j, "vehicle"), msg))
        if loss.at_s >= m.duration_max_s:
            found.append(
                (
                    (*at, "losses", j, "at_s"),
                    f"{loss.at_s:g} s is not before duration_max_s {m.duration_max_s:g} s",
                )
            )
    if m.losses and len({x.vehicle for x in m.losses}) >= len(ids):
        found.append(((*at, "losses"), "at least one vehicle must stay in the formation"))
    return found


def _check_knots(loc: tuple[Any, ...], knots: list[Any]) -> Found:
    """Knots of a path-dependent bound: s_m strictly increasing (and min below max)."""
    found: Found = []
    for j in range(1, len(knots)):
        if knots[j].s_m <= knots[j - 1].s_m:
            found.append(
                ((*loc, j, "s_m"), f"must be greater than the previous knot's {knots[j - 1].s_m:g}")
            )
    for j, k in enumerate(knots):
        if isinstance(k, SpacingKnot) and k.min_m >= k.max_m:
            found.append(((*loc, j, "min_m"), f"{k.min_m:g} must be below max_m {k.max_m:g}"))
    return found


def _check_corridor(m: ConstraintCorridor, ids: list[str] | None) -> Found:
    """Planner-free checks of a constraint corridor: paths name the vehicles, same waypoint
    count, knots increasing, spacing pairs are distinct vehicles."""
    at = ("mission",)
    found: Found = []
    if ids is not None:
        missing = [i for i in ids if i not in m.paths]
        if missing:
            found.append(((*at, "paths"), f"no path for vehicle(s) {', '.join(missing)}"))
        for k in m.paths:
            if k not in ids:
                found.append(((*at, "paths", k), f"not a vehicle id (vehicles: {', '.join(ids)})"))
    counts = {k: len(p.waypoints) for k, p in m.paths.items()}
    if len(set(counts.values())) > 1:
        first = next(iter(counts))
        for k, c in counts.items():
            if c != counts[first]:
                found.append(
                    (
                        (*at, "paths", k, "waypoints"),
                        f"has {c} waypoints, the path of {first} has {counts[first]} "
                        "(every path needs the same number: they are flown abreast)",
                    )
                )
    found += _check_knots((*at, "corridor"), m.corridor)
    for k, p in m.paths.items():
        if p.corridor is not None:
            found += _check_knots((*at, "paths", k, "corridor"), p.corridor)
    for j, sp in enumerate(m.spacing):
        loc = (*at, "spacing", j)
        a, b = sp.between
        if a == b:
            found.append(((*loc, "between"), f"needs two different vehicles, got {a!r} twice"))
        elif ids is not None:
            for v in (a, b):
                if v not in ids:
                    msg = f"{v!r} is not a vehicle id (vehicles: {', '.join(ids)})"
                    found.append(((*loc, "between"), msg))
        found += _check_knots((*loc, "bounds"), sp.bounds)
    return found


#: Mission types flown as one formation at a common speed (their members must share a band).
FORMATION_TYPES = ("rigid_formation", "reconfiguration", "constraint_corridor", "leader_follower")


def _check_fleet(vehicles: list[Vehicle | None], m: Any) -> Found:
    """A formation's members must share a straight-flight speed band (heterogeneous fleets)."""
    from planner.core.fleet import no_common_speed

    if getattr(m, "type", None) not in FORMATION_TYPES or not vehicles or None in vehicles:
        return []
    try:
        envs = [vehicle_envelope(v) for v in vehicles if v is not None]
    except (KeyError, ValueError, TypeError):
        return []  # reported by the vehicle checks
    vs = [v for v in vehicles if v is not None]
    msg = no_common_speed([v.id for v in vs], [v.airframe for v in vs], envs)
    return [(("vehicles",), msg)] if msg else []


#: Mission types whose planners use the time-varying wind and the altitude shear
#: (:class:`planner.core.wind.WindField`); the others plan with the steady part only.
VARYING_WIND_TYPES = ("spherical_formation", "circular_formation")


def _check_varying_wind(raw: Any, kind: str) -> Found:
    """``wind.variation`` / ``wind.gradient`` only where the planner accounts for them."""
    if not isinstance(raw, dict) or kind in VARYING_WIND_TYPES:
        return []
    only = ", ".join(VARYING_WIND_TYPES)
    return [
        (("wind", key), f"not supported by mission type {kind!r} (only {only})")
        for key in ("variation", "gradient")
        if raw.get(key)
    ]


def _semantic(data: dict[str, Any], base_dir: Path) -> Found:
    """Phase 2 on every part of ``data`` that is structurally valid."""
    found: Found = []
    raw = data.get("vehicles")
    vehicles: list[Vehicle | None] = []
    if isinstance(raw, list):
        for i, rv in enumerate(raw):
            try:
                v = Vehicle.model_validate(rv)
            except ValidationError:
                vehicles.append(None)  # phase 1 reported it; check the parts that are valid
                found += _check_vehicle_parts(i, rv)
                continue
            vehicles.append(v)
            found += _check_vehicle(i, v, base_dir)
        first_id: dict[str, int] = {}
        first_sysid: dict[int, int] = {}
        for i, rv in enumerate(raw):
            if not isinstance(rv, dict):
                continue
            vid, sid = rv.get("id"), rv.get("sysid")
            if isinstance(vid, str):
                if vid in first_id:
                    msg = f"duplicate vehicle id {vid!r} (also vehicles.{first_id[vid]})"
                    found.append((("vehicles", i, "id"), msg))
                first_id.setdefault(vid, i)
            if isinstance(sid, int) and not isinstance(sid, bool):
                if sid in first_sysid:
                    msg = f"duplicate sysid {sid} (also vehicles.{first_sysid[sid]})"
                    found.append((("vehicles", i, "sysid"), msg))
                first_sysid.setdefault(sid, i)
    found += _check_shared_links(vehicles)
    ids_ok = isinstance(raw, list) and all(v is not None for v in vehicles) and vehicles
    ids = [v.id for v in vehicles if v is not None] if ids_ok else None
    rm = data.get("mission")
    if isinstance(rm, dict) and isinstance(rm.get("type"), str) and rm["type"] in _BY_TYPE:
        try:
            m = _BY_TYPE[rm["type"]].model_validate(rm)
        except ValidationError:
            m = None
        if m is not None:
            found += _check_mission(m, ids, len(raw) if isinstance(raw, list) else None)
            found += _check_fleet(vehicles, m)
            found += _check_varying_wind(data.get("wind"), rm["type"])
            found += _check_circular_radii(vehicles, m)
    return found


# --- entry points ----------------------------------------------------------------------------


def validate_document(doc: YamlDocument) -> MissionFile:
    """Validate a parsed mission file; every problem of both phases at once.

    Raises:
        InputError: one located problem per line.
    """
    base_dir = Path(doc.path).resolve().parent
    found: Found = []
    model: MissionFile | None = None
    dup = list(doc.problems)
    try:
        model = MissionFile.model_validate(doc.data)
    except ValidationError as e:
        found += [_message(err, doc.data) for err in e.errors(include_url=False)]
    found += _semantic(doc.data, base_dir)
    if found or dup or model is None:
        problems = dup + [p for p in _problems(doc.path, doc.lines, found) if p not in dup]
        raise InputError(sorted(problems, key=lambda p: p.line))
    return model


def _problems(path: str, lines: dict[NodePath, int], found: Found) -> list[Problem]:
    out = []
    seen = set()
    for loc, msg in found:
        p = Problem(path, line_of(lines, loc), field_path(loc), msg)
        if p not in seen:
            seen.add(p)
            out.append(p)
    out.sort(key=lambda p: p.line)
    return out


def load_mission_file(path: str | os.PathLike[str]) -> MissionFile:
    """Read, parse and validate a mission file (the pydantic model, units as written).

    Raises:
        InputError: every problem found, located.
    """
    return validate_document(load_yaml(path))


def parse_mission_text(text: str, path: str = "<text>") -> MissionFile:
    """Validate mission YAML given as text (``path`` names it in messages, and its folder
    anchors relative key files)."""
    return validate_document(parse_yaml(path, text))


def to_spec(model: MissionFile, source: str = "") -> MissionSpec:
    """Convert a validated model to the planner's SI :class:`~planner.core.spec.MissionSpec`.

    Degrees become radians; ``signing_key_file`` becomes an absolute path resolved relative to
    the folder of ``source`` (the current directory when ``source`` is empty).
    """
    base_dir = Path(source).resolve().parent if source else Path.cwd()
    vehicles = []
    for v in model.vehicles:
        key = str((base_dir / v.signing_key_file).resolve()) if v.signing_key_file else None
        init = v.initial
        vehicles.append(
            VehicleSpec(
                id=v.id,
                sysid=v.sysid,
                airframe=v.airframe,
                envelope=vehicle_envelope(v),
                initial=InitialState(
                    north_m=init.north_m,
                    east_m=init.east_m,
                    up_m=init.up_m,
                    heading_rad=math.radians(init.heading_deg),
                    airspeed_mps=init.airspeed_mps,
                ),
                link=v.link,
                signing_key_file=key,
            )
        )
    wind = None
    if model.wind is not None:
        w = model.wind
        wind = WindSpec(
            w.north_mps,
            w.east_mps,
            w.turbulence.given(),
            tuple(
                (x.north_mps, x.east_mps, x.period_s, math.radians(x.phase_deg))
                for x in w.variation
            ),
            None
            if w.gradient is None
            else (w.gradient.north_per_s, w.gradient.east_per_s, w.gradient.ref_up_m),
        )
    return MissionSpec(
        name=model.name,
        origin=model.origin.model_dump(),
        vehicles=tuple(vehicles),
        wind=wind,
        task=task_dict(model.mission),
        source=source,
    )


def task_dict(m: RigidFormation | Reconfiguration | RadarDeception) -> dict[str, Any]:
    """The mission block as a plain SI dict (``MissionSpec.task``).

    Degrees become radians with the suffix changed (``heading_deg`` -> ``heading_rad``); the
    phantom's envelope becomes a :class:`~planner.core.envelope.Envelope`.
    """
    d = m.model_dump()
    if isinstance(m, LeaderFollower) and d.get("sensing"):
        d["sensing"]["half_fov_rad"] = math.radians(d["sensing"].pop("half_fov_deg"))
    if isinstance(m, SphericalFormation):
        for o in d["orbits"].values():
            o["polar_rad"] = math.radians(o.pop("polar_deg"))
            o["phase_rad"] = math.radians(o.pop("phase_deg"))
        d["leader"] = {
            "phase_rad": math.radians(m.leader.phase_deg),
            "rate_rps": math.radians(m.leader.rate_dps),
        }
        d["gains"] = {k: v for k, v in d["gains"].items() if v is not None}
    if isinstance(m, CircularFormation):
        for o in d["orbits"]:
            o["phase_rad"] = math.radians(o.pop("phase_deg"))
            given = o.pop("phases_deg")
            o["phases_rad"] = (
                None if given is None else {k: math.radians(x) for k, x in given.items()}
            )
    if isinstance(m, RadarDeception):
        ph = d["phantom"]
        ph["heading_rad"] = math.radians(ph.pop("heading_deg"))
        ph["envelope"] = Envelope(**_si_envelope(m.phantom.envelope.given()))
    return d


def load_mission(path: str | os.PathLike[str]) -> MissionSpec:
    """Read and validate a mission file and return it in SI units.

    Raises:
        InputError: every problem found, each ``FILE:LINE: path.to.field: message``.
    """
    return to_spec(load_mission_file(path), source=str(path))


def mission_to_dict(model: MissionFile) -> dict[str, Any]:
    """Plain dict of a mission model, as it would be written (unset optional fields left out)."""
    return model.model_dump(exclude_none=True)


def mission_to_yaml(model: MissionFile) -> str:
    """YAML text of a mission model; loading it again gives an equal model."""
    return yaml.safe_dump(mission_to_dict(model), sort_keys=False, allow_unicode=True)


def describe(spec: MissionSpec) -> str:
    """One-line summary of a mission: name, vehicles and airframes, mission type."""
    frames: dict[str, int] = {}
    for v in spec.vehicles:
        frames[v.airframe] = frames.get(v.airframe, 0) + 1
    af = ", ".join(f"{n} {k}" for k, n in frames.items())
    task = spec.task
    extra = ""
    if "waypoints" in task:
        extra = f", {len(task['waypoints'])} waypoints"
    n = len(spec.vehicles)
    return f"mission {spec.name!r}: {n} vehicle{'s' * (n != 1)} ({af}), {task['type']}{extra}"

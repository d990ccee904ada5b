"""The mission file schema (YAML) and its conversion to :class:`planner.core.spec.MissionSpec`.

Layout and every constraint are documented in ``docs/mission-format.md``. Validation runs in
two phases, and every problem of both phases is reported at once:

1. structure (pydantic v2, strict types, unknown keys forbidden, finite numbers only);
2. meaning (airframe known, envelope consistent, ids/sysids unique, offsets naming exactly the
   vehicles, ...), run on every part that passed phase 1.

The ``mission:`` block is one of the task models registered in :data:`mission.tasks.TASKS`
(one module per mission type, ``mission/tasks/<type>.py``, with its checks and its SI task
dict); this module derives the union, the known types and the per-type checks from there.

Each problem becomes one ``FILE:LINE: path.to.field: message`` line (:mod:`mission.errors`).
Units at this boundary carry their names (``heading_deg``, ``bank_max_deg``); the
:class:`~planner.core.spec.MissionSpec` produced is SI (rad).
"""

from __future__ import annotations

import difflib
import math
import os
import stat
from pathlib import Path
from typing import Annotated, Any, Union

import yaml
from pydantic import BaseModel, Field, ValidationError

from autopilot_bridge.connection import parse_connection
from mission.errors import InputError, Problem
from mission.loader import NodePath, YamlDocument, field_path, line_of, load_yaml, parse_yaml
from mission.tasks import TASKS
from mission.tasks.base import (
    ENVELOPE_REQUIRED,
    EnvelopeIn,
    Finite,
    Found,
    MissionTask,
    Positive,
    StrictModel,
    check_envelope,
    si_envelope,
)
from planner.core.airframes import AIRFRAMES, Airframe
from planner.core.envelope import Envelope
from planner.core.spec import InitialState, MissionSpec, VehicleSpec, WindSpec

#: The airframe name that means "the envelope block gives every limit".
CUSTOM = "custom"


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


class Origin(StrictModel):
    """Geodetic origin of the local tangent plane (north/east/up)."""

    lat_deg: Annotated[float, Field(ge=-90, le=90)]
    lon_deg: Annotated[float, Field(ge=-180, le=180)]
    alt_m: Annotated[float, Field(ge=-500, le=20000)]


class Initial(StrictModel):
    """A vehicle's state at t = 0 (local frame, heading in degrees)."""

    north_m: Finite
    east_m: Finite
    up_m: Finite
    heading_deg: Annotated[float, Field(ge=-360, le=360)]
    airspeed_mps: Positive


class Vehicle(StrictModel):
    """One vehicle of the team."""

    id: Annotated[str, Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_-]{0,31}$")]
    sysid: Annotated[int, Field(ge=1, le=254)]
    airframe: Annotated[str, Field(min_length=1)]
    envelope: EnvelopeIn | None = None
    initial: Initial
    link: Annotated[str, Field(min_length=1, max_length=256)]
    signing_key_file: Annotated[str, Field(min_length=1, max_length=4095)] | None = None


class Turbulence(StrictModel):
    """Turbulence of the simulator (``sim.vehicle``); unset keys take the simulator's defaults.

    An empty block means no turbulence, as does ``sigma_mps: 0``.
    """

    sigma_mps: Annotated[float, Field(ge=0, le=30)] | None = None
    sigma_w_mps: Annotated[float, Field(ge=0, le=30)] | None = None
    length_m: Annotated[float, Field(gt=0, le=10000)] | None = None

    def given(self) -> dict[str, float]:
        """The fields actually given (not None)."""
        return {k: v for k, v in self.model_dump().items() if v is not None}


class WindVariation(StrictModel):
    """A sinusoidal gust added to the steady wind: ``(north, east) sin(2 pi t/period + phase)``."""

    north_mps: Annotated[float, Field(ge=-50, le=50)] = 0.0
    east_mps: Annotated[float, Field(ge=-50, le=50)] = 0.0
    period_s: Annotated[float, Field(ge=1, le=86400)]
    phase_deg: Annotated[float, Field(ge=-360, le=360)] = 0.0


class WindGradient(StrictModel):
    """Linear wind shear with altitude: the wind changes by ``(north, east) * (up - ref_up_m)``."""

    north_per_s: Annotated[float, Field(ge=-0.1, le=0.1)] = 0.0
    east_per_s: Annotated[float, Field(ge=-0.1, le=0.1)] = 0.0
    ref_up_m: Finite = 0.0


class Wind(StrictModel):
    """Steady wind (the direction it blows towards) and turbulence settings, optionally with a
    deterministic time-varying part (``variation``) and altitude shear (``gradient``)."""

    north_mps: Annotated[float, Field(ge=-100, le=100)] = 0.0
    east_mps: Annotated[float, Field(ge=-100, le=100)] = 0.0
    turbulence: Turbulence = Field(default_factory=Turbulence)
    variation: list[WindVariation] = Field(default_factory=list)
    gradient: WindGradient | None = None


MissionBlock = Annotated[
    Union[tuple(TASKS.values())],  # noqa: UP007 (built from the registry at import)
    Field(discriminator="type"),
]

#: The ``mission.type`` values this schema knows (:data:`mission.tasks.TASKS`, in its order).
MISSION_TYPES = tuple(TASKS)


class MissionFile(StrictModel):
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


_BY_TYPE: dict[str, type[MissionTask]] = TASKS


# --- meaning (phase 2) -----------------------------------------------------------------------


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
        return Envelope(**si_envelope(given))
    base = resolve_airframe(v.airframe).envelope
    return base.with_overrides(**si_envelope(given)) if given else base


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
    env_found = check_envelope((*at, "envelope"), given, base)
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
    return check_envelope((*at, "envelope"), env.given(), base)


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


def _check_fleet(vehicles: list[Vehicle | None], m: MissionTask) -> Found:
    """A formation's members must share a straight-flight speed band (heterogeneous fleets)."""
    from planner.core.fleet import no_common_speed

    if not m.formation or not vehicles or None in vehicles:
        return []
    try:
        envs = [vehicle_envelope(v) for v in vehicles if v is not None]
    except (KeyError, ValueError, TypeError):
        return []  # reported by the vehicle checks
    vs = [v for v in vehicles if v is not None]
    msg = no_common_speed([v.id for v in vs], [v.airframe for v in vs], envs)
    return [(("vehicles",), msg)] if msg else []


def _check_varying_wind(raw: Any, kind: str) -> Found:
    """``wind.variation`` / ``wind.gradient`` only where the planner accounts for them
    (:attr:`mission.tasks.base.MissionTask.varying_wind`)."""
    if not isinstance(raw, dict) or TASKS[kind].varying_wind:
        return []
    only = ", ".join(k for k, t in TASKS.items() if t.varying_wind)
    return [
        (("wind", key), f"not supported by mission type {kind!r} (only {only})")
        for key in ("variation", "gradient")
        if raw.get(key)
    ]


def _resolved_envelopes(vehicles: list[Vehicle | None]) -> dict[str, Envelope]:
    """Vehicle id -> envelope of the vehicles whose envelope resolves (the others are reported
    by the vehicle checks); of two vehicles with one id, the later one."""
    by_id = {v.id: v for v in vehicles if v is not None}
    out: dict[str, Envelope] = {}
    for vid, v in by_id.items():
        try:
            out[vid] = vehicle_envelope(v)
        except (KeyError, ValueError, TypeError):
            continue
    return out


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
            found += m.problems(ids, len(raw) if isinstance(raw, list) else None)
            found += _check_fleet(vehicles, m)
            found += _check_varying_wind(data.get("wind"), rm["type"])
            found += m.check_envelopes(_resolved_envelopes(vehicles))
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
        task=model.mission.task_dict(),
        source=source,
    )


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

"""Plan files (JSON, ``skyform.plan/1``): atomic writing and checked, located reading.

Layout: ``docs/plan-format.md``. Writing refuses non-finite numbers (JSON has no NaN) and goes
through :mod:`mission.atomic`, so a reader never sees a half-written plan. Reading checks every
required field, equal-length finite arrays and strictly increasing ``t_s``, and reports each
problem as ``FILE:LINE: vehicles.0.airspeed_mps: message``; blocks a problem adds (``phantom``,
``radars``, ``offsets``, ...) are kept in :attr:`planner.core.plan.Plan.extras`.
"""

from __future__ import annotations

import bisect
import json
import math
import os
import re
from dataclasses import MISSING
from dataclasses import fields as dc_fields
from typing import Any

from mission.atomic import write_text
from mission.errors import InputError, Problem
from mission.loader import decode_utf8, field_path, line_of, read_bytes_checked
from planner.core.envelope import Envelope
from planner.core.plan import SCHEMA, TRACK_ARRAYS, Plan, Track, VehiclePlan

#: Largest plan file read or written, bytes (32 MiB: ~30 s to validate; a 4-vehicle plan of
#: 10 minutes at 10 Hz is ~3 MB).  ``skyform validate`` bounds a mission's vehicles x planning
#: steps (:data:`mission.tasks.base.MAX_VEHICLE_SAMPLES`) so that its plan stays below this.
MAX_PLAN_BYTES = 32 << 20

#: Top-level keys every plan has (anything else is a problem extra).
REQUIRED = ("schema", "mission", "origin", "dt_s", "vehicles")

_VEHICLE_KEYS = ("id", "sysid", "airframe", "envelope", *TRACK_ARRAYS)
_ORIGIN_KEYS = ("lat_deg", "lon_deg", "alt_m")
_ENVELOPE_KEYS = tuple(f.name for f in dc_fields(Envelope))
_ENVELOPE_REQUIRED = tuple(f.name for f in dc_fields(Envelope) if f.default is MISSING)

# --- writing ---------------------------------------------------------------------------------


def _finite(v: float) -> bool:
    """True for a finite number (ints too large for a float are not finite)."""
    try:
        return math.isfinite(v)
    except OverflowError:
        return False


def _non_finite(x: Any, path: tuple[str, ...] = ()) -> tuple[str, ...] | None:
    """Path of the first non-finite number in ``x`` (None when all are finite)."""
    if isinstance(x, float | int) and not isinstance(x, bool):
        return None if _finite(x) else path
    if isinstance(x, dict):
        for k, v in x.items():
            got = _non_finite(v, (*path, str(k)))
            if got is not None:
                return got
    elif isinstance(x, list | tuple):
        for i, v in enumerate(x):
            if isinstance(v, float) and math.isfinite(v):
                continue  # the common case, fast
            got = _non_finite(v, (*path, str(i)))
            if got is not None:
                return got
    return None


def _dump(x: Any, indent: int) -> str:
    """JSON with one field per line, but each list of numbers on a single line."""
    pad = "  " * (indent + 1)
    if isinstance(x, dict):
        if all(not isinstance(v, dict | list | tuple) for v in x.values()):
            flat = json.dumps(x, allow_nan=False)
            if len(flat) <= 100:  # small records (origin, a radar, a slot) on one line
                return flat
        items = [f"{pad}{json.dumps(str(k))}: {_dump(v, indent + 1)}" for k, v in x.items()]
        return "{\n" + ",\n".join(items) + "\n" + "  " * indent + "}"
    if isinstance(x, list | tuple):
        if all(not isinstance(v, dict | list | tuple) for v in x):
            return json.dumps(list(x), allow_nan=False)
        items = [f"{pad}{_dump(v, indent + 1)}" for v in x]
        return "[\n" + ",\n".join(items) + "\n" + "  " * indent + "]"
    return json.dumps(x, allow_nan=False)


def plan_to_json(plan: Plan) -> str:
    """The plan's JSON text (``skyform.plan/1``).

    Raises:
        ValueError: a non-finite number anywhere (named by its path), or an extras key that
            collides with a required field.
    """
    d = plan.to_dict()
    bad = _non_finite(d)
    if bad is not None:
        where = field_path(bad)
        raise ValueError(f"plan {plan.mission!r}: {where} is not finite; JSON cannot hold it")
    return _dump(d, 0) + "\n"


def write_plan(path: str | os.PathLike[str], plan: Plan) -> None:
    """Write ``plan`` to ``path`` atomically (temp file beside it, then rename).

    Raises:
        ValueError: see :func:`plan_to_json`; nothing is written then.
        InputError: the plan would be larger than :data:`MAX_PLAN_BYTES` (no reader would
            accept it); nothing is written then.
    """
    text = plan_to_json(plan)
    size = len(text.encode("utf-8"))
    if size > MAX_PLAN_BYTES:
        raise InputError(
            Problem(
                os.fspath(path),
                0,
                "",
                f"the plan would be {size / 2**20:.0f} MiB, more than the "
                f"{MAX_PLAN_BYTES / 2**20:g} MiB a plan file may have: raise mission.dt_s, "
                "shorten mission.duration_max_s or fly fewer vehicles",
            )
        )
    write_text(path, text)


# --- reading ---------------------------------------------------------------------------------

_WS = re.compile(r"[ \t\n\r]*")
_SCALAR = re.compile(
    r"-?Infinity|NaN|true|false|null|-?(?:0|[1-9][0-9]*)(?:\.[0-9]+)?(?:[eE][-+]?[0-9]+)?"
)


class _Located:
    """Where each node of a (syntactically valid) JSON text starts, and duplicate keys."""

    def __init__(self, text: str) -> None:
        self.text = text
        self.newlines = [i for i, c in enumerate(text) if c == "\n"]
        self.lines: dict[tuple[str, ...], int] = {}
        self.duplicates: list[tuple[tuple[str, ...], int]] = []
        self._scan()

    def line(self, pos: int) -> int:
        """1-based line of character offset ``pos``."""
        return bisect.bisect_right(self.newlines, pos - 1) + 1

    def _scan(self) -> None:
        text = self.text
        scanstring = json.decoder.scanstring  # type: ignore[attr-defined]
        # explicit stack of open containers: (kind, path, keys seen, next index)
        stack: list[list[Any]] = []
        pos = _WS.match(text, 0).end()  # type: ignore[union-attr]
        path: tuple[str, ...] = ()
        self.lines[()] = self.line(pos)
        while True:
            c = text[pos] if pos < len(text) else ""
            if c == "{":
                stack.append(["o", path, set(), 0])
                pos += 1
            elif c == "[":
                stack.append(["a", path, None, 0])
                pos += 1
            elif c == '"':
                _, pos = scanstring(text, pos + 1)
            elif c:
                m = _SCALAR.match(text, pos)
                pos = m.end() if m else pos + 1
            # after a value (or an opening bracket), find the next value's path
            while True:
                pos = _WS.match(text, pos).end()  # type: ignore[union-attr]
                if not stack:
                    return
                top = stack[-1]
                c = text[pos] if pos < len(text) else ""
                if c in "}]":
                    stack.pop()
                    pos += 1
                    continue
                if c == ",":
                    pos = _WS.match(text, pos + 1).end()  # type: ignore[union-attr]
                    c = text[pos]
                if top[0] == "o":
                    if c != '"':
                        return  # not reached for valid JSON
                    key, pos = scanstring(text, pos + 1)
                    path = (*top[1], key)
                    if key in top[2]:
                        self.duplicates.append((path, self.line(pos)))
                    top[2].add(key)
                    self.lines.setdefault(path, self.line(pos))
                    pos = _WS.match(text, pos).end() + 1  # type: ignore[union-attr] # ':'
                    pos = _WS.match(text, pos).end()  # type: ignore[union-attr]
                else:
                    path = (*top[1], str(top[3]))
                    top[3] += 1
                    if text[pos] in "{[":  # scalars in arrays share the array's line
                        self.lines.setdefault(path, self.line(pos))
                break


class _Checker:
    """Collects located problems while checking a decoded plan dict."""

    def __init__(self, name: str, located: _Located) -> None:
        self.name = name
        self.located = located
        self.problems: list[Problem] = []

    def add(self, loc: tuple[Any, ...], msg: str) -> None:
        parts = tuple(str(p) for p in loc)
        self.problems.append(
            Problem(self.name, line_of(self.located.lines, parts), field_path(parts), msg)
        )

    def number(self, d: dict, loc: tuple[Any, ...], key: str, positive: bool = False) -> float:
        v = d.get(key)
        if key not in d:
            self.add((*loc, key), "required field missing")
        elif isinstance(v, bool) or not isinstance(v, int | float):
            self.add((*loc, key), f"expected a number, got {type(v).__name__}")
        elif not _finite(v):
            self.add((*loc, key), f"must be finite, got {str(v)[:20]}")
        elif positive and v <= 0:
            self.add((*loc, key), f"must be > 0, got {v}")
        else:
            return float(v)
        return math.nan

    def mapping(self, x: Any, loc: tuple[Any, ...], keys: tuple[str, ...] | None) -> dict | None:
        if not isinstance(x, dict):
            self.add(loc, f"expected an object, got {type(x).__name__}")
            return None
        if keys is not None:
            for k in x:
                if k not in keys:
                    self.add((*loc, k), f"unknown key; allowed: {', '.join(keys)}")
        return x

    def track(self, d: dict, loc: tuple[Any, ...]) -> Track | None:
        ok = True
        n = None
        for name in TRACK_ARRAYS:
            arr = d.get(name)
            at = (*loc, name)
            if name not in d:
                self.add(at, "required array missing")
                ok = False
                continue
            if not isinstance(arr, list):
                self.add(at, f"expected an array of numbers, got {type(arr).__name__}")
                ok = False
                continue
            bad = next(
                (
                    i
                    for i, v in enumerate(arr)
                    if isinstance(v, bool) or not isinstance(v, int | float) or not _finite(v)
                ),
                None,
            )
            if bad is not None:
                self.add(at, f"element {bad} must be a finite number, got {arr[bad]!r}")
                ok = False
                continue
            if n is None:
                n = len(arr)
                if n == 0:
                    self.add(at, "must hold at least one sample")
                    ok = False
            elif len(arr) != n:
                self.add(at, f"length {len(arr)} differs from t_s length {n}")
                ok = False
            if name == "t_s":
                k = next((i for i in range(1, len(arr)) if arr[i] <= arr[i - 1]), None)
                if k is not None:
                    self.add(
                        at, f"must be strictly increasing: t_s[{k}] = {arr[k]} <= {arr[k - 1]}"
                    )
                    ok = False
        return Track.from_dict(d) if ok else None

    def envelope(self, x: Any, loc: tuple[Any, ...]) -> Envelope | None:
        d = self.mapping(x, loc, _ENVELOPE_KEYS)
        if d is None:
            return None
        before = len(self.problems)
        vals = {}
        for k in _ENVELOPE_KEYS:
            if k in d or k in _ENVELOPE_REQUIRED:
                vals[k] = self.number(d, loc, k)
        if len(self.problems) > before or any(k not in _ENVELOPE_KEYS for k in d):
            return None
        env = object.__new__(Envelope)
        for f in dc_fields(Envelope):
            object.__setattr__(env, f.name, vals.get(f.name, f.default))
        problems = env.problems()
        for text in problems:
            name, _, msg = text.partition(": ")
            self.add((*loc, name), msg)
        return None if problems else Envelope(**vals)


def _check_plan(c: _Checker, d: Any) -> Plan | None:
    if not isinstance(d, dict):
        c.add((), f"top level must be a JSON object, got {type(d).__name__}")
        return None
    schema = d.get("schema")
    if schema != SCHEMA:
        c.add(("schema",), f"expected {SCHEMA!r}, got {schema!r}")
        return None  # another layout: the rest would only add noise
    mission = d.get("mission")
    if "mission" not in d:
        c.add(("mission",), "required field missing")
    elif not isinstance(mission, str) or not mission:
        c.add(("mission",), f"expected the mission name (a string), got {mission!r}")
    origin = c.mapping(d.get("origin"), ("origin",), _ORIGIN_KEYS) if "origin" in d else None
    if "origin" not in d:
        c.add(("origin",), "required field missing")
    elif origin is not None:
        for k in _ORIGIN_KEYS:
            c.number(origin, ("origin",), k)
    dt = c.number(d, (), "dt_s", positive=True)
    vehicles = d.get("vehicles")
    out: list[VehiclePlan] = []
    if not isinstance(vehicles, list) or not vehicles:
        c.add(("vehicles",), "expected a non-empty array of vehicle objects")
        vehicles = []
    ids: list[str] = []
    for i, v in enumerate(vehicles):
        loc = ("vehicles", i)
        vd = c.mapping(v, loc, _VEHICLE_KEYS)
        if vd is None:
            continue
        before = len(c.problems)
        for k in ("id", "sysid", "airframe"):
            if k not in vd:
                c.add((*loc, k), "required field missing")
        vid, sysid, af = vd.get("id"), vd.get("sysid"), vd.get("airframe")
        if "id" not in vd:
            pass
        elif not isinstance(vid, str) or not vid:
            c.add((*loc, "id"), f"expected a vehicle id (string), got {vid!r}")
        elif vid in ids:
            c.add((*loc, "id"), f"duplicate vehicle id {vid!r}")
        else:
            ids.append(vid)
        if "sysid" not in vd:
            pass
        elif isinstance(sysid, bool) or not isinstance(sysid, int) or not 1 <= sysid <= 254:
            c.add((*loc, "sysid"), f"expected an integer 1-254, got {sysid!r}")
        if "airframe" in vd and (not isinstance(af, str) or not af):
            c.add((*loc, "airframe"), f"expected an airframe name, got {af!r}")
        env = (
            c.envelope(vd["envelope"], (*loc, "envelope"))
            if "envelope" in vd
            else c.add((*loc, "envelope"), "required field missing")
        )
        track = c.track(vd, loc)
        if len(c.problems) == before and env is not None and track is not None:
            out.append(VehiclePlan(vid, sysid, af, env, track))  # type: ignore[arg-type]
    extras = {k: v for k, v in d.items() if k not in REQUIRED}
    _check_extras(c, extras, ids, len(vehicles))
    if c.problems:
        return None
    return Plan(mission, dict(origin), dt, out, extras)  # type: ignore[arg-type]


def _check_extras(c: _Checker, extras: dict[str, Any], ids: list[str], n: int) -> None:
    """Check the problem blocks this format documents; others only for finite numbers."""
    for key, val in extras.items():
        if key not in ("phantom", "radars", "offsets"):
            bad = _non_finite(val, (key,))
            if bad is not None:
                c.add(bad, "numbers must be finite (JSON has no NaN/Infinity)")
    if "phantom" in extras:
        ph = c.mapping(extras["phantom"], ("phantom",), None)
        if ph is not None:
            c.track(ph, ("phantom",))
            if "envelope" in ph:
                c.envelope(ph["envelope"], ("phantom", "envelope"))
    if "radars" in extras:
        radars = extras["radars"]
        if not isinstance(radars, list):
            c.add(("radars",), "expected an array of {north_m, east_m, up_m}")
        else:
            if len(radars) != n:
                c.add(("radars",), f"needs one radar per vehicle: {n} vehicles, {len(radars)}")
            for j, r in enumerate(radars):
                rd = c.mapping(r, ("radars", j), ("north_m", "east_m", "up_m"))
                if rd is not None:
                    for k in ("north_m", "east_m", "up_m"):
                        c.number(rd, ("radars", j), k)
    if "offsets" in extras:
        shapes = extras["offsets"]
        if not isinstance(shapes, list) or not shapes:
            c.add(("offsets",), "expected a non-empty array of {from_waypoint, offsets}")
            return
        for j, s in enumerate(shapes):
            loc = ("offsets", j)
            sd = c.mapping(s, loc, ("from_waypoint", "offsets"))
            if sd is None:
                continue
            k = sd.get("from_waypoint")
            if isinstance(k, bool) or not isinstance(k, int) or k < 0:
                c.add((*loc, "from_waypoint"), f"expected a waypoint index >= 0, got {k!r}")
            slots = c.mapping(sd.get("offsets"), (*loc, "offsets"), tuple(ids))
            if slots is None:
                continue
            for vid in ids:
                if vid not in slots:
                    c.add((*loc, "offsets"), f"no slot for vehicle {vid}")
                    continue
                slot = c.mapping(slots[vid], (*loc, "offsets", vid), ("forward_m", "right_m"))
                if slot is not None:
                    c.number(slot, (*loc, "offsets", vid), "forward_m")
                    c.number(slot, (*loc, "offsets", vid), "right_m")


def field_lines(text: str) -> dict[tuple[str, ...], int]:
    """The 1-based line where each node of a (syntactically valid) plan JSON ``text`` starts, by
    field path (object keys, list indices as strings), for locating problems found later
    (``skyform verify``).

    Args:
        text: the plan file's JSON text.
    """
    return _Located(text).lines


def parse_plan(text: str, name: str = "<plan>") -> Plan:
    """Decode and check plan JSON ``text`` (``name`` labels the messages).

    Raises:
        InputError: every problem found, located by line.
    """
    try:
        # NaN/Infinity are not JSON; decode them so the checks can name where they are
        d = json.loads(text, parse_constant=lambda s: float(s.replace("Infinity", "inf")))
    except json.JSONDecodeError as e:
        raise InputError(
            Problem(name, e.lineno, "", f"JSON syntax error: {e.msg}", column=e.colno)
        ) from None
    except RecursionError:
        raise InputError(Problem(name, 0, "", "JSON nested too deeply")) from None
    except ValueError as e:  # e.g. an integer literal longer than Python's 4300-digit limit
        raise InputError(Problem(name, 0, "", f"JSON cannot be decoded: {e}")) from None
    located = _Located(text)
    c = _Checker(name, located)
    for path, line in located.duplicates:
        c.problems.append(Problem(name, line, field_path(path), "duplicate key"))
    plan = _check_plan(c, d)
    if c.problems or plan is None:
        raise InputError(sorted(c.problems, key=lambda p: p.line))
    return plan


def read_plan(path: str | os.PathLike[str]) -> Plan:
    """Read and check a plan file.

    Raises:
        InputError: unreadable, not UTF-8, bad JSON, or any layout problem (all of them, each
            ``FILE:LINE: path.to.field: message``).
    """
    name = str(path)
    data = read_bytes_checked(path, MAX_PLAN_BYTES, what="plan file")
    return parse_plan(decode_utf8(name, data), name)


def describe_plan(plan: Plan) -> str:
    """One-line summary of a plan: mission, vehicles, samples, duration, extras."""
    n = len(plan.vehicles)
    t = plan.vehicles[0].track.t_s if plan.vehicles else None
    span = f", {len(t)} samples over {t[-1] - t[0]:g} s" if t is not None and len(t) else ""
    extras = f", extras: {', '.join(plan.extras)}" if plan.extras else ""
    return f"plan {plan.mission!r}: {n} vehicle{'s' * (n != 1)}{span}{extras}"

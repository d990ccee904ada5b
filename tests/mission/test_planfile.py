"""Plan files: round trip, atomic writes, located errors for bad plans."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mission.atomic import atomic_open
from mission.errors import InputError
from mission.planfile import parse_plan, plan_to_json, read_plan, write_plan
from planner.core.airframes import AIRFRAMES
from planner.core.plan import SCHEMA, TRACK_ARRAYS, Plan, Track, VehiclePlan


def track(n: int = 50, v: float = 40.0, heading: float = 0.3, dt: float = 0.1) -> Track:
    """A straight, level, constant-speed track along ``heading`` (rad)."""
    t = np.arange(n) * dt
    return Track(
        t_s=t,
        north_m=v * t * math.cos(heading),
        east_m=v * t * math.sin(heading),
        up_m=np.full(n, 300.0),
        heading_rad=np.full(n, heading),
        airspeed_mps=np.full(n, v),
        turn_rate_rps=np.zeros(n),
    )


def plan(n_vehicles: int = 3, **extras) -> Plan:
    env = AIRFRAMES["c172p"].envelope
    vs = [VehiclePlan(f"v{i}", i + 1, "c172p", env, track()) for i in range(n_vehicles)]
    return Plan("test", {"lat_deg": 47.0, "lon_deg": 8.0, "alt_m": 500.0}, 0.1, vs, extras)


def radar_extras(n: int) -> dict:
    return {
        "phantom": track(v=400.0).to_dict(),
        "radars": [{"north_m": -20000.0 + i, "east_m": 5000.0, "up_m": 0.0} for i in range(n)],
    }


def test_round_trip(tmp_path):
    p = plan(3, **radar_extras(3))
    path = tmp_path / "plan.json"
    write_plan(path, p)
    q = read_plan(path)
    assert q.to_dict() == p.to_dict()
    assert q.extras["radars"] == p.extras["radars"]
    for a, b in zip(p.vehicles, q.vehicles, strict=True):
        assert a.envelope == b.envelope
        for name in TRACK_ARRAYS:
            np.testing.assert_array_equal(getattr(a.track, name), getattr(b.track, name))
    # the file is plain JSON with the documented schema string
    d = json.loads(path.read_text())
    assert d["schema"] == SCHEMA == "skyform.plan/1"
    assert set(d["vehicles"][0]) == {"id", "sysid", "airframe", "envelope", *TRACK_ARRAYS}


def test_offsets_extra_round_trip(tmp_path):
    shapes = [
        {
            "from_waypoint": 0,
            "offsets": {f"v{i}": {"forward_m": -50.0 * i, "right_m": 0.0} for i in range(2)},
        }
    ]
    p = plan(2, offsets=shapes)
    write_plan(tmp_path / "p.json", p)
    assert read_plan(tmp_path / "p.json").extras["offsets"] == shapes


def test_non_finite_never_written(tmp_path):
    path = tmp_path / "plan.json"
    write_plan(path, plan(1))
    before = path.read_bytes()
    bad = plan(1)
    bad.vehicles[0].track.airspeed_mps[7] = math.nan
    with pytest.raises(ValueError, match=r"vehicles\.0\.airspeed_mps\.7 is not finite"):
        write_plan(path, bad)
    with pytest.raises(ValueError, match=r"phantom\.up_m"):
        write_plan(path, plan(1, phantom={"up_m": [math.inf]}))
    assert path.read_bytes() == before  # old plan untouched
    assert sorted(x.name for x in tmp_path.iterdir()) == ["plan.json"]  # no temp file left


def test_atomic_write_leaves_no_partial_file(tmp_path):
    path = tmp_path / "plan.json"
    write_plan(path, plan(1))
    before = path.read_bytes()
    text = plan_to_json(plan(4))
    with pytest.raises(RuntimeError), atomic_open(path) as f:
        f.write(text[: len(text) // 2])  # half a plan written, then the writer fails
        raise RuntimeError("writer died")
    assert path.read_bytes() == before
    assert read_plan(path).to_dict() == plan(1).to_dict()
    assert sorted(x.name for x in tmp_path.iterdir()) == ["plan.json"]


def _text(p: Plan | None = None) -> str:
    return plan_to_json(p or plan(2, **radar_extras(2)))


def _line(text: str, needle: str, nth: int = 1) -> int:
    pos = -1
    for _ in range(nth):
        pos = text.index(needle, pos + 1)
    return text.count("\n", 0, pos) + 1


def _problems(text: str) -> list[str]:
    with pytest.raises(InputError) as e:
        parse_plan(text, "p.json")
    return [str(p) for p in e.value.problems]


BAD = [
    # (name, old, new, nth occurrence, field, message); the line is that of the replacement
    ("schema", '"skyform.plan/1"', '"skyform.plan/9"', 1, "schema", "expected 'skyform.plan/1'"),
    (
        "nan",
        '"airspeed_mps": [40.0',
        '"airspeed_mps": [NaN',
        2,
        "vehicles.1.airspeed_mps",
        "finite",
    ),
    ("inf", '"dt_s": 0.1', '"dt_s": Infinity', 1, "dt_s", "finite"),
    (
        "length",
        '"east_m": [0.0, ',
        '"east_m": [',
        1,
        "vehicles.0.east_m",
        "differs from t_s length 50",
    ),
    ("t_order", '"t_s": [0.0, 0.1', '"t_s": [0.0, 0.0', 1, "vehicles.0.t_s", "strictly increasing"),
    ("type", '"sysid": 2', '"sysid": "2"', 1, "vehicles.1.sysid", "integer 1-254"),
    ("envelope", '"r_min_m": 250.0', '"r_min_m": -250.0', 2, "vehicles.1.envelope.r_min_m", "> 0"),
    (
        "env_key",
        '"r_min_m": 250.0',
        '"r_min_deg": 250.0',
        1,
        "vehicles.0.envelope.r_min_deg",
        "unknown key",
    ),
    (
        "vehicle_key",
        '"sysid": 1,',
        '"sysid": 1, "sysidd": 1,',
        1,
        "vehicles.0.sysidd",
        "unknown key",
    ),
    ("missing", '"airframe": "c172p",', "", 1, "vehicles.0.airframe", "required field missing"),
    (
        "dup",
        '"mission": "test",',
        '"mission": "test", "mission": "x",',
        1,
        "mission",
        "duplicate key",
    ),
    (
        "phantom",
        '"heading_rad": [',
        '"heading_rad": [true, ',
        3,
        "phantom.heading_rad",
        "finite number",
    ),
    ("radar", '"up_m": 0.0}', '"up_m": "low"}', 2, "radars.1.up_m", "expected a number"),
]


@pytest.mark.parametrize("case", BAD, ids=lambda c: c[0])
def test_bad_plan_located(case):
    _, old, new, nth, field, message = case
    text = _text()
    pos = -1
    for _ in range(nth):
        pos = text.index(old, pos + 1)
    bad = text[:pos] + new + text[pos + len(old) :]
    # a removed field is located at its parent object
    line = bad.count("\n", 0, bad.rindex("{", 0, pos) if not new else pos) + 1
    got = _problems(bad)
    head = f"p.json:{line}: {field}: "
    assert any(s.startswith(head) and message in s for s in got), (head, message, got)


def test_radar_count_and_syntax():
    p = plan(3, **radar_extras(2))
    text = plan_to_json(p)
    got = _problems(text)
    radars_line = _line(text, '"radars"')
    assert got == [f"p.json:{radars_line}: radars: needs one radar per vehicle: 3 vehicles, 2"]
    broken = text.replace('"dt_s": 0.1,', '"dt_s": 0.1', 1)
    (msg,) = _problems(broken)
    line = _line(broken, '"vehicles"')
    assert msg.startswith(f"p.json:{line}:") and "JSON syntax error" in msg
    assert _problems("[]") == ["p.json:1: top level must be a JSON object, got list"]


def test_validate_cli_reads_plans(tmp_path):
    good = tmp_path / "good.json"
    write_plan(good, plan(2))
    bad = tmp_path / "bad.json"
    bad.write_text(_text().replace('"t_s": [0.0, 0.1', '"t_s": [0.0, -0.1', 1))
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "mission",
            "validate",
            str(good),
            str(bad),
            str(tmp_path / "no.json"),
        ],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert r.returncode == 2
    assert r.stdout.startswith(f"{good}: ok: plan 'test': 2 vehicles, 50 samples")
    assert f"{bad}:" in r.stderr and "vehicles.0.t_s: must be strictly increasing" in r.stderr
    assert f"{tmp_path / 'no.json'}: file not found" in r.stderr
    assert "Traceback" not in r.stderr


@settings(max_examples=150, deadline=None, database=None)
@given(st.data())
def test_plan_mutations_never_crash(data):
    """Byte-level mutations of a plan: a Plan or an InputError, never another exception."""
    text = bytearray(plan_to_json(plan(2, **radar_extras(2))).encode())
    for _ in range(data.draw(st.integers(1, 6))):
        i = data.draw(st.integers(0, len(text) - 1))
        op = data.draw(st.sampled_from(["flip", "insert", "delete"]))
        if op == "flip":
            text[i] = data.draw(st.integers(0, 255))
        elif op == "insert":
            text[i:i] = data.draw(st.sampled_from([b",", b"{", b"[", b'"', b"NaN", b"-", b"\xff"]))
        else:
            del text[i : i + data.draw(st.integers(1, 30))]
    try:
        got = parse_plan(bytes(text).decode("utf-8", errors="replace"), "p.json")
    except InputError as e:
        assert e.problems and all(str(p).startswith("p.json") for p in e.problems)
    else:
        assert isinstance(got, Plan)

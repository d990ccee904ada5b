"""Property tests: generated valid missions validate; mutations never crash the CLI.

Mutated files must give exit 0 or 2 only, never an exception or a traceback; every problem line
is located (``FILE[:LINE[:COL]]: ...``). Most runs call :func:`mission.cli.main` in-process for
speed; a few go through a real subprocess.
"""

from __future__ import annotations

import atexit
import contextlib
import copy
import io
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import yaml
from _missions import DIAMOND, radar, reconfiguration, rigid
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mission.cli import main
from mission.tasks.base import DT_MIN_S
from planner.core.airframes import AIRFRAMES

SETTINGS = settings(
    max_examples=int(os.environ.get("SKYFORM_FUZZ_EXAMPLES", "100")),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
    database=None,
)
LINE_RE = re.compile(r"^\S+?(:\d+){0,2}: .+$")
TMP = Path(tempfile.mkdtemp(prefix="skyform-fuzz-"))
atexit.register(shutil.rmtree, TMP, True)

finite = st.floats(-1e5, 1e5, allow_nan=False, allow_infinity=False)
ids = st.from_regex(r"\A[A-Za-z0-9][A-Za-z0-9_-]{0,7}\Z")


@st.composite
def valid_missions(draw: st.DrawFn) -> dict[str, Any]:
    """A random valid mission of one of the three seed-000 types."""
    kind = draw(st.sampled_from(["rigid_formation", "reconfiguration", "radar_deception"]))
    n = draw(st.integers(1, 6))
    names = draw(st.lists(ids, min_size=n, max_size=n, unique=True))
    if kind == "radar_deception":
        d = radar(n)
    else:
        d = rigid({k: (-60.0 * j, 55.0 * (j % 2)) for j, k in enumerate(names)})
        if kind == "reconfiguration":
            d = reconfiguration()
            d["vehicles"] = rigid(DIAMOND)["vehicles"]
            names = list(DIAMOND)
    sysids = draw(
        st.lists(st.integers(1, 254), min_size=len(names), max_size=len(names), unique=True)
    )
    heading = draw(st.floats(-180, 180))
    for v, vid, sid in zip(d["vehicles"], names, sysids, strict=False):
        if kind == "radar_deception":
            v["id"] = vid
        v["sysid"] = sid
        af = draw(st.sampled_from([*sorted(AIRFRAMES), "custom"]))
        v["airframe"] = af
        if af == "custom":
            vs = draw(st.floats(5, 40))
            vmin = vs * 1.2 * draw(st.floats(1.0, 1.5))
            v["envelope"] = {
                "v_stall_mps": vs,
                "v_min_mps": vmin,
                "v_max_mps": vmin + draw(st.floats(1, 60)),
                "bank_max_deg": draw(st.floats(5, 80)),
                "r_min_m": draw(st.floats(10, 2000)),
                "accel_max_mps2": draw(st.floats(0.01, 10)),
                "turn_accel_max_rps2": draw(st.floats(0.001, 1)),
            }
            lo, hi = vmin, vmin + 1
        else:
            env = AIRFRAMES[af].envelope
            if draw(st.booleans()):
                v["envelope"] = {"bank_max_deg": draw(st.floats(10, 45)), "r_min_m": 300.0}
            lo, hi = env.v_min_mps, env.v_max_mps
        v["initial"]["airspeed_mps"] = draw(st.floats(lo, hi))
        v["initial"]["heading_deg"] = heading
        v["initial"]["up_m"] = draw(finite)
    if kind != "radar_deception":
        # a formation flies at one speed: members of a generated *valid* formation share the
        # first member's airframe and envelope (mixed fleets without a common speed band are
        # rejected since issue 7; tests/planner/test_mixed_fleet.py covers them)
        v0 = d["vehicles"][0]
        for v in d["vehicles"][1:]:
            v["airframe"] = v0["airframe"]
            v.pop("envelope", None)
            if "envelope" in v0:
                v["envelope"] = copy.deepcopy(v0["envelope"])
            v["initial"]["airspeed_mps"] = v0["initial"]["airspeed_mps"]
        m = d["mission"]
        m["dt_s"] = draw(st.floats(DT_MIN_S, 2.0))
        m["cruise_mps"] = draw(st.floats(1, 100))
        if draw(st.booleans()):
            d["wind"] = (
                {"turbulence": {"sigma_mps": draw(st.floats(0, 5))}} if draw(st.booleans()) else {}
            )
            d["wind"] |= {
                "north_mps": draw(st.floats(-20, 20)),
                "east_mps": draw(st.floats(-20, 20)),
            }
    d["origin"]["lat_deg"] = draw(st.floats(-90, 90))
    d["origin"]["lon_deg"] = draw(st.floats(-180, 180))
    return d


def validate(text: bytes) -> tuple[int, str, str, Path]:
    """Write ``text`` to a file and run ``skyform validate`` on it in-process."""
    path = TMP / "m.yaml"
    path.write_bytes(text)
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(["validate", str(path)])
    return rc, out.getvalue(), err.getvalue(), path


def check_outcome(rc: int, out: str, err: str, path: Path) -> None:
    assert rc in (0, 2), (rc, err)
    assert "Traceback" not in err
    if rc == 0:
        assert out.startswith(f"{path}: ok: ") and err == ""
    else:
        lines = err.splitlines()
        assert lines, "exit 2 without a message"
        for line in lines:
            assert line.startswith(str(path)), line
            assert LINE_RE.match(line), line


@SETTINGS
@given(valid_missions())
def test_generated_missions_validate(d):
    rc, out, err, path = validate(yaml.safe_dump(d, sort_keys=False).encode())
    assert rc == 0, err
    assert out.startswith(f"{path}: ok: mission ")


WEIRD = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**70), 2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=20),
    st.lists(st.integers(), max_size=3),
    st.dictionaries(st.text(max_size=5), st.integers(), max_size=3),
    st.just(float("nan")),
    st.just(math.inf),
    st.just(-1.0),
    st.just(0),
    st.just("custom"),
    st.just(10**400),
    st.binary(max_size=5),
    st.dates(),
)


def _paths(x: Any, prefix: tuple = ()) -> list[tuple]:
    out = [prefix]
    if isinstance(x, dict):
        for k, v in x.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(x, list):
        for i, v in enumerate(x):
            out += _paths(v, (*prefix, i))
    return out


@st.composite
def field_mutations(draw: st.DrawFn) -> dict[str, Any]:
    d = copy.deepcopy(draw(valid_missions()))
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p in _paths(d) if p]
        if not paths:
            break
        p = draw(st.sampled_from(paths))
        parent = d
        for k in p[:-1]:
            parent = parent[k]
        op = draw(st.sampled_from(["set", "delete", "add_key", "rename"]))
        if op == "set":
            parent[p[-1]] = draw(WEIRD)
        elif op == "delete":
            del parent[p[-1]]
        elif op == "add_key" and isinstance(parent, dict):
            parent[draw(st.text(min_size=1, max_size=12))] = draw(WEIRD)
        elif op == "rename" and isinstance(parent, dict):
            parent[str(p[-1])[::-1] + "x"] = parent.pop(p[-1])
    return d


@SETTINGS
@given(field_mutations())
def test_field_mutations_never_crash(d):
    check_outcome(*validate(yaml.safe_dump(d, sort_keys=False, allow_unicode=True).encode()))


@st.composite
def byte_mutations(draw: st.DrawFn) -> bytes:
    data = bytearray(yaml.safe_dump(draw(valid_missions()), sort_keys=False).encode())
    for _ in range(draw(st.integers(1, 8))):
        if not data:
            break
        i = draw(st.integers(0, len(data) - 1))
        op = draw(st.sampled_from(["flip", "insert", "delete", "truncate", "dup"]))
        if op == "flip":
            data[i] = draw(st.integers(0, 255))
        elif op == "insert":
            data[i:i] = draw(
                st.sampled_from(
                    [
                        b":",
                        b"- ",
                        b"{",
                        b"[",
                        b"\t",
                        b"&a ",
                        b"*a",
                        b"!!python/object ",
                        b"\xff",
                        b"\x00",
                        b"\n  ",
                        b"'",
                        b'"',
                    ]
                )
            )
        elif op == "delete":
            del data[i : i + draw(st.integers(1, 20))]
        elif op == "truncate":
            del data[i:]
        else:
            j = draw(st.integers(i, min(len(data), i + 200)))
            data[j:j] = data[i:j]
    return bytes(data)


@SETTINGS
@given(byte_mutations())
def test_byte_mutations_never_crash(data):
    check_outcome(*validate(data))


def test_subprocess_mutations_no_traceback(tmp_path):
    """A few hostile files through the real CLI process: exit 2, no traceback."""
    texts = [
        b"a: &x [*x]\n",  # recursive alias
        b"[" * 5000 + b"]" * 5000,  # deep nesting
        b"name: !!python/object/apply:os.system ['true']\n",  # unsafe tag
        b"\x00\x01\x02",
        b"? [a, b]\n: 1\n",  # complex key
        b"name: x\n" * 3,
        yaml.safe_dump({"vehicles": [{"id": 1, "sysid": True, "initial": []}]}).encode(),
        b"x: 2001-01-01\nname: 2001-01-01\n",
        b"name: 1" + b"0" * 5000 + b"\n",  # beyond Python's int digit limit
        b"name: !!binary aGVsbG8=\nvehicles: !!set {a, b}\norigin: !!omap [a: 1]\n",
        b"<<: {name: x}\nvehicles: [&v {id: a}, *v]\n",
    ]
    paths = []
    for i, t in enumerate(texts):
        p = tmp_path / f"h{i}.yaml"
        p.write_bytes(t)
        paths.append(str(p))
    r = subprocess.run(
        [sys.executable, "-m", "mission", "validate", *paths],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    for p in paths:
        assert any(line.startswith(p + ":") for line in r.stderr.splitlines()), (p, r.stderr)
    assert all(LINE_RE.match(line) for line in r.stderr.splitlines()), r.stderr


#: YAML 1.1-only number spellings (issue 12) and how YAML 1.1 would misread them
YAML11_FORMS = st.one_of(
    st.integers(1, 7).map(lambda d: f"0{d}{d}"),  # leading-zero octal: 011 -> 9
    st.integers(1, 59).map(lambda m: f"1:{m:02d}"),  # base 60: 1:30 -> 90
    st.integers(0, 255).map(lambda x: f"0x{x:X}"),
    st.integers(0, 31).map(lambda x: f"0b{x:b}"),
    st.integers(1, 999).map(lambda x: f"1_{x:03d}"),
)


@SETTINGS
@given(valid_missions(), YAML11_FORMS, st.integers(0, 10**6))
def test_yaml11_number_forms_in_any_numeric_field_are_refused(d, form, pick):
    """Any number of a valid mission spelled in a YAML 1.1-only form: exit 2, located at it."""
    text = yaml.safe_dump(d, sort_keys=False)
    spots = [m for m in re.finditer(r"(?<=: )-?\d+(?:\.\d+)?(?=\n)", text)]
    assert spots
    m = spots[pick % len(spots)]
    bad = text[: m.start()] + form + text[m.end() :]
    rc, out, err, path = validate(bad.encode())
    check_outcome(rc, out, err, path)
    assert rc == 2, (form, out)
    line = bad.count("\n", 0, m.start()) + 1
    assert f"{path}:{line}:" in err and "YAML 1.1" in err, err

"""One home each (issue 13): the angle wrap (planner.core.frames.wrap_pi / wrap_2pi), standard
gravity (planner.core.envelope.G0_MPS2) and the Gauss-Legendre rule (planner.core.quadrature).

The source of every package, the benchmarks and the test helpers is scanned for inline copies;
a hit names the file and line.  The homes themselves are the only allowed places.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from planner.core.envelope import G0_MPS2
from planner.core.frames import wrap_2pi, wrap_pi
from planner.core.quadrature import GL8_NODES, GL8_WEIGHTS, gauss_legendre, gauss_legendre_unit

ROOT = Path(__file__).resolve().parents[2]
SCANNED = ("planner", "mission", "sim", "autopilot_bridge", "benchmarks", "tests")

#: (what, pattern, the one file allowed to hold it)
COPIES = (
    # (x + pi) % (2 pi) - pi, np.remainder(x + pi, 2 pi) - pi, math.remainder(x, 2 pi),
    # x % (2 pi) with any spelling of pi, and the complex-exponential round trip
    (
        "angle wrap",
        re.compile(r"(%|remainder\().{0,60}2(\.0)?\s*\*\s*(math|np)\.pi|np\.angle\(np\.exp\(1j"),
        "planner/core/frames.py",
    ),
    ("standard gravity", re.compile(r"\b9\.8(0665|1)?\b"), "planner/core/envelope.py"),
    ("Gauss-Legendre rule", re.compile(r"leggauss"), "planner/core/quadrature.py"),
)


def _sources() -> list[Path]:
    out: list[Path] = []
    for top in SCANNED:
        out += sorted((ROOT / top).rglob("*.py"))
    return [p for p in out if p.name != Path(__file__).name]


@pytest.mark.parametrize(("what", "pattern", "home"), COPIES, ids=[c[0] for c in COPIES])
def test_no_inline_copy_outside_its_home(what: str, pattern: re.Pattern[str], home: str) -> None:
    hits = []
    for path in _sources():
        rel = path.relative_to(ROOT).as_posix()
        if rel == home:
            continue
        for n, line in enumerate(path.read_text().splitlines(), 1):
            if pattern.search(line.split("#", 1)[0]):
                hits.append(f"{rel}:{n}: {line.strip()}")
    assert hits == [], f"{what} copied outside {home}:\n" + "\n".join(hits)


def test_the_homes_hold_what_they_say() -> None:
    """The homes compute what the copies did, bit for bit (so replacing a copy changes no
    float): the wrap is Python's float modulo, the rules are numpy's leggauss."""
    rng = np.random.default_rng(13)
    xs = np.concatenate([rng.normal(0.0, 10.0, 2000), [np.pi, -np.pi, 0.0, 2 * np.pi, 1e-300]])
    inline = np.array([(float(x) + np.pi) % (2.0 * np.pi) - np.pi for x in xs])
    assert np.array_equal(wrap_pi(xs).view(np.int64), inline.view(np.int64))
    assert all(float(wrap_pi(float(x))) == y for x, y in zip(xs, inline, strict=True))
    assert np.array_equal(wrap_2pi(xs), np.array([float(x) % (2.0 * np.pi) for x in xs]))
    assert G0_MPS2 == 9.80665  # the standard gravity itself
    for n in (4, 8):
        x, w = np.polynomial.legendre.leggauss(n)
        gx, gw = gauss_legendre(n)
        assert np.array_equal(gx, x) and np.array_equal(gw, w)
        ux, uw = gauss_legendre_unit(n)
        assert np.array_equal(ux, 0.5 * (x + 1.0)) and np.array_equal(uw, 0.5 * w)
    ux, uw = gauss_legendre_unit(8)
    assert GL8_NODES == tuple(float(v) for v in ux)
    assert GL8_WEIGHTS == tuple(float(v) for v in uw)

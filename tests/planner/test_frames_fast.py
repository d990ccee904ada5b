"""FastGeodesy: the scalar-math conversions agree with pymap3d's (LocalFrame) everywhere."""

from __future__ import annotations

import random

import pytest

from planner.core.frames import LocalFrame


@pytest.mark.parametrize(
    "origin",
    [LocalFrame(46.9, 7.5, 510.0), LocalFrame(-33.9, 151.2, 20.0), LocalFrame(78.2, -15.6, 5.0)],
    ids=["alps", "south", "arctic"],
)
def test_fast_conversions_match_pymap3d_within_a_micrometre(origin: LocalFrame) -> None:
    f = origin.fast
    rng = random.Random(1)
    for _ in range(300):
        n, e, u = rng.uniform(-50e3, 50e3), rng.uniform(-50e3, 50e3), rng.uniform(-500, 8e3)
        lat, lon, alt = origin.to_geodetic(n, e, u)
        flat, flon, falt = f.to_geodetic(n, e, u)
        # 1e-11 deg is about 1 micrometre on the ground
        assert abs(flat - lat) < 1e-11 and abs(flon - lon) < 1e-11 and abs(falt - alt) < 1e-6
        back = f.to_local(lat, lon, alt)
        ref = origin.to_local(lat, lon, alt)
        assert max(abs(a - b) for a, b in zip(back, ref, strict=True)) < 1e-6
        assert max(abs(a - b) for a, b in zip(back, (n, e, u), strict=True)) < 1e-6


def test_fast_is_built_once_per_frame() -> None:
    o = LocalFrame(47.0, 8.0, 500.0)
    assert o.fast is o.fast
    assert o == LocalFrame(47.0, 8.0, 500.0)  # the cache is not a field

"""planner.core.plan.closest_approach: the sampled closest pair and the between-samples bound."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.core.plan import closest_approach


def _brute(p: np.ndarray) -> tuple[float, tuple[int, int], int]:
    best = (np.inf, (-1, -1), -1)
    for i in range(p.shape[1]):
        for j in range(i + 1, p.shape[1]):
            d = np.linalg.norm(p[:, i] - p[:, j], axis=1)
            k = int(np.argmin(d))
            if d[k] < best[0]:
                best = (float(d[k]), (i, j), k)
    return best


@given(st.integers(2, 6), st.integers(2, 40), st.integers(0, 2**31 - 1))
@settings(max_examples=60, deadline=None)
def test_matches_brute_force_and_bounds_the_motion_between_samples(n, k, seed):
    rng = np.random.default_rng(seed)
    # random walks: vehicles that really move between samples, some pairs crossing
    p = np.cumsum(rng.normal(0.0, 30.0, (k, n, 3)), axis=0) + rng.normal(0.0, 200.0, (1, n, 3))
    t = np.arange(k) * 0.5
    ap = closest_approach(t, p[..., 0], p[..., 1], p[..., 2])
    d, pair, kk = _brute(p)
    assert ap.distance_m == d and ap.between == pair and ap.t_s == t[kk]
    # the bound is below the distance anywhere on the piecewise-linear motion (fine grid)
    s = np.linspace(0.0, 1.0, 201)[None, :, None, None]
    fine = (p[:-1, None] * (1 - s[0]) + p[1:, None] * s[0]).reshape(-1, n, 3)
    d_fine, _, _ = _brute(fine)
    assert ap.lower_bound_m <= d_fine + 1e-9
    assert ap.lower_bound_m <= ap.distance_m


def test_fewer_than_two_vehicles_is_infinite():
    z = np.zeros((5, 1))
    ap = closest_approach(np.arange(5.0), z, z, z)
    assert ap.distance_m == np.inf and ap.between == (-1, -1)


def test_head_on_pass_between_samples_is_caught():
    """Two vehicles pass through each other between two samples 10 m apart each side: the
    samples say 10 m, the bound says the chord may have brought them to zero."""
    t = np.array([0.0, 1.0])
    north = np.array([[-5.0, 5.0], [5.0, -5.0]])
    z = np.zeros((2, 2))
    ap = closest_approach(t, north, z, z)
    assert ap.distance_m == 10.0
    assert ap.lower_bound_m <= 0.0

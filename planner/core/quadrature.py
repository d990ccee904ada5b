"""The one home of Gauss-Legendre quadrature: position integrals over a step (the integrand, a
speed times the cosine or sine of a smooth heading, is smooth, so a few nodes are exact to
~1e-15 relative).  Every problem takes its rule from here."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def gauss_legendre(n: int) -> tuple[FloatArray, FloatArray]:
    """The ``n``-point Gauss-Legendre rule on [-1, 1] (numpy's ``leggauss``).

    Args:
        n: number of nodes.

    Returns:
        (nodes, weights), each (n,); the weights sum to 2.
    """
    x, w = np.polynomial.legendre.leggauss(n)
    return x, w


def gauss_legendre_unit(n: int) -> tuple[FloatArray, FloatArray]:
    """The ``n``-point Gauss-Legendre rule mapped to [0, 1]: ``(0.5 (x + 1), 0.5 w)``.

    Args:
        n: number of nodes.

    Returns:
        (nodes, weights), each (n,); the weights sum to 1.
    """
    x, w = gauss_legendre(n)
    return 0.5 * (x + 1.0), 0.5 * w


_X8, _W8 = gauss_legendre_unit(8)
#: 8-point rule on [0, 1] as Python floats, for scalar loops (same values as
#: ``gauss_legendre_unit(8)``, bit for bit).
GL8_NODES: tuple[float, ...] = tuple(float(x) for x in _X8)
GL8_WEIGHTS: tuple[float, ...] = tuple(float(w) for w in _W8)

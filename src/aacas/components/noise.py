"""Standard normal numbers from the keyed streams, in numpy and in compiled rows.

Box-Muller on two uniforms of :mod:`aacas.core.random`'s counter-based streams, so both
engines draw the same bits for an episode whatever batch it runs in. The sensors and the
turbulence take their noise from here.
"""

from __future__ import annotations

import math
from typing import Any

import numba as nb
import numpy as np
from numpy.typing import NDArray

from aacas.core.kinematics import Array
from aacas.core.random import uniform, uniform_scalar


def normal(key: NDArray[np.uint64], step: NDArray[np.integer[Any]], s1: int, s2: int) -> Array:
    """Standard normal numbers from streams ``s1``, ``s2`` (Box-Muller, as ``Randoms.normal``)."""
    u1 = 1.0 - uniform(key, step, s1)
    u2 = uniform(key, step, s2)
    return np.sqrt(-2.0 * np.log(u1)) * np.cos(2.0 * math.pi * u2)


def normal_pair(
    key: NDArray[np.uint64], step: NDArray[np.integer[Any]], s1: int, s2: int
) -> tuple[Array, Array]:
    """Two independent standard normals from streams ``s1``, ``s2`` (both Box-Muller outputs)."""
    r = np.sqrt(-2.0 * np.log(1.0 - uniform(key, step, s1)))
    a = 2.0 * math.pi * uniform(key, step, s2)
    return r * np.cos(a), r * np.sin(a)


uniform_row = nb.njit(inline="always")(uniform_scalar)


@nb.njit(inline="always", error_model="numpy")
def normal_row(key, step, s1, s2):  # type: ignore[no-untyped-def]
    """:func:`normal` for one episode (compiled)."""
    u1 = 1.0 - uniform_row(key, step, s1)
    u2 = uniform_row(key, step, s2)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@nb.njit(inline="always", error_model="numpy")
def normal_pair_row(key, step, s1, s2):  # type: ignore[no-untyped-def]
    """:func:`normal_pair` for one episode (compiled)."""
    r = math.sqrt(-2.0 * math.log(1.0 - uniform_row(key, step, s1)))
    a = 2.0 * math.pi * uniform_row(key, step, s2)
    return r * math.cos(a), r * math.sin(a)


__all__ = ["normal", "normal_pair", "normal_pair_row", "normal_row", "uniform_row"]

"""Sample points for sampled sweeps: uniform random, Sobol and Halton.

Points are drawn in the unit cube, one column per sampled axis, and scaled to each
axis's ``range``. The same method, count, seed and dimension give the same points,
bit for bit. Sobol and Halton sequences come from :mod:`scipy.stats.qmc`
(scrambled, seeded).
"""

from __future__ import annotations

import warnings
from functools import lru_cache
from typing import Literal

import numpy as np

Method = Literal["uniform", "sobol", "halton"]


@lru_cache(maxsize=8)
def unit_points(method: Method, n: int, dim: int, seed: int) -> np.ndarray:
    """``(n, dim)`` points in [0, 1): read-only, cached per process."""
    if method == "uniform":
        points = np.random.default_rng(seed).random((n, dim))
    else:
        from scipy.stats import qmc

        engine = (
            qmc.Sobol(dim, scramble=True, seed=seed)
            if method == "sobol"
            else qmc.Halton(dim, scramble=True, seed=seed)
        )
        with warnings.catch_warnings():
            # Sobol's balance wants n = 2^m; other n are still valid low-discrepancy points.
            warnings.simplefilter("ignore", UserWarning)
            points = engine.random(n)
    points.setflags(write=False)
    return points

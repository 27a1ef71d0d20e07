"""Scripted ("ignorant") obstacles that follow a time-parameterised polynomial path.

The paper's non-reactive obstacles follow paths of degree at most two:
``p(t) = c0 + c1 t + c2 t^2`` (m, with t in s). They do not react to the evader.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from aacas.core.batching import take
from aacas.core.kinematics import Array


@dataclass(frozen=True)
class PolynomialPaths:
    """``K`` polynomial paths per episode.

    Attributes:
        coeffs: shape ``(B, K, D + 1, 2)``: for each episode and obstacle, the
            coefficients ``c_0 .. c_D`` of x and y (m / s^i).
    """

    coeffs: Array

    @property
    def count(self) -> int:
        """Number of obstacles ``K``."""
        return int(self.coeffs.shape[1])

    def position(self, t: Array) -> tuple[Array, Array]:
        """Positions (m) at each episode's time ``t`` (s, ``(B,)``), each ``(B, K)``."""
        powers = np.asarray(t, dtype=float)[:, None] ** np.arange(self.coeffs.shape[2])
        p = np.einsum("bkdc,bd->bkc", self.coeffs, powers)
        return p[..., 0], p[..., 1]

    def velocity(self, t: Array) -> tuple[Array, Array]:
        """Velocities (m/s) at each episode's time ``t`` (s, ``(B,)``), each ``(B, K)``."""
        degree = self.coeffs.shape[2] - 1
        if degree == 0:
            zeros = np.zeros(self.coeffs.shape[:2])
            return zeros, zeros.copy()
        i = np.arange(1, degree + 1)
        factors = i * np.asarray(t, dtype=float)[:, None] ** (i - 1)
        v = np.einsum("bkdc,bd->bkc", self.coeffs[:, :, 1:, :], factors)
        return v[..., 0], v[..., 1]

    def take(self, index: NDArray[np.intp]) -> PolynomialPaths:
        """Rows ``index``."""
        return take(self, index)

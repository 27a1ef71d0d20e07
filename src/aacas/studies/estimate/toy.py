"""Problems with a closed-form failure probability, for the tests and the benchmark.

- :class:`Miss`: a straight-flying evader and a straight-flying intruder whose lateral
  offset at the closest approach is Gaussian, ``offset = mu + sigma z0``; the miss
  distance is ``|offset|`` and a failure is ``miss <= r``, so
  ``P = Phi((r - mu) / sigma) - Phi((-r - mu) / sigma)``. The margin is ``miss - r``;
  the other ``dim - 1`` latent coordinates are inert. The most likely failure is
  ``z0 = (r - mu) / sigma`` (the window's end nearest 0), the others 0.
- :class:`Linear`: the half-space ``a . z >= beta |a|``, ``P = Phi(-beta)``, design
  point ``beta a / |a|``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


def normal_cdf(x: float) -> float:
    """``Phi(x)``, accurate in the lower tail (``erfc``)."""
    return 0.5 * math.erfc(-x / math.sqrt(2.0))


@dataclass(frozen=True)
class Miss:
    """The miss distance of two straight flights with a Gaussian lateral offset (m)."""

    mu: float
    sigma: float = 50.0
    r: float = 15.0
    dim: int = 4

    @property
    def p(self) -> float:
        """The exact failure probability."""
        hi = (self.r - self.mu) / self.sigma
        lo = (-self.r - self.mu) / self.sigma
        return normal_cdf(hi) - normal_cdf(lo)

    @property
    def design_point(self) -> NDArray[np.float64]:
        """The failing latent point nearest the origin."""
        z = np.zeros(self.dim)
        z[0] = (self.r - self.mu) / self.sigma if self.mu > self.r else 0.0
        return z

    def margin(self, z: NDArray[np.float64], ids: NDArray[np.int64]) -> NDArray[np.float64]:
        """``|mu + sigma z0| - r``."""
        out: NDArray[np.float64] = np.abs(self.mu + self.sigma * z[:, 0]) - self.r
        return out


def miss_toy(p: float, dim: int = 4, sigma: float = 50.0, r: float = 15.0) -> Miss:
    """The :class:`Miss` toy whose probability is ``p`` (``mu`` found by bisection)."""
    lo, hi = r, r + 40.0 * sigma  # P decreases in mu for mu > 0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if Miss(mid, sigma, r, dim).p > p:
            lo = mid
        else:
            hi = mid
    return Miss(0.5 * (lo + hi), sigma, r, dim)


@dataclass(frozen=True)
class Linear:
    """The half-space failure set ``a . z >= beta |a|`` of a linear limit state."""

    beta: float
    a: tuple[float, ...]

    @property
    def dim(self) -> int:
        """Latent dimensions."""
        return len(self.a)

    @property
    def p(self) -> float:
        """``Phi(-beta)``."""
        return normal_cdf(-self.beta)

    @property
    def design_point(self) -> NDArray[np.float64]:
        """``beta a / |a|``."""
        a = np.asarray(self.a, dtype=float)
        out: NDArray[np.float64] = self.beta * a / np.linalg.norm(a)
        return out

    def margin(self, z: NDArray[np.float64], ids: NDArray[np.int64]) -> NDArray[np.float64]:
        """``beta - a . z / |a|``."""
        a = np.asarray(self.a, dtype=float)
        out: NDArray[np.float64] = self.beta - z @ (a / np.linalg.norm(a))
        return out

"""The optimisers of a search, one ask-tell protocol: cross-entropy, CMA-ES, uniform random.

An optimiser is one search's (one cell's): :func:`~aacas.studies.falsify.search`
makes one per cell with ``factory(config, lo, hi, cell)``, then every iteration
asks each live cell's for ``n`` candidates in its box, simulates them all in one
engine batch and tells each its candidates as simulated and their robustness. The
search keeps the best candidate and the budget; an optimiser only proposes.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import numpy as np

from aacas.core.errors import ConfigError
from aacas.studies.falsify.config import FalsifyConfig


@runtime_checkable
class Optimiser(Protocol):
    """One search's optimiser, minimising ``rho`` over the box ``[lo, hi]``."""

    def ask(self, n: int) -> np.ndarray:
        """``n`` candidates in the box, ``(n, D)``.

        ``n`` is the config's ``population`` but in the last iteration, where the
        budget may leave fewer.
        """
        ...

    def tell(self, x: np.ndarray, rho: np.ndarray) -> None:
        """The asked candidates as simulated ``(n, D)`` and their robustness ``(n,)`` (m).

        ``x`` is decoded: switch times sorted, disturbance pairs scaled into their disc.
        """
        ...


#: Makes one search's optimiser: ``factory(config, lo, hi, cell)``, ``lo`` and ``hi``
#: the box ``(D,)``, ``cell`` the cell's index in its grid (to key random numbers).
OptimiserFactory = Callable[[FalsifyConfig, np.ndarray, np.ndarray, int], Optimiser]


class UniformRandom:
    """Every candidate uniform in the box, from a generator keyed by ``(seed, cell)``."""

    def __init__(self, config: FalsifyConfig, lo: np.ndarray, hi: np.ndarray, cell: int) -> None:
        self.config = config
        self.lo = lo
        self.span = hi - lo
        self.rng = np.random.default_rng([config.seed, cell])

    def ask(self, n: int) -> np.ndarray:
        """``n`` uniform candidates."""
        return self.lo + self.span * self.rng.random((n, self.lo.size))

    def tell(self, x: np.ndarray, rho: np.ndarray) -> None:
        """Nothing to learn."""


class CrossEntropy(UniformRandom):
    """A diagonal Gaussian clipped to the box, refitted to the elite with smoothing.

    The first iteration is uniform; the spread is floored at ``sigma_floor`` of each
    range.
    """

    def __init__(self, config: FalsifyConfig, lo: np.ndarray, hi: np.ndarray, cell: int) -> None:
        super().__init__(config, lo, hi, cell)
        self.hi = hi
        self.mu = lo + self.span / 2.0
        self.sigma = self.span / math.sqrt(12.0)
        self.fitted = False

    def ask(self, n: int) -> np.ndarray:
        """Uniform until the first tell, then the Gaussian, clipped to the box."""
        if not self.fitted:
            return super().ask(n)
        z = self.rng.standard_normal((n, self.lo.size))
        return np.clip(self.mu + self.sigma * z, self.lo, self.hi)

    def tell(self, x: np.ndarray, rho: np.ndarray) -> None:
        """Refit mean and spread to the ``elite`` fraction of lowest ``rho``."""
        config = self.config
        k = max(1, math.ceil(config.elite * len(rho)))
        elite = x[np.argsort(rho, kind="stable")[:k]]
        a = config.alpha
        self.mu = a * elite.mean(axis=0) + (1.0 - a) * self.mu
        self.sigma = a * elite.std(axis=0) + (1.0 - a) * self.sigma
        self.sigma = np.maximum(self.sigma, config.sigma_floor * self.span)
        self.fitted = True


def _cma() -> Any:
    try:
        import cma
    except ImportError:
        raise ConfigError(
            "falsify.method = 'cmaes' needs the cma package: pip install 'aacas[cma]'"
        ) from None
    return cma


class Cmaes:
    """CMA-ES (the ``cma`` package) in unit coordinates of the box, ``popsize = population``.

    Its random numbers come from a generator keyed by ``(seed, cell, 1)``; its own
    stopping rules are off (the budget decides). A short last population is not told.
    """

    def __init__(self, config: FalsifyConfig, lo: np.ndarray, hi: np.ndarray, cell: int) -> None:
        cma = _cma()
        self.lo = lo
        self.span = hi - lo
        self.population = config.population
        rng = np.random.default_rng([config.seed, cell, 1])
        saved = np.random.get_state()  # cma seeds numpy's global generator
        try:
            self.es = cma.CMAEvolutionStrategy(
                [0.5] * lo.size,
                config.sigma0,
                {
                    "bounds": [0.0, 1.0],
                    "popsize": config.population,
                    "seed": int((config.seed * 1_000_003 + cell) % (2**31 - 1)) + 1,
                    "verbose": -9,
                    "randn": _normal(rng),
                    "tolfun": 0.0,
                    "tolx": 0.0,
                    "tolflatfitness": 10**9,
                    "tolstagnation": 10**9,
                    "maxiter": 10**9,
                    "maxfevals": 10**12,
                },
            )
        finally:
            np.random.set_state(saved)
        self.asked: list[Any] = []

    def ask(self, n: int) -> np.ndarray:
        """The first ``n`` of a population, clipped to the box."""
        self.asked = self.es.ask()
        unit = np.clip(np.asarray(self.asked, dtype=float), 0.0, 1.0)
        return self.lo + self.span * unit[:n]

    def tell(self, x: np.ndarray, rho: np.ndarray) -> None:
        """Tell the population as asked (unclipped), if it was whole."""
        if len(rho) == self.population:
            self.es.tell(self.asked, [float(v) for v in rho])


def _normal(rng: np.random.Generator) -> Callable[..., np.ndarray]:
    def randn(*shape: int) -> np.ndarray:
        return rng.standard_normal(shape)

    return randn


#: The optimisers by ``falsify.method``.
OPTIMISERS: dict[str, OptimiserFactory] = {
    "ce": CrossEntropy,
    "cmaes": Cmaes,
    "random": UniformRandom,
}

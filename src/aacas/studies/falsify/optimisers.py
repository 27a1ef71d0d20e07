"""The optimisers of a search: CMA-ES through the ``cma`` package."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from aacas.core.errors import ConfigError
from aacas.studies.falsify.config import FalsifyConfig


def _cma() -> Any:
    try:
        import cma
    except ImportError:
        raise ConfigError(
            "falsify.method = 'cmaes' needs the cma package: pip install 'aacas[cma]'"
        ) from None
    return cma


class _Cmaes:
    """One CMA-ES per cell, in unit coordinates, with its own random numbers."""

    def __init__(self, config: FalsifyConfig, cells: np.ndarray, dims: int) -> None:
        cma = _cma()
        saved = np.random.get_state()  # cma seeds numpy's global generator
        self.rngs = [np.random.default_rng([config.seed, int(c), 1]) for c in cells]
        try:
            self.es = [
                cma.CMAEvolutionStrategy(
                    [0.5] * dims,
                    config.sigma0,
                    {
                        "bounds": [0.0, 1.0],
                        "popsize": config.population,
                        "seed": int((config.seed * 1_000_003 + int(c)) % (2**31 - 1)) + 1,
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
                for c, rng in zip(cells, self.rngs, strict=True)
            ]
        finally:
            np.random.set_state(saved)
        self.asked: dict[int, list[Any]] = {}

    def ask(self, live: np.ndarray) -> np.ndarray:
        out = []
        for c in live:
            self.asked[int(c)] = self.es[int(c)].ask()
            out.append(np.asarray(self.asked[int(c)], dtype=float))
        return np.clip(np.stack(out), 0.0, 1.0)

    def tell(self, live: np.ndarray, rho: np.ndarray) -> None:
        for c, r in zip(live, rho, strict=True):
            self.es[int(c)].tell(self.asked.pop(int(c)), [float(v) for v in r])


def _normal(rng: np.random.Generator) -> Callable[..., np.ndarray]:
    def randn(*shape: int) -> np.ndarray:
        return rng.standard_normal(shape)

    return randn

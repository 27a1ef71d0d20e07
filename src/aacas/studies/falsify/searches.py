"""The searches: one per cell of a problem, batched; one scenario's search."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import xarray as xr

from aacas.scenario.models import Scenario
from aacas.studies.falsify.config import FalsifyConfig
from aacas.studies.falsify.optimisers import _Cmaes
from aacas.studies.falsify.problems import Problem, problem
from aacas.sweeps.sweep import SweepConfig


@dataclass
class SearchResult:
    """Per-cell results of a batch of searches, ``(C,)`` (``decision``: ``(C, D)``).

    Attributes:
        best_rho: the smallest robustness found (m).
        decision: the decision vector that reached it (decoded).
        simulations: simulations run.
        first_falsified: the number of the simulation (1-based, in order) that first
            reached ``rho < 0``, -1 if none did.
        history: per iteration (for a single search): the best so far, the
            population's mean rho and the simulations so far.
    """

    best_rho: np.ndarray
    decision: np.ndarray
    simulations: np.ndarray
    first_falsified: np.ndarray
    history: dict[str, list[float]] = field(default_factory=dict)

    @property
    def falsified(self) -> np.ndarray:
        """True where the search found a collision (``rho < 0``)."""
        return self.best_rho < 0.0


def search(
    prob: Problem,
    config: FalsifyConfig,
    cells: np.ndarray | None = None,
    *,
    engine: str = "auto",
    workers: int = 1,
    history: bool = False,
) -> SearchResult:
    """Run one search per cell of ``prob``, every live cell's population in one batch.

    Args:
        prob: the problem (``C`` cells).
        config: method, budget and options.
        cells: each cell's index in its grid (keys its random numbers; default
            ``0..C-1``).
        engine: the simulation engine.
        workers: CPUs per batch.
        history: keep the per-iteration history (of cell 0).
    """
    lo, hi = prob.lo, prob.hi
    n_cells, dims = lo.shape
    ids = np.arange(n_cells) if cells is None else np.asarray(cells, dtype=np.int64)
    span = hi - lo
    rngs = [np.random.default_rng([config.seed, int(c)]) for c in ids]
    best = np.full(n_cells, np.inf)
    best_x = np.full((n_cells, dims), np.nan)
    used = np.zeros(n_cells, dtype=np.int64)
    first = np.full(n_cells, -1, dtype=np.int64)
    mu = lo + span / 2.0
    sigma = span / math.sqrt(12.0)
    es = _Cmaes(config, ids, dims) if config.method == "cmaes" else None
    hist: dict[str, list[float]] = {"best_rho": [], "mean_rho": [], "simulations": []}
    live = np.arange(n_cells)
    iteration = 0
    while live.size:
        n = int(min(config.population, config.budget - used[live[0]]))
        L, H, S = lo[live, None, :], hi[live, None, :], span[live, None, :]
        if es is not None:
            x = L + S * es.ask(live)[:, :n]
        elif config.method == "random" or iteration == 0:
            x = L + S * np.stack([rngs[c].random((n, dims)) for c in live])
        else:
            z = np.stack([rngs[c].standard_normal((n, dims)) for c in live])
            x = np.clip(mu[live, None, :] + sigma[live, None, :] * z, L, H)
        xd = prob.decode(x)
        rho = prob.evaluate(live, xd, engine, workers)
        j = np.argmin(rho, axis=1)
        r = rho[np.arange(live.size), j]
        better = r < best[live]
        best[live[better]] = r[better]
        best_x[live[better]] = xd[better, j[better]]
        hit = rho < 0.0
        new = (first[live] < 0) & hit.any(axis=1)
        first[live[new]] = used[live[new]] + np.argmax(hit[new], axis=1) + 1
        used[live] += n
        if history:
            hist["best_rho"].append(float(best[0]))
            hist["mean_rho"].append(float(rho[0].mean()) if live[0] == 0 else math.nan)
            hist["simulations"].append(float(used[0]))
        if config.method == "ce":
            k = max(1, math.ceil(config.elite * n))
            order = np.argsort(rho, axis=1, kind="stable")[:, :k]
            elite = np.take_along_axis(xd, order[..., None], axis=1)
            a = config.alpha
            mu[live] = a * elite.mean(axis=1) + (1.0 - a) * mu[live]
            sigma[live] = a * elite.std(axis=1) + (1.0 - a) * sigma[live]
            sigma[live] = np.maximum(sigma[live], config.sigma_floor * span[live])
        elif es is not None and n == config.population:
            es.tell(live, rho)
        done = used[live] >= config.budget
        if config.stop_at_first:
            done |= best[live] < 0.0
        live = live[~done]
        iteration += 1
    return SearchResult(best, best_x, used, first, hist if history else {})


@dataclass(frozen=True)
class FalsifyResult:
    """A single search's result.

    Attributes:
        best_rho: the smallest robustness found (m); < 0 means falsified.
        decision: the decision vector that reached it, by field path.
        counterexample: the scenario that reached it (``aacas simulate`` replays it).
        simulations: simulations run.
        first_falsified: the simulation (1-based) that first reached ``rho < 0``, -1 if none.
        history: per iteration: ``best_rho``, ``mean_rho`` (m) and ``simulations``.
        config: the search.
    """

    best_rho: float
    decision: dict[str, float]
    counterexample: Scenario
    simulations: int
    first_falsified: int
    history: xr.Dataset
    config: FalsifyConfig

    @property
    def falsified(self) -> bool:
        """True if some simulation collided (``rho < 0``)."""
        return self.best_rho < 0.0

    @property
    def x(self) -> np.ndarray:
        """The best decision vector, in the order of :func:`decision_names`."""
        return np.array(list(self.decision.values()))


def falsify(
    target: Scenario | SweepConfig,
    config: FalsifyConfig,
    *,
    engine: str = "auto",
    workers: int | None = None,
) -> FalsifyResult:
    """Search one scenario (a sweep config's base scenario) for a collision.

    Args:
        target: the scenario, or a sweep config whose base scenario is searched.
        config: the search.
        engine: ``auto``, ``numpy`` or ``numba``.
        workers: CPUs per batch (default: all).

    Returns:
        The best robustness, its decision vector and counterexample, the simulations
        used and the history (an xarray Dataset over ``iteration``).
    """
    scenario = target.scenario if isinstance(target, SweepConfig) else target
    prob = problem(scenario, config)
    res = search(prob, config, engine=engine, workers=workers_or_default(workers), history=True)
    x = res.decision[0]
    hist = xr.Dataset(
        {
            "best_rho": ("iteration", np.array(res.history["best_rho"])),
            "mean_rho": ("iteration", np.array(res.history["mean_rho"])),
            "simulations": ("iteration", np.array(res.history["simulations"], dtype=np.int64)),
        },
        coords={"iteration": np.arange(len(res.history["best_rho"]))},
    )
    hist["best_rho"].attrs.update(long_name="best robustness so far", units="m")
    hist["mean_rho"].attrs.update(long_name="mean robustness of the iteration", units="m")
    hist["simulations"].attrs.update(long_name="simulations so far")
    hist.attrs.update(falsify=config.model_dump_json(), scenario=scenario.model_dump_json())
    return FalsifyResult(
        best_rho=float(res.best_rho[0]),
        decision={k: float(v) for k, v in zip(prob.names, x, strict=True)},
        counterexample=prob.counterexample(0, x),
        simulations=int(res.simulations[0]),
        first_falsified=int(res.first_falsified[0]),
        history=hist,
        config=config,
    )


def workers_or_default(workers: int | None) -> int:
    """``workers``, or all CPUs if None."""
    from aacas.core.processes import default_workers

    return default_workers() if workers is None else workers

"""The searches: one per cell of a problem, batched; one scenario's search."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import xarray as xr

from aacas.core.errors import AacasError
from aacas.scenario.models import Scenario
from aacas.studies.falsify.config import FalsifyConfig
from aacas.studies.falsify.optimisers import OPTIMISERS, Optimiser, OptimiserFactory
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
    optimiser: OptimiserFactory | None = None,
    progress: Callable[[int], None] | None = None,
) -> SearchResult:
    """Run one search per cell of ``prob``, every live cell's population in one batch.

    Each cell has its own optimiser, asked for a population and told its robustness
    every iteration (:class:`~aacas.studies.falsify.optimisers.Optimiser`); a cell's
    search ends at its budget or, with ``stop_at_first``, at its first ``rho < 0``.

    Args:
        prob: the problem (``C`` cells).
        config: method, budget and options.
        cells: each cell's index in its grid (keys its random numbers; default
            ``0..C-1``).
        engine: the simulation engine.
        workers: CPUs per batch.
        history: keep the per-iteration history (of cell 0).
        optimiser: makes each cell's optimiser, ``optimiser(config, lo, hi, cell)``
            (default: ``config.method``'s, from
            :data:`~aacas.studies.falsify.optimisers.OPTIMISERS`).
        progress: called with the number of simulations each iteration ran.

    Raises:
        AacasError: an optimiser's candidates are not ``(n, D)``.
    """
    lo, hi = prob.lo, prob.hi
    n_cells, dims = lo.shape
    ids = np.arange(n_cells) if cells is None else np.asarray(cells, dtype=np.int64)
    make = OPTIMISERS[config.method] if optimiser is None else optimiser
    opts = [make(config, lo[i], hi[i], int(c)) for i, c in enumerate(ids)]
    best = np.full(n_cells, np.inf)
    best_x = np.full((n_cells, dims), np.nan)
    used = np.zeros(n_cells, dtype=np.int64)
    first = np.full(n_cells, -1, dtype=np.int64)
    hist: dict[str, list[float]] = {"best_rho": [], "mean_rho": [], "simulations": []}
    live = np.arange(n_cells)
    while live.size:
        n = int(min(config.population, config.budget - used[live[0]]))
        x = np.stack([_asked(opts[c], n, dims) for c in live])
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
        if progress is not None:
            progress(n * live.size)
        if history:
            hist["best_rho"].append(float(best[0]))
            hist["mean_rho"].append(float(rho[0].mean()) if live[0] == 0 else math.nan)
            hist["simulations"].append(float(used[0]))
        for c, x_c, rho_c in zip(live, xd, rho, strict=True):
            opts[c].tell(x_c, rho_c)
        done = used[live] >= config.budget
        if config.stop_at_first:
            done |= best[live] < 0.0
        live = live[~done]
    return SearchResult(best, best_x, used, first, hist if history else {})


def _asked(opt: Optimiser, n: int, dims: int) -> np.ndarray:
    """``opt``'s ``n`` candidates, checked to be ``(n, dims)``."""
    x = np.asarray(opt.ask(n), dtype=float)
    if x.shape != (n, dims):
        raise AacasError(
            f"optimiser {type(opt).__name__}: asked for {n} candidates of {dims} decision "
            f"variables, got an array of shape {x.shape}"
        )
    return x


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
    optimiser: OptimiserFactory | None = None,
    progress: Callable[[int], None] | None = None,
) -> FalsifyResult:
    """Search one scenario (a sweep config's base scenario) for a collision.

    Args:
        target: the scenario, or a sweep config whose base scenario is searched.
        config: the search.
        engine: ``auto``, ``numpy`` or ``numba``.
        workers: CPUs per batch (default: all).
        optimiser: makes the search's optimiser in place of ``config.method``'s (as
            :func:`search`); its name is the history's ``optimiser`` attribute.
        progress: called with the number of simulations each iteration ran (at most
            ``config.budget`` in all; fewer where ``stop_at_first`` ends it early).

    Returns:
        The best robustness, its decision vector and counterexample, the simulations
        used and the history (an xarray Dataset over ``iteration``).
    """
    scenario = target.scenario if isinstance(target, SweepConfig) else target
    prob = problem(scenario, config)
    res = search(
        prob,
        config,
        engine=engine,
        workers=workers_or_default(workers),
        history=True,
        optimiser=optimiser,
        progress=progress,
    )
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
    if optimiser is not None:
        hist.attrs["optimiser"] = getattr(optimiser, "__qualname__", repr(optimiser))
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

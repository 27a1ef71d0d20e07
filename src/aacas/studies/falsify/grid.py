"""Worst-case maps: a falsification search per grid cell, in memory or in a resumable store."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import xarray as xr
from pydantic import model_validator

from aacas.studies.falsify.config import FalsifyConfig
from aacas.studies.falsify.problems import decision_names, problem
from aacas.studies.falsify.searches import search, workers_or_default
from aacas.sweeps.store import StoredArray, SweepStore
from aacas.sweeps.sweep import SweepConfig, cell_groups, empty_dataset

#: The dimension of the decision vector in results.
DECISION_DIM = "decision"
#: Cells per tile of a worst-case map's store by default.
DEFAULT_TILE_CELLS = 256


class FalsifySweep(SweepConfig):
    """A worst-case map: a sweep's grid with a falsification search per cell."""

    falsify: FalsifyConfig

    @model_validator(mode="after")
    def _grid_only(self) -> FalsifySweep:
        if self.sampling is not None:
            raise ValueError("falsify: a worst-case map takes grid axes only (no range axes)")
        if self.repeats != 1:
            raise ValueError("falsify: a worst-case map has one search per cell (no repeats)")
        return self


RESULT_ARRAYS: dict[str, tuple[Any, Any, dict[str, Any]]] = {
    "best_rho": (
        np.float64,
        np.nan,
        {
            "long_name": "smallest robustness found (min separation - collision radius)",
            "units": "m",
        },
    ),
    "falsified": (np.bool_, False, {"long_name": "the search found a collision (rho < 0)"}),
    "simulations": (np.int32, -1, {"long_name": "simulations run (-1: not computed yet)"}),
    "first_falsified": (
        np.int32,
        -1,
        {"long_name": "the simulation that first collided (1-based); -1 if none"},
    ),
}


def compute_cells(
    config: FalsifySweep, flat: np.ndarray, engine: str = "auto", workers: int = 1
) -> dict[str, np.ndarray]:
    """The searches of the grid cells ``flat`` (C-order indices): per-cell arrays in that order."""
    n = len(flat)
    dims = len(decision_names(config.falsify, config.scenario))
    out = {k: np.full(n, fill, dtype=dt) for k, (dt, fill, _) in RESULT_ARRAYS.items()}
    out[DECISION_DIM] = np.full((n, dims), np.nan)
    pos = {int(c): i for i, c in enumerate(flat)}
    for group in cell_groups(config, flat):
        prob = problem(group.scenario, config.falsify, group.overrides, len(group.cells))
        res = search(prob, config.falsify, group.cells, engine=engine, workers=workers)
        rows = np.array([pos[int(c)] for c in group.cells])
        out["best_rho"][rows] = res.best_rho
        out["falsified"][rows] = res.falsified
        out["simulations"][rows] = res.simulations
        out["first_falsified"][rows] = res.first_falsified
        out[DECISION_DIM][rows] = res.decision
    return out


def _dataset(config: FalsifySweep, values: dict[str, np.ndarray]) -> xr.Dataset:
    ds = empty_dataset(config)
    names = decision_names(config.falsify, config.scenario)
    ds = ds.assign_coords({DECISION_DIM: np.array(names, dtype=object)})
    for key, (_, _, attrs) in RESULT_ARRAYS.items():
        ds[key] = (config.dims, values[key].reshape(config.shape))
        ds[key].attrs.update(attrs)
    ds[DECISION_DIM + "_vector"] = (
        (*config.dims, DECISION_DIM),
        values[DECISION_DIM].reshape((*config.shape, len(names))),
    )
    ds[DECISION_DIM + "_vector"].attrs.update(long_name="the best candidate's decision vector")
    return ds


def falsify_grid(
    config: FalsifySweep, *, engine: str = "auto", workers: int | None = None
) -> xr.Dataset:
    """A worst-case map in memory: one search per grid cell, all cells batched together."""
    values = compute_cells(config, np.arange(config.size), engine, workers_or_default(workers))
    return _dataset(config, values)


@dataclass
class FalsifyStore(SweepStore):
    """A worst-case map streamed to a Zarr store tile by tile, resumable like a sweep's.

    Arrays: ``best_rho``, ``falsified``, ``simulations``, ``first_falsified`` over the
    grid and ``decision_vector`` over the grid and ``decision`` (the decision
    variables' field paths label it).
    """

    config_class: ClassVar[type[SweepConfig]] = FalsifySweep
    workers: int = 1

    @property
    def search(self) -> FalsifySweep:
        """The config (a :class:`FalsifySweep`)."""
        assert isinstance(self.config, FalsifySweep)
        return self.config

    def arrays(self) -> dict[str, StoredArray]:
        """Per-cell results, then the decision vectors."""
        out = {k: StoredArray(dt, fill, attrs) for k, (dt, fill, attrs) in RESULT_ARRAYS.items()}
        dims = len(decision_names(self.search.falsify, self.search.scenario))
        out[DECISION_DIM + "_vector"] = StoredArray(
            np.float64,
            np.nan,
            {"long_name": "the best candidate's decision vector"},
            ((DECISION_DIM, dims),),
        )
        return out

    def template(self) -> xr.Dataset:
        """Grid coordinates and the decision variables' names."""
        names = decision_names(self.search.falsify, self.search.scenario)
        return empty_dataset(self.config).assign_coords(
            {DECISION_DIM: np.array(names, dtype=object)}
        )

    def tile_values(self, values: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The computed blocks as they are."""
        return values

    def compute_tile(self, tile: int, engine: str | None = None) -> dict[str, np.ndarray]:
        """Search every cell of tile ``tile`` (its live cells batched per iteration)."""
        region = self.tiling.region(tile)
        block = tuple(s.stop - s.start for s in region)
        flat = self.tiling.cells(tile)
        values = compute_cells(self.search, flat, engine or self.engine or "auto", self.workers)
        out = {k: values[k].reshape(block) for k in RESULT_ARRAYS}
        out[DECISION_DIM + "_vector"] = values[DECISION_DIM].reshape((*block, -1))
        return out

    def run(
        self,
        executor: Any = None,
        progress: Callable[[int], None] | None = None,
    ) -> int:
        """Compute and write every missing tile in this process; return how many."""
        count = 0
        for tile in self.missing():
            self.write(tile, self.compute_tile(tile))
            count += 1
            if progress is not None:
                progress(self.tile_cells(tile))
        return count


def open_grid(
    path: str | Path,
    config: FalsifySweep,
    *,
    tile_size: int = DEFAULT_TILE_CELLS,
    engine: str = "auto",
    workers: int | None = None,
) -> FalsifyStore:
    """Create the store of a worst-case map, or open it to resume (it holds the lock)."""
    store = FalsifyStore.create_or_resume(path, config, tile_size, engine)
    assert isinstance(store, FalsifyStore)
    store.workers = workers_or_default(workers)
    return store

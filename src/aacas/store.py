"""Sweeps streamed to a Zarr store, tile by tile, resumable.

Layout of a store (a Zarr v3 group, read with plain ``xarray.open_zarr``):

- the result variables of :func:`aacas.run_sweep` (``outcome``, ``collided``,
  ``steps``, ``end_time``, ``collision_time``, ``min_separation``) over the sweep's
  dims, chunked so that one tile is one chunk of each;
- the coordinates (grid axes; sampled values along ``sample``);
- ``tile_done`` (dim ``tile``): 1 once a tile's data are written, 0 before;
- attributes: the sweep config (JSON), the tiling, the package version.

A tile's chunks are written first (Zarr writes each chunk file atomically), then
its ``tile_done`` flag. A sweep killed at any point therefore leaves every flagged
tile complete; running the same command again computes only the unflagged tiles
and rewrites them whole, so the finished store is the same, bit for bit, as an
uninterrupted run's. A store remembers its config: resuming with another one is
refused.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from aacas.errors import ConfigError
from aacas.executors import Executor, InProcess
from aacas.schema import RESULT_VARIABLES, VARIABLES, Outcome
from aacas.sweep import VARIABLE_ATTRS, SweepConfig, empty_dataset
from aacas.tiles import DEFAULT_TILE_SIZE, Tiling, tile_shape

FILL: dict[str, Any] = {k: v.fill for k, v in VARIABLES.items() if not v.per_agent}
DTYPES: dict[str, Any] = {**RESULT_VARIABLES, "collided": np.bool_}
ATTRS: dict[str, dict[str, Any]] = {
    **VARIABLE_ATTRS,
    "outcome": {
        **VARIABLE_ATTRS["outcome"],
        "long_name": "how the episode ended (-1: not computed yet)",
    },
}


@dataclass
class SweepStore:
    """A sweep's Zarr store on disk."""

    path: Path
    config: SweepConfig
    tiling: Tiling

    # ---- opening -----------------------------------------------------------------------
    @classmethod
    def open(cls, path: str | Path) -> SweepStore:
        """Open an existing store (raises :class:`ConfigError` if it is not one)."""
        import zarr

        p = Path(path)
        try:
            group = zarr.open_group(str(p), mode="r")
            attrs = dict(group.attrs)
            config = SweepConfig.model_validate_json(str(attrs["config"]))
            shape: Any = attrs["aacas_shape"]
            block: Any = attrs["aacas_tile"]
            tiling = Tiling(tuple(int(n) for n in shape), tuple(int(n) for n in block))
        except (FileNotFoundError, KeyError, ValueError) as exc:
            raise ConfigError(
                f"{p} is not an aacas sweep store ({exc.__class__.__name__})"
            ) from None
        return cls(p, config, tiling)

    @classmethod
    def create_or_resume(
        cls, path: str | Path, config: SweepConfig, tile_size: int = DEFAULT_TILE_SIZE
    ) -> SweepStore:
        """Open the store for ``config`` at ``path``, creating it if it does not exist.

        Raises:
            ConfigError: the store exists and was made for another config.
        """
        p = Path(path)
        if p.exists():
            store = cls.open(p)
            if store.config != config:
                raise ConfigError(
                    f"{p} holds a sweep with a different config; use another --out, or the "
                    "config the store was made with (its 'config' attribute)"
                )
            return store
        tiling = Tiling(config.shape, tile_shape(config.shape, tile_size))
        store = cls(p, config, tiling)
        store._create()
        return store

    def _create(self) -> None:
        import zarr

        tmpl = empty_dataset(self.config)
        tmpl.attrs.update(
            {
                "aacas_shape": list(self.tiling.shape),
                "aacas_tile": list(self.tiling.block),
                "aacas_store_format": 1,
            }
        )
        with warnings.catch_warnings():
            # Zarr flags fixed-width string coordinates as not yet in its v3 spec.
            warnings.simplefilter("ignore", UserWarning)
            tmpl.to_zarr(str(self.path), mode="w-", consolidated=False, zarr_format=3)
            group = zarr.open_group(str(self.path), mode="r+")
            dims = list(self.config.dims)
            for name, dtype in DTYPES.items():
                group.create_array(
                    name,
                    shape=self.tiling.shape,
                    chunks=self.tiling.block,
                    dtype=dtype,
                    fill_value=FILL[name],
                    dimension_names=dims,
                    attributes=ATTRS[name],
                )
            group.create_array(
                "tile_done",
                shape=(self.tiling.count,),
                chunks=(1,),
                dtype=np.int8,
                fill_value=0,
                dimension_names=["tile"],
                attributes={"long_name": "1 once the tile's results are written"},
            )
            zarr.consolidate_metadata(str(self.path))

    # ---- state ---------------------------------------------------------------------------
    def done(self) -> np.ndarray:
        """Boolean per tile: results written."""
        import zarr

        return np.asarray(zarr.open_array(str(self.path / "tile_done"), mode="r")[:]) == 1

    def missing(self) -> list[int]:
        """Tiles still to compute."""
        return [int(t) for t in np.flatnonzero(~self.done())]

    def tile_cells(self, tile: int) -> int:
        """Cells in tile ``tile``."""
        return int(np.prod([s.stop - s.start for s in self.tiling.region(tile)]))

    def write(self, tile: int, values: dict[str, np.ndarray]) -> None:
        """Write a tile's results, then flag it done."""
        import zarr

        region = self.tiling.region(tile)
        group = zarr.open_group(str(self.path), mode="r+")

        def array(name: str) -> Any:
            return group[name]

        for name in RESULT_VARIABLES:
            array(name)[region] = values[name]
        array("collided")[region] = values["outcome"] == int(Outcome.COLLISION)
        array("tile_done")[tile] = 1

    def dataset(self) -> xr.Dataset:
        """The store as an xarray Dataset (lazy)."""
        return xr.open_zarr(str(self.path))

    # ---- running -------------------------------------------------------------------------
    def run(
        self,
        executor: Executor | None = None,
        progress: Callable[[int], None] | None = None,
    ) -> int:
        """Compute and write every missing tile; return how many tiles were computed."""
        todo = self.missing()
        count = 0
        for tile, values in (executor or InProcess()).run(self.config, self.tiling, todo):
            self.write(tile, values)
            count += 1
            if progress is not None:
                progress(self.tile_cells(tile))
        return count

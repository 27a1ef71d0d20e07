"""One opener for every result on disk: a sweep's store or ``.nc`` file, or a worst-case map.

:func:`open_result` tells apart

- a sweep's Zarr store (``aacas sweep --out run.zarr``): kind ``sweep``, with its
  :class:`~aacas.sweeps.store.SweepStore`;
- a sweep's ``.nc`` file (``aacas sweep --out run.nc``, ``aacas reproduce``'s
  ``data/*.nc``): kind ``sweep``, no store;
- a worst-case map (``aacas falsify --grid``, or ``aacas sweep`` of a config with a
  ``[falsify]`` table): kind ``falsify-grid``, one search per grid cell, with the
  per-cell arrays :data:`MAP_VARIABLES`; its store opens as a :class:`MapStore`
  (checked like a sweep's; recomputing it is the falsifier's, in ``aacas.studies``);

and refuses anything else in one line naming the path and the cause: a missing
path, a file that is not netCDF, a folder named ``.nc``, a folder that is not a
store, a store written with a component whose module cannot be imported now. A
``.nc`` file's config is read leniently: where it cannot be read now (a component's
module gone, say), its arrays still open and :meth:`Result.sweep_config` says why
to a command that needs the config (``report``, ``replay``).

Opening reads only what tells the kind (the store's manifest, the file's
attributes); :meth:`Result.dataset` first checks a store against the checksums it
records (:meth:`~aacas.sweeps.store.SweepStore.check`: metadata, coordinates, flags,
every finished tile's chunk files) and refuses a damaged one in one error naming the
damage and ``aacas verify PATH --repair``, then opens the arrays lazily (read block by
block when used); what cannot be read even so is one clean error in :func:`reading`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Hashable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import xarray as xr
from pydantic import ConfigDict

from aacas.components.base import unimportable_component
from aacas.core.errors import AacasError, ConfigError, first_line
from aacas.sweeps.analysis import _fmt, wilson_interval
from aacas.sweeps.store import MANIFEST, StoredArray, StoreError, SweepStore
from aacas.sweeps.sweep import SweepConfig

ResultKind = Literal["sweep", "falsify-grid"]
#: A sweep's result: one episode per cell (and sample, and repeat).
SWEEP: ResultKind = "sweep"
#: A worst-case map: one falsification search per grid cell.
FALSIFY_GRID: ResultKind = "falsify-grid"
#: The per-cell arrays of a worst-case map.
MAP_VARIABLES = ("best_rho", "falsified", "simulations", "first_falsified")
#: The config key that marks a worst-case map's config (its search's table).
SEARCH_KEY = "falsify"
#: Files of which a store has at least one.
_STORE_FILES = ("zarr.json", MANIFEST)
#: The first bytes of an HDF5 (netCDF-4) file.
_HDF5 = b"\x89HDF\r\n\x1a\n"


class MapConfig(SweepConfig):
    """A worst-case map's config read back: the sweep's grid and scenario, its search kept.

    The search's table (``falsify``) is kept as written, unvalidated: its model is
    the falsifier's, in ``aacas.studies`` (:attr:`Result.search` reads it).
    """

    model_config = ConfigDict(extra="allow", frozen=True, ser_json_inf_nan="constants")


@dataclass
class MapStore(SweepStore):
    """A worst-case map's store opened to read and check: its arrays as the store lists them.

    Verifying works as for a sweep's store; computing tiles is the falsifier's
    (``aacas.studies.falsify.FalsifyStore``), so :meth:`run` refuses.
    """

    config_class = MapConfig
    _stored: dict[str, StoredArray] | None = field(default=None, repr=False, compare=False)

    def arrays(self) -> dict[str, StoredArray]:
        """The per-tile arrays, as ``tile_sha256`` lists them, with their trailing dims.

        Raises:
            StoreError: the store's array metadata cannot be read.
        """
        if self._stored is None:
            import zarr

            try:
                group = zarr.open_group(str(self.path), mode="r")
                listed: Any = group["tile_sha256"].attrs["tile_variables"]
                names = [str(n) for n in listed]
                dims = len(self.config.dims)
                stored: dict[str, StoredArray] = {}
                for name in names:
                    a: Any = group[name]
                    extra = tuple(
                        (str(d), int(n))
                        for d, n in zip(
                            a.metadata.dimension_names[dims:], a.shape[dims:], strict=True
                        )
                    )
                    stored[name] = StoredArray(a.dtype, a.fill_value, dict(a.attrs), extra)
            except Exception as exc:  # noqa: BLE001 - missing or damaged metadata
                raise StoreError(
                    f"{self.path}: cannot read its arrays ({first_line(exc)}); "
                    f"check it with 'aacas verify {self.path}'"
                ) from None
            self._stored = stored
        return self._stored

    def run(self, executor: Any = None, progress: Any = None) -> int:
        """Refused: a worst-case map's tiles are computed by the falsifier.

        Raises:
            StoreError: always.
        """
        raise StoreError(
            f"{self.path}: a falsify --grid map's tiles are computed by 'aacas falsify --grid'"
        )


@dataclass
class Result:
    """A result on disk, opened: what it is, its config, its store, its arrays (lazy)."""

    path: Path
    kind: ResultKind
    #: The sweep's config (a :class:`MapConfig` for a worst-case map); ``None`` for a
    #: ``.nc`` file without one in its attributes, or with one that cannot be read now
    #: (:attr:`problem` says why).
    config: SweepConfig | None
    #: The Zarr store; ``None`` for a ``.nc`` file.
    store: SweepStore | None = None
    #: The sweep's name as written (the file's where it has no config).
    name: str = ""
    #: A worst-case map's search table as written; empty for a sweep.
    search: dict[str, Any] = field(default_factory=dict)
    #: Why :attr:`config` is ``None``: one line naming the file.
    problem: str | None = None
    _data: xr.Dataset | None = field(default=None, repr=False)

    def sweep_config(self) -> SweepConfig:
        """The config, where a command needs one (a ``.nc`` file's is read leniently).

        Raises:
            ConfigError: a ``.nc`` file without a sweep config in its attributes, or
                with one that cannot be read now (a component's module gone, say).
        """
        if self.config is None:
            raise ConfigError(self.problem or f"{self.path} has no sweep config in its attributes")
        return self.config

    def dataset(self) -> xr.Dataset:
        """The result's arrays, lazily (each is read when used, block by block).

        Raises:
            StoreError: the store is damaged (its metadata, coordinates, flags or a
                finished tile's chunk files differ from their checksums).
            ConfigError: the store's arrays cannot be read, or the arrays of its kind
                are missing.
        """
        if self._data is None:
            assert self.store is not None
            store = self.store
            store.check()
            with reading(self.path):
                ds = xr.open_zarr(str(store.path), chunks=None)
            _check_arrays(self.path, ds, self.kind, "store")
            self._data = ds
        return self._data

    def load(self) -> xr.Dataset:
        """The result's arrays, read into memory."""
        return self.dataset().load()

    def close(self) -> None:
        """Close the result's file (a ``.nc`` file stays open while its arrays are lazy)."""
        if self._data is not None:
            self._data.close()


def _check_arrays(path: Path, ds: xr.Dataset, kind: ResultKind, what: str) -> None:
    need = "outcome" if kind == SWEEP else MAP_VARIABLES[0]
    if need not in ds:
        if what == "store":
            raise ConfigError(f"{path} is not an aacas sweep store (no {need} array)")
        raise ConfigError(f"{path} is a netCDF file but not an aacas sweep result (no {need})")


def _written(config_json: Any) -> dict[str, Any]:
    """A config as written (its JSON text parsed; empty if it is not a table)."""
    try:
        data = json.loads(str(config_json))
    except ValueError:
        return {}
    return data if isinstance(data, dict) else {}


def _kind(written: dict[str, Any]) -> ResultKind:
    """``falsify-grid`` where the config holds a search's table, else ``sweep``."""
    return FALSIFY_GRID if SEARCH_KEY in written else SWEEP


def _result(
    path: Path,
    written: dict[str, Any],
    config: SweepConfig | None,
    store: SweepStore | None = None,
    problem: str | None = None,
    data: xr.Dataset | None = None,
) -> Result:
    search = written.get(SEARCH_KEY)
    return Result(
        path,
        _kind(written),
        config,
        store,
        str(written.get("name", path.name)),
        dict(search) if isinstance(search, dict) else {},
        problem,
        data,
    )


def _config(path: Path, text: str, kind: ResultKind) -> tuple[SweepConfig | None, str | None]:
    """A ``.nc`` file's config attribute, validated; or ``None`` and why it cannot be."""
    model = MapConfig if kind == FALSIFY_GRID else SweepConfig
    try:
        return model.model_validate_json(text), None
    except ValueError as exc:
        why = unimportable_component(_written(text))
        if why is not None:
            return None, f"{path}: {why}"
        return None, f"{path}: its sweep config cannot be read ({first_line(exc)})"


def _open_netcdf(path: Path) -> Result:
    try:
        with path.open("rb") as fh:
            head = fh.read(len(_HDF5))
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read it ({exc.strerror or exc})") from None
    if head != _HDF5:
        what = "an empty file" if not head else "no HDF5 signature"
        if head.startswith(b"CDF"):
            what = "a classic netCDF-3 file; aacas reads netCDF-4"
        raise ConfigError(f"{path} is not a NetCDF file ({what})")
    try:
        ds = xr.open_dataset(path, engine="h5netcdf")
    except Exception as exc:  # noqa: BLE001 - h5py's many ways to fail
        raise ConfigError(f"{path} is not a NetCDF file ({first_line(exc)})") from None
    text = ds.attrs.get("config")
    written = _written(text) if text is not None else {}
    kind = _kind(written)
    try:
        _check_arrays(path, ds, kind, "file")
    except ConfigError:
        ds.close()
        raise
    config, problem = _config(path, str(text), kind) if text is not None else (None, None)
    return _result(path, written, config, None, problem, ds)


def open_result(path: str | Path) -> Result:
    """Open a sweep's store or ``.nc`` file, or a worst-case map's store (see the module).

    Only what tells the kind is read; the arrays are opened by :meth:`Result.dataset`.

    Raises:
        ConfigError: ``path`` is missing, or none of those, or cannot be read; one line
            naming it and why.
    """
    p = Path(path)
    if not p.exists():
        raise ConfigError(f"no such store or file: {p}")
    if p.is_file() and p.suffix == ".nc":
        return _open_netcdf(p)
    if p.is_dir() and p.suffix == ".nc" and not any((p / f).exists() for f in _STORE_FILES):
        raise ConfigError(
            f"{p}: a folder, not a netCDF file (and not an aacas sweep store: no zarr.json)"
        )
    attrs = SweepStore.identity(p)
    written = _written(attrs["config"])
    cls = MapStore if _kind(written) == FALSIFY_GRID else SweepStore
    store = cls.from_identity(p, attrs)
    return _result(p, written, store.config, store)


@contextmanager
def reading(path: Path) -> Iterator[None]:
    """Reading a result's arrays: a damaged chunk or metadata file is one clean error."""
    try:
        yield
    except (AacasError, KeyboardInterrupt):
        raise
    except Exception as exc:  # noqa: BLE001 - damaged chunks or metadata
        raise ConfigError(
            f"{path}: cannot read its results ({first_line(exc)}); "
            f"check it with 'aacas verify {path}'"
        ) from None


# ---- a worst-case map's read-out -----------------------------------------------------------

#: Keys of :func:`map_table`'s rows, in order (``--format csv`` columns, ``json`` keys).
MAP_FIELDS = (
    "by",
    "label",
    "cells",
    "falsified",
    "falsified_rate",
    "wilson_low",
    "wilson_high",
    "least_rho",
    "median_rho",
    "simulations",
)


def _map_row(
    by: str | None, label: str, rho: np.ndarray, hit: np.ndarray, sims: np.ndarray
) -> dict[str, Any]:
    done = sims >= 0
    n = int(done.sum())
    k = int((hit & done).sum())
    low, high = wilson_interval(k, n)
    values = rho[done & np.isfinite(rho)]
    return {
        "by": by,
        "label": label,
        "cells": n,
        "falsified": k,
        "falsified_rate": k / n if n else math.nan,
        "wilson_low": low,
        "wilson_high": high,
        "least_rho": float(values.min()) if values.size else math.nan,
        "median_rho": float(np.median(values)) if values.size else math.nan,
        "simulations": int(sims[done].sum()),
    }


def map_table(ds: xr.Dataset, by: Hashable | None = None) -> list[dict[str, Any]]:
    """A worst-case map's read-out, overall or per value of the grid axis ``by``.

    Each row: the cells computed, how many the search falsified (with the 95 %
    Wilson interval of the fraction), the least and the median robustness found
    (``best_rho``, m; < 0: a collision) and the simulations run. Cells not computed
    yet are left out.

    Raises:
        ValueError: ``by`` is not a grid axis of the map.
    """
    rho_da = ds["best_rho"]
    dims = [str(d) for d in rho_da.dims]
    rho = np.asarray(rho_da.values, dtype=float)
    hit = np.asarray(ds["falsified"].values, dtype=bool)
    sims = np.asarray(ds["simulations"].values)
    if by is None:
        return [_map_row(None, "all", rho, hit, sims)]
    if by not in dims:
        raise ValueError(f"{by!r} is not a grid axis of the map; axes: {', '.join(dims)}")
    axis = dims.index(str(by))
    return [
        _map_row(
            str(by),
            _fmt(v),
            np.take(rho, i, axis),
            np.take(hit, i, axis),
            np.take(sims, i, axis),
        )
        for i, v in enumerate(ds[by].values)
    ]


__all__ = [
    "FALSIFY_GRID",
    "MAP_FIELDS",
    "MAP_VARIABLES",
    "SWEEP",
    "MapConfig",
    "MapStore",
    "Result",
    "ResultKind",
    "map_table",
    "open_result",
    "reading",
]

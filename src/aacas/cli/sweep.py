"""``aacas sweep`` and ``aacas verify``: run a sweep into a store; check and repair a store."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from aacas.cli.common import (
    ByOption,
    EngineOption,
    FormatOption,
    SetOption,
    _check_format,
    _check_sweep_engine,
    _executor,
    _guarded,
    _load_sweep,
    _marks,
    _parse_sets,
    _progress,
    _run_store,
    _save_figure,
    _study_workers,
    _writes,
    check_image,
    console,
    err_console,
)
from aacas.cli.falsify import _falsify_grid
from aacas.cli.summary import _print_rates
from aacas.core.atomic import check_output, check_output_file, write_netcdf
from aacas.core.errors import AacasError, ConfigError


@_guarded
@_writes
def sweep(
    config: Annotated[Path, typer.Argument(help="Sweep TOML: preset, [scenario], [[axes]].")],
    out: Annotated[
        Path, typer.Option(help="Zarr store (a folder; resumable), or a .nc file (in memory).")
    ] = Path("sweep.zarr"),
    sets: SetOption = None,
    workers: Annotated[
        int | None,
        typer.Option(
            min=1,
            help="Local processes, one tile each (default: this process, tiles split over "
            "every CPU).",
        ),
    ] = None,
    dask: Annotated[str | None, typer.Option(help="Dask scheduler address.")] = None,
    dask_local: Annotated[
        int | None, typer.Option(min=1, help="Start a Dask LocalCluster of N workers.")
    ] = None,
    tile_size: Annotated[int, typer.Option(min=1, help="Episodes per stored tile.")] = 65_536,
    figure: Annotated[Path | None, typer.Option(help="Also draw a failure map PNG.")] = None,
    engine: EngineOption = "auto",
    by: ByOption = None,
    fmt: FormatOption = "table",
) -> None:
    """Run a sweep over any scenario fields; stream it to a Zarr store tile by tile.

    Interrupted, the same command resumes: only missing tiles are computed. At the
    end it prints the overall success rate, and a breakdown by each --by axis.
    """
    from aacas.core.processes import default_workers
    from aacas.plots import failure_map
    from aacas.sweeps.store import SweepStore
    from aacas.sweeps.sweep import run_sweep

    _check_format(fmt)
    from aacas.sweeps.sweep import load_toml

    if "falsify" in load_toml(config):  # a worst-case map: one search per cell
        from aacas.studies.falsify import DEFAULT_TILE_CELLS, FalsifySweep, load

        if figure is not None:
            raise ConfigError(
                f"--figure {figure}: a worst-case map ([falsify]) is drawn by 'aacas plot'"
            )
        target = load(config, None, _parse_sets(sets))
        if not isinstance(target, FalsifySweep):
            raise ConfigError(f"{config}: a [falsify] table needs [[axes]] for a sweep")
        cells = DEFAULT_TILE_CELLS if tile_size == 65_536 else tile_size
        _falsify_grid(target, out, cells, workers, engine)
        return
    cfg = _load_sweep(config, sets)
    axes = [a.dim for a in cfg.axes]
    for name in by or []:
        if name not in axes:
            raise ConfigError(f"--by {name}: not an axis of this sweep; axes: {', '.join(axes)}")
    info = console if fmt == "table" else err_console  # csv and json: data only on stdout
    cfg.check_size(cfg.size if out.suffix == ".nc" else tile_size)
    _check_sweep_engine(engine, cfg)
    if out.suffix == ".nc":
        check_output_file(out)
    if figure is not None:  # before the sweep runs: a refused figure leaves no store
        check_image(figure, "--figure")
        if len(cfg.grid_axes) < 2:
            raise ConfigError("--figure needs two grid axes; use 'aacas plot' for samples")
        check_output_file(figure, "--figure")
    if dask is not None or dask_local is not None:
        from aacas.sweeps.executors import DaskExecutor

        DaskExecutor.check_installed()  # before a store is created
    if out.suffix == ".nc":
        with _progress(cfg.size, cfg.name) as advance:
            ds = run_sweep(
                cfg, progress=advance, workers=workers or default_workers(), engine=engine
            )
        write_netcdf(out, ds, "--out")
    else:
        check_output(out)
        executor = _executor(workers, dask, dask_local, engine)  # Dask connects here
        try:
            with SweepStore.create_or_resume(out, cfg, tile_size, engine) as store:
                missing = store.missing()
                todo = sum(store.tile_cells(t) for t in missing)
                if not todo:
                    info.print(f"nothing to do: every tile of {out} is written")
                if cfg.size - todo:
                    info.print(
                        f"resuming {out}: {store.tiling.count - len(missing)} of "
                        f"{store.tiling.count} tiles already written"
                    )
                _run_store(store, executor if todo else None, todo, cfg.name, str(out))
                store.check()  # the rates below read it back: never from a damaged store
                ds = store.dataset()
        finally:
            if hasattr(executor, "close"):
                executor.close()
    _print_rates(ds, by, f"{cfg.name}: {cfg.size:,} episodes", fmt, brief=True)
    info.print(f"wrote {out}", highlight=False)
    if figure is not None:
        dims = [a.dim for a in cfg.grid_axes][-2:]
        fig = failure_map(ds, dims[0], dims[1], title=cfg.name, marks=_marks(cfg, *dims))
        _save_figure(fig, figure, "--figure")
        info.print(f"wrote {figure}", highlight=False)


@_guarded
@_writes
def verify(
    store: Annotated[
        Path, typer.Argument(help="Zarr store written by 'aacas sweep' or 'falsify --grid'.")
    ],
    repair: Annotated[
        bool,
        typer.Option(
            help="Recompute the damaged tiles (and rebuild damaged metadata and coordinates)."
        ),
    ] = False,
    workers: Annotated[
        int | None, typer.Option(min=1, help="Local processes for --repair, one tile each.")
    ] = None,
) -> None:
    """Check a store's metadata, coordinates, flags and finished tiles against its checksums.

    Prints one line per damaged metadata file, coordinate chunk or tile; exit status
    1 if any, 0 if none. With --repair, rebuilds damaged metadata and coordinates and
    recomputes only the damaged tiles (with the store's engine): the store is then the
    same, byte for byte, as a clean run's. A store whose aacas.json is damaged cannot
    be repaired (one line, exit status 2). A falsify --grid map's store is checked and
    repaired the same way.
    """
    from aacas.sweeps.results import FALSIFY_GRID, open_result

    opened = open_result(store)
    if opened.store is None:
        raise ConfigError(
            f"{store}: a netCDF file has no tiles or checksums; 'aacas verify' checks a Zarr store"
        )
    s = opened.store
    if not repair:
        bad_meta = s.verify_metadata()
        bad_coords = s.verify_coordinates()
        try:
            damaged = s.verify()
        except AacasError:
            if not bad_meta:
                raise
            damaged = {}  # the tiles cannot be read until the metadata is rebuilt
        for line in bad_meta:
            console.print(f"damaged metadata {line}", highlight=False, soft_wrap=True)
        for line in bad_coords:
            console.print(f"damaged coordinate {line}", highlight=False, soft_wrap=True)
        for tile, why in damaged.items():
            console.print(f"damaged tile {tile}: {why}", highlight=False, soft_wrap=True)
        if bad_meta or bad_coords or damaged:
            coords = f", {len(bad_coords)} coordinate files" if bad_coords else ""
            console.print(
                f"{store}: {len(bad_meta)} metadata files{coords} and {len(damaged)} tiles "
                f"damaged; run 'aacas verify {store} --repair' to repair them",
                highlight=False,
                soft_wrap=True,
            )
            raise typer.Exit(1)
        console.print(
            f"{store}: all {int(s.done().sum())} finished tiles intact",
            highlight=False,
            soft_wrap=True,
        )
        return
    from aacas.sweeps.store import resolve_store_engine

    executor: Any = None
    if opened.kind == FALSIFY_GRID:  # the searches recompute in this process
        from aacas.studies.falsify import FalsifyStore

        grid = FalsifyStore.open(store)
        assert isinstance(grid, FalsifyStore)
        grid.workers = _study_workers(workers)
        s = grid
    else:
        engine = s.engine or "auto"
        if s.engine is not None and resolve_store_engine(s.config, "auto") == s.engine:
            engine = "auto"  # as the sweep ran it, group by group
        executor = _executor(workers, None, None, engine)
    with s:
        s.lock()
        fixed_meta, fixed_coords, fixed = s.repair(executor)
    for line in fixed_meta:
        console.print(f"rebuilt metadata {line}", highlight=False, soft_wrap=True)
    for line in fixed_coords:
        console.print(f"rebuilt coordinate {line}", highlight=False, soft_wrap=True)
    for tile, why in fixed.items():
        console.print(f"recomputed tile {tile}: {why}", highlight=False, soft_wrap=True)
    coords = f", {len(fixed_coords)} coordinate files rebuilt" if fixed_coords else ""
    console.print(
        f"{store}: {len(fixed_meta)} metadata files rebuilt{coords}, {len(fixed)} tiles recomputed",
        highlight=False,
        soft_wrap=True,
    )

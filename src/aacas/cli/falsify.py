"""``aacas falsify``: search for a collision, once or per cell of a grid (a worst-case map)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated, Any

import typer

from aacas.cli.common import (
    EngineOption,
    SetOption,
    WorkersOption,
    _check_engine,
    _guarded,
    _parse_sets,
    _progress,
    _run_store,
    _writes,
    console,
)
from aacas.core.atomic import check_output, check_output_folder
from aacas.core.errors import ConfigError


@_guarded
@_writes
def falsify_command(
    config: Annotated[Path, typer.Argument(help="Scenario or sweep TOML with a [falsify] table.")],
    out: Annotated[
        Path | None,
        typer.Option(
            help="Output folder (default: falsify); with --grid, the Zarr store "
            "(default: falsify.zarr)."
        ),
    ] = None,
    method: Annotated[
        str | None, typer.Option(help="Search method: ce, cmaes or random (overrides the file).")
    ] = None,
    budget: Annotated[
        int | None, typer.Option(help="Simulations per search (overrides the file).")
    ] = None,
    seed: Annotated[
        int | None, typer.Option(help="Seed of the search (overrides the file).")
    ] = None,
    sets: SetOption = None,
    grid: Annotated[
        bool, typer.Option("--grid", help="One search per cell of the config's grid axes.")
    ] = False,
    tile_size: Annotated[
        int, typer.Option(min=1, help="With --grid: cells per stored tile.")
    ] = 256,
    workers: WorkersOption = None,
    engine: EngineOption = "auto",
) -> None:
    """Search for a collision: pursuer turn rates, bang-bang turns or start states.

    Prints the best robustness rho (min separation - collision radius, m; < 0: a
    collision) and writes OUT/counterexample.toml (replay it with 'aacas simulate')
    and OUT/history.nc. With --grid, runs a search per grid cell into a resumable
    Zarr store (a worst-case map).
    """
    from aacas.studies.falsify import FalsifySweep, falsify, load, write_outputs

    _check_engine(engine)
    overrides: dict[str, Any] = {}
    for key, value in (("method", method), ("budget", budget), ("seed", seed)):
        if value is not None:
            overrides[key] = value
    target = load(config, overrides, _parse_sets(sets))
    if grid:
        if not isinstance(target, FalsifySweep):
            raise ConfigError(f"--grid: {config} has no [[axes]] to map")
        _falsify_grid(target, out or Path("falsify.zarr"), tile_size, workers, engine)
        return
    from aacas.studies.falsify import load_config

    cfg = load_config(config, overrides)
    folder = out or Path("falsify")
    check_output_folder(folder)
    t0 = time.perf_counter()
    with _progress(cfg.budget, "falsify", "simulations") as advance:
        result = falsify(target, cfg, engine=engine, workers=workers, progress=advance)
    wall = time.perf_counter() - t0
    written = write_outputs(result, folder)
    verdict = "falsified" if result.falsified else "not falsified"
    first = (
        f", first collision at simulation {result.first_falsified}"
        if result.first_falsified > 0
        else ""
    )
    console.print(
        f"best rho = {result.best_rho:.6g} m ({verdict}) after {result.simulations:,} "
        f"simulations{first}, {wall:.2f} s. Wrote " + ", ".join(map(str, written)) + ".",
        highlight=False,
        soft_wrap=True,
    )


def _falsify_grid(cfg: Any, out: Path, tile_size: int, workers: int | None, engine: str) -> None:
    """A worst-case map into the store ``out``: one search per cell, resumable."""
    from aacas.studies.falsify import open_grid

    check_output(out)
    with open_grid(out, cfg, tile_size=tile_size, engine=engine, workers=workers) as store:
        missing = store.missing()
        todo = sum(store.tile_cells(t) for t in missing)
        if not todo:
            console.print(f"nothing to do: every tile of {out} is written", highlight=False)
        elif cfg.size - todo:
            console.print(
                f"resuming {out}: {store.tiling.count - len(missing)} of "
                f"{store.tiling.count} tiles already written",
                highlight=False,
            )
        t0 = time.perf_counter()
        _run_store(store, store if todo else None, todo, cfg.name, str(out), "cells")
        wall = time.perf_counter() - t0
        ds = store.dataset().load()
    n = int(ds["best_rho"].size)
    hit = int(ds["falsified"].sum())
    sims = int(ds["simulations"].sum())
    console.print(
        f"{cfg.name}: {hit:,} of {n:,} cells falsified; {sims:,} simulations; "
        f"least rho {float(ds['best_rho'].min()):.4g} m; {wall:.1f} s. Wrote {out}",
        highlight=False,
        soft_wrap=True,
    )

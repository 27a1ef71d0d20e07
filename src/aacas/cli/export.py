"""``aacas export`` and ``aacas trajectories``: selected cells as a table; their paths drawn."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from aacas.cli.common import _guarded, _save_figure, _writes, check_image, console, err_console
from aacas.core.atomic import check_output_file
from aacas.core.errors import ConfigError

StoreArgument = Annotated[
    Path,
    typer.Argument(
        help="A sweep's Zarr store or .nc file (or a falsify --grid map's store, for export)."
    ),
]
CellOption = Annotated[
    list[str] | None,
    typer.Option(help="AXIS=VALUE[,AXIS=VALUE...]: one cell (nearest grid value), as replay."),
]
WhereOption = Annotated[
    list[str] | None,
    typer.Option("--where", help="AXIS=VALUE: the cells at that value (nearest; repeatable)."),
]
OutcomeOption = Annotated[
    str | None, typer.Option(help="Only the cells that ended so: collision, goal or timeout.")
]
LimitOption = Annotated[
    int | None,
    typer.Option(min=1, help="Re-simulate the first N selected cells (default: all, at most 500)."),
]


def _select(
    store: Path,
    cell: list[str] | None,
    where: list[str] | None,
    outcome: str | None,
    every: bool,
) -> tuple[Any, Any, Any]:
    """The opened result, its arrays and the selection (a damaged store refused)."""
    from aacas.outputs.export import select_cells
    from aacas.sweeps.results import open_result, reading

    result = open_result(store)
    with reading(store):
        ds = result.load()
        selection = select_cells(result, ds, cell=cell, where=where, outcome=outcome, every=every)
    if selection.skipped:
        err_console.print(
            f"note: {selection.skipped:,} selected cells are not computed yet; left out",
            highlight=False,
        )
    return result, ds, selection


def _check_replayed(sim: Any, ds: Any, selection: Any) -> None:
    """A warning where a re-simulated cell ends otherwise than stored."""
    import numpy as np

    stored = np.asarray(ds["outcome"].values).ravel()
    differ = [c for c, o in sim.outcome_of().items() if int(stored[c]) != o]
    if differ:
        err_console.print(
            f"warning: {len(differ):,} of {sim.count:,} re-simulated cells end otherwise "
            f"than stored (cells {', '.join(map(str, differ[:5]))}"
            f"{', ...' if len(differ) > 5 else ''})",
            highlight=False,
        )


@_guarded
@_writes
def export(
    store: StoreArgument,
    out: Annotated[Path, typer.Option(help="Table to write: FILE.csv or FILE.parquet.")],
    cell: CellOption = None,
    where: WhereOption = None,
    outcome: OutcomeOption = None,
    every: Annotated[bool, typer.Option("--all", help="Every computed cell.")] = False,
    trajectories: Annotated[
        bool,
        typer.Option(
            "--trajectories",
            help="Also re-simulate the cells; write their paths to NAME_trajectories.SUFFIX.",
        ),
    ] = False,
    limit: LimitOption = None,
) -> None:
    """Write the selected cells of a sweep as a table: one row per episode.

    Each row holds the cell's id (its flat index in the result), its coordinates and
    every per-episode variable (outcome by name, steps, end_time, min_separation,
    ...). Select with --cell (one cell), --where and --outcome (combined), or --all.
    --trajectories re-simulates the selected cells (at most 500 without --limit) and
    writes their paths in long form (cell, t, agent, x, y, heading) beside --out.
    Parquet needs pyarrow: pip install 'aacas[export]'.
    """
    from aacas.outputs.export import (
        check_selection_options,
        check_table_path,
        check_trajectory_count,
        episode_table,
        resimulate,
        trajectories_path,
        trajectory_table,
        write_tables,
    )
    from aacas.sweeps.results import FALSIFY_GRID

    check_selection_options(cell, where, outcome, every)
    check_table_path(out)
    check_output_file(out, parents=True)
    paths_out = trajectories_path(out) if trajectories else None
    if paths_out is not None:
        check_output_file(paths_out, "--trajectories", parents=True)
    elif limit is not None:
        raise ConfigError("--limit: caps --trajectories; give --trajectories too")
    result, ds, selection = _select(store, cell, where, outcome, every)
    if paths_out is not None and result.kind == FALSIFY_GRID:
        raise ConfigError(
            f"--trajectories: {store} is a falsify --grid map (one search per cell), "
            "not episodes to re-simulate"
        )
    todo = check_trajectory_count(selection, limit, "--trajectories") if paths_out else None
    tables = {out: episode_table(result, ds, selection)}
    if paths_out is not None and todo is not None:
        sim = resimulate(result, todo)
        _check_replayed(sim, ds, selection)
        tables[paths_out] = trajectory_table(sim)
    result.close()
    write_tables(tables)
    for path, frame in tables.items():
        console.print(
            f"wrote {path} ({len(frame):,} row{'' if len(frame) == 1 else 's'})", highlight=False
        )


@_guarded
@_writes
def trajectories(
    store: Annotated[Path, typer.Argument(help="A sweep's Zarr store or .nc file.")],
    out: Annotated[Path, typer.Option(help="Figure to write (.png, .pdf or .svg).")] = Path(
        "trajectories.png"
    ),
    outcome: OutcomeOption = None,
    where: WhereOption = None,
    cell: CellOption = None,
    every: Annotated[bool, typer.Option("--all", help="Every computed cell.")] = False,
    limit: LimitOption = None,
) -> None:
    """Re-simulate the selected cells of a sweep and draw all their paths on one figure.

    E.g. every collision: --outcome collision (with --where to take a slice). The
    cells run as batches (one per group of cells sharing every static field); at
    most 500 are drawn without --limit N (the first N).
    """
    import matplotlib.pyplot as plt

    from aacas.outputs.export import (
        check_selection_options,
        check_trajectory_count,
        resimulate,
        title_counts,
    )
    from aacas.plots import many_trajectories

    check_selection_options(cell, where, outcome, every)
    check_image(out)
    check_output_file(out)
    result, ds, selection = _select(store, cell, where, outcome, every)
    todo = check_trajectory_count(selection, limit, "trajectories")
    sim = resimulate(result, todo)
    _check_replayed(sim, ds, selection)
    config = result.sweep_config()
    stored = ds["outcome"].values.ravel()[todo]
    name = str(ds.attrs.get("title", result.name))
    line = f"{title_counts(stored)} cells"
    if selection.described:
        line += f" ({selection.described})"
    if len(todo) < len(selection.cells):
        line += f"; the first {len(todo):,} of {len(selection.cells):,}"
    result.close()
    sc = config.scenario
    fig = many_trajectories(
        sim.trajectories,
        title=f"{name} ({store.name})\n{line}",
        goal=(sc.evader.goal_x, sc.evader.goal_y),
    )
    try:
        _save_figure(fig, out)
    finally:
        plt.close(fig)
    console.print(f"wrote {out} ({sim.count:,} cells)", highlight=False)

"""The ``aacas`` command line: reproduce the paper, simulate an episode, run a sweep."""

from __future__ import annotations

import csv
import functools
import importlib
import io
import json
import math
import os
import signal
import sys
import time
import tomllib
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer
from rich import box
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from aacas.core.atomic import (
    check_output,
    check_output_file,
    check_output_folder,
    write_file,
    write_text,
)
from aacas.core.errors import AacasError, ConfigError, first_line

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    help="Safety analysis for the AACAS detect-and-avoid planner.",
)
console = Console(soft_wrap=True)  # a long path stays on one line (logs, copy and paste)
err_console = Console(stderr=True, soft_wrap=True)


def _show_version(value: bool) -> None:
    if value:
        from aacas.core.version import __version__

        console.print(f"aacas {__version__}", highlight=False)
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option(
            "--version", callback=_show_version, is_eager=True, help="Print the version and exit."
        ),
    ] = False,
) -> None:
    """Safety analysis for the AACAS detect-and-avoid planner."""


F = TypeVar("F", bound=Callable[..., Any])


class Terminated(KeyboardInterrupt):
    """SIGTERM, handled like Ctrl-C: stop, keep what is written, exit 143 (128 + 15)."""


def _interrupt_status(exc: KeyboardInterrupt) -> int:
    return 143 if isinstance(exc, Terminated) else 130


def _raise_terminated(signum: int, frame: Any) -> None:
    raise Terminated()


@contextmanager
def _writer_signals() -> Iterator[None]:
    """Signals while a command writes files: SIGTERM acts like Ctrl-C, SIGXFSZ is ignored.

    With SIGXFSZ ignored, a write past ``ulimit -f`` fails with EFBIG (reported in one
    line) instead of killing the process. The previous handlers are restored after.
    """
    saved: dict[int, Any] = {}
    try:
        saved[signal.SIGTERM] = signal.signal(signal.SIGTERM, _raise_terminated)
        if hasattr(signal, "SIGXFSZ"):
            saved[signal.SIGXFSZ] = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    except ValueError:  # not the main thread: leave the signals alone
        pass
    try:
        yield
    finally:
        for signum, handler in saved.items():
            signal.signal(signum, handler)


def _guarded(fn: F) -> F:
    """Turn user errors into one line on stderr and exit status 2."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except AacasError as exc:
            err_console.print(
                f"[bold red]error:[/] {escape(str(exc))}", highlight=False, soft_wrap=True
            )
            raise typer.Exit(2) from None
        except KeyboardInterrupt as exc:
            err_console.print("[bold red]interrupted[/]")
            raise typer.Exit(_interrupt_status(exc)) from None

    return wrapper  # type: ignore[return-value]


def _writes(fn: F) -> F:
    """Run the command under :func:`_writer_signals`."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        with _writer_signals():
            return fn(*args, **kwargs)

    return wrapper  # type: ignore[return-value]


@contextmanager
def _progress(total: int, label: str) -> Iterator[Callable[[int], None]]:
    columns = (
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("episodes"),
        TimeRemainingColumn(),
    )
    if not err_console.is_terminal:  # a log or a pipe: a plain line every few seconds
        from aacas.core.progress import LogProgress

        log = LogProgress(total, label, sys.stderr)
        yield log
        log.finish()
        return
    # No refresh thread: the numpy engine and the outputs fork worker processes,
    # and forking a threaded process is unsafe. The bar redraws when it advances.
    with Progress(*columns, console=err_console, auto_refresh=False) as bar:
        task = bar.add_task(label, total=total)

        last = [0.0]

        def advance(k: int) -> None:
            bar.advance(task, k)
            now = time.monotonic()
            if now - last[0] > 0.1 or bar.finished:  # redraw at most 10 times a second
                last[0] = now
                bar.refresh()

        yield advance


def _process_age() -> float:
    """Seconds since this process started (Linux: from /proc; elsewhere 0)."""
    try:
        start_ticks = int(open("/proc/self/stat").read().rsplit(")", 1)[1].split()[19])
        uptime = float(open("/proc/uptime").read().split()[0])
        return max(0.0, uptime - start_ticks / os.sysconf("SC_CLK_TCK"))
    except (OSError, ValueError, IndexError):
        return 0.0


def _parse_sets(sets: list[str] | None) -> dict[str, Any]:
    values: dict[str, Any] = {}
    for item in sets or []:
        if "=" not in item:
            raise ConfigError(f"--set expects FIELD=VALUE, got {item!r}")
        key, raw = item.split("=", 1)
        try:
            value = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw
        values[key.strip()] = value
    return values


WorkersOption = Annotated[int | None, typer.Option(min=1, help="CPUs to use (default: all).")]
EngineOption = Annotated[
    str,
    typer.Option(help="Simulation engine: auto (numba where it models the game), numpy or numba."),
]
SetOption = Annotated[
    list[str] | None,
    typer.Option("--set", "-s", help="FIELD=VALUE, e.g. pursuer.x=5 (repeatable)."),
]


@app.command()
@_guarded
def reproduce(
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("results"),
    figures: Annotated[bool, typer.Option(help="Draw the figures.")] = True,
    workers: WorkersOption = None,
    engine: EngineOption = "auto",
) -> None:
    """Run the paper's 12 sweeps; write Table I, the figures and the Datasets under OUT."""
    from aacas.outputs.reproduce import episode_steps, reproduce, sweeps

    _check_engine(engine)
    total = sum(cfg.size for cfg in sweeps())
    t0 = time.perf_counter()
    startup = _process_age()
    with _progress(total, "paper sweeps") as advance:
        result = reproduce(out, progress=advance, figures=figures, workers=workers, engine=engine)
    wall = time.perf_counter() - t0 + startup

    table = Table(title="Table I: success rate (%), ours vs the paper")
    for col in ("test", "case", "ours", "paper", "diff (pp)", "time-outs", "cells ≠ figure"):
        table.add_column(col, justify="right" if col not in ("test", "case") else "left")
    for r in result.rows:
        table.add_row(
            r.test,
            r.case,
            f"{r.ours:.2f}",
            f"{r.paper:.2f}",
            f"{r.difference:+.2f}",
            str(r.timeouts),
            "n/a" if r.differing_cells is None else str(r.differing_cells),
        )
    console.print(table)
    steps = episode_steps(result.datasets)
    sim = result.timings["simulation"]
    parts = {"imports and start-up": startup, **result.timings}
    console.print(
        f"{steps:,} episode-steps in {sim:.2f} s ({steps / sim / 1e6:.1f} M/s); "
        + ", ".join(f"{k} {v:.2f} s" for k, v in parts.items())
        + f"; total {wall:.2f} s since the process started. "
        + f"Wrote {out}/table1.md, {out}/figures/, {out}/data/, {out}/report.html."
    )


@app.command()
@_guarded
def simulate(
    config: Annotated[Path | None, typer.Argument(help="Scenario TOML (optional).")] = None,
    preset_name: Annotated[str, typer.Option("--preset", help="Base preset.")] = "paper-v1",
    sets: SetOption = None,
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("episode"),
    gif: Annotated[Path | None, typer.Option(help="Also write an animation (GIF).")] = None,
    stride: Annotated[
        int | None,
        typer.Option(
            min=1,
            help="Keep the states every N steps (and the first and last). Default: every "
            "step up to 10,000 steps, else at most 10,000 rows.",
        ),
    ] = None,
) -> None:
    """Simulate one episode; write its trajectories (CSV) and a PNG of them.

    Memory is bounded: an episode longer than 10,000 steps is kept at a stride
    (--stride 1 keeps every step).
    """
    from aacas.outputs.episode import run_episode
    from aacas.scenario.models import Scenario, preset
    from aacas.sweeps.sweep import load_toml

    if gif is not None:
        from aacas.outputs.replay import check_animation_path

        check_animation_path(gif)
    data = load_toml(config) if config is not None else {}
    base = preset(str(data.pop("preset", preset_name)))
    scenario = Scenario.from_dict(data, base=base).with_values(_parse_sets(sets))
    episode = run_episode(scenario, stride=stride)
    written = episode.write(out)
    console.print(f"{episode.summary()}. Wrote " + ", ".join(str(p) for p in written) + ".")
    if gif is not None:
        title = f"{episode.outcome} after {float(episode.outcomes.end_time[0]):.2f} s"
        _animate(scenario, episode.trajectories, gif, title)


def _load_sweep(config: Path, sets: list[str] | None) -> Any:
    from aacas.sweeps.sweep import SweepConfig

    cfg = SweepConfig.from_toml(config)
    values = _parse_sets(sets)
    return cfg.with_values(values) if values else cfg


def _check_engine(engine: str, scenario: Any = None) -> None:
    """Fail early for an unknown engine or numba on a game it cannot run.

    Says when ``auto`` falls back to numpy, and why.
    """
    from aacas.engines import check_engine_name, choose
    from aacas.scenario.models import build_setup

    check_engine_name(engine)
    if scenario is not None:
        choice = choose(engine, build_setup(scenario))
        if engine == "auto" and choice.reason is not None:
            err_console.print(f"engine: numpy ({choice.reason})", highlight=False, soft_wrap=True)


def _executor(workers: int | None, dask: str | None, dask_local: int | None, engine: str) -> Any:
    from aacas.core.processes import default_workers
    from aacas.sweeps.executors import DaskExecutor, InProcess, LocalProcesses

    if dask is not None and dask_local is not None:
        raise ConfigError("give --dask or --dask-local, not both")
    if dask is not None or dask_local is not None:
        return DaskExecutor(address=dask, local_workers=dask_local, engine=engine)
    if workers is not None and workers > 1:
        return LocalProcesses(workers, engine)
    return InProcess(engine, default_workers() if workers is None else 1)


FORMATS = ("table", "csv", "json")
#: Columns of ``--format csv`` and the keys of ``--format json``, in order.
RATE_FIELDS = (
    "by",
    "label",
    "episodes",
    "successes",
    "success_rate",
    "wilson_low",
    "wilson_high",
    "collisions",
    "goals",
    "timeouts",
)
_TABLE_COLUMNS = ("n", "success %", "95 % Wilson", "collisions", "goals", "time-outs")
#: Further columns and keys where the result has the DAA metrics (episodes with a loss
#: of well clear, with a near collision; rates as fractions with 95 % Wilson intervals).
METRIC_RATE_FIELDS = tuple(
    f"{e}{k}" for e in ("lowc", "nmac") for k in ("", "_rate", "_low", "_high")
)

FormatOption = Annotated[
    str,
    typer.Option(
        "--format",
        help="How to print the rates: table, csv or json (csv and json: data only on stdout).",
    ),
]
ByOption = Annotated[
    list[str] | None,
    typer.Option("--by", help="Axis to break the rates down by (repeatable)."),
]


def _check_format(fmt: str) -> None:
    if fmt not in FORMATS:
        raise ConfigError(f"--format {fmt}: choose from {', '.join(FORMATS)}")


def _rate_groups(ds: Any, by: list[str] | None) -> list[tuple[str | None, list[dict[str, Any]]]]:
    """``(axis, rows)``: the overall row (axis ``None``), then the rows of each ``--by`` axis."""
    from aacas.sweeps.reading import rate_table

    groups: list[tuple[str | None, list[dict[str, Any]]]] = []
    for group in [None, *(by or [])]:
        if group == "sample":
            raise ConfigError("--by sample: not an axis; break samples down by a sampled field")
        try:
            groups.append((group, rate_table(ds, group)))
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
    return groups


def _number(value: Any) -> float | None:
    """A float for JSON and CSV: ``None`` for NaN (no episodes, no value)."""
    return None if math.isnan(float(value)) else float(value)


def _write_records(records: list[dict[str, Any]], names: Sequence[str], fmt: str) -> None:
    """Machine-readable rows on stdout, and nothing else: JSON (a list) or CSV (a header)."""
    if fmt == "json":
        sys.stdout.write(json.dumps(records, indent=2) + "\n")
    else:
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, fieldnames=list(names), lineterminator="\n")
        writer.writeheader()
        writer.writerows(records)
        sys.stdout.write(buffer.getvalue())
    sys.stdout.flush()


def _record(group: str | None, r: dict[str, Any]) -> dict[str, Any]:
    """One machine-readable row: rates as fractions, ``None`` where there are no episodes."""
    out = {
        "by": group,
        "label": str(r["label"]),
        "episodes": int(r["episodes"]),
        "successes": int(r["successes"]),
        "success_rate": _number(r["rate"]),
        "wilson_low": _number(r["low"]),
        "wilson_high": _number(r["high"]),
        "collisions": int(r["collisions"]),
        "goals": int(r["goals"]),
        "timeouts": int(r["timeouts"]),
    }
    for key in METRIC_RATE_FIELDS:
        if key in r:
            out[key] = int(r[key]) if key in ("lowc", "nmac") else _number(r[key])
    return out


def _cells(r: dict[str, Any]) -> list[str]:
    """Table cells after the label: n, rate, interval (both %) and the three counts."""
    rate, low, high = (float(r[k]) * 100 for k in ("rate", "low", "high"))
    return [
        f"{int(r['episodes']):,}",
        f"{rate:.2f}",
        f"{low:.2f}-{high:.2f}",
        *(f"{int(r[k]):,}" for k in ("collisions", "goals", "timeouts")),
    ]


def _rates_table(group: str | None, rows: list[dict[str, Any]], title: str) -> Table:
    """A compact table (no vertical rules); no cell is ever shortened or wrapped."""
    table = Table(title=title, box=box.SIMPLE_HEAD, pad_edge=False)
    table.add_column(group or "episodes", justify="left", no_wrap=True)
    for col in _TABLE_COLUMNS:
        table.add_column(col, justify="right", no_wrap=True)
    for r in rows:
        table.add_row(str(r["label"]), *_cells(r))
    return table


def _print_rates_lines(group: str | None, rows: list[dict[str, Any]], title: str) -> None:
    """The narrow layout: one soft-wrapped line per row, every value in full."""
    console.print(title, highlight=False, soft_wrap=True)
    for r in rows:
        n, rate, interval, collisions, goals, timeouts = _cells(r)
        label = f"{group} {r['label']}" if group else str(r["label"])
        console.print(
            f"  {label}: {rate} % success of {n} (95 % Wilson {interval}); "
            f"{collisions} collisions, {goals} goals, {timeouts} time-outs",
            highlight=False,
            soft_wrap=True,
        )


def _print_table(group: str | None, rows: list[dict[str, Any]], title: str) -> None:
    _print_fitting(_rates_table(group, rows, title), lambda: _print_rates_lines(group, rows, title))


def _print_fitting(table: Table, narrow: Callable[[], None]) -> None:
    """``table`` where it fits the console's width, else the ``narrow`` layout."""
    natural = console.measure(table, options=console.options.update_width(1_000_000))
    if natural.maximum <= console.width:
        console.print(table)
    else:
        narrow()


def _print_rates(
    ds: Any, by: list[str] | None, title: str, fmt: str = "table", brief: bool = False
) -> None:
    """Print the rates overall and by each ``by`` axis as tables, CSV or JSON.

    Args:
        ds: a sweep result.
        by: axes to break the rates down by.
        title: title of the overall table.
        fmt: ``table``, ``csv`` or ``json`` (one record per row of every group).
        brief: print the overall rate as one line instead of a table (``table`` only).
    """
    groups = _rate_groups(ds, by)
    if fmt in ("csv", "json"):
        records = [_record(group, r) for group, rows in groups for r in rows]
        names = [*RATE_FIELDS, *(k for k in METRIC_RATE_FIELDS if records and k in records[0])]
        _write_records(records, names, fmt)
        return
    for group, rows in groups:
        if group is None and brief:
            n, rate, interval, collisions, goals, timeouts = _cells(rows[0])
            console.print(
                f"{title}, {rate} % success (95 % Wilson {interval}); "
                f"{collisions} collisions, {goals} goals, {timeouts} time-outs",
                highlight=False,
                soft_wrap=True,
            )
        else:
            _print_table(group, rows, title if group is None else f"by {group}")


@app.command()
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
    _check_engine(engine, cfg.scenario)
    if out.suffix == ".nc":
        check_output_file(out)
    if figure is not None:
        check_output_file(figure, "--figure")
    if dask is not None or dask_local is not None:
        from aacas.sweeps.executors import DaskExecutor

        DaskExecutor.check_installed()  # before a store is created
    if out.suffix == ".nc":
        with _progress(cfg.size, cfg.name) as advance:
            ds = run_sweep(
                cfg, progress=advance, workers=workers or default_workers(), engine=engine
            )
        write_file(out, lambda tmp: ds.to_netcdf(tmp, engine="h5netcdf"), "--out")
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
                ds = store.dataset()
        finally:
            if hasattr(executor, "close"):
                executor.close()
    _print_rates(ds, by, f"{cfg.name}: {cfg.size:,} episodes", fmt, brief=True)
    info.print(f"wrote {out}", highlight=False)
    if figure is not None:
        dims = [a.dim for a in cfg.grid_axes][-2:]
        if len(dims) < 2:
            raise ConfigError("--figure needs two grid axes; use 'aacas plot' for samples")
        fig = failure_map(ds, dims[0], dims[1], title=cfg.name, marks=_marks(cfg, *dims))
        _save_figure(fig, figure, "--figure")
        info.print(f"wrote {figure}", highlight=False)


@app.command("falsify")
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
    result = falsify(target, cfg, engine=engine, workers=workers)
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
        _run_store(store, store if todo else None, todo, f"{cfg.name} (cells)", str(out))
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


def _save_figure(fig: Any, out: Path, option: str = "--out", palette: bool = False) -> None:
    """Save ``fig`` by its suffix; ``palette``: a PNG of 256 colours (a third of the size)."""
    fmt = out.suffix.lstrip(".").lower() or "png"
    supported = fig.canvas.get_supported_filetypes()
    if fmt not in supported:
        raise ConfigError(f"{option} {out}: unknown image format {fmt!r}; use .png, .pdf or .svg")
    if palette and fmt == "png":
        write_file(out, lambda tmp: _save_palette_png(fig, tmp), option)
    else:
        write_file(out, lambda tmp: fig.savefig(tmp, dpi=110, format=fmt), option)


def _save_palette_png(fig: Any, path: Path) -> None:
    from PIL import Image

    buffer = io.BytesIO()
    fig.savefig(buffer, dpi=110, format="png")
    buffer.seek(0)
    with Image.open(buffer) as image:
        image.convert("RGB").quantize(colors=256).save(path, format="PNG", optimize=True)


def _run_store(store: Any, executor: Any, todo: int, label: str, out: str) -> None:
    """Compute a store's missing tiles; on Ctrl-C or SIGTERM, one line and exit 130/143."""
    if todo == 0:
        return
    interrupted: KeyboardInterrupt | None = None
    with _progress(todo, label) as advance:
        try:
            if executor is not None:
                store.run(executor, progress=advance)
        except KeyboardInterrupt as exc:
            interrupted = exc
    if interrupted is not None:
        left = len(store.missing())
        how = "interrupted by SIGTERM" if isinstance(interrupted, Terminated) else "interrupted"
        err_console.print(
            f"{how}: {store.tiling.count - left} of {store.tiling.count} "
            f"tiles are written to {out}; run the same command to resume",
            soft_wrap=True,
            highlight=False,
        )
        raise typer.Exit(_interrupt_status(interrupted))


@app.command()
@_guarded
@_writes
def verify(
    store: Annotated[
        Path, typer.Argument(help="Zarr store written by 'aacas sweep' or 'falsify --grid'.")
    ],
    repair: Annotated[
        bool, typer.Option(help="Recompute the damaged tiles (and rebuild damaged metadata).")
    ] = False,
    workers: Annotated[
        int | None, typer.Option(min=1, help="Local processes for --repair, one tile each.")
    ] = None,
) -> None:
    """Check every finished tile of a store against its checksums.

    Prints one line per damaged tile or metadata file; exit status 1 if any, 0 if
    none. With --repair, recomputes only what is damaged (with the store's engine).
    A falsify --grid map's store is checked and repaired the same way.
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
        try:
            damaged = s.verify()
        except AacasError:
            if not bad_meta:
                raise
            damaged = {}  # the tiles cannot be read until the metadata is rebuilt
        for line in bad_meta:
            console.print(f"damaged metadata {line}", highlight=False, soft_wrap=True)
        for tile, why in damaged.items():
            console.print(f"damaged tile {tile}: {why}", highlight=False, soft_wrap=True)
        if bad_meta or damaged:
            console.print(
                f"{store}: {len(bad_meta)} metadata files and {len(damaged)} tiles damaged; "
                f"run 'aacas verify {store} --repair' to recompute them",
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
        fixed_meta, fixed = s.repair(executor)
    for line in fixed_meta:
        console.print(f"rebuilt metadata {line}", highlight=False, soft_wrap=True)
    for tile, why in fixed.items():
        console.print(f"recomputed tile {tile}: {why}", highlight=False, soft_wrap=True)
    console.print(
        f"{store}: {len(fixed_meta)} metadata files rebuilt, {len(fixed)} tiles recomputed",
        highlight=False,
        soft_wrap=True,
    )


@app.command()
@_guarded
def summary(
    store: Annotated[
        Path,
        typer.Argument(help="Zarr store (or .nc) written by 'aacas sweep' or 'falsify --grid'."),
    ],
    by: ByOption = None,
    fmt: FormatOption = "table",
) -> None:
    """Success rates with Wilson intervals, overall and by any axis.

    --format csv or json prints one record per row (the overall one, then each --by
    axis's) and nothing else on stdout. Of a worst-case map (falsify --grid): the
    cells falsified, with Wilson intervals, and the least robustness found.
    """
    _check_format(fmt)
    from aacas.sweeps.reading import computed
    from aacas.sweeps.results import FALSIFY_GRID, open_result, reading

    result = open_result(store)
    ds = result.dataset()
    if result.kind == FALSIFY_GRID:
        with reading(store):
            _print_map(result, ds, by, fmt)
        return
    with reading(store):  # block by block: memory does not grow with the store
        done, total = computed(ds)
        title = f"{result.name}: {done:,} of {total:,} episodes computed"
        if "repeat" in ds.dims:
            title += f" ({ds.sizes['repeat']:,} repeats per cell)"
        _print_rates(ds, by, title, fmt)
        if fmt == "table":
            _print_statistics(ds)


def _print_statistics(ds: Any) -> None:
    """Every rate with its 95 % Wilson interval, then the per-episode variables' statistics.

    Both are read block by block (:mod:`aacas.sweeps.reading`), like the rates.
    """
    from aacas.sweeps.reading import rates, statistics

    table = Table(title="rates (95 % Wilson)", box=box.SIMPLE_HEAD, pad_edge=False)
    table.add_column("event", justify="left", no_wrap=True)
    for col in ("episodes", "rate %", "95 % Wilson"):
        table.add_column(col, justify="right", no_wrap=True)
    for r in rates(ds):
        pct = [float(r[k]) * 100 for k in ("rate", "low", "high")]
        table.add_row(
            str(r["event"]), f"{int(r['count']):,}", f"{pct[0]:.2f}", f"{pct[1]:.2f}-{pct[2]:.2f}"
        )
    console.print(table)
    stats = Table(title="per episode", box=box.SIMPLE_HEAD, pad_edge=False)
    stats.add_column("variable", justify="left", no_wrap=True)
    for col in ("n", "mean", "p5", "median", "p95"):
        stats.add_column(col, justify="right", no_wrap=True)
    for r in statistics(ds):
        unit = f" ({r['units']})" if r["units"] else ""
        cells = [f"{float(r[k]):.3g}" for k in ("mean", "p5", "p50", "p95")]
        stats.add_row(f"{r['variable']}{unit}", f"{int(r['values']):,}", *cells)
    console.print(stats)


def _print_map(result: Any, ds: Any, by: list[str] | None, fmt: str) -> None:
    """A worst-case map's summary: the cells falsified and the least robustness, by axis."""
    from aacas.sweeps.results import MAP_FIELDS, map_table

    groups: list[tuple[str | None, list[dict[str, Any]]]] = []
    for group in [None, *(by or [])]:
        try:
            groups.append((group, map_table(ds, group)))
        except ValueError as exc:
            raise ConfigError(f"--by {group}: {exc}") from None
    if fmt in ("csv", "json"):
        floats = ("falsified_rate", "wilson_low", "wilson_high", "least_rho", "median_rho")
        records = [
            {k: _number(v) if k in floats else v for k, v in r.items()}
            for _, rows in groups
            for r in rows
        ]
        _write_records(records, MAP_FIELDS, fmt)
        return
    search = result.search
    total = int(ds["best_rho"].size)
    title = (
        f"{result.name}: {groups[0][1][0]['cells']:,} of {total:,} cells computed, a "
        f"{search.get('method', '?')} search of {search.get('budget', '?'):,} simulations "
        "each (falsify --grid); rho = min separation - collision radius (m), < 0: a collision"
    )
    for group, rows in groups:
        table = Table(
            title=title if group is None else f"by {group}", box=box.SIMPLE_HEAD, pad_edge=False
        )
        table.add_column(group or "cells", justify="left", no_wrap=True)
        for col in ("n", "falsified", "%", "95 % Wilson", "least rho", "median rho", "sims"):
            table.add_column(col, justify="right", no_wrap=True)
        for r in rows:
            table.add_row(str(r["label"]), *_map_cells(r))
        _print_fitting(table, functools.partial(_print_map_lines, group, rows, table.title))


def _map_cells(r: dict[str, Any]) -> list[str]:
    """A worst-case map row's cells after the label (rates in %)."""
    rate, low, high = (float(r[k]) * 100 for k in ("falsified_rate", "wilson_low", "wilson_high"))
    return [
        f"{int(r['cells']):,}",
        f"{int(r['falsified']):,}",
        f"{rate:.2f}",
        f"{low:.2f}-{high:.2f}",
        f"{float(r['least_rho']):.4g}",
        f"{float(r['median_rho']):.4g}",
        f"{int(r['simulations']):,}",
    ]


def _print_map_lines(group: str | None, rows: list[dict[str, Any]], title: Any) -> None:
    """The narrow layout of a worst-case map's summary: one line per row."""
    console.print(str(title), highlight=False, soft_wrap=True)
    for r in rows:
        n, hit, rate, interval, least, median, sims = _map_cells(r)
        label = f"{group} {r['label']}" if group else str(r["label"])
        console.print(
            f"  {label}: {hit} of {n} cells falsified ({rate} %, 95 % Wilson {interval}); "
            f"least rho {least} m, median {median} m; {sims} simulations",
            highlight=False,
            soft_wrap=True,
        )


def _parse_where(items: list[str] | None) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items or []:
        if "=" not in item:
            raise ConfigError(f"--where expects AXIS=VALUE, got {item!r}")
        key, raw = item.split("=", 1)
        try:
            out[key] = float(raw)
        except ValueError:
            out[key] = raw
    return out


PLOT_VARIABLES = (
    "collided",
    "outcome",
    "min_separation",
    "collision_time",
    "t_closest",
    "lowc_time",
    "lowc_duration",
    "near_collisions",
)


@app.command()
@_guarded
def plot(
    store: Annotated[
        Path,
        typer.Argument(help="Zarr store (or .nc) written by 'aacas sweep' or 'falsify --grid'."),
    ],
    x: Annotated[str, typer.Option("--x", help="Axis along the horizontal.")],
    y: Annotated[str, typer.Option("--y", help="Axis along the vertical.")],
    where: Annotated[
        list[str] | None, typer.Option("--where", help="AXIS=VALUE selection (repeatable).")
    ] = None,
    out: Annotated[Path, typer.Option(help="PNG to write.")] = Path("map.png"),
    bins: Annotated[int, typer.Option(min=2, help="Bins per sampled axis.")] = 40,
    var: Annotated[
        str | None,
        typer.Option(
            help="What to map: collided (collision or not; the default), outcome (collision "
            "/ goal / time-out), min_separation, collision_time, or a DAA metric (t_closest, "
            "lowc_time, lowc_duration, near_collisions). Of a falsify --grid map: best_rho "
            "(the least robustness found, m; the default), falsified, simulations or "
            "first_falsified."
        ),
    ] = None,
    y_down: Annotated[
        bool, typer.Option("--y-down", help="The paper's orientation: y grows downward.")
    ] = False,
    reach: Annotated[
        Path | None,
        typer.Option(
            help="A map of U(T) written by 'aacas reach --out' for the same grid: hold the "
            "collisions against it (four classes, counted)."
        ),
    ] = None,
) -> None:
    """Draw a failure-set map slice over two axes (collisions, outcomes or a variable).

    Other grid axes are selected with --where (nearest value) or averaged over; the
    title names the slice and its success rate. With --reach, each cell is classed
    by whether it collided and whether capture was unavoidable there. Of a worst-case
    map (falsify --grid): a per-cell result, the title the cells falsified.
    """
    check_output_file(out)
    from aacas.sweeps.results import MAP_VARIABLES, reading

    if var is not None and var not in (*PLOT_VARIABLES, *MAP_VARIABLES):
        raise ConfigError(f"--var {var}: choose from {', '.join(PLOT_VARIABLES)}")
    with reading(store):  # chunk by chunk: memory does not grow with the store
        fig, title = _plot(store, x, y, where, bins, var, y_down, reach)
    _save_figure(fig, out)
    console.print(f"{title.replace(chr(10), '; ')}. Wrote {out}", highlight=False)


def _plot(
    store: Path,
    x: str,
    y: str,
    where: list[str] | None,
    bins: int,
    var: str | None,
    y_down: bool,
    reach: Path | None,
) -> tuple[Any, str]:
    """``aacas plot``'s figure and title, from the store read chunk by chunk (Dask)."""
    from aacas.plots import describe_selection, failure_map, reach_map, sample_map, select
    from aacas.sweeps.reading import lazy_variables
    from aacas.sweeps.results import FALSIFY_GRID, open_result

    result = open_result(store)
    sel = _parse_where(where)
    if result.kind == FALSIFY_GRID:
        return _plot_map(result, x, y, sel, var, y_down, reach)
    var = var or "collided"
    if var not in PLOT_VARIABLES:
        raise ConfigError(f"--var {var}: choose from {', '.join(PLOT_VARIABLES)}")
    config = result.config
    ds = lazy_variables(result.dataset(), ["outcome", "collided", var])
    for key in sel:
        if key not in ds.dims or key == "sample":
            raise ConfigError(f"--where {key}: not a grid axis; axes: {list(ds['outcome'].dims)}")
    title = _plot_title(ds, x, y, sel, describe_selection(ds, sel), select)
    if reach is not None:
        figure = _reach_figure(ds, config, reach, x, y, sel, title, y_down, select, reach_map)
        return figure, title
    try:
        if x in ds["outcome"].dims and y in ds["outcome"].dims:
            fig = failure_map(
                ds, x, y, where=sel, title=title, var=var, y_down=y_down, marks=_marks(config, x, y)
            )
        else:
            if var != "collided":
                raise ConfigError("--var: a map of samples shows the collision fraction only")
            fig = sample_map(
                ds,
                x,
                y,
                bins=bins,
                where=sel,
                title=title,
                y_down=y_down,
                marks=_marks(config, x, y),
            )
    except (ValueError, KeyError) as exc:
        raise ConfigError(f"cannot draw that map: {exc}") from None
    return fig, title


def _plot_map(
    result: Any,
    x: str,
    y: str,
    sel: dict[str, Any],
    var: str | None,
    y_down: bool,
    reach: Path | None,
) -> tuple[Any, str]:
    """``aacas plot`` of a worst-case map: a per-cell result over two grid axes."""
    from aacas.plots import describe_selection, search_map, select
    from aacas.sweeps.results import MAP_VARIABLES, map_table

    if reach is not None:
        raise ConfigError(
            f"--reach: holds a sweep's collisions against U(T); {result.path} is a falsify "
            "--grid map (one search per cell, no episodes); see 'aacas study ground-truth'"
        )
    var = var or "best_rho"
    if var not in MAP_VARIABLES:
        raise ConfigError(f"--var {var}: a falsify --grid map has {', '.join(MAP_VARIABLES)}")
    ds = result.dataset()
    dims = [str(d) for d in ds["best_rho"].dims]
    for key in [*sel, x, y]:
        if key not in dims:
            option = "--where" if key in sel else "--x" if key == x else "--y"
            raise ConfigError(f"{option} {key}: not a grid axis of the map; axes: {dims}")
    part = select(ds[list(MAP_VARIABLES)], sel)
    row = map_table(part)[0]
    rest = [d for d in dims if d not in (x, y) and d not in sel]
    slice_ = describe_selection(ds, sel) + ([f"averaged over {', '.join(rest)}"] if rest else [])
    least = f"least rho {row['least_rho']:.4g} m" if row["cells"] else "none computed yet"
    title = result.name + (f": {'; '.join(slice_)}" if slice_ else "")
    title += f"\n{row['falsified']:,} of {row['cells']:,} cells falsified; {least}"
    fig = search_map(
        ds, x, y, var=var, where=sel, title=title, y_down=y_down, marks=_marks(result.config, x, y)
    )
    return fig, title


@app.command("fields-plot")
@_guarded
def fields_plot(
    out: Annotated[Path, typer.Option(help="Image to write (.png, .pdf or .svg).")] = Path(
        "fields.png"
    ),
    r_safe: Annotated[float, typer.Option(help="Safety radius (m), > 0.")] = 5.0,
    k_conv: Annotated[float, typer.Option(help="Convergence gain (1/m^2), >= 0.")] = 0.01,
    direction: Annotated[
        str, typer.Option(help="Orbit direction: cw (clockwise) or ccw (counter-clockwise).")
    ] = "cw",
) -> None:
    """Draw the planner's vector fields: go-to-goal, and the orbit field about one obstacle.

    The orbit field's unit vectors around an obstacle at the origin, with its safety
    circle (the limit cycle: tangent on it, outward inside, inward outside).
    """
    from aacas.plots import ORBIT_DIRECTIONS, vector_field

    if direction not in ORBIT_DIRECTIONS:
        raise ConfigError(f"--direction {direction}: choose from {', '.join(ORBIT_DIRECTIONS)}")
    if not (0 < r_safe < math.inf):
        raise ConfigError(f"--r-safe {r_safe:g}: must be a positive number of metres")
    if not (0 <= k_conv < math.inf):
        raise ConfigError(f"--k-conv {k_conv:g}: must be zero or positive")
    check_output_file(out)
    fig = vector_field(r_safe, k_conv, direction)
    _save_figure(fig, out, palette=True)
    console.print(f"wrote {out}", highlight=False)


def _reach_figure(
    ds: Any,
    config: Any,
    path: Path,
    x: str,
    y: str,
    sel: dict[str, Any],
    title: str,
    y_down: bool,
    select: Any,
    reach_map: Any,
) -> Any:
    """The collisions of one slice held against the ``unavoidable`` map in ``path``."""
    import numpy as np
    import xarray as xr

    if not path.is_file():
        raise ConfigError(f"--reach {path}: no such file")
    try:
        with xr.open_dataset(path) as f:
            u = f["unavoidable"].load()
    except (OSError, ValueError, KeyError) as exc:
        raise ConfigError(f"--reach {path}: not a map of U(T) ({first_line(exc)})") from None
    caught = select(ds[["collided", "outcome"]], sel)
    rest = [d for d in caught["collided"].dims if d not in (x, y)]
    if rest:
        raise ConfigError(f"--reach: select {', '.join(map(str, rest))} with --where")
    if not bool((caught["outcome"] >= 0).all()):
        raise ConfigError("--reach: the slice has cells not computed yet")
    u = select(u.to_dataset(), {k: v for k, v in sel.items() if k in u.dims})["unavoidable"]
    for d in (x, y):
        if d not in u.dims or not np.allclose(u[d].values, caught[d].values):
            raise ConfigError(f"--reach {path}: its {d} axis is not the sweep's")
    u = u.assign_coords({x: caught[x].values, y: caught[y].values})
    extra = [d for d in u.dims if d not in (x, y)]
    if extra:
        raise ConfigError(f"--reach {path}: select {', '.join(map(str, extra))} with --where")
    return reach_map(
        caught["collided"], u, x, y, title=title, y_down=y_down, marks=_marks(config, x, y)
    )


def _plot_title(
    ds: Any, x: str, y: str, where: dict[str, Any], picked: list[str], select: Any
) -> str:
    """Sweep name; the slice (values --where picked, dims averaged); its success rate."""
    part = select(ds[["outcome"]], where)["outcome"]
    done = part >= 0
    n = int(done.sum())  # reductions: a Dask-backed result is read chunk by chunk
    rate = float((done & (part != 0)).sum()) / n * 100 if n else float("nan")
    dims = [str(d) for d in ds["outcome"].dims if d not in (x, y) and d not in where]
    slice_ = list(picked) + ([f"averaged over {', '.join(dims)}"] if dims else [])
    name = str(ds.attrs.get("title", "sweep"))
    lines = [name + (f": {'; '.join(slice_)}" if slice_ else "")]
    lines.append(f"{rate:.2f} % success of {n:,} episodes")
    return "\n".join(lines)


def _marks(config: Any, x: str, y: str) -> dict[str, Any] | None:
    """Evader start, goal and collision circle on a map of the pursuer's start position."""
    from aacas.outputs.report import map_marks

    return None if config is None else map_marks(config, x, y)


@app.command("list-fields")
@_guarded
def list_fields(
    kind: Annotated[
        list[str] | None,
        typer.Option(
            "--kind",
            help="Show the fields of this evader or pursuer kind (repeatable; a registered "
            "name or module:Class).",
        ),
    ] = None,
    preset_name: Annotated[str, typer.Option("--preset", help="Base preset.")] = "paper-v1",
    filter_kind: Annotated[
        str | None,
        typer.Option(
            "--filter",
            help="Give the evader a safety filter of this kind (hocbf_distance, "
            "collision_cone, hj) and list its fields too.",
        ),
    ] = None,
) -> None:
    """List the scenario fields a config or an axis can set, with units and defaults."""
    from aacas.components.base import component, kinds
    from aacas.scenario.models import preset, scenario_fields

    base = preset(preset_name)
    if filter_kind is not None:
        base = base.with_values({"evader.filter": {"kind": filter_kind}})
    for name in kind or []:
        try:
            comp, role = component("evader", name), "evader"
        except ConfigError:
            comp, role = component("pursuer", name), "pursuer"
        path = "evader.kind" if role == "evader" else "pursuers[0].kind"
        base = base.with_values({path: name})
        console.print(f"{role} kind {name!r}: {comp.describe()}", highlight=False)
    title = f"scenario fields (defaults: {preset_name})"
    if not kind:
        title += "; evader kinds: " + ", ".join(kinds("evader"))
        title += "; pursuer kinds: " + ", ".join(kinds("pursuer"))
    table = Table(title=title)
    for col in ("field", "units", "range", "default", "per episode"):
        table.add_column(col)
    for spec in scenario_fields(base):
        table.add_row(
            spec.path,
            spec.units,
            spec.range,
            json.dumps(spec.default),
            "yes" if spec.per_episode else "no (one batch per value)",
        )
    console.print(table)


app.command("fields", hidden=True, help="Alias of 'list-fields'.")(list_fields)


@app.command()
@_guarded
def report(
    results: Annotated[
        Path,
        typer.Argument(help="An 'aacas reproduce' folder, a sweep store (.zarr) or a .nc file."),
    ],
    out: Annotated[Path, typer.Option(help="HTML file to write.")] = Path("report.html"),
) -> None:
    """Write one self-contained HTML report (tables, maps, config) of a result."""
    from aacas.outputs.report import write

    path = write(results, out, display=str(results))
    size = path.stat().st_size / 1e6
    console.print(f"wrote {path} ({size:.1f} MB)", highlight=False)


@app.command()
@_guarded
def replay(
    store: Annotated[Path, typer.Argument(help="Zarr store (or .nc) written by 'aacas sweep'.")],
    cell: Annotated[
        list[str],
        typer.Option(help="AXIS=VALUE[,AXIS=VALUE...]: the cell (nearest grid value)."),
    ],
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("replay"),
    gif: Annotated[Path | None, typer.Option(help="Also write an animation (GIF).")] = None,
    mp4: Annotated[
        Path | None, typer.Option(help="Also write an animation (MP4; needs ffmpeg).")
    ] = None,
) -> None:
    """Re-simulate one cell of a sweep; check its outcome; draw (and animate) it."""
    from aacas.outputs.replay import (
        check_animation_path,
        draw,
        episode_title,
        outcome_name,
        parse_cell,
    )
    from aacas.outputs.replay import replay as run_replay
    from aacas.sweeps.results import FALSIFY_GRID, open_result

    for path in (gif, mp4):
        if path is not None:
            check_animation_path(path)
    opened = open_result(store)
    if opened.kind == FALSIFY_GRID:
        raise ConfigError(
            f"{store}: a falsify --grid map holds one search per cell (its best decision "
            "vector), not an episode to re-simulate; replay works on a sweep's cells"
        )
    config = opened.sweep_config()
    result = run_replay(config, opened.load(), parse_cell(cell))
    console.print(f"cell: {result.cell.describe()}", highlight=False)
    stored = outcome_name(result.stored)
    title = episode_title(result.outcomes)
    if result.stored < 0:
        err_console.print(f"warning: this cell is not computed yet in {store}", highlight=False)
    elif not result.matches:
        err_console.print(
            f"warning: replayed outcome {outcome_name(result.outcome)} differs from the "
            f"stored {stored}",
            highlight=False,
            soft_wrap=True,
        )
    else:
        console.print(f"replayed: {title} (as stored)", highlight=False)
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "scenario.json", result.scenario.model_dump_json(indent=2), "--out")
    fig = draw(result.scenario, result.outcomes, result.trajectories, title)
    _save_figure(fig, out / "trajectory.png")
    wrote = [out / "trajectory.png", out / "scenario.json"]
    for path in (gif, mp4):
        if path is not None:
            _animate(result.scenario, result.trajectories, path, title)
    console.print("wrote " + ", ".join(map(str, wrote)), highlight=False)


def _parse_domain(text: str | None) -> tuple[float, float, float, float] | None:
    if text is None:
        return None
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 4:
        raise ConfigError(f"--domain {text}: expected X_MIN,X_MAX,Y_MIN,Y_MAX (m)")
    return values


@app.command()
@_guarded
@_writes
def reach(
    config: Annotated[
        Path | None,
        typer.Argument(help="Sweep TOML (default: the paper-v1 position test's start grid)."),
    ] = None,
    out: Annotated[Path, typer.Option(help="netCDF file of the map.")] = Path("reach.nc"),
    sets: SetOption = None,
    nodes: Annotated[int, typer.Option(help="Grid nodes per axis (x, y, psi).")] = 51,
    horizon: Annotated[float, typer.Option(help="Horizon T (s).")] = 4.75,
    accuracy: Annotated[
        str, typer.Option(help="Solver accuracy: low, medium, high, very_high.")
    ] = "medium",
    domain: Annotated[
        str | None,
        typer.Option(help="X_MIN,X_MAX,Y_MIN,Y_MAX of the relative positions (m)."),
    ] = None,
    evader_u_max: Annotated[
        float | None,
        typer.Option(help="The evader's turn bound (rad/s; default: its u_max, or gain * pi)."),
    ] = None,
    pursuer_u_max: Annotated[
        float | None,
        typer.Option(help="The pursuer's turn bound (rad/s; default: its u_max, or gain * pi)."),
    ] = None,
    max_tables: Annotated[
        int, typer.Option(min=1, help="Refuse sweeps that need more value tables.")
    ] = 8,
    evader_policy: Annotated[
        str | None,
        typer.Option(
            help="Instead of U(T), the closed-loop set of this relative-state evader against "
            "the optimal pursuer: 'hj_optimal' (the optimal evader of U(T)'s table) or "
            "'module:function' (u_e = f(x, y, psi), rad/s, traceable by JAX)."
        ),
    ] = None,
) -> None:
    """Hamilton-Jacobi ground truth: where capture within T is unavoidable, U(T).

    Computes (or loads from the cache) the air3d backward reachable tube for the
    sweep's speeds and turn bounds, reads it at every start state and writes the map
    (value, unavoidable) as netCDF. With --evader-policy, the tube of that fixed
    evader instead (where the optimal pursuer catches it within T). Needs the reach
    extra (JAX, hj-reachability).
    """
    from aacas.studies import reach as hj_reach

    cfg = _load_sweep(config, sets) if config is not None else hj_reach.position_geometry()
    if config is None and sets:
        values = _parse_sets(sets)
        cfg = cfg.with_values(values)
    if not (math.isfinite(horizon) and horizon > 0):
        raise ConfigError(f"--horizon {horizon}: must be a positive number of seconds")
    check_output_file(out)
    t0 = time.perf_counter()
    ds = hj_reach.readout(
        cfg,
        horizon=horizon,
        nodes=nodes,
        domain=_parse_domain(domain) or hj_reach.DEFAULT_DOMAIN,
        accuracy=accuracy,
        evader_u_max=evader_u_max,
        pursuer_u_max=pursuer_u_max,
        max_tables=max_tables,
    )
    label = f"U({horizon:g} s)"
    if evader_policy is not None:
        ds = _closed_loop_readout(hj_reach, cfg, ds, evader_policy, horizon, nodes)
        label = f"the closed-loop set of {evader_policy!r} ({horizon:g} s)"
    seconds = time.perf_counter() - t0
    write_file(out, lambda tmp: ds.to_netcdf(tmp, engine="h5netcdf"), "--out")
    count = int(ds["unavoidable"].sum())
    outside = int((~ds["inside"]).sum())
    tables = json.loads(ds.attrs["reach_tables"])
    console.print(
        f"{cfg.name}: {count:,} of {cfg.size:,} start states in {label}"
        + (f" ({outside:,} outside the table's domain)" if outside else "")
        + f"; {len(tables)} table(s), {nodes}^3 nodes, {seconds:.2f} s",
        highlight=False,
    )
    console.print(f"wrote {out}", highlight=False)


def _closed_loop_readout(
    hj_reach: Any, cfg: Any, ds: Any, policy: str, horizon: float, nodes: int
) -> Any:
    """The sweep's map of the closed-loop set of ``policy`` (one game for all cells)."""
    from dataclasses import replace

    tables = json.loads(ds.attrs["reach_tables"])
    if len(tables) != 1:
        raise ConfigError(
            f"--evader-policy: the sweep's cells play {len(tables)} games; a closed-loop set "
            "is one game's"
        )
    t = tables[0]
    key = hj_reach.game_key(
        t["evader_speed"],
        t["pursuer_speed"],
        t["evader_u_max"],
        t["pursuer_u_max"],
        radius=t["radius"],
        horizon=t["horizon"],
        nodes=tuple(t["nodes"]),
        domain=tuple(t["domain"]),
        accuracy=t["accuracy"],
    )
    if policy == "hj_optimal":
        fn = hj_reach.table_policy(hj_reach.unavoidable_set(key=key))
        name = "hj_optimal-evader"
    else:
        module, _, attr = policy.partition(":")
        if not module or not attr:
            raise ConfigError(f"--evader-policy {policy}: give hj_optimal or module:function")
        try:
            fn = getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as exc:
            raise ConfigError(f"--evader-policy {policy}: {first_line(exc)}") from None
        if not callable(fn):
            raise ConfigError(f"--evader-policy {policy}: not a function")
        name = None  # a user's function: computed afresh, not cached under its name
    closed = hj_reach.closed_loop_set(fn, replace(key, policy=""), name=name)
    out = hj_reach.readout(cfg, table=closed, horizon=horizon, nodes=nodes)
    out.attrs["reach_policy"] = policy
    out["unavoidable"].attrs["long_name"] = (
        f"start state where the optimal pursuer catches {policy} within T"
    )
    return out


def _animate(scenario: Any, traj: Any, path: Path, title: str) -> None:
    from aacas.outputs.replay import animate

    frames = animate(scenario, traj, path, title=title)
    console.print(f"wrote {path} ({frames} frames)", highlight=False)


study_app = typer.Typer(
    help="Studies beyond the paper: each AACAS variant against stronger adversaries.",
    no_args_is_help=True,
)
app.add_typer(study_app, name="study")


def _study_workers(workers: int | None) -> int:
    from aacas.core.processes import default_workers

    return default_workers() if workers is None else workers


@study_app.command("worst-case")
@_guarded
def study_worst_case(
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("worst-case"),
    n: Annotated[int, typer.Option(min=2, max=500, help="Grid points per axis.")] = 50,
    tests: Annotated[
        str, typer.Option(help="Comma-separated tests: position, velocity.")
    ] = "position,velocity",
    adversaries: Annotated[
        str | None,
        typer.Option(help="Comma-separated adversary names (default: all; see the docs)."),
    ] = None,
    nodes: Annotated[
        int, typer.Option(min=5, max=301, help="U(T)'s and the HJ pursuer's nodes per axis.")
    ] = 91,
    workers: WorkersOption = None,
    engine: EngineOption = "auto",
) -> None:
    """Each AACAS variant against each adversary, beside the unavoidable set U(T).

    Writes OUT/worst-case.md and .csv (success rates; cells per class against U(T)),
    OUT/worst-case-TEST.nc (per-cell failures) and a PNG per test and variant. The
    HJ-optimal pursuer and U(T) need the [reach] extra.
    """
    from aacas.studies import worst_case as studies

    _check_engine(engine)
    check_output_folder(out)
    chosen = [t.strip() for t in tests.split(",") if t.strip()]
    for t in chosen:
        if t not in studies.TESTS:
            raise ConfigError(f"--tests {t}: choose from {', '.join(studies.TESTS)}")
    if not chosen:
        raise ConfigError("--tests: name at least one test")
    by_name = {a.name: a for a in studies.ADVERSARIES}
    picked = list(studies.ADVERSARIES)
    if adversaries is not None:
        names = [a.strip() for a in adversaries.split(",") if a.strip()]
        unknown = [a for a in names if a not in by_name]
        if unknown or not names:
            raise ConfigError(
                f"--adversaries {unknown[0] if unknown else adversaries!r}: choose from "
                + ", ".join(by_name)
            )
        picked = [by_name[a] for a in names]
    study = studies.worst_case(
        out,
        n=n,
        tests=chosen,
        adversaries=picked,
        nodes=nodes,
        engine=engine,
        workers=_study_workers(workers),
        log=lambda line: console.print(line, highlight=False),
    )
    console.print(
        f"wrote {', '.join(str(p) for p in study.files[:2])} and the maps", highlight=False
    )


@study_app.command("ground-truth")
@_guarded
def study_ground_truth(
    n: Annotated[int, typer.Option(min=2, max=500, help="Grid points per axis.")] = 50,
    nodes: Annotated[int, typer.Option(min=5, max=301, help="Value tables' nodes per axis.")] = 91,
    budget: Annotated[int, typer.Option(min=1, help="Simulations per cell.")] = 1500,
    band: Annotated[
        float,
        typer.Option(min=0.0, help="Grid-error band (m): cells with |V| <= band are not judged."),
    ] = 0.25,
    workers: WorkersOption = None,
    engine: EngineOption = "auto",
) -> None:
    """Falsification held against HJ ground truth on the position grid.

    Against the HJ-optimal evader, every falsified cell should lie in the evader's
    closed-loop reachable set B (soundness), and the search should find the cells
    inside B (recall); every cell in U(T) should be caught by the HJ-optimal pursuer.
    """
    from aacas.studies import worst_case as studies

    _check_engine(engine)
    g = studies.ground_truth(
        n=n, nodes=nodes, budget=budget, band=band, engine=engine, workers=_study_workers(workers)
    )
    console.print(
        f"falsified outside B (beyond {g.band:g} m): {g.sound}; falsified inside B: "
        f"{100 * g.recall:.2f} % of {g.inside} cells; U(T) cells the HJ-optimal pursuer "
        f"catches: {100 * g.caught_in_u:.2f} %; search {g.seconds:.1f} s",
        highlight=False,
    )


def _pick(option: str, given: str | None, cases: Sequence[Any]) -> list[Any]:
    """The cases named in a comma-separated option (all of them without one)."""
    if given is None:
        return list(cases)
    by_name = {c.name: c for c in cases}
    names = [a.strip() for a in given.split(",") if a.strip()]
    unknown = [a for a in names if a not in by_name]
    if unknown or not names:
        raise ConfigError(
            f"{option} {unknown[0] if unknown else given!r}: choose from " + ", ".join(by_name)
        )
    return [by_name[a] for a in names]


@study_app.command("robustness")
@_guarded
def study_robustness(
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("robustness"),
    n: Annotated[int, typer.Option(min=2, max=500, help="Grid points per axis.")] = 50,
    controllers: Annotated[
        str | None,
        typer.Option(help="Comma-separated rows (default: all; see the docs)."),
    ] = None,
    conditions: Annotated[
        str | None,
        typer.Option(help="Comma-separated columns (default: all; see the docs)."),
    ] = None,
    repeats: Annotated[
        int | None,
        typer.Option(min=1, max=1000, help="Episodes per start of the random columns."),
    ] = None,
    workers: WorkersOption = None,
    engine: EngineOption = "auto",
) -> None:
    """AACAS and its safety filters with one assumption broken at a time (position test).

    Writes OUT/robustness.md and .csv (success rates with 95 % Wilson intervals,
    goal-reaching, time to goal, infeasible filter steps), OUT/robustness.nc (per-start
    collision shares) and OUT/robustness.png. The HJ filter and the HJ-optimal pursuer
    need the [reach] extra.
    """
    from aacas.studies import robustness

    _check_engine(engine)
    rows = _pick("--controllers", controllers, robustness.ROWS)
    cols = _pick("--conditions", conditions, robustness.COLUMNS)
    check_output_folder(out)
    table = robustness.robustness(
        out,
        n=n,
        rows=rows,
        columns=cols,
        repeats=repeats,
        engine=engine,
        workers=_study_workers(workers),
        log=lambda line: console.print(line, highlight=False),
    )
    console.print(
        f"wrote {', '.join(str(p) for p in table.files[:2])} and the maps", highlight=False
    )


def main() -> None:
    """Entry point of the ``aacas`` command.

    Ends the process without the interpreter's teardown (freeing every object of
    numpy, xarray, matplotlib and numba takes about 0.4 s): every command has closed
    its files and processes by the time it returns.
    """
    code: int | str | None = 0
    try:
        app()
    except SystemExit as e:
        code = e.code
    sys.stdout.flush()
    sys.stderr.flush()
    if isinstance(code, str):
        print(code, file=sys.stderr)
        code = 1
    os._exit(code or 0)


if __name__ == "__main__":
    main()

"""The ``aacas`` command line: reproduce the paper, simulate an episode, run a sweep."""

from __future__ import annotations

import functools
import json
import time
import tomllib
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from aacas.errors import AacasError, ConfigError

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    help="Safety analysis for the AACAS detect-and-avoid planner.",
)
console = Console()
err_console = Console(stderr=True)

F = TypeVar("F", bound=Callable[..., Any])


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
        except KeyboardInterrupt:
            err_console.print("[bold red]interrupted[/]")
            raise typer.Exit(130) from None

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
    # No refresh thread: the simulation forks worker processes, and forking a
    # threaded process is unsafe. The bar redraws when it advances.
    with Progress(*columns, console=err_console, auto_refresh=False) as bar:
        task = bar.add_task(label, total=total)

        def advance(k: int) -> None:
            bar.advance(task, k)
            bar.refresh()

        yield advance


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


WorkersOption = Annotated[
    int | None, typer.Option(min=1, help="Processes (default: one per CPU).")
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
) -> None:
    """Run the paper's 12 sweeps; write Table I, the figures and the Datasets under OUT."""
    from aacas.reproduce import episode_steps, reproduce, sweeps

    total = sum(cfg.size for cfg in sweeps())
    t0 = time.perf_counter()
    with _progress(total, "paper sweeps") as advance:
        result = reproduce(out, progress=advance, figures=figures, workers=workers)
    wall = time.perf_counter() - t0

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
    console.print(
        f"{steps:,} episode-steps in {sim:.2f} s ({steps / sim / 1e6:.1f} M/s); "
        + ", ".join(f"{k} {v:.2f} s" for k, v in result.timings.items())
        + f"; total {wall:.2f} s. Wrote {out}/table1.md, {out}/figures/, {out}/data/."
    )


@app.command()
@_guarded
def simulate(
    config: Annotated[Path | None, typer.Argument(help="Scenario TOML (optional).")] = None,
    preset_name: Annotated[str, typer.Option("--preset", help="Base preset.")] = "paper-v1",
    sets: SetOption = None,
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("episode"),
) -> None:
    """Simulate one episode; write its trajectories (CSV) and a PNG of them."""
    import numpy as np

    from aacas.game import Outcome, record
    from aacas.plots import trajectories
    from aacas.scenarios import Scenario, build_setup, preset
    from aacas.sweep import load_toml

    data = load_toml(config) if config is not None else {}
    base = preset(str(data.pop("preset", preset_name)))
    scenario = Scenario.from_dict(data, base=base).with_values(_parse_sets(sets))
    outcomes, traj = record(build_setup(scenario))
    out.mkdir(parents=True, exist_ok=True)
    n = int(outcomes.steps[0])
    cols = {
        "t": traj.t[: n + 1],
        "evader_x": traj.evader.x[: n + 1, 0],
        "evader_y": traj.evader.y[: n + 1, 0],
        "evader_heading": traj.evader.heading[: n + 1, 0],
    }
    if traj.pursuer is not None:
        cols |= {
            "pursuer_x": traj.pursuer.x[: n + 1, 0],
            "pursuer_y": traj.pursuer.y[: n + 1, 0],
            "pursuer_heading": traj.pursuer.heading[: n + 1, 0],
        }
    for k in range(traj.obstacles_x.shape[2]):
        cols |= {
            f"obstacle{k}_x": traj.obstacles_x[: n + 1, 0, k],
            f"obstacle{k}_y": traj.obstacles_y[: n + 1, 0, k],
        }
    np.savetxt(
        out / "trajectory.csv",
        np.column_stack(list(cols.values())),
        delimiter=",",
        header=",".join(cols),
        comments="",
        fmt="%.9g",
    )
    (out / "scenario.json").write_text(scenario.model_dump_json(indent=2))
    outcome = Outcome(int(outcomes.outcome[0])).name.lower()
    title = f"{outcome} after {float(outcomes.end_time[0]):.2f} s"
    fig = trajectories(
        traj,
        title=title,
        goal=(scenario.evader.goal_x, scenario.evader.goal_y),
        collision_radius=scenario.collision_radius,
    )
    fig.savefig(out / "trajectory.png", dpi=110)
    console.print(
        f"{outcome}: {n} steps, t = {float(outcomes.end_time[0]):.2f} s, "
        f"min separation {float(outcomes.min_separation[0]):.3f} m. "
        f"Wrote {out}/trajectory.csv, {out}/trajectory.png, {out}/scenario.json."
    )


@app.command()
@_guarded
def sweep(
    config: Annotated[Path, typer.Argument(help="Sweep TOML: preset, [scenario], [[axes]].")],
    out: Annotated[Path, typer.Option(help="NetCDF file to write.")] = Path("sweep.nc"),
    sets: SetOption = None,
    figure: Annotated[Path | None, typer.Option(help="Also draw a failure map PNG.")] = None,
    workers: WorkersOption = None,
) -> None:
    """Run a grid over any scenario fields; write an xarray Dataset (NetCDF)."""
    from aacas.game import default_workers
    from aacas.plots import failure_map
    from aacas.sweep import SweepConfig, load_toml, run_sweep

    data = load_toml(config)
    overrides = _parse_sets(sets)
    if overrides:
        scenario = dict(data.get("scenario", {}))
        for path, value in overrides.items():
            node = scenario
            *parents, leaf = path.split(".")
            for p in parents:
                node = node.setdefault(p, {})
            node[leaf] = value
        data["scenario"] = scenario
    cfg = SweepConfig.from_dict(data)
    with _progress(cfg.size, cfg.name) as advance:
        ds = run_sweep(cfg, progress=advance, workers=workers or default_workers())
    out.parent.mkdir(parents=True, exist_ok=True)
    ds.to_netcdf(out, engine="h5netcdf")
    first = cfg.axes[0].dim
    rates = ds.aacas.success_rate(first)
    table = Table(title=f"{cfg.name}: success rate by {first}")
    table.add_column(first)
    table.add_column("success %", justify="right")
    for value in rates[first].values:
        label = f"{value:g}" if isinstance(value, float) else str(value)
        table.add_row(label, f"{float(rates.sel({first: value})) * 100:.2f}")
    console.print(table)
    lo, hi = ds.aacas.wilson()
    console.print(
        f"overall {float(ds.aacas.success_rate()) * 100:.2f} % "
        f"(95 % Wilson {lo * 100:.2f}-{hi * 100:.2f}) over {cfg.size:,} episodes; "
        f"wrote {out}"
    )
    if figure is not None:
        dims = [a.dim for a in cfg.axes][-2:]
        fig = failure_map(ds, dims[0], dims[1], title=cfg.name)
        fig.savefig(figure, dpi=110)
        console.print(f"wrote {figure}")


@app.command()
@_guarded
def fields() -> None:
    """List the scenario fields a config or an axis can set, with units and defaults."""
    from aacas.scenarios import PER_EPISODE_FIELDS, SWEEPABLE_FIELDS, preset
    from aacas.sweep import field_units

    base = preset("paper-v1")
    table = Table(title="scenario fields (defaults: paper-v1)")
    for col in ("field", "units", "default", "per episode"):
        table.add_column(col)
    for path in SWEEPABLE_FIELDS:
        table.add_row(
            path,
            field_units(path),
            json.dumps(base.get(path)),
            "yes" if path in PER_EPISODE_FIELDS else "no (one batch per value)",
        )
    console.print(table)


def main() -> None:
    """Entry point of the ``aacas`` command."""
    app()


if __name__ == "__main__":
    main()

"""``aacas reproduce`` and ``aacas simulate``: the paper's sweeps; one episode."""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import Annotated, Any

import typer
from rich import box
from rich.table import Table

from aacas.cli.common import (
    EngineOption,
    SetOption,
    WorkersOption,
    _animate,
    _check_engine,
    _guarded,
    _load_scenario,
    _print_fitting,
    _process_age,
    _progress,
    console,
    err_console,
)


@_guarded
def reproduce(
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("results"),
    figures: Annotated[bool, typer.Option(help="Draw the figures.")] = True,
    workers: WorkersOption = None,
    engine: EngineOption = "auto",
    y_down: Annotated[
        bool, typer.Option("--y-down", help="The paper's orientation: y grows downward.")
    ] = False,
) -> None:
    """Run the paper's 12 sweeps; write Table I, the figures and the Datasets under OUT."""
    from aacas.core.atomic import check_output_folder
    from aacas.outputs.reproduce import episode_steps, output_process, reproduce, sweeps

    check_output_folder(out)
    # The output process first: its imports (xarray, matplotlib) overlap the engine's.
    with output_process(workers, figures=figures) as outputs:
        _check_engine(engine)
        total = sum(cfg.size for cfg in sweeps())
        t0 = time.perf_counter()
        startup = _process_age()
        with _progress(total, "paper sweeps") as advance:
            result = reproduce(
                out,
                progress=advance,
                figures=figures,
                workers=workers,
                engine=engine,
                outputs=outputs,
                y_down=y_down,
            )
    wall = time.perf_counter() - t0 + startup

    _print_table_one(result.rows)
    steps = episode_steps(result.datasets)
    sim = result.timings["simulation"]
    parts = {"imports and start-up": startup, **result.timings}
    console.print(
        f"{steps:,} episode-steps in {sim:.2f} s ({steps / sim / 1e6:.1f} M/s); "
        + ", ".join(f"{k} {v:.2f} s" for k, v in parts.items())
        + f"; total {wall:.2f} s since the process started. "
        + f"Wrote {out}/table1.md, {out}/figures/, {out}/data/, {out}/report.html."
    )


#: Table I's headers, the longer ones on two lines (each word whole: cells never wrap).
_TABLE_ONE = ("test", "case", "ours", "paper", "diff\n(pp)", "time-outs", "cells ≠\nfigure")


def _print_table_one(rows: Sequence[Any]) -> None:
    """Table I, ours beside the paper's: a compact table, or a line a row where it is narrow."""
    title = "Table I: success rate (%), ours vs the paper"
    cells = [
        [
            r.test,
            r.case,
            f"{r.ours:.2f}",
            f"{r.paper:.2f}",
            f"{r.difference:+.2f}",
            str(r.timeouts),
            "n/a" if r.differing_cells is None else str(r.differing_cells),
        ]
        for r in rows
    ]
    table = Table(title=title, box=box.SIMPLE_HEAD, pad_edge=False)
    for col in _TABLE_ONE:
        table.add_column(col, justify="left" if col in ("test", "case") else "right", no_wrap=True)
    for row in cells:
        table.add_row(*row)

    def lines() -> None:
        console.print(title, highlight=False, soft_wrap=True)
        for test, case, ours, paper, diff, timeouts, differing in cells:
            console.print(
                f"  {test} {case}: ours {ours}, paper {paper} ({diff} pp); "
                f"{timeouts} time-outs; cells ≠ figure: {differing}",
                highlight=False,
                soft_wrap=True,
            )

    _print_fitting(table, lines)


@_guarded
def simulate(
    config: Annotated[
        Path | None,
        typer.Argument(
            help="Scenario file (optional): TOML, or a scenario.json that simulate or replay wrote."
        ),
    ] = None,
    preset_name: Annotated[str, typer.Option("--preset", help="Base preset.")] = "paper-v1",
    sets: SetOption = None,
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("episode"),
    gif: Annotated[Path | None, typer.Option(help="Also write an animation (GIF).")] = None,
    mp4: Annotated[
        Path | None, typer.Option(help="Also write an animation (MP4; needs ffmpeg).")
    ] = None,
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
    from aacas.core.atomic import check_output_folder
    from aacas.outputs.episode import run_episode

    check_output_folder(out)
    animations = [(o, p) for o, p in (("--gif", gif), ("--mp4", mp4)) if p is not None]
    for option, path in animations:
        from aacas.outputs.replay import check_animation_path

        check_animation_path(path, option)
    scenario = _load_scenario(config, preset_name, sets)
    episode = run_episode(scenario, stride=stride)
    written = episode.write(out)
    console.print(f"{episode.summary()}. Wrote " + ", ".join(str(p) for p in written) + ".")
    err_console.print(
        f"engine: {episode.outcomes.engine} (an episode is recorded state by state on the "
        "numpy engine)",
        highlight=False,
        soft_wrap=True,
    )
    title = f"{episode.outcome} after {float(episode.outcomes.end_time[0]):.2f} s"
    for option, path in animations:
        _animate(scenario, episode.trajectories, path, title, option)

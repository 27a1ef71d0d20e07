"""``aacas reproduce`` and ``aacas simulate``: the paper's sweeps; one episode."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from aacas.cli.common import (
    EngineOption,
    SetOption,
    WorkersOption,
    _animate,
    _check_engine,
    _guarded,
    _parse_sets,
    _process_age,
    _progress,
    console,
)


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

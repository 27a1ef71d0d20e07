"""``aacas report`` and ``aacas replay``: a result's HTML report; one cell re-simulated."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from aacas.cli.common import _animate, _guarded, _save_figure, console, err_console
from aacas.core.atomic import atomic_folder, check_output_file, check_output_folder, write_text
from aacas.core.errors import ConfigError


@_guarded
def report(
    results: Annotated[
        Path,
        typer.Argument(
            help="An 'aacas reproduce' or 'aacas estimate' folder, a sweep store (.zarr) "
            "or a .nc file."
        ),
    ],
    out: Annotated[Path, typer.Option(help="HTML file to write.")] = Path("report.html"),
) -> None:
    """Write one self-contained HTML report (tables, maps, config) of a result."""
    from aacas.outputs.report import write

    check_output_file(out, parents=True)
    path = write(results, out, display=str(results))
    size = path.stat().st_size / 1e6
    console.print(f"wrote {path} ({size:.1f} MB)", highlight=False)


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
    """Re-simulate one cell of a sweep; check its outcome; draw (and animate) it.

    Writes OUT/trajectory.csv (one row per time: t, then x, y and heading of each
    agent, as 'aacas simulate --out' writes it), OUT/trajectory.png and
    OUT/scenario.json.
    """
    from aacas.outputs.episode import Episode
    from aacas.outputs.replay import (
        check_animation_path,
        draw,
        episode_title,
        outcome_name,
        parse_cell,
    )
    from aacas.outputs.replay import replay as run_replay
    from aacas.sweeps.results import FALSIFY_GRID, open_result

    check_output_folder(out)
    for option, path in (("--gif", gif), ("--mp4", mp4)):
        if path is not None:
            check_animation_path(path, option)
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
    name = f"{config.name}: {result.cell.coordinates()}"
    fig = draw(result.scenario, result.outcomes, result.trajectories, f"{name}\n{title}")
    episode = Episode(result.scenario, result.outcomes, result.trajectories)
    with atomic_folder(out, "--out") as stage:
        episode.write_csv(stage / "trajectory.csv", "--out")
        write_text(stage / "scenario.json", result.scenario.model_dump_json(indent=2), "--out")
        _save_figure(fig, stage / "trajectory.png")
    wrote = [out / "trajectory.csv", out / "trajectory.png", out / "scenario.json"]
    for option, path in (("--gif", gif), ("--mp4", mp4)):
        if path is not None:
            _animate(result.scenario, result.trajectories, path, title, option, name)
    console.print("wrote " + ", ".join(map(str, wrote)), highlight=False)

"""``aacas study robustness``: the planner and its safety filters under broken assumptions.

The paper's analysis assumes one obstacle no faster than expected, perfect sensing,
no disturbances and its own lead-point pursuer. This study reruns the position test
(evader at the origin heading for (20, 0) at 4 m/s, the pursuer's start on a grid of
the 20 x 20 m square beside it) with one assumption broken at a time, for each
controller: the four AACAS variants and AACAS ``both`` behind each safety filter.

- rows (:data:`ROWS`): ``original``, ``convergence``, ``radius``, ``both``, and
  ``both`` with the ``hocbf_distance``, ``collision_cone`` and ``hj`` filters;
- columns (:data:`COLUMNS`): the paper's lead-point pursuer, proportional navigation
  (N = 4), the HJ-optimal pursuer, a 2 m/s crosswind, Dryden turbulence, the AACAS
  flight sensor, a pursuer 1.5 times faster, and a second pursuer.

Each cell of the table is a success rate with its 95 % Wilson interval, over the
grid's starts times the column's repeats (random columns run several episodes per
start, each with its own random streams), beside the share of episodes that reach
the goal, their mean time to it and, for a filter, its infeasible steps.
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from aacas.core.atomic import (
    atomic_folder,
    atomic_open,
    check_output_folder,
    placed,
    write_file,
    write_netcdf,
    write_text,
)
from aacas.core.errors import ConfigError
from aacas.scenario.presets import preset
from aacas.sweeps.analysis import wilson_interval
from aacas.sweeps.sweep import Axis, SweepConfig, run_sweeps

#: The paper's pursuer and evader turn at most 2 pi rad/s (gain 2 on a wrapped error).
TURN_BOUND = 2.0 * math.pi
#: The horizon of the HJ tables (s): the earliest an evader at 4 m/s reaches its goal.
HORIZON = 4.75


@dataclass(frozen=True)
class Case:
    """A row (a controller) or a column (a broken assumption) of the table.

    Attributes:
        name: the key (CSV, file names).
        label: the title in the table.
        values: scenario field values (paths as in configs and ``--set``) it sets.
        repeats: episodes per start (> 1 where the case makes episodes random).
        reach: needs value tables (the ``[reach]`` extra).
    """

    name: str
    label: str
    values: Mapping[str, Any] = field(default_factory=dict)
    repeats: int = 1
    reach: bool = False


def _filter(kind: str) -> dict[str, Any]:
    return {"evader.variant": "both", "evader.filter": {"kind": kind}}


ROWS: tuple[Case, ...] = (
    Case("original", "original", {"evader.variant": "original"}),
    Case("convergence", "convergence", {"evader.variant": "convergence"}),
    Case("radius", "radius", {"evader.variant": "radius"}),
    Case("both", "both", {"evader.variant": "both"}),
    Case("hocbf_distance", "both + HOCBF (distance)", _filter("hocbf_distance")),
    Case("collision_cone", "both + collision cone", _filter("collision_cone")),
    Case(
        "hj",
        "both + HJ filter",
        {
            "evader.variant": "both",
            "evader.filter": {"kind": "hj", "nodes": 91, "horizon": HORIZON},
        },
        reach=True,
    ),
)
COLUMNS: tuple[Case, ...] = (
    Case("lead_point", "lead point (paper)"),
    Case("pn4", "PN, N = 4", {"pursuer.kind": "pn", "pursuer.N": 4.0}),
    Case(
        "hj_optimal",
        "HJ-optimal pursuer",
        {"pursuer.kind": "hj_optimal", "pursuer.nodes": 91, "pursuer.horizon": HORIZON},
        reach=True,
    ),
    Case("wind", "crosswind 2 m/s", {"wind_y": 2.0}),
    Case("dryden", "Dryden turbulence", {"turbulence": {"kind": "dryden"}}, repeats=10),
    Case("sensing", "flight sensor", {"evader.sensor": {"preset": "flight"}}, repeats=10),
    Case("fast", "pursuer 1.5x faster", {"pursuer.speed": 6.0}),
    Case(
        "two",
        "two pursuers",
        {"pursuers[1]": {"kind": "lead_point", "x": 10.0, "y": 10.0}},
    ),
)


def case_scenario(row: Case, column: Case) -> Any:
    """The position test's scenario with ``row``'s controller under ``column``'s condition.

    A pursuer of another kind keeps the paper's start heading (``aim_lead`` = the
    lead point's lead, 0.5), so that every column starts from the same states; a
    ``pursuers[1]`` value adds a second pursuer.
    """
    from aacas.scenario.models import Scenario

    scenario = preset("paper-v1")
    lead = float(getattr(scenario.pursuer, "lead", 0.5))
    kind = row.values.get("evader.kind")
    if kind is not None and kind != scenario.evader.kind:  # a planner row: its kind first
        scenario = scenario.with_values({"evader.kind": kind})
    values = {**{k: v for k, v in row.values.items() if k != "evader.kind"}, **column.values}
    added = values.pop("pursuers[1]", None)
    if added is not None:
        data = scenario.model_dump()
        data["pursuers"].append(dict(added))
        scenario = Scenario.from_dict(data)
    kind = values.get("pursuer.kind")
    if kind is not None and kind != scenario.pursuer.kind:
        scenario = scenario.with_values({"pursuer.kind": kind, "pursuer.aim_lead": lead})
        values.pop("pursuer.kind")
    return scenario.with_values(values) if values else scenario


def case_sweep(row: Case, column: Case, n: int = 50, repeats: int | None = None) -> SweepConfig:
    """The position test on an ``n x n`` grid for one controller under one condition."""
    reps = column.repeats if repeats is None else repeats
    extra: dict[str, Any] = {"repeats": reps} if reps > 1 else {}
    return SweepConfig(
        name=f"robustness, {row.name}, {column.name}",
        scenario=case_scenario(row, column),
        axes=[
            Axis(field="pursuer.x", linspace=(0.0, 20.0, n)),
            Axis(field="pursuer.y", linspace=(-10.0, 10.0, n)),
        ],
        **extra,
    )


@dataclass
class Cell:
    """One controller under one condition: its episodes' outcomes and costs.

    Attributes:
        row: the controller.
        column: the condition.
        episodes: episodes run (starts x repeats).
        collisions: episodes that ended in a collision.
        goals: episodes that reached the goal.
        goal_time: mean time to the goal of those that reached it (s; NaN if none).
        infeasible: mean infeasible filter steps per episode (NaN without a filter).
        collided: per start, the share of its repeats that collided.
        seconds: wall time (s).
    """

    row: Case
    column: Case
    episodes: int
    collisions: int
    goals: int
    goal_time: float
    infeasible: float
    collided: xr.DataArray
    seconds: float

    @property
    def success(self) -> float:
        """Success rate (%): episodes without a collision."""
        return 100.0 * (1.0 - self.collisions / self.episodes)

    @property
    def interval(self) -> tuple[float, float]:
        """95 % Wilson interval of the success rate (%)."""
        lo, hi = wilson_interval(self.episodes - self.collisions, self.episodes)
        return 100.0 * lo, 100.0 * hi


def _cell(row: Case, column: Case, ds: xr.Dataset, seconds: float) -> Cell:
    outcome = ds["outcome"]
    done = outcome >= 0
    collided = (outcome == 0).where(done)
    goal = outcome == 1
    steps_time = ds["end_time"] if "end_time" in ds else None
    goal_time = (
        float(steps_time.where(goal).mean())
        if steps_time is not None and bool(goal.any())
        else math.nan
    )
    infeasible = (
        float(ds["filter_infeasible_steps"].mean())
        if "filter_infeasible_steps" in ds and "evader.filter" in row.values
        else math.nan
    )
    per_start = collided.mean("repeat") if "repeat" in collided.dims else collided
    return Cell(
        row,
        column,
        int(done.sum()),
        int((outcome == 0).sum()),
        int(goal.sum()),
        goal_time,
        infeasible,
        per_start,
        seconds,
    )


@dataclass
class Table:
    """The study's cells, by row and column name, and the files written."""

    rows: tuple[Case, ...]
    columns: tuple[Case, ...]
    cells: dict[tuple[str, str], Cell] = field(default_factory=dict)
    files: list[Path] = field(default_factory=list)


def robustness(
    out: Path | None = None,
    *,
    n: int = 50,
    rows: Sequence[Case] = ROWS,
    columns: Sequence[Case] = COLUMNS,
    repeats: int | None = None,
    engine: str = "auto",
    workers: int = 1,
    log: Callable[[str], None] = lambda line: None,
) -> Table:
    """Run the study; with ``out``, write ``robustness.md``, ``.csv``, ``.nc`` and figures.

    Args:
        out: folder for the outputs.
        n: grid points per position axis.
        rows: the controllers (:data:`ROWS`).
        columns: the conditions (:data:`COLUMNS`).
        repeats: episodes per start of the random columns (default: each column's).
        engine: the simulation engine.
        workers: CPUs.
        log: called with a line per finished column.

    Raises:
        ConfigError: a bad argument, or ``out`` cannot be written (checked before any
            work; its files are written all or none).
    """
    if out is not None:
        check_output_folder(Path(out), None)
    if n < 2:
        raise ConfigError(f"n = {n}: the grid needs at least 2 points per axis")
    if repeats is not None and repeats < 1:
        raise ConfigError(f"repeats = {repeats}: must be at least 1")
    table = Table(tuple(rows), tuple(columns))
    for column in columns:
        reps = column.repeats if repeats is None else repeats
        configs = [case_sweep(r, column, n, reps) for r in rows]
        start = time.perf_counter()
        results = run_sweeps(configs, engine=engine, workers=workers)
        seconds = time.perf_counter() - start
        for r, ds in zip(rows, results, strict=True):
            table.cells[r.name, column.name] = _cell(r, column, ds, seconds / len(rows))
        rates = ", ".join(f"{r.name} {table.cells[r.name, column.name].success:.2f}" for r in rows)
        log(f"{column.label}: {rates} ({seconds:.1f} s)")
    if out is not None:
        with atomic_folder(out) as stage:
            files = write_tables(table, stage) + write_data(table, stage)
            files += write_figure(table, stage)
        table.files += placed(files, stage, Path(out))
    return table


def write_tables(table: Table, out: Path) -> list[Path]:
    """``robustness.csv`` (a row per controller and condition) and ``robustness.md``."""
    csv_path = out / "robustness.csv"
    with atomic_open(csv_path, newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            [
                "controller",
                "condition",
                "success_%",
                "ci_low_%",
                "ci_high_%",
                "episodes",
                "collisions",
                "goal_%",
                "goal_time_s",
                "infeasible_steps",
                "seconds",
            ]
        )
        for (row_name, col_name), cell in table.cells.items():
            lo, hi = cell.interval
            w.writerow(
                [
                    row_name,
                    col_name,
                    f"{cell.success:.2f}",
                    f"{lo:.2f}",
                    f"{hi:.2f}",
                    cell.episodes,
                    cell.collisions,
                    f"{100.0 * cell.goals / cell.episodes:.2f}",
                    f"{cell.goal_time:.3f}",
                    f"{cell.infeasible:.3f}",
                    f"{cell.seconds:.1f}",
                ]
            )
    cols = table.columns
    md = [
        "# AACAS and its safety filters under broken assumptions",
        "",
        "Position test; success rate (%) = episodes without a collision / episodes, with "
        "its 95 % Wilson interval.",
        "",
        "| controller | " + " | ".join(c.label for c in cols) + " |",
        "|---|" + "---|" * len(cols),
    ]
    for r in table.rows:
        parts = []
        for c in cols:
            cell = table.cells[r.name, c.name]
            lo, hi = cell.interval
            parts.append(f"{cell.success:.2f} ({lo:.1f}-{hi:.1f})")
        md.append(f"| {r.label} | " + " | ".join(parts) + " |")
    md += [
        "",
        "Goal reached (%) and mean time to the goal of those that reach it (s; a time-out "
        "counts as a success above):",
        "",
        "| controller | " + " | ".join(c.label for c in cols) + " |",
        "|---|" + "---|" * len(cols),
    ]
    for r in table.rows:
        parts = []
        for c in cols:
            cell = table.cells[r.name, c.name]
            when = "-" if math.isnan(cell.goal_time) else f"{cell.goal_time:.2f} s"
            parts.append(f"{100.0 * cell.goals / cell.episodes:.1f}, {when}")
        md.append(f"| {r.label} | " + " | ".join(parts) + " |")
    filtered = [r for r in table.rows if "evader.filter" in r.values]
    if filtered:
        md += [
            "",
            "Infeasible filter steps per episode (mean):",
            "",
            "| controller | " + " | ".join(c.label for c in cols) + " |",
            "|---|" + "---|" * len(cols),
        ]
        for r in filtered:
            cells = [f"{table.cells[r.name, c.name].infeasible:.2f}" for c in cols]
            md.append(f"| {r.label} | " + " | ".join(cells) + " |")
    reps = ", ".join(f"{c.label} {c.repeats}" for c in cols if c.repeats > 1)
    if reps:
        md += ["", f"Episodes per start: {reps}; one elsewhere."]
    md_path = out / "robustness.md"
    write_text(md_path, "\n".join(md) + "\n")
    return [csv_path, md_path]


def write_data(table: Table, out: Path) -> list[Path]:
    """``robustness.nc``: per controller, condition and start, the share that collided."""
    rows = [r.name for r in table.rows]
    cols = [c.name for c in table.columns]
    first = next(iter(table.cells.values())).collided
    data = np.stack([np.stack([table.cells[r, c].collided.values for c in cols]) for r in rows])
    da = xr.DataArray(
        data,
        dims=("controller", "condition", *first.dims),
        coords={"controller": rows, "condition": cols, **{d: first[d] for d in first.dims}},
        name="collision_fraction",
        attrs={"long_name": "share of the start's episodes that collided", "units": "1"},
    )
    path = out / "robustness.nc"
    write_netcdf(path, da.to_dataset())
    return [path]


def write_figure(table: Table, out: Path) -> list[Path]:
    """``robustness.png``: the collision map of every controller under every condition."""
    import matplotlib.pyplot as plt

    from aacas.plots import failure_map

    nr, nc = len(table.rows), len(table.columns)
    fig, axes = plt.subplots(nr, nc, figsize=(2.3 * nc, 2.4 * nr + 0.6), squeeze=False)
    for i, r in enumerate(table.rows):
        for j, c in enumerate(table.columns):
            cell = table.cells[r.name, c.name]
            ax = axes[i, j]
            ds = xr.Dataset({"collided": cell.collided})
            failure_map(ds, "pursuer_x", "pursuer_y", ax=ax, var="collided", legend=False)
            ax.set_title(f"{cell.success:.1f} %", fontsize="small")
            ax.set_xlabel("")
            ax.set_ylabel(r.label if j == 0 else "", fontsize="small")
            ax.tick_params(labelsize="x-small")
            if i == 0:
                ax.annotate(
                    c.label,
                    (0.5, 1.22),
                    xycoords="axes fraction",
                    ha="center",
                    fontsize="small",
                )
    fig.suptitle("Position test: collision share per start (black = always)", y=0.995)
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 0.975))
    path = out / "robustness.png"
    write_file(path, lambda tmp: fig.savefig(tmp, dpi=80))
    plt.close(fig)
    return [path]


__all__ = ["COLUMNS", "ROWS", "Case", "Cell", "Table", "case_scenario", "case_sweep", "robustness"]

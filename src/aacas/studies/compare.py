"""``aacas study compare``: every planner against every adversary and broken assumption.

The benchmark a detect-and-avoid engineer asks for after "where does AACAS fail?":
the same starts, adversaries and broken assumptions for every avoidance method, in
one table. Rows are planners (:data:`PLANNERS`: AACAS ``both`` and the comparison
planners; any evader kind or ``module:Class`` by name); columns are conditions
(:data:`CONDITIONS`): the paper's lead-point pursuer, proportional navigation, the
HJ-optimal pursuer, a cross-entropy falsification search per start, a crosswind,
Dryden turbulence, the flight sensor, a faster pursuer and a second pursuer.

Each test is one of the paper's grids (:data:`TESTS`): the position test (the
pursuer's start on a 20 x 20 m grid beside an evader flying from the origin to
(20, 0)) and the velocity test (head-on from 20 m, both speeds 1-11 m/s). Every
scenario has a ``[well_clear]`` table (the defaults: DTHR 5 m, TTHR 2 s), so each
cell reports the success rate with its 95 % Wilson interval, goal-reaching, the mean
time to the goal, the mean minimum separation and the share of episodes that lose
well clear. For the position test, each planner's collisions are also held against
the unavoidable set ``U(4.75 s)`` of the capture-time solver (no JAX): a collision
outside ``U`` is one an evader could have avoided.
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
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
from aacas.scenario.models import Scenario
from aacas.scenario.presets import preset
from aacas.studies.robustness import Case
from aacas.sweeps.analysis import wilson_interval
from aacas.sweeps.sweep import Axis, SweepConfig, run_sweeps

#: The paper's pursuer turns at most 2 pi rad/s (gain 2 on a wrapped error).
TURN_BOUND = 2.0 * math.pi
#: The horizon of ``U(T)`` and of the HJ-optimal pursuer's table (s).
HORIZON = 4.75
TESTS = ("position", "velocity")

PLANNERS: tuple[Case, ...] = (
    Case("aacas", "AACAS (both)", {"evader.kind": "aacas", "evader.variant": "both"}),
    Case("mvp", "MVP", {"evader.kind": "mvp"}),
    Case("velocity_obstacle", "velocity obstacle", {"evader.kind": "velocity_obstacle"}),
    Case("daidalus_bands", "DAIDALUS-style bands", {"evader.kind": "daidalus_bands"}),
    Case("potential_field", "potential field", {"evader.kind": "potential_field"}),
    Case("mppi", "MPPI", {"evader.kind": "mppi"}),
)


@dataclass(frozen=True)
class Condition(Case):
    """A column: scenario values (as :class:`Case`), or a falsification search per start.

    Attributes:
        search: the ``[falsify]`` table of a per-start search (the pursuer's turn rates).
        tests: the tests it applies to (the velocity test sweeps both speeds, so a
            faster pursuer means nothing there; the HJ-optimal pursuer there would need
            one table per speed pair).
    """

    search: Mapping[str, Any] | None = None
    tests: tuple[str, ...] = TESTS


#: The searched turn rates: 20 constant rates over the first 5 s, within the paper's bound.
TURNS: dict[str, Any] = {"segments": 20, "u_max": TURN_BOUND, "duration": 5.0}
CONDITIONS: tuple[Condition, ...] = (
    Condition("lead_point", "lead point (paper)"),
    Condition("pn4", "PN, N = 4", {"pursuer.kind": "pn", "pursuer.N": 4.0}),
    Condition(
        "hj_optimal",
        "HJ-optimal pursuer",
        {
            "pursuer.kind": "hj_optimal",
            "pursuer.nodes": 91,
            "pursuer.horizon": HORIZON,
            "pursuer.solver": "capture",
        },
        tests=("position",),
    ),
    Condition(
        "ce1500",
        "falsification, CE, 1,500",
        search={"method": "ce", "budget": 1500, "turns": TURNS},
    ),
    Condition("wind", "crosswind 2 m/s", {"wind_y": 2.0}),
    Condition("dryden", "Dryden turbulence", {"turbulence": {"kind": "dryden"}}, repeats=10),
    Condition("sensing", "flight sensor", {"evader.sensor": {"preset": "flight"}}, repeats=10),
    Condition("fast", "pursuer 1.5x faster", {"pursuer.speed": 6.0}, tests=("position",)),
    Condition("two", "two pursuers", {"pursuers[1]": {"kind": "lead_point", "x": 10.0, "y": 10.0}}),
)


def planner(spec: str) -> Case:
    """The row a name stands for.

    ``spec``: a name of :data:`PLANNERS`, ``aacas:VARIANT`` (an AACAS variant), or any
    evader kind (registered, or ``module:Class``) with its default parameters.

    Raises:
        ConfigError: none of those (listing the names).
    """
    from aacas.components.base import component
    from aacas.scenario.models import VARIANTS

    by_name = {c.name: c for c in PLANNERS}
    if spec in by_name:
        return by_name[spec]
    kind, _, variant = spec.partition(":")
    if kind == "aacas" and variant:
        if variant not in VARIANTS:
            raise ConfigError(f"planner {spec!r}: AACAS variants are {', '.join(VARIANTS)}")
        return Case(spec, f"AACAS ({variant})", {"evader.kind": "aacas", "evader.variant": variant})
    try:
        component("evader", spec)
    except ConfigError as exc:
        raise ConfigError(
            f"planner {spec!r}: not a planner of this study ({', '.join(by_name)}, "
            f"aacas:VARIANT) nor an evader kind ({exc})"
        ) from None
    return Case(spec, spec, {"evader.kind": spec})


def _base(test: str) -> Scenario:
    """The test's scenario (before its grid), with the DAA metrics on."""
    if test == "position":
        sc = preset("paper-v1")
    elif test == "velocity":
        sc = preset("paper-v1", evader__goal_x=100.0, pursuer__x=20.0, pursuer__heading=math.pi)
    else:
        raise ConfigError(f"test {test!r}: choose from {', '.join(TESTS)}")
    return sc.with_values({"well_clear.distance": 5.0})


def with_planner(sc: Scenario, row: Case) -> Scenario:
    """``sc`` flown by ``row``'s planner: its kind, then its other values.

    The kind comes with its own defaults; the start, speed, goal and heading
    controller of ``sc`` are kept.
    """
    values = {**row.values}
    kind = values.pop("evader.kind", None)
    if kind is not None and kind != sc.evader.kind:
        sc = sc.with_values({"evader.kind": kind})
    return sc.with_values(values) if values else sc


def scenario(test: str, row: Case, column: Condition) -> Scenario:
    """``test``'s scenario flown by ``row``'s planner under ``column``'s condition.

    The planner's kind is set first (its own defaults, the test's start, speed and
    goal kept); a pursuer of another kind keeps the paper's start heading
    (``aim_lead`` = the lead point's lead); ``pursuers[1]`` adds a second pursuer.
    """
    sc = with_planner(_base(test), row)
    values = dict(column.values)
    added = values.pop("pursuers[1]", None)
    if added is not None:
        data = sc.model_dump()
        data["pursuers"].append(dict(added))
        sc = Scenario.from_dict(data)
    kind = values.pop("pursuer.kind", None)
    if kind is not None and kind != sc.pursuer.kind:
        lead = float(getattr(sc.pursuer, "lead", 0.5))
        sc = sc.with_values({"pursuer.kind": kind, "pursuer.aim_lead": lead})
    return sc.with_values(values) if values else sc


def sweep(
    test: str, row: Case, column: Condition, n: int = 50, repeats: int | None = None
) -> SweepConfig:
    """The test's ``n x n`` grid for one planner under one condition."""
    reps = column.repeats if repeats is None else repeats
    extra: dict[str, Any] = {"repeats": reps} if reps > 1 and column.search is None else {}
    if test == "position":
        axes = [
            Axis(field="pursuer.x", linspace=(0.0, 20.0, n)),
            Axis(field="pursuer.y", linspace=(-10.0, 10.0, n)),
        ]
    else:
        axes = [
            Axis(field="evader.speed", linspace=(1.0, 11.0, n)),
            Axis(field="pursuer.speed", linspace=(1.0, 11.0, n)),
        ]
    return SweepConfig(
        name=f"compare, {test}, {row.name}, {column.name}",
        scenario=scenario(test, row, column),
        axes=axes,
        **extra,
    )


@dataclass
class Result:
    """One planner under one condition on one test.

    Attributes:
        episodes: episodes run (starts x repeats; for a search, starts).
        collisions: episodes that collided (for a search, starts it falsified).
        goals: episodes that reached the goal (NaN-free count; 0 for a search).
        goal_time: mean time to the goal of those that reached it (s; NaN if none).
        separation: mean over episodes of the minimum separation (m); for a search,
            of the smallest the search found.
        lowc: share of episodes that lost well clear (NaN for a search).
        collided: per start, the share of its episodes that collided.
        seconds: wall time (s).
    """

    episodes: int
    collisions: int
    goals: int
    goal_time: float
    separation: float
    lowc: float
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


def _from_sweep(ds: xr.Dataset, seconds: float) -> Result:
    outcome = ds["outcome"]
    done = outcome >= 0
    goal = outcome == 1
    collided = (outcome == 0).where(done)
    goal_time = float(ds["end_time"].where(goal).mean()) if bool(goal.any()) else math.nan
    per_start = collided.mean("repeat") if "repeat" in collided.dims else collided
    return Result(
        int(done.sum()),
        int((outcome == 0).sum()),
        int(goal.sum()),
        goal_time,
        float(ds["min_separation"].mean()),
        float(np.isfinite(ds["lowc_time"]).mean()),
        per_start,
        seconds,
    )


def _from_search(ds: xr.Dataset, radius: float, seconds: float) -> Result:
    falsified = ds["falsified"].astype(bool)
    return Result(
        int(falsified.size),
        int(falsified.sum()),
        0,
        math.nan,
        float((ds["best_rho"] + radius).mean()),
        math.nan,
        falsified.astype(float),
        seconds,
    )


@dataclass
class Table:
    """The study's results by (test, planner, condition), ``U(T)`` per test, its files."""

    rows: tuple[Case, ...]
    columns: tuple[Condition, ...]
    tests: tuple[str, ...]
    results: dict[tuple[str, str, str], Result] = field(default_factory=dict)
    unavoidable: dict[str, xr.DataArray] = field(default_factory=dict)
    files: list[Path] = field(default_factory=list)
    seconds: float = 0.0

    def columns_of(self, test: str) -> list[Condition]:
        """The conditions run on ``test``."""
        return [c for c in self.columns if test in c.tests]

    def classes(self, test: str, row: str, column: str) -> dict[str, int] | None:
        """Starts by class against ``U(T)``: caught/escaped x in U/outside U (None: no U)."""
        u = self.unavoidable.get(test)
        if u is None:
            return None
        caught = self.results[test, row, column].collided.values > 0
        uu = u.values.astype(bool)
        counts = (caught & uu, caught & ~uu, ~caught & uu, ~caught & ~uu)
        return {k: int(c.sum()) for k, c in zip(CLASS_COLUMNS, counts, strict=True)}


CLASS_COLUMNS = ("caught_in_U", "caught_outside_U", "escaped_in_U", "escaped_outside_U")


def compare(
    out: Path | None = None,
    *,
    n: int = 50,
    tests: Sequence[str] = TESTS,
    rows: Sequence[Case] = PLANNERS,
    columns: Sequence[Condition] = CONDITIONS,
    repeats: int | None = None,
    budget: int | None = None,
    nodes: int = 91,
    engine: str = "auto",
    workers: int = 1,
    log: Callable[[str], None] = lambda line: None,
) -> Table:
    """Run the comparison; with ``out``, write ``compare.md``, ``.csv``, ``.nc``s and figure.

    Args:
        out: folder for the outputs.
        n: grid points per axis.
        tests: ``position`` and/or ``velocity``.
        rows: the planners (:data:`PLANNERS`, or :func:`planner` of a name).
        columns: the conditions (:data:`CONDITIONS`).
        repeats: episodes per start of the random conditions (default: each one's).
        budget: simulations per start of the searches (default: each one's, 1,500).
        nodes: ``U(T)``'s grid nodes per axis (capture-time solver).
        engine: the simulation engine.
        workers: CPUs.
        log: called with a line per finished condition.

    Raises:
        ConfigError: a bad argument, or ``out`` cannot be written (checked before any
            work; its files are written all or none).
    """
    from aacas.studies.falsify import FalsifyConfig, FalsifySweep, falsify_grid
    from aacas.studies.reach import readout

    if out is not None:
        check_output_folder(Path(out), None)
    if n < 2:
        raise ConfigError(f"n = {n}: the grid needs at least 2 points per axis")
    if repeats is not None and repeats < 1:
        raise ConfigError(f"repeats = {repeats}: must be at least 1")
    if budget is not None and budget < 1:
        raise ConfigError(f"budget = {budget}: must be at least 1")
    for test in tests:
        _base(test)  # an unknown test fails before any work
    for test in tests:  # every scenario builds before any work
        for r in rows:
            for c in columns:
                if test in c.tests:
                    sweep(test, r, c, 2, repeats)
    if budget is not None:  # the search columns say the budget they ran with
        columns = [
            replace(c, label=f"falsification, {c.search['method'].upper()}, {budget:,}")
            if c.search is not None
            else c
            for c in columns
        ]
    start_all = time.perf_counter()
    table = Table(tuple(rows), tuple(columns), tuple(tests))
    for test in tests:
        if test == "position":
            start = time.perf_counter()
            grid = sweep(test, rows[0], CONDITIONS[0], n)
            u = readout(grid, horizon=HORIZON, nodes=nodes, solver="capture")["unavoidable"]
            table.unavoidable[test] = u
            log(
                f"{test}: U({HORIZON:g} s) on {nodes}^3 (capture solver): {int(u.sum())} "
                f"of {u.size} starts ({time.perf_counter() - start:.1f} s)"
            )
        for column in table.columns_of(test):
            start = time.perf_counter()
            configs = [sweep(test, r, column, n, repeats) for r in rows]
            if column.search is None:
                found = run_sweeps(configs, engine=engine, workers=workers)
                seconds = time.perf_counter() - start
                for r, ds in zip(rows, found, strict=True):
                    table.results[test, r.name, column.name] = _from_sweep(ds, seconds / len(rows))
            else:
                search = dict(column.search)
                if budget is not None:
                    search["budget"] = budget
                for r, cfg in zip(rows, configs, strict=True):
                    t0 = time.perf_counter()
                    fs = FalsifySweep.model_validate(
                        {**cfg.model_dump(), "falsify": FalsifyConfig(**search).model_dump()}
                    )
                    ds = falsify_grid(fs, engine=engine, workers=workers)
                    radius = float(cfg.scenario.collision_radius)
                    table.results[test, r.name, column.name] = _from_search(
                        ds, radius, time.perf_counter() - t0
                    )
                seconds = time.perf_counter() - start
            rates = ", ".join(
                f"{r.name} {table.results[test, r.name, column.name].success:.2f}" for r in rows
            )
            log(f"{test}: {column.label}: {rates} ({seconds:.1f} s)")
    table.seconds = time.perf_counter() - start_all
    if out is not None:
        with atomic_folder(out) as stage:
            files = write_tables(table, stage) + write_data(table, stage)
            files += write_figure(table, stage)
        table.files += placed(files, stage, Path(out))
    return table


_CSV = (
    "test",
    "planner",
    "condition",
    "success_%",
    "ci_low_%",
    "ci_high_%",
    "episodes",
    "collisions",
    "goal_%",
    "goal_time_s",
    "min_separation_m",
    "lowc_%",
    "seconds",
    *CLASS_COLUMNS,
)


def _num(x: float, fmt: str) -> str:
    return "" if math.isnan(x) else format(x, fmt)


def write_tables(table: Table, out: Path) -> list[Path]:
    """``compare.csv`` (a row per test, planner and condition) and ``compare.md``."""
    csv_path = out / "compare.csv"
    with atomic_open(csv_path, newline="") as fh:
        w = csv.writer(fh)
        w.writerow(_CSV)
        for (test, row, col), res in table.results.items():
            lo, hi = res.interval
            classes = table.classes(test, row, col)
            w.writerow(
                [
                    test,
                    row,
                    col,
                    f"{res.success:.2f}",
                    f"{lo:.2f}",
                    f"{hi:.2f}",
                    res.episodes,
                    res.collisions,
                    f"{100.0 * res.goals / res.episodes:.2f}",
                    _num(res.goal_time, ".3f"),
                    _num(res.separation, ".3f"),
                    _num(100.0 * res.lowc, ".2f"),
                    f"{res.seconds:.1f}",
                    *(classes.values() if classes else [""] * len(CLASS_COLUMNS)),
                ]
            )
    md = [
        "# Planners compared",
        "",
        "Success rate (%) = episodes without a collision / episodes, with its 95 % Wilson "
        "interval; for the falsification search, starts where no simulation collided.",
        "",
    ]
    for test in table.tests:
        cols = table.columns_of(test)
        head = "| planner | " + " | ".join(c.label for c in cols) + " |"
        rule = "|---|" + "---|" * len(cols)

        def grid(
            cell: Callable[[Result], str], cols: list[Condition] = cols, test: str = test
        ) -> list[str]:
            lines = []
            for r in table.rows:
                parts = [cell(table.results[test, r.name, c.name]) for c in cols]
                lines.append(f"| {r.label} | " + " | ".join(parts) + " |")
            return lines

        md += [f"## {test} test", "", head, rule]
        md += grid(lambda res: f"{res.success:.2f} ({res.interval[0]:.1f}-{res.interval[1]:.1f})")
        md += ["", "Goal reached (%), mean time to it (s):", "", head, rule]
        md += grid(
            lambda res: (
                "-"
                if math.isnan(res.goal_time) and res.goals == 0 and math.isnan(res.lowc)
                else f"{100.0 * res.goals / res.episodes:.1f}, "
                + ("-" if math.isnan(res.goal_time) else f"{res.goal_time:.2f}")
            )
        )
        md += [
            "",
            "Mean minimum separation (m), and episodes that lose well clear (%; DTHR 5 m, "
            "TTHR 2 s):",
            "",
            head,
            rule,
        ]
        md += grid(
            lambda res: (
                f"{res.separation:.2f}"
                + ("" if math.isnan(res.lowc) else f", {100.0 * res.lowc:.1f}")
            )
        )
        u = table.unavoidable.get(test)
        if u is not None:
            size = int(u.sum())
            md += [
                "",
                f"Starts caught outside U({HORIZON:g} s), which an evader could have escaped "
                f"(U holds {size} of {u.size} starts; caught inside U / caught outside U):",
                "",
                head,
                rule,
            ]
            for r in table.rows:
                parts = []
                for c in cols:
                    k = table.classes(test, r.name, c.name)
                    assert k is not None
                    parts.append(f"{k['caught_in_U']} / {k['caught_outside_U']}")
                md.append(f"| {r.label} | " + " | ".join(parts) + " |")
        md.append("")
    reps = ", ".join(f"{c.label} {c.repeats}" for c in table.columns if c.repeats > 1)
    if reps:
        md.append(f"Episodes per start: {reps}; one elsewhere.")
    md += [f"The whole table took {table.seconds:.0f} s.", ""]
    md_path = out / "compare.md"
    write_text(md_path, "\n".join(md))
    return [csv_path, md_path]


def write_data(table: Table, out: Path) -> list[Path]:
    """``compare-TEST.nc``: per planner, condition and start, the share that collided."""
    paths = []
    for test in table.tests:
        cols = [c.name for c in table.columns_of(test)]
        rows = [r.name for r in table.rows]
        first = table.results[test, rows[0], cols[0]].collided
        dims = [d for d in first.dims if d != "variant"]
        data = np.stack(
            [
                np.stack(
                    [table.results[test, r, c].collided.values.reshape(first.shape) for c in cols]
                )
                for r in rows
            ]
        )
        ds = xr.Dataset(
            {
                "collision_fraction": (
                    ("planner", "condition", *dims),
                    data,
                    {"long_name": "share of the start's episodes that collided", "units": "1"},
                )
            },
            coords={"planner": rows, "condition": cols, **{d: first[d].values for d in dims}},
        )
        if test in table.unavoidable:
            ds["unavoidable"] = (dims, table.unavoidable[test].values)
            ds["unavoidable"].attrs["long_name"] = f"start state in U({HORIZON:g} s)"
        path = out / f"compare-{test}.nc"
        write_netcdf(path, ds)
        paths.append(path)
    return paths


def write_figure(table: Table, out: Path) -> list[Path]:
    """``compare.png``: a heat table per test, planner x condition, coloured by success."""
    import matplotlib.pyplot as plt

    tests = table.tests
    nr = len(table.rows)
    widths = [len(table.columns_of(t)) for t in tests]
    fig, axes = plt.subplots(
        1,
        len(tests),
        figsize=(0.95 * sum(widths) + 3.5, 0.5 * nr + 2.8),
        squeeze=False,
        sharey=True,
        gridspec_kw={"width_ratios": widths},
        layout="constrained",
    )
    cmap = plt.get_cmap("RdYlGn")
    image = None
    for k, (ax, test) in enumerate(zip(axes.flat, tests, strict=True)):
        cols = table.columns_of(test)
        rates = np.array(
            [[table.results[test, r.name, c.name].success for c in cols] for r in table.rows]
        )
        image = ax.imshow(rates, cmap=cmap, vmin=0.0, vmax=100.0, aspect="auto")
        for i in range(nr):
            for j in range(len(cols)):
                r, g, b, _ = cmap(rates[i, j] / 100.0)
                dark = 0.299 * r + 0.587 * g + 0.114 * b < 0.5
                ax.text(
                    j,
                    i,
                    f"{rates[i, j]:.1f}",
                    ha="center",
                    va="center",
                    fontsize="small",
                    color="white" if dark else "black",
                )
        ax.set_xticks(range(len(cols)), [c.label for c in cols], rotation=40, ha="right")
        ax.set_yticks(range(nr), [r.label for r in table.rows])
        ax.tick_params(axis="y", labelleft=k == 0)
        ax.set_title(f"{test} test")
    assert image is not None
    fig.colorbar(image, ax=axes.ravel().tolist(), label="success rate (%)", shrink=0.8)
    fig.suptitle("Planners against adversaries and broken assumptions: success rate (%)")
    path = out / "compare.png"
    write_file(path, lambda tmp: fig.savefig(tmp, dpi=90))
    plt.close(fig)
    return [path]


__all__ = [
    "CONDITIONS",
    "PLANNERS",
    "TESTS",
    "Condition",
    "Result",
    "Table",
    "compare",
    "planner",
    "scenario",
    "sweep",
    "with_planner",
]

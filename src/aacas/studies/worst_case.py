"""``aacas study worst-case``: every AACAS variant against every adversary, beside ground truth.

The paper's success rates are rates against one heuristic chaser, the lead-point
pursuer. This study reruns its position and velocity tests against stronger
adversaries from the same start states (every pursuer starts with the paper's
start heading) and writes, per test and variant, the success rate against each one
next to the unavoidable set ``U(T)`` of the same grid:

- pursuit laws (:data:`LAWS`): the paper's lead point, pure pursuit, proportional
  navigation (N = 3 and 4), collision course and the HJ-optimal pursuer;
- searches (:data:`SEARCHES`): a falsification search per cell over the pursuer's
  piecewise-constant turn rates (:data:`TURNS`; cross-entropy at 300 and 1,500
  simulations, uniform random at 1,500); a cell fails if any simulation collides;
- ``any``: the cells that at least one of them catches.

A cell inside ``U(T)`` is lost whatever the evader does; a cell a strong adversary
catches outside ``U(T)`` is the evader's weakness. The position test's ``U(4.75 s)``
and HJ-optimal pursuer read one ``hj_reachability`` table (the ``[reach]`` extra); the
velocity test's read one capture-time table per speed pair (2,500 on the full grid,
:mod:`aacas.core.capture`, no JAX), over the episode's 15 s, on one domain chosen for
all of them, with the cells whose optimal play leaves it counted apart.

:func:`ground_truth` checks the searches against a second ground truth: for a
relative-state evader (the HJ-optimal one) every falsified cell must lie in its
closed-loop reachable set, and the search should find the cells inside it.
"""

from __future__ import annotations

import csv
import functools
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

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
from aacas.scenario.models import VARIANTS, Scenario
from aacas.scenario.presets import preset
from aacas.studies import experiments
from aacas.sweeps.sweep import Axis, SweepConfig, run_sweep

#: The paper's pursuer turns at most 2 pi rad/s (gain 2 on a wrapped error).
PAPER_TURN_BOUND = 2.0 * math.pi
#: The horizon of ``U(T)``: no evader at 4 m/s ends the position test at its goal sooner (s).
HORIZON = 4.75
#: The velocity test's ``U(T)`` and HJ-optimal tables: the capture-time solver on this
#: many nodes per axis, over the episode's whole length, one table per speed pair.
VELOCITY_NODES = 51


@dataclass(frozen=True)
class Adversary:
    """One column of the study: a pursuit law (``pursuer``) or a search (``search``).

    Attributes:
        name: the column key (CSV, file names).
        label: the column title.
        pursuer: fields of the first pursuer (its ``kind`` and parameters) for a law.
        search: the ``[falsify]`` table of a per-cell search (:data:`TURNS` by default).
        reach: needs value tables (the ``[reach]`` extra, one table per speed pair).
    """

    name: str
    label: str
    pursuer: Mapping[str, Any] | None = None
    search: Mapping[str, Any] | None = None
    reach: bool = False


LAWS: tuple[Adversary, ...] = (
    Adversary("lead_point", "lead point (paper)", {"kind": "lead_point"}),
    Adversary("pure_pursuit", "pure pursuit", {"kind": "pure_pursuit"}),
    Adversary("pn3", "PN, N = 3", {"kind": "pn", "N": 3.0}),
    Adversary("pn4", "PN, N = 4", {"kind": "pn", "N": 4.0}),
    Adversary("collision_course", "collision course", {"kind": "collision_course"}),
    Adversary("hj_optimal", "HJ-optimal", {"kind": "hj_optimal"}, reach=True),
)
#: The searched turn rates: 20 constant rates over the first 5 s (0.25 s each; the last
#: is held), within the paper's bound.
TURNS: dict[str, Any] = {"segments": 20, "u_max": PAPER_TURN_BOUND, "duration": 5.0}
SEARCHES: tuple[Adversary, ...] = (
    Adversary("ce300", "falsification, CE, 300", search={"method": "ce", "budget": 300}),
    Adversary("ce1500", "falsification, CE, 1,500", search={"method": "ce", "budget": 1500}),
    Adversary("random1500", "uniform random, 1,500", search={"method": "random", "budget": 1500}),
)
ADVERSARIES: tuple[Adversary, ...] = LAWS + SEARCHES
TESTS = ("position", "velocity")
#: The class counts of a map held against ``U(T)``, in the order of ``plots.REACH_CLASSES``.
CLASS_COLUMNS = ("caught_in_U", "caught_outside_U", "escaped_in_U", "escaped_outside_U")


def adversary_sweep(
    base: SweepConfig, adversary: Adversary, reach: Mapping[str, Any] | None = None
) -> SweepConfig:
    """``base`` with its first pursuer steered by ``adversary``'s law, from the same starts.

    A pursuer that starts with ``heading = "aim"`` keeps the paper's start heading
    (``aim_lead`` = the preset's lead) whatever the new kind's own aim; ``reach``
    sets the HJ-optimal pursuer's table fields (``nodes``, ``horizon``, ...).
    """
    if adversary.pursuer is None:
        raise ValueError(f"{adversary.name} is a search, not a pursuit law")
    first = base.scenario.pursuer
    values: dict[str, Any] = {"pursuer.kind": adversary.pursuer["kind"]}
    if adversary.pursuer["kind"] != first.kind and first.heading == "aim":
        values["pursuer.aim_lead"] = float(getattr(first, "lead", 0.0))
    scenario = base.scenario.with_values(values)
    rest = {f"pursuer.{k}": v for k, v in adversary.pursuer.items() if k != "kind"}
    if adversary.reach:
        rest.update({f"pursuer.{k}": v for k, v in (reach or {}).items()})
    if rest:
        scenario = scenario.with_values(rest)
    return base.model_copy(update={"scenario": scenario, "name": f"{base.name}, {adversary.name}"})


def _with_variant(failed: xr.DataArray, base: SweepConfig, name: str | None = None) -> xr.DataArray:
    """A map with a ``variant`` dim (a one-variant test holds its variant in the scenario).

    ``name`` labels a planner's map (a row that is not an AACAS variant).
    """
    if "variant" in failed.dims:
        return failed
    label = name if name is not None else str(getattr(base.scenario.evader, "variant", ""))
    return failed.expand_dims(variant=[label])


def planner_sweep(test: str, n: int, row: Any) -> SweepConfig:
    """``test``'s grid flown by a planner row (:func:`aacas.studies.compare.planner`)."""
    from aacas.studies.compare import with_planner

    base = test_sweep(test, n, ("both",))
    return base.model_copy(
        update={"scenario": with_planner(base.scenario, row), "name": f"{base.name}, {row.name}"}
    )


def test_sweep(test: str, n: int = 50, variants: Sequence[str] = VARIANTS) -> SweepConfig:
    """The paper's ``position`` or ``velocity`` test on an ``n x n`` grid."""
    if test == "position":
        return experiments.position_test(tuple(variants), n)
    if test == "velocity":
        return experiments.velocity_test(tuple(variants), n)
    raise ConfigError(f"test {test!r}: choose from {', '.join(TESTS)}")


@dataclass
class Column:
    """One adversary's results on one test: per-cell failures (collisions found)."""

    adversary: Adversary
    failed: xr.DataArray
    seconds: float

    def rate(self, variant: str) -> float:
        """Success rate (%) of ``variant``: cells not failed / cells."""
        return float(100.0 * (1.0 - self.failed.sel(variant=variant).mean()))


@dataclass
class Study:
    """The study's results: per test, its columns and (where computed) ``U(T)``."""

    variants: tuple[str, ...]
    columns: dict[str, list[Column]] = field(default_factory=dict)
    unavoidable: dict[str, xr.DataArray] = field(default_factory=dict)
    horizons: dict[str, float] = field(default_factory=dict)
    unjudged: dict[str, int] = field(default_factory=dict)
    files: list[Path] = field(default_factory=list)

    def classes(self, test: str, column: Column, variant: str) -> dict[str, int] | None:
        """Cells of ``variant``'s map in each class of :data:`CLASS_COLUMNS` (None: no U)."""
        u = self.unavoidable.get(test)
        if u is None:
            return None
        f = column.failed.sel(variant=variant).values.astype(bool)
        uu = u.values.astype(bool)
        counts = (f & uu, f & ~uu, ~f & uu, ~f & ~uu)
        return {k: int(c.sum()) for k, c in zip(CLASS_COLUMNS, counts, strict=True)}


def run_law(
    base: SweepConfig,
    adversary: Adversary,
    *,
    engine: str = "auto",
    workers: int = 1,
    reach: Mapping[str, Any] | None = None,
    name: str | None = None,
    also: Mapping[str, Sequence[str]] | None = None,
) -> Column:
    """Sweep ``base`` against a pursuit law; a cell fails if it ends in a collision.

    ``name``: the row's label in the ``variant`` dim, for a planner's grid; ``also``:
    per axis field, further fields the law's pursuer takes the same value in (the
    velocity test's HJ-optimal pursuer reads the evader's speed from its own table's
    ``evader_speed``).
    """
    start = time.perf_counter()
    sweep = adversary_sweep(base, adversary, reach)
    if also:
        axes = [
            a.model_copy(update={"also": [*a.also, *also.get(a.field, ())]}) for a in sweep.axes
        ]
        sweep = SweepConfig.model_validate({**sweep.model_dump(), "axes": axes})
    ds = run_sweep(sweep, engine=engine, workers=workers)
    failed = _with_variant(ds["collided"], base, name)
    return Column(adversary, failed, time.perf_counter() - start)


def run_search(
    base: SweepConfig,
    adversary: Adversary,
    *,
    engine: str = "auto",
    workers: int = 1,
    name: str | None = None,
) -> Column:
    """A falsification search per cell of ``base``; a cell fails if any simulation collides."""
    from aacas.studies.falsify import FalsifyConfig, FalsifySweep, falsify_grid

    if adversary.search is None:
        raise ValueError(f"{adversary.name} is a pursuit law, not a search")
    start = time.perf_counter()
    table = {"turns": TURNS, **adversary.search}
    config = FalsifySweep.model_validate(
        {**base.model_dump(), "falsify": FalsifyConfig(**table).model_dump()}
    )
    ds = falsify_grid(config, engine=engine, workers=workers)
    failed = _with_variant(ds["falsified"], base, name)
    return Column(adversary, failed, time.perf_counter() - start)


def _any(columns: list[Column]) -> Column:
    failed = columns[0].failed.astype(bool)
    for c in columns[1:]:
        failed = failed | c.failed.astype(bool)
    return Column(Adversary("any", "any of these"), failed, sum(c.seconds for c in columns))


def worst_case(
    out: Path | None = None,
    *,
    n: int = 50,
    tests: Sequence[str] = TESTS,
    variants: Sequence[str] = VARIANTS,
    adversaries: Sequence[Adversary] = ADVERSARIES,
    nodes: int = 91,
    engine: str = "auto",
    workers: int = 1,
    log: Callable[[str], None] = lambda line: None,
    planners: Sequence[Any] = (),
    velocity_nodes: int = VELOCITY_NODES,
) -> Study:
    """Run the study; with ``out``, write its tables, maps and data there.

    Args:
        out: folder for ``worst-case.md``, ``worst-case.csv``, ``worst-case-TEST.nc``
            and one PNG per test and variant.
        n: grid points per axis.
        tests: ``position`` and/or ``velocity``.
        variants: AACAS variants (rows; may be empty with ``planners``).
        adversaries: the columns (:data:`ADVERSARIES`).
        nodes: ``U(T)``'s and the HJ-optimal pursuer's grid nodes per axis.
        engine: the simulation engine.
        workers: CPUs.
        log: called with a line per finished column.
        planners: more rows: other evaders (:func:`aacas.studies.compare.planner`),
            each run on the same grid and labelled by its name.
        velocity_nodes: the velocity test's tables' nodes per axis (the capture-time
            solver, one table per speed pair, over the episode: ``U(15 s)``).

    Raises:
        ConfigError: a bad argument, or ``out`` cannot be written (checked before any
            work; its files are written all or none).
    """
    if out is not None:
        check_output_folder(Path(out), None)
    if not variants and not planners:
        raise ConfigError("worst_case: give at least one AACAS variant or planner")
    for test in tests:
        test_sweep(test, 2, VARIANTS)  # an unknown test fails before any work
        for row in planners:  # so does a planner whose scenario cannot be built
            planner_sweep(test, 2, row)
    study = Study(tuple(variants) + tuple(row.name for row in planners))
    for test in tests:
        grids = [(None, test_sweep(test, n, variants))] if variants else []
        grids += [(row.name, planner_sweep(test, n, row)) for row in planners]
        base = grids[0][1]
        reach: dict[str, Any] = {"nodes": nodes, "horizon": HORIZON}
        also: dict[str, list[str]] = {}
        if any(a.reach for a in adversaries):
            from aacas.studies.reach import readout

            start = time.perf_counter()
            if test == "position":
                ds = readout(base, horizon=HORIZON, nodes=nodes)
            else:
                # one capture-time table per speed pair, over the whole episode, on one
                # domain chosen for all of them; the HJ-optimal pursuer reads the same
                horizon = float(base.scenario.t_max)
                ds = readout(
                    base, horizon=horizon, nodes=velocity_nodes, domain="auto", solver="capture"
                )
                x0, x1, y0, y1 = ds.attrs["reach_domain"]
                reach = {
                    "nodes": velocity_nodes,
                    "horizon": horizon,
                    "solver": "capture",
                    "table_x_min": x0,
                    "table_x_max": x1,
                    "table_y_min": y0,
                    "table_y_max": y1,
                }
                also = {"evader.speed": ["pursuer.evader_speed"]}
            u = ds["unavoidable"]
            if "judged" in ds:
                u = u & ds["judged"]
                study.unjudged[test] = int((~ds["judged"]).sum() // max(1, len(variants)))
            study.unavoidable[test] = u.isel(variant=0, drop=True) if "variant" in u.dims else u
            study.horizons[test] = float(ds.attrs["reach_horizon"])
            took = time.perf_counter() - start
            size = int(study.unavoidable[test].sum())
            log(
                f"{test}: U({study.horizons[test]:g} s) on {ds.attrs['reach_nodes'][0]}^3 "
                f"({ds.attrs['reach_solver']}, {ds.attrs['reach_table_count']} tables): "
                f"{size} cells ({took:.1f} s)"
            )
        cols = []
        for adv in adversaries:
            parts = []
            for name, grid in grids:
                if adv.pursuer is not None:
                    parts.append(
                        run_law(
                            grid,
                            adv,
                            engine=engine,
                            workers=workers,
                            reach=reach,
                            name=name,
                            also=also if adv.reach else None,
                        )
                    )
                else:
                    parts.append(run_search(grid, adv, engine=engine, workers=workers, name=name))
            col = (
                parts[0]
                if len(parts) == 1
                else Column(
                    adv,
                    xr.concat([p.failed for p in parts], dim="variant"),
                    sum(p.seconds for p in parts),
                )
            )
            rates = ", ".join(f"{v} {col.rate(v):.2f}" for v in study.variants)
            log(f"{test}: {adv.label}: {rates} ({col.seconds:.1f} s)")
            cols.append(col)
        if len(cols) > 1:
            cols.append(_any(cols))
        study.columns[test] = cols
    if out is not None:
        with atomic_folder(out) as stage:
            files = write_tables(study, stage) + write_data(study, stage)
            files += write_figures(study, stage)
        study.files += placed(files, stage, Path(out))
    return study


def write_tables(study: Study, out: Path) -> list[Path]:
    """``worst-case.csv`` (a row per test, variant and adversary) and ``worst-case.md``."""
    published = experiments.PUBLISHED_TABLE1
    csv_path = out / "worst-case.csv"
    with atomic_open(csv_path, newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            ["test", "variant", "adversary", "success_%", "failed_cells", "cells", "seconds"]
            + list(CLASS_COLUMNS)
        )
        for test, cols in study.columns.items():
            for v in study.variants:
                for c in cols:
                    f = c.failed.sel(variant=v)
                    classes = study.classes(test, c, v)
                    extra = list(classes.values()) if classes else [""] * len(CLASS_COLUMNS)
                    w.writerow(
                        [test, v, c.adversary.name, f"{c.rate(v):.2f}", int(f.sum()), f.size]
                        + [f"{c.seconds:.1f}"]
                        + extra
                    )
    md = [
        "# AACAS against stronger adversaries",
        "",
        "Success rate (%) = cells without a collision / cells; for a search, a cell fails "
        "if any of its simulations collides. `any` = cells that at least one adversary "
        "catches.",
        "",
    ]
    for test, cols in study.columns.items():
        md += [f"## {test} test", ""]
        u = study.unavoidable.get(test)
        if u is not None:
            size = int(u.sum())
            horizon = study.horizons.get(test, HORIZON)
            md += [
                f"U({horizon:g} s), where capture is unavoidable: {size} of {u.size} cells "
                f"({100.0 * size / u.size:.2f} %); the best any evader can do is "
                f"{100.0 * (1 - size / u.size):.2f} %."
                + (
                    f" {study.unjudged[test]} cells are not judged (the table's domain is "
                    "too small for their optimal play) and count as outside U."
                    if study.unjudged.get(test)
                    else ""
                ),
                "",
            ]
        md.append("| variant | paper | " + " | ".join(c.adversary.label for c in cols) + " |")
        md.append("|---|---|" + "---|" * len(cols))
        for v in study.variants:
            paper = published.get((test, v))
            cells = ["" if paper is None else f"{paper:.2f}"] + [f"{c.rate(v):.2f}" for c in cols]
            md.append(f"| {v} | " + " | ".join(cells) + " |")
        md.append("")
        if u is not None:
            md += [
                "Cells per class (caught in U / caught outside U / escaped in U / escaped "
                "outside U):",
                "",
                "| variant | " + " | ".join(c.adversary.label for c in cols) + " |",
                "|---|" + "---|" * len(cols),
            ]
            for v in study.variants:
                parts = []
                for c in cols:
                    k = study.classes(test, c, v)
                    assert k is not None
                    parts.append(" / ".join(str(x) for x in k.values()))
                md.append(f"| {v} | " + " | ".join(parts) + " |")
            md.append("")
        times = ", ".join(f"{c.adversary.label} {c.seconds:.1f} s" for c in cols[:-1])
        md += [f"Wall time: {times}.", ""]
    md_path = out / "worst-case.md"
    write_text(md_path, "\n".join(md))
    return [csv_path, md_path]


def write_data(study: Study, out: Path) -> list[Path]:
    """``worst-case-TEST.nc``: ``failed`` per adversary, variant and cell (and ``U(T)``)."""
    paths = []
    for test, cols in study.columns.items():
        failed = xr.concat(
            [c.failed.astype(bool) for c in cols],
            dim=xr.DataArray([c.adversary.name for c in cols], dims="adversary"),
        )
        ds = xr.Dataset({"failed": failed})
        ds["failed"].attrs["long_name"] = "a collision found (a law's sweep, or a search)"
        if test in study.unavoidable:
            ds["unavoidable"] = study.unavoidable[test]
            horizon = study.horizons.get(test, HORIZON)
            ds["unavoidable"].attrs["long_name"] = f"start state in U({horizon:g} s)"
        ds.attrs["title"] = f"{test} test against each adversary"
        path = out / f"worst-case-{test}.nc"
        write_netcdf(path, ds)
        paths.append(path)
    return paths


def write_figures(study: Study, out: Path) -> list[Path]:
    """One PNG per test and variant: a map per adversary (held against ``U(T)`` if known)."""
    import matplotlib.pyplot as plt

    from aacas.plots import failure_map, reach_map

    paths = []
    for test, cols in study.columns.items():
        x, y = [str(d) for d in cols[0].failed.dims if d != "variant"]
        u = study.unavoidable.get(test)
        for v in study.variants:
            ncols = min(4, len(cols))
            nrows = -(-len(cols) // ncols)
            fig, axes = plt.subplots(
                nrows, ncols, figsize=(4.2 * ncols, 4.6 * nrows + 1.2), squeeze=False
            )
            for ax, c in zip(axes.flat, cols, strict=False):
                f = c.failed.sel(variant=v).astype(bool)
                title = f"{c.adversary.label}: {c.rate(v):.2f} %"
                if u is not None:
                    reach_map(f, u, x, y, ax=ax, title=title, legend=ax is axes.flat[0])
                else:
                    ds = xr.Dataset({"collided": f})
                    failure_map(ds, x, y, ax=ax, title=title, var="collided", legend=False)
            for ax in axes.flat[len(cols) :]:
                ax.set_visible(False)
            who = f"AACAS {v}" if v in VARIANTS else v
            fig.suptitle(f"{test} test, {who}: cells each adversary catches")
            fig.tight_layout()
            path = out / f"worst-case-{test}-{v}.png"
            write_file(path, functools.partial(fig.savefig, dpi=90))
            plt.close(fig)
            paths.append(path)
    return paths


# ---- a second ground truth: the closed-loop set of a relative-state evader ----------------
#: The ground truth's solvers: ``hj_reachability`` (JAX; the closed-loop set ``B``) and
#: ``capture`` (:mod:`aacas.core.capture`, compiled; judged against ``U(T)`` itself).
GROUND_TRUTH_SOLVERS = ("hj_reachability", "capture")
#: The evaders the HJ-optimal pursuer must catch from every cell of ``U(T)``.
GROUND_TRUTH_EVADERS = ("both", "original", "hj_optimal")


@dataclass
class GroundTruth:
    """Falsification held against the closed-loop set ``B`` of the HJ-optimal evader.

    With ``solver = "capture"`` the set is ``U(T)`` itself (no closed-loop set):
    ``value`` is ``U(T)``'s, ``sound`` counts the cells that any adversary (the laws and
    the searches) catches outside ``U(T)`` beyond the band, ``recall`` is the
    cross-entropy search's share of the cells inside it, ``caught_in_u`` the least share
    of ``U(T)`` the HJ-optimal pursuer catches over :data:`GROUND_TRUTH_EVADERS`, and
    ``failed``, ``caught`` and ``times`` hold every adversary's map, each evader's share
    and the wall times (:meth:`judge` counts the classes for any band).

    Attributes:
        value: ``B``'s value at each start (``<= 0``: in ``B``).
        falsified: cells the search caught.
        band: the grid-error band (m): cells with ``|value| <= band`` are not judged.
        sound: falsified cells outside ``B`` beyond the band (should be 0).
        recall: falsified share of the cells inside ``B`` beyond the band.
        caught_in_u: share of ``U(T)``'s cells the HJ-optimal pursuer catches.
        seconds: wall time of the search (s).
        solver: the tables' solver.
        horizon: ``T`` (s): the tables' horizon and the episodes' length.
        failed: ``capture``: per adversary (dim ``adversary``) the cells it catches
            against the HJ-optimal evader.
        caught: ``capture``: per evader, the share of ``U(T)`` the HJ-optimal pursuer catches.
        times: wall time per adversary and part (s).
    """

    value: xr.DataArray
    falsified: xr.DataArray
    band: float
    sound: int
    recall: float
    inside: int
    caught_in_u: float
    seconds: float
    solver: str = "hj_reachability"
    horizon: float = HORIZON
    failed: xr.DataArray | None = None
    caught: dict[str, float] = field(default_factory=dict)
    times: dict[str, float] = field(default_factory=dict)

    def judge(self, band: float | None = None) -> dict[str, dict[str, int]]:
        """Per adversary (and ``any``): cells judged inside, caught there, caught outside.

        Cells with ``|value| <= band`` are not judged; ``inside`` counts those judged
        inside, ``found`` those caught there and ``outside`` the cells caught outside
        beyond the band. ``band``: this result's by default.
        """
        if self.failed is None:
            raise ValueError("judge: only a capture-solver result keeps every adversary's map")
        b = self.band if band is None else band
        v = self.value.values
        judged_in, judged_out = v < -b, v > b
        maps = {
            str(a): self.failed.sel(adversary=a).values.astype(bool)
            for a in self.failed["adversary"].values
        }
        maps["any"] = functools.reduce(lambda a, c: a | c, maps.values())
        return {
            name: {
                "inside": int(judged_in.sum()),
                "found": int((f & judged_in).sum()),
                "outside": int((f & judged_out).sum()),
            }
            for name, f in maps.items()
        }


def search_turns(horizon: float) -> dict[str, Any]:
    """The searched turns over episodes of ``horizon``: :data:`TURNS`, over at most 5 s.

    20 rates of 0.25 s over the first 5 s (over all of a shorter episode), the last
    held: the resolution at which the search finds every cell of ``U(T)``. Capture in
    this game is decided in about the first second (``U(T)`` stops growing after it), so
    longer episodes gain no search dimension; the laws chase for the whole episode.
    """
    return {**TURNS, "duration": min(float(TURNS["duration"]), horizon)}


def ground_truth(
    *,
    n: int = 50,
    nodes: int = 91,
    budget: int = 1500,
    band: float = 0.25,
    engine: str = "auto",
    workers: int = 1,
    solver: str = "hj_reachability",
    horizon: float = HORIZON,
    log: Callable[[str], None] = lambda line: None,
) -> GroundTruth:
    """The position grid, the HJ-optimal evader (goal far away) and episodes of ``T``.

    ``B`` is the set from which the optimal pursuer catches that evader within ``T``;
    a search over the pursuer's turns (:data:`TURNS`, over ``T``) that collides from
    outside ``B`` is unsound, and one that misses cells inside it lacks recall.

    ``solver = "capture"`` (:mod:`aacas.core.capture`, no JAX; any ``horizon``) has no
    closed-loop set: soundness and recall are judged against ``U(T)`` itself. Since
    ``U(T) ⊆ B`` for any evader, "no catch outside ``U(T)`` beyond the band" is the
    stronger soundness statement (it also says that the HJ-optimal evader does as well
    as the optimal one). The tables are of horizon ``T`` and so are the episodes; the
    adversaries against the HJ-optimal evader are every law of :data:`LAWS` and two
    searches over the pursuer's turns (:func:`search_turns`; cross-entropy and uniform
    random, ``budget`` simulations per cell); the HJ-optimal pursuer must catch every
    cell of ``U(T)`` against AACAS ``both``, ``original`` and the HJ-optimal evader.
    ``hj_reachability`` works at ``T = 4.75 s`` only.

    Raises:
        ConfigError: an unknown solver, or ``hj_reachability`` at another horizon.
    """
    if solver not in GROUND_TRUTH_SOLVERS:
        raise ConfigError(f"solver {solver!r}: choose from {', '.join(GROUND_TRUTH_SOLVERS)}")
    if solver == "capture":
        return _capture_ground_truth(
            n=n,
            nodes=nodes,
            budget=budget,
            band=band,
            engine=engine,
            workers=workers,
            horizon=horizon,
            log=log,
        )
    if horizon != HORIZON:
        raise ConfigError(
            f"horizon {horizon:g} s: the hj_reachability ground truth works at "
            f"{HORIZON:g} s only (solver = 'capture' takes any)"
        )
    from aacas.studies import reach
    from aacas.studies.falsify import FalsifyConfig, FalsifySweep, falsify_grid

    table = {"nodes": nodes, "horizon": HORIZON}
    key = reach.game_key(4.0, 4.0, PAPER_TURN_BOUND, PAPER_TURN_BOUND, **table)
    u = reach.unavoidable_set(key=key)
    closed = reach.closed_loop_set(reach.table_policy(u), key, name="hj_optimal-evader")
    base = _ground_truth_grid(n, HORIZON, table)
    value = reach.readout(base, table=closed, horizon=HORIZON, nodes=nodes)["value"]
    turns = {**TURNS, "duration": HORIZON}
    config = FalsifySweep.model_validate(
        {
            **base.model_dump(),
            "falsify": FalsifyConfig(method="ce", budget=budget, turns=turns).model_dump(),
        }
    )
    start = time.perf_counter()
    falsified = falsify_grid(config, engine=engine, workers=workers)["falsified"]
    seconds = time.perf_counter() - start
    v = value.values
    f = falsified.values.astype(bool)
    judged_in = v < -band
    sound = int((f & (v > band)).sum())
    recall = float(f[judged_in].mean()) if judged_in.any() else math.nan
    # every cell of U(T) is caught by the HJ-optimal pursuer (against AACAS both)
    hj = adversary_sweep(test_sweep("position", n, ("both", "original")), LAWS[-1], table)
    caught = run_sweep(hj, engine=engine, workers=workers)["collided"].values.astype(bool)
    in_u = reach.readout(hj, horizon=HORIZON, nodes=nodes)["unavoidable"].values.astype(bool)
    share = float(caught[in_u].mean()) if in_u.any() else math.nan
    return GroundTruth(value, falsified, band, sound, recall, int(judged_in.sum()), share, seconds)


def _ground_truth_grid(n: int, horizon: float, table: Mapping[str, Any]) -> SweepConfig:
    """The position grid flown by the HJ-optimal evader (goal 1 km away) for ``horizon`` s."""
    scenario = Scenario.from_dict(
        {
            "t_max": horizon,
            "evader": {"kind": "hj_optimal", "goal_x": 1000.0, **table},
            "pursuers": [{"kind": "lead_point", "u_max": PAPER_TURN_BOUND}],
        },
        base=preset("paper-v1"),
    )
    return SweepConfig(
        name="ground truth",
        scenario=scenario,
        axes=[
            Axis(field="pursuer.x", linspace=(0.0, 20.0, n)),
            Axis(field="pursuer.y", linspace=(-10.0, 10.0, n)),
        ],
    )


def _share(caught: Any, in_u: Any) -> float:
    return float(caught[in_u].mean()) if in_u.any() else math.nan


def _capture_ground_truth(
    *,
    n: int,
    nodes: int,
    budget: int,
    band: float,
    engine: str,
    workers: int,
    horizon: float,
    log: Callable[[str], None],
) -> GroundTruth:
    """:func:`ground_truth` with capture-solver tables, judged against ``U(T)``."""
    from aacas.studies import reach
    from aacas.studies.falsify import FalsifyConfig, FalsifySweep, falsify_grid

    table = {"nodes": nodes, "horizon": horizon, "solver": "capture"}
    times: dict[str, float] = {}
    start = time.perf_counter()
    base = _ground_truth_grid(n, horizon, table)
    u = reach.readout(base, horizon=horizon, nodes=nodes, solver="capture")
    value, in_u = u["value"], u["unavoidable"].values.astype(bool)
    times["table"] = time.perf_counter() - start
    log(
        f"U({horizon:g} s) on {nodes}^3 (capture): {int(in_u.sum())} cells ({times['table']:.1f} s)"
    )
    maps: dict[str, xr.DataArray] = {}
    for adv in LAWS:
        start = time.perf_counter()
        ds = run_sweep(adversary_sweep(base, adv, table), engine=engine, workers=workers)
        maps[adv.name] = ds["collided"].astype(bool)
        times[adv.name] = time.perf_counter() - start
        log(f"{adv.label}: {int(maps[adv.name].sum())} caught ({times[adv.name]:.1f} s)")
    turns = search_turns(horizon)
    for name, method in ((f"ce{budget}", "ce"), (f"random{budget}", "random")):
        config = FalsifySweep.model_validate(
            {
                **base.model_dump(),
                "falsify": FalsifyConfig(method=method, budget=budget, turns=turns).model_dump(),
            }
        )
        start = time.perf_counter()
        maps[name] = falsify_grid(config, engine=engine, workers=workers)["falsified"].astype(bool)
        times[name] = time.perf_counter() - start
        log(f"search {name}: {int(maps[name].sum())} caught ({times[name]:.1f} s)")
    failed = xr.concat(list(maps.values()), dim=xr.DataArray(list(maps), dims="adversary"))
    caught = {"hj_optimal": _share(maps["hj_optimal"].values, in_u)}
    # the AACAS evaders, on the same grid and episodes
    start = time.perf_counter()
    aacas = test_sweep("position", n, ("both", "original"))
    aacas = aacas.model_copy(update={"scenario": aacas.scenario.with_values({"t_max": horizon})})
    hj = adversary_sweep(aacas, LAWS[-1], table)
    hit = run_sweep(hj, engine=engine, workers=workers)["collided"]
    u_aacas = reach.readout(hj, horizon=horizon, nodes=nodes, solver="capture")["unavoidable"]
    for variant in ("both", "original"):
        caught[variant] = _share(
            hit.sel(variant=variant).values.astype(bool),
            u_aacas.sel(variant=variant).values.astype(bool),
        )
    times["hj_optimal vs AACAS"] = time.perf_counter() - start
    log(f"HJ-optimal pursuer vs AACAS: {times['hj_optimal vs AACAS']:.1f} s")
    ce = f"ce{budget}"
    g = GroundTruth(
        value,
        maps[ce],
        band,
        0,
        math.nan,
        0,
        min(caught.values()),
        times[ce],
        solver="capture",
        horizon=horizon,
        failed=failed,
        caught=caught,
        times=times,
    )
    judged = g.judge()
    g.sound = judged["any"]["outside"]
    g.inside = judged[ce]["inside"]
    g.recall = judged[ce]["found"] / g.inside if g.inside else math.nan
    return g


__all__ = [
    "ADVERSARIES",
    "LAWS",
    "SEARCHES",
    "TURNS",
    "Adversary",
    "Column",
    "GROUND_TRUTH_EVADERS",
    "GROUND_TRUTH_SOLVERS",
    "GroundTruth",
    "Study",
    "adversary_sweep",
    "ground_truth",
    "search_turns",
    "worst_case",
]

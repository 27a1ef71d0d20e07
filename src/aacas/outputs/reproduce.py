"""``aacas reproduce``: the paper's twelve sweeps, Table I, figures, data files, a report."""

from __future__ import annotations

import csv
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import xarray as xr

from aacas.core.atomic import atomic_open, write_file, write_text
from aacas.core.processes import default_workers, process_context
from aacas.engines import numba_available
from aacas.outputs.paper import paper_map
from aacas.plots import failure_map, panel
from aacas.studies import experiments
from aacas.sweeps.analysis import map_differences
from aacas.sweeps.sweep import SweepConfig, run_sweeps

#: Paper figure number of each (test, variant) map.
FIGURE_NUMBERS = {
    ("position", "original"): 5,
    ("position", "convergence"): 6,
    ("position", "radius"): 7,
    ("position", "both"): 8,
    ("velocity", "original"): 10,
    ("velocity", "convergence"): 11,
    ("velocity", "radius"): 12,
    ("velocity", "both"): 13,
}


@dataclass
class Row:
    """One line of the reproduction table."""

    test: str
    case: str
    paper: float
    ours: float
    collisions: int
    goals: int
    timeouts: int
    differing_cells: int | None

    @property
    def difference(self) -> float:
        """Ours minus the paper's, in percentage points."""
        return round(self.ours - self.paper, 10)


@dataclass
class Reproduction:
    """What :func:`reproduce` computed and where it wrote it."""

    datasets: dict[str, xr.Dataset]
    rows: list[Row]
    timings: dict[str, float] = field(default_factory=dict)
    files: list[Path] = field(default_factory=list)


def sweeps() -> list[SweepConfig]:
    """The three sweeps of the paper (12 maps of 2,500 cells)."""
    return [experiments.position_test(), experiments.velocity_test(), experiments.restricted_test()]


def _rows(name: str, ds: xr.Dataset) -> list[Row]:
    key_dim = "variant" if name in ("position", "velocity") else "u_max"
    counts = ds.aacas.counts(key_dim)
    rate = ds.aacas.success_rate(key_dim)
    rows = []
    for key in ds[key_dim].values:
        if name == "restricted":
            paper = experiments.PUBLISHED_RESTRICTED[float(key)]
            map_name = f"restricted_umax_{float(key):g}"
            case = f"u_max={float(key):g}"
        else:
            paper = experiments.PUBLISHED_TABLE1[(name, str(key))]
            map_name = f"{name}_{key}"
            case = str(key)
        published = paper_map(map_name)
        ours_map = ds["collided"].sel({key_dim: key}).values
        differing = None if published is None else len(map_differences(ours_map, published))
        c = counts.sel({key_dim: key})
        rows.append(
            Row(
                name,
                case,
                paper,
                round(float(rate.sel({key_dim: key})) * 100, 10),
                int(c["collisions"]),
                int(c["goals"]),
                int(c["timeouts"]),
                differing,
            )
        )
    return rows


def write_tables(rows: list[Row], out: Path) -> list[Path]:
    """Write ``table1.csv`` and ``table1.md``; return their paths."""
    header = [
        "test",
        "case",
        "paper_%",
        "ours_%",
        "difference_pp",
        "collisions",
        "goals",
        "timeouts",
        "cells_differing_from_figure",
    ]
    csv_path = out / "table1.csv"
    with atomic_open(csv_path, newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for r in rows:
            w.writerow(
                [
                    r.test,
                    r.case,
                    f"{r.paper:.2f}",
                    f"{r.ours:.2f}",
                    f"{r.difference:+.2f}",
                    r.collisions,
                    r.goals,
                    r.timeouts,
                    "" if r.differing_cells is None else r.differing_cells,
                ]
            )
    md = [
        "# Table I reproduced",
        "",
        "Success rate = episodes without a collision / 2,500 (time-outs count as success).",
        "",
        "## Table I (paper-v1)",
        "",
        "| test | original | convergence | radius | both |",
        "|---|---|---|---|---|",
    ]
    for test in ("position", "velocity"):
        cells = [
            f"{r.ours:.2f} (paper {r.paper:.2f}, {r.difference:+.2f})"
            for r in rows
            if r.test == test
        ]
        md.append(f"| {test} | " + " | ".join(cells) + " |")
    md += [
        "",
        "## Restricted control, Fig. 9 (paper-v2, variant both)",
        "",
        "| u_max (rad/s) | ours % | paper % | difference (pp) |",
        "|---|---|---|---|",
    ]
    for r in rows:
        if r.test == "restricted":
            md.append(
                f"| {r.case.split('=')[1]} | {r.ours:.2f} | {r.paper:.2f} | {r.difference:+.2f} |"
            )
    md += [
        "",
        "## Every map",
        "",
        "| test | case | ours % | paper % | collisions | goals | time-outs | "
        "cells differing from the paper's figure |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        diff = "n/a" if r.differing_cells is None else str(r.differing_cells)
        md.append(
            f"| {r.test} | {r.case} | {r.ours:.2f} | {r.paper:.2f} | {r.collisions} | "
            f"{r.goals} | {r.timeouts} | {diff} |"
        )
    md_path = out / "table1.md"
    write_text(md_path, "\n".join(md) + "\n")
    return [csv_path, md_path]


POSITION_MARKS = {"evader": (0.0, 0.0), "goal": (20.0, 0.0), "collision_radius": 2.0}
RESTRICTED_MARKS = {"evader": (0.0, 0.0), "goal": (30.0, 0.0), "collision_radius": 2.0}


@dataclass(frozen=True)
class _Figure:
    """One PNG to draw: a map (``by is None``) or a panel over ``by``."""

    path: Path
    data: xr.Dataset
    dims: tuple[str, str]
    title: str
    marks: dict[str, object] | None
    by: str | None = None
    titles: tuple[str, ...] = ()
    dpi: int = 110


def _figure_jobs(datasets: dict[str, xr.Dataset], rows: list[Row], out: Path) -> list[_Figure]:
    rate = {(r.test, r.case): r.ours for r in rows}
    jobs = []
    for test, dims, marks in (
        ("position", ("pursuer_x", "pursuer_y"), POSITION_MARKS),
        ("velocity", ("evader_speed", "pursuer_speed"), None),
    ):
        ds = datasets[test][["collided", "outcome"]]
        for variant in ds["variant"].values:
            num = FIGURE_NUMBERS[(test, str(variant))]
            ours = rate[(test, str(variant))]
            jobs.append(
                _Figure(
                    out / f"fig{num:02d}_{test}_{variant}.png",
                    ds.sel(variant=variant),
                    dims,
                    f"Fig. {num}: {test} test, {variant}: {ours:.2f} % success",
                    dict(marks) if marks else None,
                )
            )
    ds = datasets["restricted"][["collided", "outcome"]]
    titles = tuple(
        f"u_max = {u:g} rad/s: {rate[('restricted', f'u_max={u:g}')]:.2f} %"
        for u in ds["u_max"].values
    )
    jobs.append(
        _Figure(
            out / "fig09_restricted.png",
            ds,
            ("pursuer_x", "pursuer_y"),
            "Fig. 9: restricted control (paper-v2, variant both)",
            dict(RESTRICTED_MARKS),
            by="u_max",
            titles=titles,
            dpi=90,
        )
    )
    return jobs


def _draw(job: _Figure) -> Path:
    if job.by is None:
        fig = failure_map(job.data, *job.dims, title=job.title, marks=job.marks, y_down=True)
    else:
        fig = panel(
            job.data,
            job.by,
            *job.dims,
            titles=job.titles,
            marks=job.marks,
            suptitle=job.title,
            y_down=True,
        )
    write_file(job.path, lambda tmp: fig.savefig(tmp, dpi=job.dpi))
    plt.close(fig)
    return job.path


@dataclass(frozen=True)
class _NetCDF:
    """One Dataset to write."""

    path: Path
    data: xr.Dataset


def _output(job: _Figure | _NetCDF) -> tuple[Path, str, float]:
    """Write one output; return its path, kind ('figures' or 'io') and CPU seconds."""
    t0 = time.process_time()
    if isinstance(job, _NetCDF):
        write_file(job.path, lambda tmp: job.data.to_netcdf(tmp, engine="h5netcdf"))
        return job.path, "io", time.process_time() - t0
    return _draw(job), "figures", time.process_time() - t0


def write_outputs(
    jobs: list[_Figure | _NetCDF], workers: int = 1
) -> tuple[list[Path], dict[str, float]]:
    """Write figures and data files, over ``workers`` processes; CPU seconds by kind."""
    if workers <= 1:
        done = [_output(job) for job in jobs]
    else:
        # Slowest first: the Fig. 9 panel, then the data files.
        jobs = sorted(
            jobs, key=lambda j: (isinstance(j, _Figure) and j.by is None, isinstance(j, _Figure))
        )
        with ProcessPoolExecutor(workers, mp_context=process_context()) as pool:
            done = list(pool.map(_output, jobs))
    cpu: dict[str, float] = {}
    for _, kind, seconds in done:
        cpu[kind] = cpu.get(kind, 0.0) + seconds
    return [path for path, _, _ in done], cpu


def reproduce(
    out: Path,
    *,
    progress: Callable[[int], None] | None = None,
    figures: bool = True,
    workers: int | None = None,
    engine: str = "auto",
) -> Reproduction:
    """Run the paper's sweeps and write ``table1.*``, ``figures/`` and ``data/`` under ``out``.

    Also writes ``run.json`` (version, timings, episode-steps, configs) and
    ``report.html`` (:mod:`aacas.outputs.report`; the figures just drawn, embedded).

    Timings: ``engine load`` (importing numba and loading the compiled kernels),
    ``simulation`` and ``outputs`` (tables, data files and figures, written
    over the worker processes together) are wall seconds; ``io (CPU)`` and
    ``figures (CPU)`` the CPU seconds spent on each kind of output; ``report``
    the wall seconds of writing the report.

    Args:
        out: output folder.
        progress: called with the number of episodes that just finished.
        figures: draw the figures.
        workers: CPUs to use (default: all): simulation threads (compiled engine) or
            processes (numpy), and processes for the outputs.
        engine: simulation engine (``"auto"``, ``"numpy"`` or ``"numba"``).
    """
    out = Path(out)
    (out / "data").mkdir(parents=True, exist_ok=True)
    workers = default_workers() if workers is None else workers
    timings: dict[str, float] = {}
    if engine != "numpy" and numba_available():
        t0 = time.perf_counter()
        from aacas.engines.compiled import warm_up

        warm_up()
        timings["engine load"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    configs = sweeps()
    results = run_sweeps(configs, workers=workers, progress=progress, engine=engine)
    datasets = {cfg.name: ds for cfg, ds in zip(configs, results, strict=True)}
    timings["simulation"] = time.perf_counter() - t0
    rows = [row for name, ds in datasets.items() for row in _rows(name, ds)]

    t0 = time.perf_counter()
    files = write_tables(rows, out)
    jobs: list[_Figure | _NetCDF] = [
        _NetCDF(out / "data" / f"{name}.nc", ds) for name, ds in datasets.items()
    ]
    if figures:
        (out / "figures").mkdir(parents=True, exist_ok=True)
        jobs += _figure_jobs(datasets, rows, out / "figures")
    paths, cpu = write_outputs(jobs, workers)
    files += paths
    timings["outputs"] = time.perf_counter() - t0
    timings.update({f"{kind} (CPU)": seconds for kind, seconds in cpu.items()})
    files += _write_report(out, datasets, timings)
    return Reproduction(datasets, rows, timings, files)


def _write_report(
    out: Path, datasets: dict[str, xr.Dataset], timings: dict[str, float]
) -> list[Path]:
    """Write ``run.json`` and ``report.html`` (the PNGs already drawn, embedded)."""
    from aacas.outputs import report

    t0 = time.perf_counter()
    configs = {name: str(ds.attrs["config"]) for name, ds in datasets.items()}
    run = report.write_run_file(
        out, timings=timings, episode_steps=episode_steps(datasets), configs=configs
    )
    page = report.write(out, out / "report.html")
    timings["report"] = time.perf_counter() - t0
    return [run, page]


def episode_steps(datasets: dict[str, xr.Dataset]) -> int:
    """Total episode-steps simulated."""
    return int(sum(int(np.sum(ds["steps"].values)) for ds in datasets.values()))

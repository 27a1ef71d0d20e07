"""``aacas reproduce``: the paper's twelve sweeps, Table I, figures, data files, a report.

With more than one CPU the outputs are written by an output process that
:func:`output_process` starts first, before the engine is imported: it imports
xarray, matplotlib and h5netcdf while this process imports the engine and loads its
kernels, and waits while the sweeps run. It then gets the results as numpy arrays
(:class:`~aacas.sweeps.parts.DatasetParts`), makes the Datasets and writes the data
files, the figures (over as many processes as CPUs, forked from it, each taking the
next output to write) and the report. This process imports neither xarray nor
matplotlib; :attr:`Reproduction.datasets` makes each Dataset when it is first read.
"""

from __future__ import annotations

import contextlib
import csv
import importlib
import os
import signal
import sys
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from aacas.core.atomic import (
    atomic_folder,
    atomic_open,
    check_output_folder,
    placed,
    write_file,
    write_netcdf,
    write_text,
)
from aacas.core.processes import default_workers, die_with_parent, process_context

if TYPE_CHECKING:
    from multiprocessing.connection import Connection
    from multiprocessing.sharedctypes import Synchronized

    import xarray as xr

    from aacas.sweeps.parts import DatasetParts
    from aacas.sweeps.sweep import SweepConfig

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


class _Datasets(Mapping[str, "xr.Dataset"]):
    """The sweeps' Datasets, each made from its parts when it is first read."""

    def __init__(
        self, parts: dict[str, DatasetParts], made: dict[str, xr.Dataset] | None = None
    ) -> None:
        self.parts = parts
        self._made = dict(made or {})

    def __getitem__(self, name: str) -> xr.Dataset:
        if name not in self._made:
            self._made[name] = self.parts[name].dataset()
        return self._made[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self.parts)

    def __len__(self) -> int:
        return len(self.parts)


@dataclass
class Reproduction:
    """What :func:`reproduce` computed and where it wrote it."""

    datasets: Mapping[str, xr.Dataset]
    rows: list[Row]
    timings: dict[str, float] = field(default_factory=dict)
    files: list[Path] = field(default_factory=list)


def sweeps() -> list[SweepConfig]:
    """The three sweeps of the paper (12 maps of 2,500 cells)."""
    from aacas.studies import experiments

    return [experiments.position_test(), experiments.velocity_test(), experiments.restricted_test()]


def _rows(name: str, parts: DatasetParts) -> list[Row]:
    """Table I's rows of one sweep, counted from its outcome array."""
    import numpy as np

    from aacas.core.schema import Outcome
    from aacas.outputs.paper import paper_map
    from aacas.studies import experiments
    from aacas.sweeps.maps import map_differences

    key_dim = "variant" if name in ("position", "velocity") else "u_max"
    axis = parts.dims("outcome").index(key_dim)
    outcome = parts.values("outcome")
    rows = []
    for k, key in enumerate(parts.coords[key_dim][1]):
        if name == "restricted":
            paper = experiments.PUBLISHED_RESTRICTED[float(key)]
            map_name = f"restricted_umax_{float(key):g}"
            case = f"u_max={float(key):g}"
        else:
            paper = experiments.PUBLISHED_TABLE1[(name, str(key))]
            map_name = f"{name}_{key}"
            case = str(key)
        ours = np.take(outcome, k, axis=axis)
        collided = ours == int(Outcome.COLLISION)
        done = ours >= 0
        rate = np.sum(done & ~collided) / np.sum(done)
        published = paper_map(map_name)
        differing = None if published is None else len(map_differences(collided, published))
        rows.append(
            Row(
                name,
                case,
                paper,
                round(float(rate) * 100, 10),
                int(np.sum(collided)),
                int(np.sum(ours == int(Outcome.GOAL))),
                int(np.sum(ours == int(Outcome.TIMEOUT))),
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


#: Each test's geometry, as its figures state it.
GEOMETRY = {
    "position": "evader from (0, 0) heading +x to the goal (20, 0); pursuer starts on the grid",
    "velocity": "head-on: evader from (0, 0) to the goal (100, 0); "
    "pursuer from (20, 0), heading -x",
    "restricted": "evader from (0, 0) heading +x to the goal (30, 0); pursuer starts on the grid",
}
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
    y_down: bool = False


@dataclass(frozen=True)
class _Maps:
    """Maps over the same grid, drawn in turn into one figure (:func:`aacas.plots.failure_maps`)."""

    maps: tuple[_Figure, ...]


Job = _Figure | _Maps


def _figure_jobs(
    datasets: Mapping[str, xr.Dataset], rows: list[Row], out: Path, y_down: bool = False
) -> list[Job]:
    """The figures to draw; ``y_down``: the paper's orientation (default: y up)."""
    rate = {(r.test, r.case): r.ours for r in rows}
    jobs: list[Job] = []
    for test, dims, marks in (
        ("position", ("pursuer_x", "pursuer_y"), POSITION_MARKS),
        ("velocity", ("evader_speed", "pursuer_speed"), None),
    ):
        geometry = GEOMETRY[test]
        ds = datasets[test][["collided", "outcome"]]
        maps = []
        for variant in ds["variant"].values:
            num = FIGURE_NUMBERS[(test, str(variant))]
            ours = rate[(test, str(variant))]
            maps.append(
                _Figure(
                    out / f"fig{num:02d}_{test}_{variant}.png",
                    ds.sel(variant=variant),
                    dims,
                    f"Fig. {num}: {test} test, variant {variant}: {ours:.2f} % success\n{geometry}",
                    dict(marks) if marks else None,
                    y_down=y_down,
                )
            )
        jobs.append(_Maps(tuple(maps)))
    ds = datasets["restricted"][["collided", "outcome"]]
    titles = tuple(
        f"evader u_max = {u:g} rad/s: {rate[('restricted', f'u_max={u:g}')]:.2f} %"
        for u in ds["u_max"].values
    )
    jobs.append(
        _Figure(
            out / "fig09_restricted.png",
            ds,
            ("pursuer_x", "pursuer_y"),
            "Fig. 9: restricted control, paper-v2, variant both: the evader's turn rate "
            f"bounded by u_max, the pursuer's not\n{GEOMETRY['restricted']}",
            dict(RESTRICTED_MARKS),
            by="u_max",
            titles=titles,
            dpi=90,
            y_down=y_down,
        )
    )
    return jobs


def _save(fig: Any, path: Path, dpi: int) -> Path:
    return write_file(path, lambda tmp: fig.savefig(tmp, dpi=dpi))


def _draw(job: _Figure) -> Path:
    import matplotlib.pyplot as plt

    from aacas.plots import failure_map, panel

    if job.by is None:
        fig = failure_map(job.data, *job.dims, title=job.title, marks=job.marks, y_down=job.y_down)
    else:
        fig = panel(
            job.data,
            job.by,
            *job.dims,
            titles=job.titles,
            marks=job.marks,
            suptitle=job.title,
            y_down=job.y_down,
        )
    _save(fig, job.path, job.dpi)
    plt.close(fig)
    return job.path


def _draw_maps(job: _Maps) -> list[Path]:
    from aacas.plots import failure_maps

    first = job.maps[0]
    figs = failure_maps(
        ((m.data, m.title) for m in job.maps), *first.dims, marks=first.marks, y_down=first.y_down
    )
    return [_save(fig, m.path, m.dpi) for m, fig in zip(job.maps, figs, strict=True)]


@dataclass(frozen=True)
class _NetCDF:
    """One Dataset to write."""

    path: Path
    data: xr.Dataset


def _output(job: Job | _NetCDF) -> tuple[list[Path], str, float]:
    """Write one output; return its paths, kind ('figures' or 'io') and CPU seconds."""
    t0 = time.process_time()
    if isinstance(job, _NetCDF):
        write_netcdf(job.path, job.data)
        return [job.path], "io", time.process_time() - t0
    paths = _draw_maps(job) if isinstance(job, _Maps) else [_draw(job)]
    return paths, "figures", time.process_time() - t0


Done = tuple[list[Path], str, float]


def _take(jobs: list[Job | _NetCDF], taken: Synchronized[int]) -> dict[int, Done]:
    """Write the next job not yet taken (``taken`` counts them, over processes) until none."""
    done: dict[int, Done] = {}
    while True:
        with taken.get_lock():
            i = taken.value
            if i >= len(jobs):
                return done
            taken.value = i + 1
        done[i] = _output(jobs[i])


def _take_and_send(
    jobs: list[Job | _NetCDF], taken: Synchronized[int], conn: Connection, parent: int
) -> None:
    """A sibling output process: :func:`_take`, then send what it wrote (or its error)."""
    die_with_parent(parent)
    try:
        result: tuple[bool, Any] = (True, _take(jobs, taken))
    except BaseException as exc:  # sent to the process that forked this one, raised there
        result = (False, exc)
    _send(conn, result)


def _send(conn: Connection, result: tuple[bool, Any]) -> None:
    with contextlib.suppress(OSError):  # the other end has gone: no one to tell
        try:
            conn.send(result)
        except OSError:
            raise
        except Exception:  # an error that does not pickle: its text
            conn.send((False, RuntimeError(repr(result[1]))))
    conn.close()


def _receive(conn: Connection, what: str, proc: Any) -> Any:
    """The value another process sent with :func:`_send` (raising the error it sent)."""
    try:
        ok, value = conn.recv()
    except EOFError:
        proc.join()
        raise RuntimeError(
            f"{what} ended (exit status {proc.exitcode}) before it was done"
        ) from None
    if not ok:
        raise value
    return value


def _slowest_first(job: Job | _NetCDF) -> int:
    """The order the outputs are taken in: a panel, the map series, the single maps, data."""
    if isinstance(job, _Figure):
        return 0 if job.by is not None else 2
    return 1 if isinstance(job, _Maps) else 3


def write_outputs(
    jobs: list[Job | _NetCDF], workers: int = 1
) -> tuple[list[Path], dict[str, float]]:
    """Write figures and data files over ``workers`` processes; CPU seconds by kind.

    This process writes too; the others are started from it (forked: they share its
    Datasets), and each process takes the next output that none has taken, the
    slowest first (the Fig. 9 panel, then the map series, then the data files).
    """
    jobs = sorted(jobs, key=_slowest_first)
    done: dict[int, Done] = {}
    helpers = min(workers, len(jobs)) - 1
    if helpers <= 0:
        done = {i: _output(job) for i, job in enumerate(jobs)}
    else:
        ctx = process_context()
        taken = ctx.Value("i", 0)
        started = []
        try:
            for _ in range(helpers):
                receive, send = ctx.Pipe(duplex=False)
                proc = ctx.Process(  # type: ignore[attr-defined]
                    target=_take_and_send,
                    args=(jobs, taken, send, os.getpid()),
                    name="aacas-outputs",
                )
                proc.start()
                send.close()
                started.append((proc, receive))
            done = _take(jobs, taken)
            for proc, receive in started:
                done.update(_receive(receive, "an output process", proc))
                proc.join()
        except BaseException as exc:
            with taken.get_lock():
                taken.value = len(jobs)  # the others take no more
            if not isinstance(exc, Exception):  # stopped (Ctrl-C, SIGTERM): them too
                for proc, _ in started:
                    proc.terminate()
            for proc, _ in started:
                proc.join()
            raise
    cpu: dict[str, float] = {}
    for kind in ("io", "figures"):
        seconds = [s for _, k, s in done.values() if k == kind]
        if seconds:
            cpu[kind] = sum(seconds)
    return [path for i in range(len(jobs)) for path in done[i][0]], cpu


@dataclass(frozen=True)
class _Work:
    """What the outputs are made from: the results, Table I's rows, what to write."""

    out: Path
    parts: dict[str, DatasetParts]
    rows: list[Row]
    figures: bool
    workers: int
    timings: dict[str, float]
    #: Wall seconds of the outputs spent before this work was handed over (Table I).
    started: float
    #: The figures in the paper's orientation, y growing downward.
    y_down: bool = False


def _write(work: _Work) -> tuple[list[Path], dict[str, float], dict[str, xr.Dataset]]:
    """The Datasets, data files, figures, ``run.json`` and report; the timings so far."""
    t0 = time.perf_counter()
    out = work.out
    datasets = {name: parts.dataset() for name, parts in work.parts.items()}
    jobs: list[Job | _NetCDF] = [
        _NetCDF(out / "data" / f"{name}.nc", ds) for name, ds in datasets.items()
    ]
    if work.figures:
        (out / "figures").mkdir(parents=True, exist_ok=True)
        jobs += _figure_jobs(datasets, work.rows, out / "figures", work.y_down)
    files, cpu = write_outputs(jobs, work.workers)
    timings = dict(work.timings)
    timings["outputs"] = work.started + time.perf_counter() - t0
    timings.update({f"{kind} (CPU)": seconds for kind, seconds in cpu.items()})
    files += _write_report(out, work.parts, timings)
    return files, timings, datasets


def _prepare(figures: bool) -> None:
    """Import what the outputs need (in the output process, while the engine loads)."""
    # This process never makes a Dask array: with Dask marked absent here, before
    # xarray is imported (it remembers whether Dask is there), xarray imports neither
    # dask.array (to tell Dask arrays apart, about 0.5 s) nor dask.distributed (to
    # pick a file lock) when it makes and writes the Datasets.
    if "dask" not in sys.modules and "xarray" not in sys.modules:
        sys.modules["dask"] = None  # type: ignore[assignment]
    names = ["xarray", "h5netcdf", "aacas.sweeps.parts", "aacas.outputs.report"]
    for name in [*names, "aacas.plots"] if figures else names:
        importlib.import_module(name)


class _Stopped(BaseException):
    """SIGTERM in the output process: stop, removing any file half written."""


def _stop(signum: int, frame: Any) -> None:
    raise _Stopped()


def _serve(conn: Connection, parent: int, figures: bool) -> None:
    """The output process: import, wait for the work, write it, send back what it wrote.

    Ctrl-C is left to the parent, which stops this process with SIGTERM (then the
    processes it started stop too, and no file is left half written).
    """
    die_with_parent(parent)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _stop)
    try:
        _prepare(figures)
        work = conn.recv()
        files, timings, _ = _write(work)
        result: tuple[bool, Any] = (True, (files, timings))
    except (_Stopped, EOFError):  # stopped, or the parent ended before the outputs
        return
    except BaseException as exc:  # sent to the parent, raised there
        result = (False, exc)
    finally:
        # The work is over: a SIGTERM from now on (the parent stopping this process
        # while it exits) just ends it, without a traceback from its exit handlers.
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _send(conn, result)


class OutputProcess:
    """The process that writes :func:`reproduce`'s outputs (see :func:`output_process`)."""

    def __init__(self, figures: bool = True) -> None:
        ctx = process_context()
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(  # type: ignore[attr-defined]
            target=_serve, args=(child, os.getpid(), figures), name="aacas-outputs"
        )
        self._proc.start()
        child.close()
        self._done = False

    def write(self, work: _Work) -> tuple[list[Path], dict[str, float]]:
        """Hand over the work; wait for the files written and the timings."""
        self._conn.send(work)
        value: tuple[list[Path], dict[str, float]] = _receive(
            self._conn, "the output process", self._proc
        )
        self._done = True
        return value

    def close(self) -> None:
        """End the process: it has ended by itself after its work, else it is stopped.

        A process stopped (SIGTERM) that has not ended within a few seconds is killed:
        its inherited copy of this end of the pipe keeps it from seeing the pipe close,
        so it must not be left waiting on it.
        """
        self._conn.close()
        if not self._done:
            self._proc.terminate()
            self._proc.join(timeout=5.0)
            if self._proc.is_alive():
                self._proc.kill()
        self._proc.join()


@contextmanager
def output_process(
    workers: int | None = None, *, figures: bool = True
) -> Iterator[OutputProcess | None]:
    """Start :func:`reproduce`'s output process now, if it has more than one CPU.

    Start it first, before anything imports the engine, and give it to
    :func:`reproduce` (``outputs``): its imports then overlap the engine's. Without
    one, :func:`reproduce` starts its own. It is stopped when the block ends.

    Args:
        workers: the CPUs :func:`reproduce` will use (default: all); with one there is
            no output process (None).
        figures: whether the figures will be drawn (the process then imports matplotlib).
    """
    workers = default_workers() if workers is None else workers
    if workers <= 1:
        yield None
        return
    proc = OutputProcess(figures)
    try:
        yield proc
    finally:
        proc.close()


def reproduce(
    out: Path,
    *,
    progress: Callable[[int], None] | None = None,
    figures: bool = True,
    workers: int | None = None,
    engine: str = "auto",
    outputs: OutputProcess | None = None,
    y_down: bool = False,
) -> Reproduction:
    """Run the paper's sweeps and write ``table1.*``, ``figures/`` and ``data/`` under ``out``.

    Also writes ``run.json`` (version, timings, episode-steps, configs) and
    ``report.html`` (:mod:`aacas.outputs.report`; the figures just drawn, embedded).

    Timings: ``engine load`` (loading the compiled kernels), ``simulation`` and
    ``outputs`` (tables, Datasets, data files and figures, written over the output
    processes together) are wall seconds; ``io (CPU)`` and ``figures (CPU)`` the
    CPU seconds spent on each kind of output; ``report`` the wall seconds of
    writing the report.

    Args:
        out: output folder.
        progress: called with the number of episodes that just finished.
        figures: draw the figures.
        workers: CPUs to use (default: all): simulation threads (compiled engine) or
            processes (numpy), and processes for the outputs.
        engine: simulation engine (``"auto"``, ``"numpy"`` or ``"numba"``).
        outputs: the output process (:func:`output_process`); by default, with more
            than one CPU, one is started here.
        y_down: draw the maps in the paper's orientation, y growing downward (default:
            up, as every figure of the package).

    Raises:
        ConfigError: ``out`` cannot be written: checked before any work; its files
            are written all or none (:func:`~aacas.core.atomic.atomic_folder`).
    """
    out = Path(out)
    check_output_folder(out, None)
    workers = default_workers() if workers is None else workers
    with ExitStack() as stack:
        if outputs is None:
            outputs = stack.enter_context(output_process(workers, figures=figures))
        from aacas.engines import numba_available
        from aacas.sweeps.sweep import simulate_sweeps

        timings: dict[str, float] = {}
        if engine != "numpy" and numba_available():
            t0 = time.perf_counter()
            from aacas.engines.compiled import warm_up

            warm_up()
            timings["engine load"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        configs = sweeps()
        results = simulate_sweeps(configs, workers=workers, progress=progress, engine=engine)
        parts = {cfg.name: p for cfg, p in zip(configs, results, strict=True)}
        timings["simulation"] = time.perf_counter() - t0

        t0 = time.perf_counter()
        rows = [row for name, p in parts.items() for row in _rows(name, p)]
        with atomic_folder(out) as stage:
            (stage / "data").mkdir()
            files = write_tables(rows, stage)
            work = _Work(
                stage, parts, rows, figures, workers, timings, time.perf_counter() - t0, y_down
            )
            if outputs is not None:
                written, timings = outputs.write(work)
                datasets = _Datasets(parts)
            else:
                written, timings, made = _write(work)
                datasets = _Datasets(parts, made)
    return Reproduction(datasets, rows, timings, placed(files + written, stage, out))


def _write_report(
    out: Path, parts: dict[str, DatasetParts], timings: dict[str, float]
) -> list[Path]:
    """Write ``run.json`` and ``report.html`` (the PNGs already drawn, embedded)."""
    from aacas.outputs import report

    t0 = time.perf_counter()
    configs = {name: str(p.attrs["config"]) for name, p in parts.items()}
    steps = sum(int(p.values("steps").sum()) for p in parts.values())
    run = report.write_run_file(out, timings=timings, episode_steps=steps, configs=configs)
    page = report.write(out, out / "report.html")
    timings["report"] = time.perf_counter() - t0
    return [run, page]


def episode_steps(datasets: Mapping[str, xr.Dataset]) -> int:
    """Total episode-steps simulated."""
    if isinstance(datasets, _Datasets):  # without making the Datasets
        return int(sum(int(p.values("steps").sum()) for p in datasets.parts.values()))
    return int(sum(int(ds["steps"].values.sum()) for ds in datasets.values()))

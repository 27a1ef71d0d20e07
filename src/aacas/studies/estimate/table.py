"""``aacas study probability``: P(collision) and P(loss of well clear) for every planner.

One estimate per row and failure, under the config's encounter distribution, with the
estimator of its ``[estimate]`` table: AACAS ``both`` alone and behind each safety
filter, and each other evader kind the project ships. Each estimate also searches its
most likely failure. Writes ``probability.md`` and ``.csv`` and, for every failure
found, ``ROW-FAILURE.toml`` (replay it with ``aacas simulate``) and ``ROW-FAILURE.png``.
"""

from __future__ import annotations

import csv
import io
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from aacas.core.errors import ConfigError
from aacas.scenario.models import Scenario
from aacas.studies.compare import PLANNERS, Case, planner, with_planner
from aacas.studies.estimate.run import EstimateConfig, EstimateRun, estimate, stall_note

FAILURES: tuple[str, ...] = ("collision", "loss_of_well_clear")


def _filtered(kind: str, label: str, **extra: object) -> Case:
    return Case(
        f"aacas+{kind}",
        f"AACAS (both) + {label}",
        {
            "evader.kind": "aacas",
            "evader.variant": "both",
            "evader.filter": {"kind": kind, **extra},
        },
    )


#: The rows: AACAS both, behind each safety filter, and every other planner.
ROWS: tuple[Case, ...] = (
    PLANNERS[0],
    _filtered("hocbf_distance", "HOCBF (distance)"),
    _filtered("collision_cone", "collision cone"),
    _filtered("velocity_obstacle", "velocity-obstacle filter"),
    _filtered("hj", "HJ filter (capture solver)", solver="capture"),
    *PLANNERS[1:],
)


def row(spec: str) -> Case:
    """The row a name stands for: a name of :data:`ROWS`, or what :func:`planner` takes."""
    by_name = {c.name: c for c in ROWS}
    return by_name[spec] if spec in by_name else planner(spec)


@dataclass(frozen=True)
class Entry:
    """One row and failure of the table."""

    row: Case
    failure: str
    run: EstimateRun


def probability_table(
    scenario: Scenario,
    cfg: EstimateConfig,
    rows: Sequence[Case] = ROWS,
    failures: Sequence[str] = FAILURES,
    *,
    out: Path,
    engine: str = "auto",
    workers: int = 1,
    log: Callable[[str], None] | None = None,
) -> list[Entry]:
    """Every row's estimate of every failure; the simulations logged under ``out``.

    Raises:
        ConfigError: a failure that is not ``collision`` or ``loss_of_well_clear``, or a
            row that does not fit the scenario.
    """
    for f in failures:
        if f not in FAILURES:
            raise ConfigError(f"--failures: {f!r} is not one of {', '.join(FAILURES)}")
    entries: list[Entry] = []
    for r in rows:
        sc = with_planner(scenario, r)
        for f in failures:
            t0 = time.perf_counter()
            one = cfg.model_copy(update={"failure": f})
            run = estimate(
                sc, one, engine=engine, workers=workers, log=out / "evaluations" / f"{r.name}-{f}"
            )
            entries.append(Entry(r, f, run))
            if log is not None:
                e = run.estimate
                log(
                    f"{r.label}, {f.replace('_', ' ')}: P = {e.p:.3g} [{e.low:.3g}, {e.high:.3g}], "
                    f"{e.n_sims:,} simulations, {time.perf_counter() - t0:.0f} s"
                )
    return entries


def markdown(entries: Sequence[Entry], cfg: EstimateConfig, seconds: float) -> str:
    """The table as Markdown: one line per row, a column pair per failure."""
    failures = list(dict.fromkeys(e.failure for e in entries))
    rows = list(dict.fromkeys(e.row.name for e in entries))
    by = {(e.row.name, e.failure): e for e in entries}
    pct = int(round(100 * cfg.confidence))
    head = ["planner"]
    for f in failures:
        name = f.replace("_", " ")
        head += [f"P({name}) [{pct} % interval]", "simulations", "most likely: log-lik."]
    lines = [
        f"# Failure probability by {cfg.method.replace('_', ' ')}, seed {cfg.seed}",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for name in rows:
        cells = [by[(name, failures[0])].row.label]
        for f in failures:
            e = by[(name, f)]
            est, ml = e.run.estimate, e.run.most_likely
            stalled = "*" if stall_note(est) else ""
            cells.append(f"{est.p:.3g} [{est.low:.3g}, {est.high:.3g}]{stalled}")
            cells.append(f"{est.n_sims:,}")
            cells.append("none found" if ml is None or not ml.found else f"{ml.log_likelihood:.2f}")
        lines.append("| " + " | ".join(cells) + " |")
    sims = sum(e.run.simulations for e in entries)
    if any(stall_note(e.run.estimate) for e in entries):
        lines += [
            "",
            "\\* the cross-entropy levels stopped short of margin 0: unbiased, but the "
            "proposal is not focused on the failures.",
        ]
    lines += ["", f"{sims:,} simulations in {seconds:.0f} s."]
    return "\n".join(lines) + "\n"


def write_tables(
    entries: Sequence[Entry], cfg: EstimateConfig, seconds: float, out: Path
) -> list[Path]:
    """``probability.md``, ``probability.csv`` and each found failure's TOML and PNG."""
    from aacas.core.atomic import atomic_folder, placed, write_text
    from aacas.studies.estimate.run import _write

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(
        [
            "planner",
            "failure",
            "p",
            "low",
            "high",
            "std_error",
            "simulations",
            "ess",
            "most_likely_log_likelihood",
            "most_likely_margin",
        ]
    )
    for e in entries:
        est, ml = e.run.estimate, e.run.most_likely
        found = ml is not None and ml.found
        w.writerow(
            [
                e.row.name,
                e.failure,
                repr(est.p),
                repr(est.low),
                repr(est.high),
                repr(est.std_error),
                est.n_sims,
                repr(est.ess),
                repr(ml.log_likelihood) if found and ml else "",
                repr(ml.margin) if found and ml else "",
            ]
        )
    with atomic_folder(out) as stage:
        files = [
            write_text(stage / "probability.md", markdown(entries, cfg, seconds)),
            write_text(stage / "probability.csv", buf.getvalue()),
        ]
        for e in entries:
            sub = stage / f"{e.row.name}-{e.failure}"
            sub.mkdir()
            files += _write(e.run, cfg.model_copy(update={"failure": e.failure}), sub)
    return placed(files, stage, out)

"""``aacas study``: worst case, ground truth and robustness, the studies beyond the paper."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Annotated, Any

import typer

from aacas.cli.common import (
    EngineOption,
    PlainCommand,
    PlainGroup,
    WorkersOption,
    _check_engine,
    _guarded,
    _study_workers,
    console,
)
from aacas.core.atomic import check_output_folder
from aacas.core.errors import ConfigError

study_app = typer.Typer(
    cls=PlainGroup,
    help="Studies beyond the paper: each AACAS variant against stronger adversaries.",
    no_args_is_help=True,
)


@study_app.command("worst-case", cls=PlainCommand)
@_guarded
def study_worst_case(
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("worst-case"),
    n: Annotated[int, typer.Option(min=2, max=500, help="Grid points per axis.")] = 50,
    tests: Annotated[
        str, typer.Option(help="Comma-separated tests: position, velocity.")
    ] = "position,velocity",
    adversaries: Annotated[
        str | None,
        typer.Option(help="Comma-separated adversary names (default: all; see the docs)."),
    ] = None,
    nodes: Annotated[
        int, typer.Option(min=5, max=301, help="U(T)'s and the HJ pursuer's nodes per axis.")
    ] = 91,
    velocity_nodes: Annotated[
        int,
        typer.Option(
            min=5,
            max=301,
            help="The velocity test's tables' nodes per axis (capture-time solver, one "
            "table per speed pair, U(15 s)).",
        ),
    ] = 51,
    evaders: Annotated[
        str | None,
        typer.Option(
            help="Comma-separated rows: aacas:VARIANT, planner names or evader kinds "
            "(module:Class too); default: the four AACAS variants."
        ),
    ] = None,
    workers: WorkersOption = None,
    engine: EngineOption = "auto",
) -> None:
    """Each AACAS variant (or other evader) against each adversary, beside U(T).

    Writes OUT/worst-case.md and .csv (success rates; cells per class against U(T)),
    OUT/worst-case-TEST.nc (per-cell failures) and a PNG per test and variant. The
    position test's HJ-optimal pursuer and U(T) need the [reach] extra; the velocity
    test's read one capture-time table per speed pair (no JAX).
    """
    from aacas.studies import worst_case as studies

    _check_engine(engine)
    check_output_folder(out)
    chosen = [t.strip() for t in tests.split(",") if t.strip()]
    for t in chosen:
        if t not in studies.TESTS:
            raise ConfigError(f"--tests {t}: choose from {', '.join(studies.TESTS)}")
    if not chosen:
        raise ConfigError("--tests: name at least one test")
    by_name = {a.name: a for a in studies.ADVERSARIES}
    picked = list(studies.ADVERSARIES)
    if adversaries is not None:
        names = [a.strip() for a in adversaries.split(",") if a.strip()]
        unknown = [a for a in names if a not in by_name]
        if unknown or not names:
            raise ConfigError(
                f"--adversaries {unknown[0] if unknown else adversaries!r}: choose from "
                + ", ".join(by_name)
            )
        picked = [by_name[a] for a in names]
    variants: list[str] = list(studies.VARIANTS)
    planners: list[Any] = []
    if evaders is not None:
        variants = []
        for row in _planners(evaders, "--evaders"):
            variant = row.values.get("evader.variant")
            if row.values.get("evader.kind") == "aacas" and variant is not None:
                variants.append(str(variant))
            else:
                planners.append(row)
    study = studies.worst_case(
        out,
        n=n,
        tests=chosen,
        variants=variants,
        planners=planners,
        adversaries=picked,
        nodes=nodes,
        velocity_nodes=velocity_nodes,
        engine=engine,
        workers=_study_workers(workers),
        log=lambda line: console.print(line, highlight=False),
    )
    console.print(
        f"wrote {', '.join(str(p) for p in study.files[:2])} and the maps", highlight=False
    )


@study_app.command("ground-truth", cls=PlainCommand)
@_guarded
def study_ground_truth(
    n: Annotated[int, typer.Option(min=2, max=500, help="Grid points per axis.")] = 50,
    nodes: Annotated[int, typer.Option(min=5, max=301, help="Value tables' nodes per axis.")] = 91,
    budget: Annotated[int, typer.Option(min=1, help="Simulations per cell.")] = 1500,
    band: Annotated[
        float,
        typer.Option(min=0.0, help="Grid-error band (m): cells with |V| <= band are not judged."),
    ] = 0.25,
    solver: Annotated[
        str,
        typer.Option(
            help="Tables: hj_reachability (JAX, the closed-loop set B, T = 4.75 s) or "
            "capture (compiled; judged against U(T), any horizon)."
        ),
    ] = "hj_reachability",
    horizon: Annotated[
        float, typer.Option(min=0.0, help="T (s): the tables' horizon and the episodes' length.")
    ] = 4.75,
    workers: WorkersOption = None,
    engine: EngineOption = "auto",
) -> None:
    """Falsification held against HJ ground truth on the position grid.

    Against the HJ-optimal evader, every falsified cell should lie in the evader's
    closed-loop reachable set B (soundness), and the search should find the cells
    inside B (recall); every cell in U(T) should be caught by the HJ-optimal pursuer.
    With --solver capture every law and two searches (cross-entropy, uniform random)
    are held against U(T) itself, at any --horizon.
    """
    from aacas.studies import worst_case as studies

    _check_engine(engine)
    g = studies.ground_truth(
        n=n,
        nodes=nodes,
        budget=budget,
        band=band,
        engine=engine,
        workers=_study_workers(workers),
        solver=solver,
        horizon=horizon,
        log=lambda line: console.print(line, highlight=False),
    )
    if g.solver != "capture":
        console.print(
            f"falsified outside B (beyond {g.band:g} m): {g.sound}; falsified inside B: "
            f"{100 * g.recall:.2f} % of {g.inside} cells; U(T) cells the HJ-optimal pursuer "
            f"catches: {100 * g.caught_in_u:.2f} %; search {g.seconds:.1f} s",
            highlight=False,
        )
        return
    _print_capture_ground_truth(g)


def _print_capture_ground_truth(g: Any) -> None:
    """The capture-solver ground truth: a row per adversary and band, the shares of U(T)."""
    shares = ", ".join(f"{k} {100 * v:.2f} %" for k, v in g.caught.items())
    console.print(
        f"U({g.horizon:g} s): {int((g.value.values <= 0).sum())} cells; the HJ-optimal "
        f"pursuer catches of them: {shares}",
        highlight=False,
    )
    bands = sorted({0.0, 0.25, 0.5, g.band})
    judged = {b: g.judge(b) for b in bands}
    head = " | ".join(f"band {b:g} m: found / inside, outside" for b in bands)
    console.print(f"| adversary | {head} |", highlight=False)
    console.print("|---|" + "---|" * len(bands), highlight=False)
    for name in judged[bands[0]]:
        cells = [
            f"{j[name]['found']} / {j[name]['inside']}, {j[name]['outside']}"
            for j in (judged[b] for b in bands)
        ]
        console.print(f"| {name} | " + " | ".join(cells) + " |", highlight=False)
    console.print(
        f"caught outside U(T) beyond {g.band:g} m by any adversary: {g.sound}; the "
        f"cross-entropy search finds {100 * g.recall:.2f} % of {g.inside} cells inside",
        highlight=False,
    )
    console.print(
        "wall time: " + ", ".join(f"{k} {v:.1f} s" for k, v in g.times.items()), highlight=False
    )


def _pick(option: str, given: str | None, cases: Sequence[Any]) -> list[Any]:
    """The cases named in a comma-separated option (all of them without one)."""
    if given is None:
        return list(cases)
    by_name = {c.name: c for c in cases}
    names = [a.strip() for a in given.split(",") if a.strip()]
    unknown = [a for a in names if a not in by_name]
    if unknown or not names:
        raise ConfigError(
            f"{option} {unknown[0] if unknown else given!r}: choose from " + ", ".join(by_name)
        )
    return [by_name[a] for a in names]


def _controllers(given: str | None, cases: Sequence[Any]) -> list[Any]:
    """``--controllers``: the study's rows by name, or planners and evader kinds."""
    if given is None:
        return list(cases)
    by_name = {c.name: c for c in cases}
    names = [a.strip() for a in given.split(",") if a.strip()]
    if not names:
        raise ConfigError(f"--controllers {given!r}: choose from " + ", ".join(by_name))
    rows = []
    for name in names:
        if name in by_name:
            rows.append(by_name[name])
            continue
        try:
            rows.extend(_planners(name, "--controllers"))
        except ConfigError:
            from aacas.studies.compare import PLANNERS

            raise ConfigError(
                f"--controllers {name!r}: choose from {', '.join(by_name)}, a planner "
                f"({', '.join(p.name for p in PLANNERS)}, aacas:VARIANT) or an evader kind"
            ) from None
    return rows


@study_app.command("robustness", cls=PlainCommand)
@_guarded
def study_robustness(
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("robustness"),
    n: Annotated[int, typer.Option(min=2, max=500, help="Grid points per axis.")] = 50,
    controllers: Annotated[
        str | None,
        typer.Option(
            help="Comma-separated rows (default: all; see the docs), or planners and "
            "evader kinds as for study compare."
        ),
    ] = None,
    conditions: Annotated[
        str | None,
        typer.Option(help="Comma-separated columns (default: all; see the docs)."),
    ] = None,
    repeats: Annotated[
        int | None,
        typer.Option(min=1, max=1000, help="Episodes per start of the random columns."),
    ] = None,
    workers: WorkersOption = None,
    engine: EngineOption = "auto",
) -> None:
    """AACAS and its safety filters with one assumption broken at a time (position test).

    Writes OUT/robustness.md and .csv (success rates with 95 % Wilson intervals,
    goal-reaching, time to goal, infeasible filter steps), OUT/robustness.nc (per-start
    collision shares) and OUT/robustness.png. The HJ filter and the HJ-optimal pursuer
    need the [reach] extra.
    """
    from aacas.studies import robustness

    _check_engine(engine)
    rows = _controllers(controllers, robustness.ROWS)
    cols = _pick("--conditions", conditions, robustness.COLUMNS)
    check_output_folder(out)
    table = robustness.robustness(
        out,
        n=n,
        rows=rows,
        columns=cols,
        repeats=repeats,
        engine=engine,
        workers=_study_workers(workers),
        log=lambda line: console.print(line, highlight=False),
    )
    console.print(
        f"wrote {', '.join(str(p) for p in table.files[:2])} and the maps", highlight=False
    )


def _planners(given: str | None, option: str = "--planners") -> list[Any]:
    """The rows named in ``option`` (all of :data:`compare.PLANNERS` without one)."""
    from aacas.studies import compare

    if given is None:
        return list(compare.PLANNERS)
    names = [a.strip() for a in given.split(",") if a.strip()]
    if not names:
        raise ConfigError(f"{option} {given!r}: name at least one planner")
    rows = []
    for name in names:
        try:
            rows.append(compare.planner(name))
        except ConfigError as exc:
            raise ConfigError(f"{option}: {exc}") from None
    return rows


@study_app.command("compare", cls=PlainCommand)
@_guarded
def study_compare(
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("compare"),
    n: Annotated[int, typer.Option(min=2, max=500, help="Grid points per axis.")] = 50,
    tests: Annotated[
        str, typer.Option(help="Comma-separated tests: position, velocity.")
    ] = "position,velocity",
    planners: Annotated[
        str | None,
        typer.Option(
            help="Comma-separated rows: planner names, aacas:VARIANT, or evader kinds "
            "(module:Class too); default: AACAS both and every comparison planner."
        ),
    ] = None,
    conditions: Annotated[
        str | None,
        typer.Option(help="Comma-separated columns (default: all; see the docs)."),
    ] = None,
    repeats: Annotated[
        int | None,
        typer.Option(min=1, max=1000, help="Episodes per start of the random columns."),
    ] = None,
    budget: Annotated[
        int | None,
        typer.Option(min=1, help="Simulations per start of the falsification column."),
    ] = None,
    nodes: Annotated[
        int, typer.Option(min=5, max=301, help="U(T)'s nodes per axis (capture solver).")
    ] = 91,
    workers: WorkersOption = None,
    engine: EngineOption = "auto",
) -> None:
    """Every planner against every adversary and broken assumption, in one table.

    Writes OUT/compare.md and .csv (success rates with 95 % Wilson intervals,
    goal-reaching, time to goal, minimum separation, loss of well clear; for the
    position test, collisions inside and outside U(T)), OUT/compare-TEST.nc (per-start
    collision shares) and OUT/compare.png (a heat table of planner x condition).
    """
    from aacas.studies import compare

    _check_engine(engine)
    chosen = [t.strip() for t in tests.split(",") if t.strip()]
    for t in chosen:
        if t not in compare.TESTS:
            raise ConfigError(f"--tests {t}: choose from {', '.join(compare.TESTS)}")
    if not chosen:
        raise ConfigError("--tests: name at least one test")
    rows = _planners(planners)
    cols = _pick("--conditions", conditions, compare.CONDITIONS)
    check_output_folder(out)
    table = compare.compare(
        out,
        n=n,
        tests=chosen,
        rows=rows,
        columns=cols,
        repeats=repeats,
        budget=budget,
        nodes=nodes,
        engine=engine,
        workers=_study_workers(workers),
        log=lambda line: console.print(line, highlight=False),
    )
    console.print(
        f"wrote {', '.join(str(p) for p in table.files[:2])}, the data and the heat table "
        f"({table.seconds:.0f} s)",
        highlight=False,
    )


@study_app.command("probability", cls=PlainCommand)
@_guarded
def study_probability(
    config: Annotated[Path, typer.Argument(help="Scenario TOML with an [estimate] table.")],
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("probability"),
    rows: Annotated[
        str | None,
        typer.Option(
            help="Comma-separated rows: aacas, aacas+FILTER, planner names or evader kinds "
            "(default: all; see the docs)."
        ),
    ] = None,
    failures: Annotated[
        str, typer.Option(help="Comma-separated failures: collision, loss_of_well_clear.")
    ] = "collision,loss_of_well_clear",
    method: Annotated[
        str | None,
        typer.Option(help="monte_carlo, cross_entropy or splitting (overrides the file)."),
    ] = None,
    workers: WorkersOption = None,
    engine: EngineOption = "auto",
) -> None:
    """P(collision) and P(loss of well clear) of every planner under one encounter distribution.

    Rows: AACAS (both) alone and behind each safety filter, and every other planner.
    Writes OUT/probability.md and .csv and, per row and failure, a folder with its
    estimate.json and its most likely failure (TOML to replay, PNG). The simulations
    are logged under OUT/evaluations: rerun the same command to resume.
    """
    import time

    from aacas.studies.estimate import table
    from aacas.studies.estimate.run import load

    _check_engine(engine)
    scenario, cfg = load(config, {"method": method} if method else None)
    chosen = (
        list(table.ROWS)
        if rows is None
        else [table.row(s.strip()) for s in rows.split(",") if s.strip()]
    )
    kinds = [f.strip() for f in failures.split(",") if f.strip()]
    if "loss_of_well_clear" in kinds and scenario.well_clear is None:
        raise ConfigError(
            "--failures loss_of_well_clear needs the DAA metrics: add [well_clear] to the config"
        )
    check_output_folder(out)
    t0 = time.perf_counter()
    entries = table.probability_table(
        scenario,
        cfg,
        chosen,
        kinds,
        out=out,
        engine=engine,
        workers=_study_workers(workers),
        log=lambda line: console.print(line, highlight=False, soft_wrap=True),
    )
    seconds = time.perf_counter() - t0
    files = table.write_tables(entries, cfg, seconds, out)
    console.print(
        f"wrote {', '.join(str(p) for p in files[:2])} and each failure's replay ({seconds:.0f} s)",
        highlight=False,
    )

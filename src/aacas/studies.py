"""``aacas study worst-case``: every AACAS variant against every adversary, beside ground truth.

The paper's success rates are rates against one heuristic chaser, the lead-point
pursuer. This study reruns its position and velocity tests against stronger
adversaries from the same start states (every pursuer starts with the paper's
start heading), and writes, per test and variant, the success rate against each one
next to the size of the unavoidable set ``U(T)`` of the same grid:

- pursuit laws (:data:`LAWS`): the paper's lead point, pure pursuit, proportional
  navigation (N = 3 and 4), collision course and the HJ-optimal pursuer;
- searches (:data:`SEARCHES`): a falsification search per cell over the pursuer's
  piecewise-constant turn-rate sequence (cross-entropy at 300 and 1,500 simulations,
  uniform random at 1,500); a cell counts as a failure if any simulation collides.

A cell inside ``U(T)`` is lost whatever the evader does; a cell a strong adversary
catches outside ``U(T)`` is the evader's weakness.
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import xarray as xr

from aacas import experiments
from aacas.errors import ConfigError
from aacas.scenarios import VARIANTS
from aacas.sweep import SweepConfig, run_sweep

#: The paper's pursuer turns at most 2 pi rad/s (gain 2 on a wrapped error).
PAPER_TURN_BOUND = 2.0 * math.pi


@dataclass(frozen=True)
class Adversary:
    """One column of the study: a pursuit law (``pursuer``) or a search (``search``).

    Attributes:
        name: the column key (CSV, file names).
        label: the column title.
        pursuer: fields of the first pursuer (its ``kind`` and parameters) for a law.
        search: the ``[falsify]`` table of a per-cell search.
    """

    name: str
    label: str
    pursuer: Mapping[str, Any] | None = None
    search: Mapping[str, Any] | None = None


LAWS: tuple[Adversary, ...] = (
    Adversary("lead_point", "lead point (paper)", {"kind": "lead_point"}),
    Adversary("pure_pursuit", "pure pursuit", {"kind": "pure_pursuit"}),
    Adversary("pn3", "PN, N = 3", {"kind": "pn", "N": 3.0}),
    Adversary("pn4", "PN, N = 4", {"kind": "pn", "N": 4.0}),
    Adversary("collision_course", "collision course", {"kind": "collision_course"}),
    Adversary("hj_optimal", "HJ-optimal", {"kind": "hj_optimal"}),
)

#: The searched turn sequence: 15 constant turn rates over the episode, within the paper's bound.
TURNS = {"segments": 20, "u_max": PAPER_TURN_BOUND, "duration": 5.0}
SEARCHES: tuple[Adversary, ...] = (
    Adversary("ce300", "falsification, CE, 300", search={"method": "ce", "budget": 300}),
    Adversary("ce1500", "falsification, CE, 1,500", search={"method": "ce", "budget": 1500}),
    Adversary("random1500", "uniform random, 1,500", search={"method": "random", "budget": 1500}),
)

TESTS = ("position", "velocity")


def adversary_sweep(base: SweepConfig, adversary: Adversary) -> SweepConfig:
    """``base`` with its first pursuer steered by ``adversary``'s law, from the same starts.

    A pursuer that starts with ``heading = "aim"`` keeps the paper's start heading
    (``aim_lead`` = the preset's lead) whatever the new kind's own aim.
    """
    if adversary.pursuer is None:
        raise ValueError(f"{adversary.name} is a search, not a pursuit law")
    scenario = base.scenario
    first = scenario.pursuer
    values: dict[str, Any] = {"pursuer.kind": adversary.pursuer["kind"]}
    if adversary.pursuer["kind"] != first.kind:
        if first.heading == "aim":
            values["pursuer.aim_lead"] = float(getattr(first, "lead", 0.0))
    scenario = scenario.with_values(values)
    rest = {f"pursuer.{k}": v for k, v in adversary.pursuer.items() if k != "kind"}
    if rest:
        scenario = scenario.with_values(rest)
    return base.model_copy(update={"scenario": scenario, "name": f"{base.name}, {adversary.name}"})


def test_sweep(test: str, n: int = 50, variants: Sequence[str] = VARIANTS) -> SweepConfig:
    """The paper's ``position`` or ``velocity`` test on an ``n x n`` grid."""
    if test == "position":
        return experiments.position_test(tuple(variants), n)
    if test == "velocity":
        return experiments.velocity_test(tuple(variants), n)
    raise ConfigError(f"test {test!r}: choose from {', '.join(TESTS)}")


@dataclass
class Column:
    """One adversary's results on one test: per-cell failures and the rate per variant."""

    adversary: Adversary
    failed: xr.DataArray
    seconds: float

    def rate(self, variant: str) -> float:
        """Success rate (%) of ``variant``: cells not failed / cells."""
        f = self.failed.sel(variant=variant)
        return float(100.0 * (1.0 - f.mean()))


@dataclass
class Study:
    """The study's results: per test, its columns and the unavoidable set."""

    columns: dict[str, list[Column]] = field(default_factory=dict)
    unavoidable: dict[str, xr.DataArray] = field(default_factory=dict)
    files: list[Path] = field(default_factory=list)


def run_law(
    base: SweepConfig, adversary: Adversary, *, engine: str = "auto", workers: int = 1
) -> Column:
    """Sweep ``base`` against a pursuit law; a cell fails if it ends in a collision."""
    start = time.perf_counter()
    ds = run_sweep(adversary_sweep(base, adversary), engine=engine, workers=workers)
    return Column(adversary, ds["collided"], time.perf_counter() - start)


def run_search(
    base: SweepConfig, adversary: Adversary, *, engine: str = "auto", workers: int = 1
) -> Column:
    """A falsification search per cell of ``base``; a cell fails if any simulation collides."""
    from aacas.falsify import FalsifyConfig, FalsifySweep, falsify_grid

    if adversary.search is None:
        raise ValueError(f"{adversary.name} is a pursuit law, not a search")
    start = time.perf_counter()
    table = {"turns": TURNS, **adversary.search}
    config = FalsifySweep.model_validate(
        {**base.model_dump(), "falsify": FalsifyConfig(**table).model_dump()}
    )
    ds = falsify_grid(config, engine=engine, workers=workers)
    return Column(adversary, ds["falsified"], time.perf_counter() - start)


def worst_case(
    out: Path | None = None,
    *,
    n: int = 50,
    tests: Sequence[str] = TESTS,
    variants: Sequence[str] = VARIANTS,
    adversaries: Sequence[Adversary] | None = None,
    engine: str = "auto",
    workers: int = 1,
    log: Callable[[str], None] = lambda line: None,
) -> Study:
    """Run the study; write ``worst-case.md``, ``worst-case.csv`` and maps to ``out``."""
    chosen = list(adversaries) if adversaries is not None else [*LAWS, *SEARCHES]
    study = Study()
    for test in tests:
        base = test_sweep(test, n, variants)
        cols = []
        for adv in chosen:
            run = run_law if adv.pursuer is not None else run_search
            col = run(base, adv, engine=engine, workers=workers)
            rates = ", ".join(f"{v} {col.rate(v):.2f}" for v in variants)
            log(f"{test}: {adv.label}: {rates} ({col.seconds:.1f} s)")
            cols.append(col)
        study.columns[test] = cols
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        study.files += write_tables(study, out, variants)
    return study


def write_tables(study: Study, out: Path, variants: Sequence[str]) -> list[Path]:
    """``worst-case.csv`` (one row per test, variant and adversary) and ``worst-case.md``."""
    published = experiments.PUBLISHED_TABLE1
    csv_path = out / "worst-case.csv"
    with csv_path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["test", "variant", "adversary", "success_%", "failed_cells", "cells"])
        for test, cols in study.columns.items():
            for v in variants:
                for c in cols:
                    f = c.failed.sel(variant=v)
                    w.writerow(
                        [test, v, c.adversary.name, f"{c.rate(v):.2f}", int(f.sum()), f.size]
                    )
    md = ["# AACAS against stronger adversaries", ""]
    for test, cols in study.columns.items():
        md += [f"## {test} test", ""]
        md.append("| variant | paper | " + " | ".join(c.adversary.label for c in cols) + " |")
        md.append("|---|---|" + "---|" * len(cols))
        for v in variants:
            paper = published.get((test, v))
            cells = [f"{c.rate(v):.2f}" for c in cols]
            md.append(
                f"| {v} | {'' if paper is None else f'{paper:.2f}'} | " + " | ".join(cells) + " |"
            )
        md.append("")
    md_path = out / "worst-case.md"
    md_path.write_text("\n".join(md))
    return [csv_path, md_path]


__all__ = ["LAWS", "SEARCHES", "Adversary", "Column", "Study", "adversary_sweep", "worst_case"]

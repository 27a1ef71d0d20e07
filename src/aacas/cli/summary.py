"""``aacas summary``: a result's rates and statistics; the rate tables ``aacas sweep`` prints."""

from __future__ import annotations

import functools
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Annotated, Any

import typer
from rich import box
from rich.table import Table

from aacas.cli.common import (
    ByOption,
    FormatOption,
    _check_format,
    _guarded,
    _print_fitting,
    console,
)
from aacas.outputs.tables import (
    map_groups,
    map_record,
    rate_fields,
    rate_groups,
    rate_record,
    records_text,
)

_TABLE_COLUMNS = ("n", "success %", "95 % Wilson", "collisions", "goals", "time-outs")


@_guarded
def summary(
    store: Annotated[
        Path,
        typer.Argument(help="Zarr store (or .nc) written by 'aacas sweep' or 'falsify --grid'."),
    ],
    by: ByOption = None,
    fmt: FormatOption = "table",
) -> None:
    """Success rates with Wilson intervals, overall and by any axis.

    --format csv or json prints one record per row (the overall one, then each --by
    axis's) and nothing else on stdout. Of a worst-case map (falsify --grid): the
    cells falsified, with Wilson intervals, and the least robustness found.
    """
    _check_format(fmt)
    from aacas.sweeps.reading import computed
    from aacas.sweeps.results import FALSIFY_GRID, open_result, reading

    result = open_result(store)
    ds = result.dataset()
    if result.kind == FALSIFY_GRID:
        with reading(store):
            _print_map(result, ds, by, fmt)
        return
    with reading(store):  # block by block: memory does not grow with the store
        done, total = computed(ds)
        title = f"{result.name}: {done:,} of {total:,} episodes computed"
        if "repeat" in ds.dims:
            title += f" ({ds.sizes['repeat']:,} repeats per cell)"
        _print_rates(ds, by, title, fmt)
        if fmt == "table":
            _print_statistics(ds)


def _write_records(records: list[dict[str, Any]], names: Sequence[str], fmt: str) -> None:
    """Machine-readable rows on stdout, and nothing else: JSON (a list) or CSV (a header)."""
    sys.stdout.write(records_text(records, names, fmt))
    sys.stdout.flush()


def _cells(r: dict[str, Any]) -> list[str]:
    """Table cells after the label: n, rate, interval (both %) and the three counts."""
    rate, low, high = (float(r[k]) * 100 for k in ("rate", "low", "high"))
    return [
        f"{int(r['episodes']):,}",
        f"{rate:.2f}",
        f"{low:.2f}-{high:.2f}",
        *(f"{int(r[k]):,}" for k in ("collisions", "goals", "timeouts")),
    ]


def _rates_table(group: str | None, rows: list[dict[str, Any]], title: str) -> Table:
    """A compact table (no vertical rules); no cell is ever shortened or wrapped."""
    table = Table(title=title, box=box.SIMPLE_HEAD, pad_edge=False)
    table.add_column(group or "episodes", justify="left", no_wrap=True)
    for col in _TABLE_COLUMNS:
        table.add_column(col, justify="right", no_wrap=True)
    for r in rows:
        table.add_row(str(r["label"]), *_cells(r))
    return table


def _print_rates_lines(group: str | None, rows: list[dict[str, Any]], title: str) -> None:
    """The narrow layout: one soft-wrapped line per row, every value in full."""
    console.print(title, highlight=False, soft_wrap=True)
    for r in rows:
        n, rate, interval, collisions, goals, timeouts = _cells(r)
        label = f"{group} {r['label']}" if group else str(r["label"])
        console.print(
            f"  {label}: {rate} % success of {n} (95 % Wilson {interval}); "
            f"{collisions} collisions, {goals} goals, {timeouts} time-outs",
            highlight=False,
            soft_wrap=True,
        )


def _print_table(group: str | None, rows: list[dict[str, Any]], title: str) -> None:
    _print_fitting(_rates_table(group, rows, title), lambda: _print_rates_lines(group, rows, title))


def _print_rates(
    ds: Any, by: list[str] | None, title: str, fmt: str = "table", brief: bool = False
) -> None:
    """Print the rates overall and by each ``by`` axis as tables, CSV or JSON.

    Args:
        ds: a sweep result.
        by: axes to break the rates down by.
        title: title of the overall table.
        fmt: ``table``, ``csv`` or ``json`` (one record per row of every group).
        brief: print the overall rate as one line instead of a table (``table`` only).
    """
    groups = rate_groups(ds, by)
    if fmt in ("csv", "json"):
        records = [rate_record(group, r) for group, rows in groups for r in rows]
        _write_records(records, rate_fields(records), fmt)
        return
    for group, rows in groups:
        if group is None and brief:
            n, rate, interval, collisions, goals, timeouts = _cells(rows[0])
            console.print(
                f"{title}, {rate} % success (95 % Wilson {interval}); "
                f"{collisions} collisions, {goals} goals, {timeouts} time-outs",
                highlight=False,
                soft_wrap=True,
            )
        else:
            _print_table(group, rows, title if group is None else f"by {group}")


def _print_statistics(ds: Any) -> None:
    """Every rate with its 95 % Wilson interval, then the per-episode variables' statistics.

    Both are read block by block (:mod:`aacas.sweeps.reading`), like the rates.
    """
    from aacas.sweeps.reading import rates, statistics

    rows = []
    for r in rates(ds):
        pct = [float(r[k]) * 100 for k in ("rate", "low", "high")]
        rows.append(
            [str(r["event"]), f"{int(r['count']):,}", f"{pct[0]:.2f}", f"{pct[1]:.2f}-{pct[2]:.2f}"]
        )
    _print_rows("rates (95 % Wilson)", ("event", "episodes", "rate %", "95 % Wilson"), rows)
    rows = []
    for r in statistics(ds):
        unit = f" ({r['units']})" if r["units"] else ""
        cells = [f"{float(r[k]):.3g}" for k in ("mean", "p5", "p50", "p95")]
        rows.append([f"{r['variable']}{unit}", f"{int(r['values']):,}", *cells])
    _print_rows("per episode", ("variable", "n", "mean", "p5", "median", "p95"), rows)


def _print_rows(title: str, columns: Sequence[str], rows: list[list[str]]) -> None:
    """A compact table of ``rows`` (label first), or where it does not fit, a line each."""
    table = Table(title=title, box=box.SIMPLE_HEAD, pad_edge=False)
    table.add_column(columns[0], justify="left", no_wrap=True)
    for col in columns[1:]:
        table.add_column(col, justify="right", no_wrap=True)
    for row in rows:
        table.add_row(*row)

    def lines() -> None:
        console.print(title, highlight=False, soft_wrap=True)
        for label, *cells in rows:
            named = ", ".join(f"{col} {cell}" for col, cell in zip(columns[1:], cells, strict=True))
            console.print(f"  {label}: {named}", highlight=False, soft_wrap=True)

    _print_fitting(table, lines)


def _print_map(result: Any, ds: Any, by: list[str] | None, fmt: str) -> None:
    """A worst-case map's summary: the cells falsified and the least robustness, by axis."""
    from aacas.sweeps.results import MAP_FIELDS

    groups = map_groups(ds, by)
    if fmt in ("csv", "json"):
        records = [map_record(r) for _, rows in groups for r in rows]
        _write_records(records, MAP_FIELDS, fmt)
        return
    search = result.search
    total = int(ds["best_rho"].size)
    title = (
        f"{result.name}: {groups[0][1][0]['cells']:,} of {total:,} cells computed, a "
        f"{search.get('method', '?')} search of {search.get('budget', '?'):,} simulations "
        "each (falsify --grid); rho = min separation - collision radius (m), < 0: a collision"
    )
    for group, rows in groups:
        table = Table(
            title=title if group is None else f"by {group}", box=box.SIMPLE_HEAD, pad_edge=False
        )
        table.add_column(group or "cells", justify="left", no_wrap=True)
        for col in ("n", "falsified", "%", "95 % Wilson", "least rho", "median rho", "sims"):
            table.add_column(col, justify="right", no_wrap=True)
        for r in rows:
            table.add_row(str(r["label"]), *_map_cells(r))
        _print_fitting(table, functools.partial(_print_map_lines, group, rows, table.title))


def _map_cells(r: dict[str, Any]) -> list[str]:
    """A worst-case map row's cells after the label (rates in %)."""
    rate, low, high = (float(r[k]) * 100 for k in ("falsified_rate", "wilson_low", "wilson_high"))
    return [
        f"{int(r['cells']):,}",
        f"{int(r['falsified']):,}",
        f"{rate:.2f}",
        f"{low:.2f}-{high:.2f}",
        f"{float(r['least_rho']):.4g}",
        f"{float(r['median_rho']):.4g}",
        f"{int(r['simulations']):,}",
    ]


def _print_map_lines(group: str | None, rows: list[dict[str, Any]], title: Any) -> None:
    """The narrow layout of a worst-case map's summary: one line per row."""
    console.print(str(title), highlight=False, soft_wrap=True)
    for r in rows:
        n, hit, rate, interval, least, median, sims = _map_cells(r)
        label = f"{group} {r['label']}" if group else str(r["label"])
        console.print(
            f"  {label}: {hit} of {n} cells falsified ({rate} %, 95 % Wilson {interval}); "
            f"least rho {least} m, median {median} m; {sims} simulations",
            highlight=False,
            soft_wrap=True,
        )

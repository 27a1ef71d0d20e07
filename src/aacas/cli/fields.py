"""``aacas list-fields``: the scenario fields a config or an axis can set."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any

import typer
from rich import box
from rich.cells import cell_len
from rich.table import Table

from aacas.cli.common import (
    SetOption,
    _check_format,
    _guarded,
    _load_scenario,
    _parse_sets,
    _print_fitting,
    console,
)
from aacas.core.errors import ConfigError
from aacas.outputs.tables import records_text

#: The keys of a field's record (``--format csv`` and ``json``), in order.
FIELD_RECORD = ("path", "value", "per_episode", "categorical", "bounds", "description")
#: The description column is never narrower than this (else: a line per field).
_DESCRIPTION_MIN = 30


@_guarded
def list_fields(
    config: Annotated[
        Path | None,
        typer.Argument(
            help="Scenario file (optional; TOML, or a scenario.json aacas wrote): list its "
            "fields, with its values."
        ),
    ] = None,
    kind: Annotated[
        list[str] | None,
        typer.Option(
            "--kind",
            help="Show the fields of this evader or pursuer kind (repeatable; a registered "
            "name or module:Class).",
        ),
    ] = None,
    preset_name: Annotated[str, typer.Option("--preset", help="Base preset.")] = "paper-v1",
    filter_kind: Annotated[
        str | None,
        typer.Option(
            "--filter",
            help="Give the evader a safety filter of this kind (hocbf_distance, "
            "collision_cone, hj, velocity_obstacle, or your own) and list its fields too.",
        ),
    ] = None,
    sets: SetOption = None,
    fmt: Annotated[
        str,
        typer.Option(
            "--format",
            help="table, csv or json (csv and json: a record per field with its path, "
            "value, per_episode, categorical, bounds and description, and nothing else).",
        ),
    ] = "table",
) -> None:
    """List the scenario fields a config or an axis can set: units, range, value, description.

    A field name is never shortened: where the table does not fit the terminal, each
    field is a line of its own.
    """
    from aacas.components.base import component, kinds
    from aacas.scenario.fields import scenario_fields

    _check_format(fmt)
    base = _load_scenario(config, preset_name, None)
    if filter_kind is not None:
        base = base.with_values({"evader.filter": {"kind": filter_kind}})
    described = []
    for name in kind or []:
        try:
            comp, role = component("evader", name), "evader"
        except ConfigError:
            comp, role = component("pursuer", name), "pursuer"
        path = "evader.kind" if role == "evader" else "pursuers[0].kind"
        base = base.with_values({path: name})
        described.append(f"{role} kind {name!r}: {comp.describe()}")
    if sets:
        base = base.with_values(_parse_sets(sets))
    specs = scenario_fields(base)
    if fmt != "table":
        sys.stdout.write(records_text([_record(s, fmt) for s in specs], FIELD_RECORD, fmt))
        sys.stdout.flush()
        return
    for line in described:
        console.print(line, highlight=False, soft_wrap=True)
    source = f"preset {preset_name}" if config is None else str(config)
    title = f"scenario fields (values: {source}{', --set' if sets else ''})"
    console.print(title, highlight=False, soft_wrap=True)
    if not kind:
        for role in ("evader", "pursuer"):
            console.print(
                f"{role} kinds: {', '.join(kinds(role))}", highlight=False, soft_wrap=True
            )
    _print_fields(specs)


def _print_fields(specs: list[Any]) -> None:
    """A table, names and values whole and the descriptions wrapped; else a line a field."""
    table = Table(box=box.SIMPLE_HEAD, pad_edge=False)
    for col in ("field", "units", "range", "value", "per episode"):
        longest = max((cell_len(_cells(s)[col]) for s in specs), default=0)
        table.add_column(col, no_wrap=True, min_width=max(longest, cell_len(col)))
    table.add_column("description", overflow="fold", min_width=_DESCRIPTION_MIN)
    for spec in specs:
        table.add_row(*_cells(spec).values(), spec.description)
    natural = console.measure(table, options=console.options.update_width(1_000_000)).maximum
    longest = max([cell_len("description"), *(cell_len(s.description) for s in specs)])
    needed = natural - longest + min(longest, _DESCRIPTION_MIN)

    def lines() -> None:
        for spec in specs:
            cells = _cells(spec)
            parts = [spec.description, f"value {cells['value']}"]
            if cells["range"]:
                parts.append(f"range {cells['range']}")
            parts.append("per episode" if spec.per_episode else "one batch per value")
            console.print(f"{spec.path}: {'; '.join(parts)}", highlight=False, soft_wrap=True)

    _print_fitting(table, lines, width=needed)
    if any(not s.per_episode for s in specs):
        console.print(
            "per episode no: a sweep over the field runs one batch per value",
            highlight=False,
            soft_wrap=True,
        )


def _cells(spec: Any) -> dict[str, str]:
    """The table's cells of a field before its description."""
    return {
        "field": spec.path,
        "units": spec.units,
        "range": spec.range,
        "value": json.dumps(spec.default),
        "per episode": "yes" if spec.per_episode else "no",
    }


def _number(x: float) -> str:
    """``x`` short where that is exact (``1e+06``), else in full (``9007199254740992.0``)."""
    short = f"{x:g}"
    return short if float(short) == x else repr(x)


def _bounds(spec: Any) -> str | None:
    """A number's valid values as an interval, exact, e.g. ``(0, 1000]``; ``None`` for names."""
    if spec.categorical:
        return None
    if spec.bounds is None:
        return "(-inf, inf)"
    (low, low_open), (high, high_open) = spec.bounds
    return f"{'(' if low_open else '['}{_number(low)}, {_number(high)}{')' if high_open else ']'}"


def _record(spec: Any, fmt: str) -> dict[str, Any]:
    """A field as a record: JSON values as they are; CSV cells as JSON text (``"aim"``, 4.0)."""
    record = {
        "path": spec.path,
        "value": spec.default,
        "per_episode": spec.per_episode,
        "categorical": spec.categorical,
        "bounds": _bounds(spec),
        "description": spec.description,
    }
    if fmt == "csv":
        for key in ("value", "per_episode", "categorical"):
            record[key] = json.dumps(record[key])
    return record

"""``aacas list-fields``: the scenario fields a config or an axis can set."""

from __future__ import annotations

import json
from typing import Annotated

import typer
from rich.table import Table

from aacas.cli.common import _guarded, console
from aacas.core.errors import ConfigError


@_guarded
def list_fields(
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
            "collision_cone, hj) and list its fields too.",
        ),
    ] = None,
) -> None:
    """List the scenario fields a config or an axis can set, with units and defaults."""
    from aacas.components.base import component, kinds
    from aacas.scenario.models import preset, scenario_fields

    base = preset(preset_name)
    if filter_kind is not None:
        base = base.with_values({"evader.filter": {"kind": filter_kind}})
    for name in kind or []:
        try:
            comp, role = component("evader", name), "evader"
        except ConfigError:
            comp, role = component("pursuer", name), "pursuer"
        path = "evader.kind" if role == "evader" else "pursuers[0].kind"
        base = base.with_values({path: name})
        console.print(f"{role} kind {name!r}: {comp.describe()}", highlight=False)
    title = f"scenario fields (defaults: {preset_name})"
    if not kind:
        title += "; evader kinds: " + ", ".join(kinds("evader"))
        title += "; pursuer kinds: " + ", ".join(kinds("pursuer"))
    table = Table(title=title)
    for col in ("field", "units", "range", "default", "per episode"):
        table.add_column(col)
    for spec in scenario_fields(base):
        table.add_row(
            spec.path,
            spec.units,
            spec.range,
            json.dumps(spec.default),
            "yes" if spec.per_episode else "no (one batch per value)",
        )
    console.print(table)

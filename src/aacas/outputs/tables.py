"""A result's rates as machine-readable records: the rows of ``--format csv`` and ``json``.

The rates overall and by each of some axes (:func:`rate_groups`; :func:`map_groups` for a
worst-case map), each row as a record of plain numbers (:func:`rate_record`,
:func:`map_record`: rates as fractions, ``None`` where there are no episodes), and the
records as JSON or CSV text (:func:`records_text`). Imports nothing heavy until a group
is read.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Sequence
from typing import Any

from aacas.core.errors import ConfigError

#: Columns of ``--format csv`` and the keys of ``--format json``, in order.
RATE_FIELDS = (
    "by",
    "label",
    "episodes",
    "successes",
    "success_rate",
    "wilson_low",
    "wilson_high",
    "collisions",
    "goals",
    "timeouts",
)
#: Further columns and keys where the result has the DAA metrics (episodes with a loss
#: of well clear, with a near collision; rates as fractions with 95 % Wilson intervals).
METRIC_RATE_FIELDS = tuple(
    f"{e}{k}" for e in ("lowc", "nmac") for k in ("", "_rate", "_low", "_high")
)
#: The keys of a worst-case map's row that are floats (NaN where no cell is computed).
MAP_FLOAT_FIELDS = ("falsified_rate", "wilson_low", "wilson_high", "least_rho", "median_rho")

Groups = list[tuple[str | None, list[dict[str, Any]]]]


def rate_groups(ds: Any, by: Sequence[str] | None) -> Groups:
    """``(axis, rows)``: the overall row (axis ``None``), then the rows of each ``by`` axis.

    The rows are :func:`aacas.sweeps.reading.rate_table`'s, read block by block.

    Raises:
        ConfigError: ``by`` names ``sample`` or a name that is not an axis of ``ds``.
    """
    from aacas.sweeps.reading import rate_table

    groups: Groups = []
    for group in [None, *(by or [])]:
        if group == "sample":
            raise ConfigError("--by sample: not an axis; break samples down by a sampled field")
        try:
            groups.append((group, rate_table(ds, group)))
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
    return groups


def map_groups(ds: Any, by: Sequence[str] | None) -> Groups:
    """A worst-case map's ``(axis, rows)`` (:func:`aacas.sweeps.results.map_table`), as above.

    Raises:
        ConfigError: ``by`` names something that is not a grid axis of the map.
    """
    from aacas.sweeps.results import map_table

    groups: Groups = []
    for group in [None, *(by or [])]:
        try:
            groups.append((group, map_table(ds, group)))
        except ValueError as exc:
            raise ConfigError(f"--by {group}: {exc}") from None
    return groups


def number(value: Any) -> float | None:
    """A float for JSON and CSV: ``None`` for NaN (no episodes, no value)."""
    return None if math.isnan(float(value)) else float(value)


def rate_record(group: str | None, r: dict[str, Any]) -> dict[str, Any]:
    """One machine-readable row: rates as fractions, ``None`` where there are no episodes."""
    out = {
        "by": group,
        "label": str(r["label"]),
        "episodes": int(r["episodes"]),
        "successes": int(r["successes"]),
        "success_rate": number(r["rate"]),
        "wilson_low": number(r["low"]),
        "wilson_high": number(r["high"]),
        "collisions": int(r["collisions"]),
        "goals": int(r["goals"]),
        "timeouts": int(r["timeouts"]),
    }
    for key in METRIC_RATE_FIELDS:
        if key in r:
            out[key] = int(r[key]) if key in ("lowc", "nmac") else number(r[key])
    return out


def rate_fields(records: Sequence[dict[str, Any]]) -> list[str]:
    """The columns of ``records``: :data:`RATE_FIELDS`, then the DAA metrics they hold."""
    return [*RATE_FIELDS, *(k for k in METRIC_RATE_FIELDS if records and k in records[0])]


def map_record(r: dict[str, Any]) -> dict[str, Any]:
    """A worst-case map's row with its floats as :func:`number` gives them."""
    return {k: number(v) if k in MAP_FLOAT_FIELDS else v for k, v in r.items()}


def records_text(records: list[dict[str, Any]], names: Sequence[str], fmt: str) -> str:
    """``records`` as JSON (a list, ``fmt == "json"``) or else CSV (a header, then a line each)."""
    if fmt == "json":
        return json.dumps(records, indent=2) + "\n"
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(names), lineterminator="\n")
    writer.writeheader()
    writer.writerows(records)
    return buffer.getvalue()


__all__ = [
    "MAP_FLOAT_FIELDS",
    "METRIC_RATE_FIELDS",
    "RATE_FIELDS",
    "map_groups",
    "map_record",
    "number",
    "rate_fields",
    "rate_groups",
    "rate_record",
    "records_text",
]

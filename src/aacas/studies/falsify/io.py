"""Files: reading a falsification TOML, writing ``counterexample.toml`` and ``history.nc``."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from aacas.core.atomic import atomic_folder, placed, write_netcdf, write_text
from aacas.core.errors import AacasError, ConfigError
from aacas.scenario.models import Scenario
from aacas.scenario.presets import preset
from aacas.studies.falsify.config import FalsifyConfig
from aacas.studies.falsify.grid import FalsifySweep
from aacas.studies.falsify.searches import FalsifyResult
from aacas.sweeps.sweep import load_toml


def load(
    path: str | Path,
    overrides: Mapping[str, Any] | None = None,
    sets: Mapping[str, Any] | None = None,
) -> Scenario | FalsifySweep:
    """Read a falsification TOML: a scenario or sweep config with a ``[falsify]`` table.

    A file with ``[[axes]]`` is a sweep (:class:`FalsifySweep`); otherwise its top-level
    fields are a scenario over ``preset`` (as ``aacas simulate`` reads it), and the
    result is that :class:`Scenario` (the search config: :func:`load_config`).

    Args:
        path: the file.
        overrides: values for the ``[falsify]`` table (e.g. the command line's
            ``--method``).
        sets: scenario fields to set (``--set``).
    """
    data = load_toml(path)
    table = data.pop("falsify", None)
    if table is None:
        raise ConfigError(f"{path}: no [falsify] table (method, budget, the decision variables)")
    if not isinstance(table, Mapping):
        raise ConfigError(f"falsify = {table!r}: expected a table")
    table = {**table, **(overrides or {})}
    if "axes" in data:
        cfg = FalsifySweep.from_dict({**data, "falsify": table})
        assert isinstance(cfg, FalsifySweep)
        if sets:
            swept = cfg.with_values(sets)
            assert isinstance(swept, FalsifySweep)
            cfg = swept
        return cfg
    name = data.pop("preset", "paper-v1")
    if not isinstance(name, str):
        raise ConfigError(f"preset = {name!r}: expected a preset name")
    scenario = Scenario.from_dict(data, base=preset(name))
    if sets:
        scenario = scenario.with_values(sets)
    FalsifyConfig.from_table(table)
    return scenario


def load_config(path: str | Path, overrides: Mapping[str, Any] | None = None) -> FalsifyConfig:
    """The ``[falsify]`` table of a file, validated (``overrides`` set on top)."""
    table = load_toml(path).get("falsify")
    if table is None:
        raise ConfigError(f"{path}: no [falsify] table (method, budget, the decision variables)")
    if not isinstance(table, Mapping):
        raise ConfigError(f"falsify = {table!r}: expected a table")
    return FalsifyConfig.from_table({**table, **(overrides or {})})


def scenario_toml(scenario: Scenario, base: str = "paper-v1") -> str:
    """The scenario as a TOML config that ``aacas simulate`` reads back to the same scenario.

    Raises:
        AacasError: the text would not read back to ``scenario`` (never expected).
    """
    import tomllib

    data = scenario.model_dump()
    lines = [f"preset = {json.dumps(base)}"]
    tables: list[str] = []
    for key, value in data.items():
        if isinstance(value, dict):
            tables += ["", f"[{key}]", *_toml_pairs(value)]
        elif isinstance(value, list) and value and isinstance(value[0], dict):
            for item in value:
                tables += ["", f"[[{key}]]", *_toml_pairs(item)]
        elif isinstance(value, list):
            lines.append(f"{key} = []")
        elif value is not None:
            lines.append(f"{key} = {_toml_value(value)}")
    text = "\n".join(lines + tables) + "\n"
    parsed = tomllib.loads(text)
    name = parsed.pop("preset")
    if Scenario.from_dict(parsed, base=preset(name)) != scenario:
        raise AacasError("the counterexample does not read back as written (a TOML writer bug)")
    return text


def _toml_pairs(table: Mapping[str, Any]) -> list[str]:
    return [f"{k} = {_toml_value(v)}" for k, v in table.items() if v is not None]


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):  # a nested table (a sensor, a filter) inline
        pairs = ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items() if v is not None)
        return "{ " + pairs + " }" if pairs else "{}"
    raise AacasError(f"cannot write {value!r} as TOML")


def write_outputs(result: FalsifyResult, out: Path) -> list[Path]:
    """Write ``counterexample.toml`` and ``history.nc`` under ``out``; return the paths.

    Both or neither (:func:`~aacas.core.atomic.atomic_folder`).

    Raises:
        ConfigError: ``out`` cannot be written (a file in its way, no space left, ...).
    """
    out = Path(out)
    with atomic_folder(out) as stage:
        files = _write_outputs(result, stage)
    return placed(files, stage, out)


def _write_outputs(result: FalsifyResult, out: Path) -> list[Path]:
    toml = out / "counterexample.toml"
    header = (
        f"# aacas falsify: best rho = {result.best_rho!r} m "
        f"({'falsified' if result.falsified else 'not falsified'}) after "
        f"{result.simulations} simulations; replay with: aacas simulate {toml.name}\n"
    )
    write_text(toml, header + scenario_toml(result.counterexample))
    nc = write_netcdf(out / "history.nc", result.history)
    return [toml, nc]

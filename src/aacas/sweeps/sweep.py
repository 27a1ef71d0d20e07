"""Grids of scenarios: axes over any scenario fields -> batches -> an xarray Dataset.

A sweep is a base :class:`~aacas.scenario.models.Scenario` and a list of axes. Each axis
names a field (a dotted path such as ``pursuer.x``) and its values; the sweep runs
the cartesian product. Fields that may differ per episode (positions, speeds,
gains, ...) become arrays in one batch; fields shared by a batch (variant, laws,
``dt``, ...) run one batch per value.
"""

from __future__ import annotations

import itertools
import json
import math
import re
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    Strict,
    ValidationError,
    field_validator,
    model_validator,
)

from aacas.core import args
from aacas.core.errors import ConfigError
from aacas.core.sampling import Method, unit_points
from aacas.core.schema import AGENT_DIM, VARIABLES, result_variables
from aacas.engines import MAX_STEPS, Choice, check_engine_name, choose, simulate
from aacas.scenario.build import build_setup
from aacas.scenario.fields import field_spec
from aacas.scenario.models import Scenario, format_validation_error
from aacas.scenario.paths import canonical, parse_path
from aacas.scenario.presets import preset
from aacas.scenario.setup import GameSetup
from aacas.sweeps.parts import PER_AGENT, DatasetParts, Labelled
from aacas.sweeps.parts import describe as describe  # the name this module always had

if TYPE_CHECKING:
    import xarray as xr

AxisValue = float | str | bool | None
#: The dimension along which a sampled sweep's samples lie.
SAMPLE_DIM = "sample"
#: The dimension of a sweep's repeated episodes per cell (``repeats > 1``).
REPEAT_DIM = "repeat"
#: The most repeats per cell.
MAX_REPEATS = 10**6
#: The most episodes a sweep may have.
MAX_EPISODES = 10**9
#: The most episode-steps a sweep may hold in memory (``run_sweep``; a store has no limit).
MAX_EPISODE_STEPS = 10**10
#: Names an axis may not take: result variables, the store's own arrays, path names.
RESERVED_NAMES = frozenset(
    {
        *VARIABLES,
        AGENT_DIM,
        SAMPLE_DIM,
        REPEAT_DIM,
        "tile",
        "tile_done",
        "tile_sha256",
        "tile_variable",
    }
    | {"sha256", ".", "..", "zarr.json"}
)
_Float = Annotated[float, Strict()]
_Count = Annotated[int, Strict(), Field(ge=0)]


class Axis(BaseModel):
    """One swept axis: a scenario field and its values.

    Give the values either explicitly (``values``), as ``linspace = [start, stop,
    num]`` (both ends included, like ``numpy.linspace``), or, in a sampled sweep, as
    ``range = [low, high]`` to draw the field's values by the sweep's ``sampling``.
    ``also`` lists further fields set to the same value at each point (e.g. clamp
    both agents' ``u_max``).
    """

    model_config = ConfigDict(
        extra="forbid", frozen=True, allow_inf_nan=False, ser_json_inf_nan="constants"
    )

    field: str
    name: str | None = Field(None, description="dimension name (default: field with '_' for '.')")
    values: list[AxisValue] | None = None
    linspace: tuple[_Float, _Float, _Count] | None = None
    range: tuple[_Float, _Float] | None = None
    also: list[str] = Field(default_factory=list)

    def __init__(self, **data: Any) -> None:
        try:
            super().__init__(**data)
        except ValidationError as exc:
            field = data.get("field")
            where = f"axis {field}" if isinstance(field, str) else "axis"
            raise ConfigError(f"{where}: {format_validation_error(exc, model=Axis)}") from None

    @field_validator("name")
    @classmethod
    def _name(cls, value: str | None) -> str | None:
        if value is not None:
            _check_dim(value)
        return value

    @field_validator("field")
    @classmethod
    def _field_path(cls, value: str) -> str:
        parse_path(value)  # a path's form; the sweep checks it names a field
        return value

    @field_validator("also")
    @classmethod
    def _also_paths(cls, value: list[str]) -> list[str]:
        for path in value:
            parse_path(path)
        return value

    @model_validator(mode="after")
    def _also_distinct(self) -> Axis:
        seen = {canonical(self.field)}
        for path in self.also:
            if canonical(path) in seen:
                raise ValueError(f"also: {path} is set twice by this axis")
            seen.add(canonical(path))
        return self

    @model_validator(mode="after")
    def _one_source(self) -> Axis:
        given = [k for k in ("values", "linspace", "range") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError("give exactly one of 'values', 'linspace' or 'range'")
        if self.range is not None and not self.range[0] < self.range[1]:
            raise ValueError(f"range needs low < high, got {list(self.range)}")
        if self.linspace is not None and self.linspace[2] < 2:
            raise ValueError(f"linspace needs at least 2 points, got {self.linspace[2]}")
        if self.linspace is not None and self.linspace[0] == self.linspace[1]:
            raise ValueError(f"linspace needs start != stop, got {list(self.linspace)}")
        if self.linspace is not None and self.linspace[2] > MAX_EPISODES:
            raise ValueError(
                f"linspace asks for {self.linspace[2]:,} points, more than {MAX_EPISODES:,}"
            )
        if self.name is None:
            _check_dim(self.dim)
        if self.values is not None and len(self.values) < 2:
            raise ValueError(f"an axis needs at least 2 values, got {len(self.values)}")
        if self.values is not None and len(set(map(_value_key, self.values))) != len(self.values):
            raise ValueError("axis values repeat (0.0 and -0.0, or 1 and 1.0, are one value)")
        return self

    @property
    def dim(self) -> str:
        """The Dataset dimension name (default: the field with ``_`` for ``.``, ``[``, ``]``)."""
        return self.name or re.sub(r"[.\[\]]+", "_", self.field).strip("_")

    @property
    def fields(self) -> list[str]:
        """Every field this axis sets."""
        return [self.field, *self.also]

    @property
    def count(self) -> int:
        """Number of grid values (2, the range's ends, for a sampled axis)."""
        if self.linspace is not None:
            return self.linspace[2]
        return len(self.values) if self.values is not None else 2

    def check_points(self) -> list[AxisValue]:
        """The values to validate against the field: a linspace's ends, or every value."""
        if self.linspace is not None:
            return [float(self.linspace[0]), float(self.linspace[1])]
        return self.points()

    def per_episode(self, scenario: Scenario) -> bool:
        """True if the axis varies within a batch of ``scenario``."""
        return all(field_spec(f, scenario).per_episode for f in self.fields)

    @property
    def sampled(self) -> bool:
        """True for a ``range`` axis (values drawn by the sweep's sampling)."""
        return self.range is not None

    def points(self) -> list[AxisValue]:
        """The grid values, in order (a sampled axis has none: see ``SweepConfig``)."""
        if self.range is not None:
            return list(self.range)
        if self.linspace is not None:
            start, stop, num = self.linspace
            return [float(v) for v in np.linspace(start, stop, num)]
        assert self.values is not None
        return list(self.values)


class Sampling(BaseModel):
    """How a sampled sweep draws its ``range`` axes: ``n`` points by ``method``."""

    model_config = ConfigDict(
        extra="forbid", frozen=True, strict=True, ser_json_inf_nan="constants"
    )

    method: Method = "sobol"
    n: int = Field(gt=0, le=MAX_EPISODES, description="number of sample points")
    seed: int = Field(0, ge=0, le=2**63 - 1)

    def __init__(self, **data: Any) -> None:
        try:
            super().__init__(**data)
        except ValidationError as exc:
            raise ConfigError(format_validation_error(exc, "sampling", Sampling)) from None


class SweepConfig(BaseModel):
    """A named sweep over a base scenario: a grid, optionally times a set of samples.

    Grid axes (``values``, ``linspace``) become dims; ``range`` axes are sampled
    jointly by ``sampling`` along one more dim, ``sample``, and the same samples are
    used for every grid point. ``repeats > 1`` runs that many episodes per cell along
    a last dim, ``repeat``: each is its own episode (its own index, so its own random
    draws; a deterministic game repeats itself exactly).
    """

    model_config = ConfigDict(extra="forbid", frozen=True, ser_json_inf_nan="constants")

    name: str = "sweep"
    scenario: Scenario = Scenario()
    axes: list[Axis] = Field(min_length=1)
    sampling: Sampling | None = None
    repeats: Annotated[int, Strict()] = Field(
        1, ge=1, le=MAX_REPEATS, description="episodes per cell (a 'repeat' dim when > 1)"
    )

    def __init__(self, **data: Any) -> None:
        try:
            super().__init__(**data)
        except ValidationError as exc:
            raise ConfigError(format_validation_error(exc, model=type(self))) from None

    @field_validator("name")
    @classmethod
    def _one_line(cls, value: str) -> str:
        if not value.strip() or not value.isprintable():
            raise ValueError(f"{value!r}: a sweep's name is one line of printable text")
        return value

    @model_validator(mode="after")
    def _distinct(self) -> SweepConfig:
        dims = [a.dim for a in self.axes]
        if len(set(dims)) != len(dims):
            raise ValueError(f"axis names repeat: {dims}")
        paths = [f for a in self.axes for f in a.fields]
        if len(set(paths)) != len(paths):
            raise ValueError(f"a field is swept twice: {paths}")
        sampled = [a for a in self.axes if a.sampled]
        if sampled and self.sampling is None:
            raise ValueError("range axes need a [sampling] table (method, n, seed)")
        if self.sampling is not None and not sampled:
            raise ValueError("[sampling] needs at least one axis with a range")
        if SAMPLE_DIM in dims:
            raise ValueError(f"{SAMPLE_DIM!r} is reserved for the sample dimension")
        if REPEAT_DIM in dims:
            raise ValueError(f"{REPEAT_DIM!r} is reserved for the repeat dimension")
        canon = [canonical(f) for f in paths]
        if len(set(canon)) != len(canon):
            raise ValueError(f"a field is swept twice: {paths}")
        for axis in self.axes:
            for f in axis.fields:
                spec = field_spec(f, self.scenario)
                if axis.sampled and (spec.categorical or not spec.per_episode):
                    raise ValueError(f"{f} cannot be sampled from a range")
                if axis.linspace is not None and spec.categorical:
                    raise ValueError(f"{f} takes names or flags, not a linspace; give values")
        size = math.prod(self.shape)
        if size > MAX_EPISODES:
            raise ValueError(
                f"the sweep has {size:,} episodes ({' x '.join(map(str, self.shape))}), more "
                f"than {MAX_EPISODES:,}; use fewer axis points or samples"
            )
        self.check_values()
        return self

    @property
    def grid_axes(self) -> list[Axis]:
        """The axes that are dims of the result."""
        return [a for a in self.axes if not a.sampled]

    @property
    def sampled_axes(self) -> list[Axis]:
        """The axes drawn by ``sampling``."""
        return [a for a in self.axes if a.sampled]

    @property
    def dims(self) -> tuple[str, ...]:
        """Dims of the result: the grid axes, ``sample`` if sampled, ``repeat`` if repeated."""
        grid = tuple(a.dim for a in self.grid_axes)
        grid += (SAMPLE_DIM,) if self.sampling is not None else ()
        return grid + ((REPEAT_DIM,) if self.repeats > 1 else ())

    @property
    def shape(self) -> tuple[int, ...]:
        """Shape of the result, one entry per dim."""
        grid = tuple(a.count for a in self.grid_axes)
        grid += (self.sampling.n,) if self.sampling is not None else ()
        return grid + ((self.repeats,) if self.repeats > 1 else ())

    @property
    def metrics(self) -> bool:
        """True if the sweep computes the DAA metrics (its scenario has ``well_clear``)."""
        return self.scenario.well_clear is not None

    @property
    def filtered(self) -> bool:
        """True if the evader has a safety filter (the result has its infeasible steps)."""
        return getattr(self.scenario.evader, "filter", None) is not None

    @property
    def longest_episode(self) -> int:
        """The most steps an episode of the sweep can take (``ceil(t_max / dt)``)."""
        return int(math.ceil(self._extreme("t_max", max) / self._extreme("dt", min)))

    @property
    def episode_steps(self) -> int:
        """An upper estimate of the steps of every episode: size x the longest episode."""
        return self.size * self.longest_episode

    def check_size(self, tile_size: int) -> None:
        """Refuse a sweep whose tiles of ``tile_size`` episodes are too long to run.

        Raises:
            ConfigError: an episode of more than :data:`aacas.engines.MAX_STEPS` steps,
                or a tile of more than :data:`MAX_EPISODE_STEPS` episode-steps.
        """
        steps = self.longest_episode
        if steps > MAX_STEPS:
            raise ConfigError(
                f"t_max / dt = {steps:,} steps per episode, more than {MAX_STEPS:,}; "
                "raise dt or lower t_max"
            )
        tile = min(self.size, tile_size)
        if tile * steps > MAX_EPISODE_STEPS:
            fit = max(1, MAX_EPISODE_STEPS // steps)
            raise ConfigError(
                f"about {tile * steps:,} episode-steps per tile ({tile:,} episodes x {steps:,} "
                f"steps), more than {MAX_EPISODE_STEPS:,}; use --tile-size {fit:,} or less"
            )

    def _extreme(self, path: str, pick: Callable[..., float]) -> float:
        """The largest or smallest value of a numeric field over the sweep."""
        values = [float(self.scenario.get(path))]
        for axis in self.axes:
            if path in map(canonical, axis.fields):
                values += [float(v) for v in axis.check_points() if isinstance(v, int | float)]
        return float(pick(values))

    def samples(self) -> dict[str, np.ndarray]:
        """Values of the sampled axes, ``(n,)`` per axis name (empty for a grid)."""
        if self.sampling is None:
            return {}
        axes = self.sampled_axes
        s = self.sampling
        unit = unit_points(s.method, s.n, len(axes), s.seed)
        out = {}
        for j, axis in enumerate(axes):
            assert axis.range is not None
            low, high = axis.range
            out[axis.dim] = low + (high - low) * unit[:, j]
        return out

    @property
    def size(self) -> int:
        """Number of episodes."""
        return math.prod(self.shape)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SweepConfig:
        """Build from a dict shaped like the TOML file (``preset``, ``scenario``, ``axes``)."""
        if not isinstance(data, Mapping):
            raise ConfigError(f"sweep = {data!r}: expected a table of fields")
        data = dict(data)
        name = data.pop("preset", "paper-v1")
        if not isinstance(name, str):
            raise ConfigError(f"preset = {name!r}: expected a preset name")
        base = preset(name)
        scenario = Scenario.from_dict(data.pop("scenario", {}), base=base)
        try:
            return cls.model_validate({**data, "scenario": scenario})
        except ValidationError as exc:
            raise ConfigError(format_validation_error(exc, model=cls)) from None

    def with_values(self, values: Mapping[str, Any]) -> SweepConfig:
        """A copy with scenario fields set (e.g. from ``--set``); a swept field is refused."""
        swept = {canonical(f) for a in self.axes for f in a.fields}
        for path in args.field_values("values", values):
            if canonical(path) in swept:
                raise ConfigError(f"{path}: an axis sweeps this field; drop the axis or the value")
        return self.model_copy(update={"scenario": self.scenario.with_values(values)})

    @classmethod
    def from_toml(cls, path: str | Path) -> SweepConfig:
        """Read and validate a sweep TOML file."""
        return cls.from_dict(load_toml(path))

    def check_values(self) -> None:
        """Validate every axis value against its field (raises :class:`ConfigError`).

        A sampled axis is checked at both ends of its range.
        """
        for axis in self.axes:
            for value in axis.check_points():
                try:
                    self.scenario.with_values({f: value for f in axis.fields})
                except ConfigError as exc:
                    raise ConfigError(f"axes[{axis.dim}]: {exc}") from None


def load_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file; a missing, unreadable or malformed file raises :class:`ConfigError`."""
    p, text = _read_config(path, "TOML")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: invalid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{p}: invalid TOML: nested too deep") from None


def load_config(path: str | Path) -> dict[str, Any]:
    """A config file by its suffix: ``.json`` (a ``scenario.json`` aacas wrote) or TOML.

    Raises:
        ConfigError: a missing, unreadable or malformed file; a bad JSON file's message
            names its line and column.
    """
    if not isinstance(path, str | Path) or Path(path).suffix.lower() != ".json":
        return load_toml(path)
    p, text = _read_config(path, "JSON")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(
            f"{p}: invalid JSON at line {exc.lineno}, column {exc.colno}: {exc.msg}"
        ) from None
    except RecursionError:
        raise ConfigError(f"{p}: invalid JSON: nested too deep") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{p}: expected a JSON object of fields, got a {type(data).__name__}")
    return data


def _read_config(path: str | Path, kind: str) -> tuple[Path, str]:
    """The text of a config file, checked: it exists, is a regular file, small, UTF-8."""
    if not isinstance(path, str | Path):
        raise ConfigError(f"path = {path!r:.60}: expected a file path (a str or Path)")
    p = Path(path)
    if p.is_dir():
        raise ConfigError(f"config file {p} is a folder, not a {kind} file")
    if not p.exists():
        raise ConfigError(f"config file not found: {p}")
    if not p.is_file():
        raise ConfigError(f"config file {p} is not a regular file (a device, pipe or socket)")
    if p.stat().st_size > MAX_CONFIG_BYTES:
        raise ConfigError(f"config file {p} is larger than {MAX_CONFIG_BYTES:,} bytes")
    try:
        return p, p.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{p}: not UTF-8 text: {exc}") from None
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read: {exc.strerror or exc}") from None


#: The largest config file read (bytes).
MAX_CONFIG_BYTES = 10_000_000


def _value_key(value: AxisValue) -> tuple[str, Any]:
    """An axis value as a key: equal numbers (``0.0``, ``-0.0``; ``1``, ``1.0``) are one."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return (type(value).__name__, value)
    return ("number", float(value) + 0.0)


#: Characters an axis name may not hold: it names a folder of a Zarr store.
_PATH_CHARS = frozenset('/\\:*?"<>|')
#: The longest axis name (bytes of UTF-8): a file name's limit.
MAX_NAME_BYTES = 255


def _check_dim(name: str) -> None:
    r"""Raise ``ValueError`` for a name a result dimension cannot take.

    A dimension names a folder of a Zarr store: it must not be blank, start or end
    with a space, start with ``.``, hold a control character or one of ``/ \ : * ? "
    < > |``, or be longer than 255 bytes.
    """
    if not name.strip():
        raise ValueError("an axis name cannot be blank")
    if "/" in name or "\\" in name:
        raise ValueError(f"axis name {name!r}: no '/' or '\\' allowed")
    bad = sorted({c for c in name if c in _PATH_CHARS or not c.isprintable()})
    if bad:
        raise ValueError(f"axis name {name!r}: no {', '.join(map(repr, bad))} allowed")
    if name != name.strip():
        raise ValueError(f"axis name {name!r}: no leading or trailing space allowed")
    if name.startswith(".") and name not in RESERVED_NAMES:
        raise ValueError(f"axis name {name!r}: cannot start with '.' (a hidden file)")
    if len(name.encode()) > MAX_NAME_BYTES:
        raise ValueError(f"axis name of {len(name.encode())} bytes: at most {MAX_NAME_BYTES}")
    if name in RESERVED_NAMES:
        names = ", ".join(sorted(RESERVED_NAMES))
        raise ValueError(f"axis name {name!r} is reserved (reserved: {names})")


def _column(values: list[AxisValue], path: str, scenario: Scenario) -> np.ndarray:
    """Axis values as an engine column: floats, or objects for names and flags."""
    if field_spec(path, scenario).categorical:
        return np.array(values, dtype=object)
    none = math.inf if path.endswith("u_max") else math.nan
    return np.array([none if v is None or v == "aim" else float(v) for v in values])


def field_units(path: str, scenario: Scenario | None = None) -> str:
    """Units of a scenario field, read from its description (``""`` if none)."""
    return field_spec(path, scenario if scenario is not None else Scenario()).units


@dataclass(frozen=True)
class CellGroup:
    """Cells of a sweep that share every static field: one scenario, per-episode arrays.

    Attributes:
        scenario: the scenario with the group's static values set.
        overrides: per-episode values of the swept per-episode fields.
        cells: flat (C-order) indices of the cells in the sweep's grid.
    """

    scenario: Scenario
    overrides: dict[str, np.ndarray]
    cells: np.ndarray


def cell_groups(config: SweepConfig, cells: np.ndarray | None = None) -> list[CellGroup]:
    """Split result cells (flat C-order indices, default all) into static groups.

    The cells of a group share every static field, so they run as one batch.
    """
    shape = config.shape
    flat = np.arange(config.size) if cells is None else np.asarray(cells, dtype=np.intp)
    index = dict(zip(config.dims, np.unravel_index(flat, shape), strict=True))
    grid = config.grid_axes
    static = [a for a in grid if not a.per_episode(config.scenario)]
    if static:
        keys = np.ravel_multi_index(
            tuple(index[a.dim] for a in static), tuple(len(a.points()) for a in static)
        )
    else:
        keys = np.zeros(len(flat), dtype=np.intp)
    samples = config.samples()
    groups: list[CellGroup] = []
    for key in np.unique(keys):
        rows = np.flatnonzero(keys == key)
        values: dict[str, Any] = {}
        if static:
            combo = np.unravel_index(key, tuple(len(a.points()) for a in static))
            for axis, j in zip(static, combo, strict=True):
                for f in axis.fields:
                    values[f] = axis.points()[int(j)]
        scenario = config.scenario.with_values(values) if values else config.scenario
        overrides = {}
        for axis in config.axes:
            if axis.sampled:
                picked = samples[axis.dim][index[SAMPLE_DIM][rows]]
                for f in axis.fields:
                    overrides[f] = picked
            elif axis.per_episode(config.scenario):
                for f in axis.fields:
                    overrides[f] = _column(axis.points(), f, config.scenario)[index[axis.dim][rows]]
        groups.append(CellGroup(scenario, overrides, flat[rows]))
    return groups


def simulate_groups(
    jobs: list[list[CellGroup]],
    *,
    workers: int = 1,
    progress: Callable[[int], None] | None = None,
    chunk_size: int | None = None,
    engine: str = "auto",
    choices: list[list[Choice]] | None = None,
) -> list[dict[str, np.ndarray]]:
    """Simulate the cell groups of several sweeps, merging compatible batches.

    Each cell is one episode, numbered by its flat index in its sweep's result (with
    repeats, the repeat is the last dim: repeat ``r`` of cell ``c`` is episode
    ``c * repeats + r``), which keys its random draws.

    Groups whose static settings agree (``dt``, collision check, pursuer, obstacle
    count) run as one batch, whichever sweep they come from, so that small sweeps
    share the working batch and the CPUs.

    Args:
        jobs: each sweep's cell groups.
        workers: CPUs to use.
        progress: called with the number of episodes that just finished.
        chunk_size: episodes simulated together (default: the engine's).
        engine: ``"auto"``, ``"numpy"`` or ``"numba"``.
        choices: if given, gets one list per job of the engines that ran its batches.

    Returns:
        For each job, the result variables (``schema.result_variables``) aligned with the
        concatenation of its groups' cells.
    """
    if choices is not None:
        choices[:] = [[] for _ in jobs]
    setups = [
        [build_setup(g.scenario, g.overrides, len(g.cells), episodes=g.cells) for g in job]
        for job in jobs
    ]
    sizes = [[s.n for s in job] for job in setups]
    results: list[dict[str, np.ndarray]] = []
    for job, sz in zip(setups, sizes, strict=True):
        metrics = all(s.well_clear is not None for s in job) and bool(job)
        filtered = all(s.filter is not None for s in job) and bool(job)
        values = {
            k: np.zeros(sum(sz), dtype=dt) for k, dt in result_variables(metrics, filtered).items()
        }
        names = {tuple(s.agent_names()) for s in job}
        if len(names) == 1:  # the same agents in every group: one agent dim
            k = len(next(iter(names)))
            values[PER_AGENT] = np.zeros((sum(sz), k))
        results.append(values)
    batches: dict[tuple[Any, ...], list[tuple[int, int, GameSetup]]] = {}
    for j, job in enumerate(setups):
        for g, setup in enumerate(job):
            batches.setdefault(setup.static_key(), []).append((j, g, setup))
    for members in batches.values():
        merged = GameSetup.concat([m[2] for m in members])
        if choices is not None:
            choice = choose(engine, merged)
            for j in {m[0] for m in members}:
                choices[j].append(choice)
        out = simulate(
            merged, workers=workers, progress=progress, chunk_size=chunk_size, engine=engine
        )
        start = 0
        for j, g, setup in members:
            offset = sum(sizes[j][:g])
            for key in results[j]:
                results[j][key][offset : offset + setup.n] = getattr(out, key)[
                    start : start + setup.n
                ]
            start += setup.n
    return results


def agent_names(config: SweepConfig) -> list[str]:
    """Labels of the ``agent`` dim of a sweep's per-agent results (pursuers, then obstacles)."""
    sc = config.scenario
    return [f"pursuers[{i}]" for i, p in enumerate(sc.pursuers) if p.enabled] + [
        f"obstacles[{k}]" for k in range(len(sc.obstacles))
    ]


def empty_dataset(config: SweepConfig) -> xr.Dataset:
    """The labelled coordinates and attributes of a sweep's result, without data."""
    return empty_parts(config).dataset()


def empty_parts(config: SweepConfig) -> DatasetParts:
    """:func:`empty_dataset` as :class:`~aacas.sweeps.parts.DatasetParts` (no xarray)."""
    sc = config.scenario
    coords: dict[str, Labelled] = {a.dim: _coord(a, sc) for a in config.grid_axes}
    for name, values in config.samples().items():
        axis = next(a for a in config.sampled_axes if a.dim == name)
        coords[name] = ((SAMPLE_DIM,), values, _coord_attrs(axis, sc))
    if config.repeats > 1:
        coords[REPEAT_DIM] = (
            (REPEAT_DIM,),
            np.arange(config.repeats),
            {"long_name": "repeated episode of the cell (own random draws)"},
        )
    attrs = {
        "title": config.name,
        "aacas_version": _version(),
        "config": config.model_dump_json(),
        "scenario": config.scenario.model_dump_json(),
    }
    return DatasetParts(coords, attrs)


def engine_attrs(choices: list[Choice]) -> dict[str, str]:
    """Result attributes: the engine(s) that ran a sweep and why ``auto`` fell back."""
    names = sorted({c.engine for c in choices})
    reasons = sorted({c.reason for c in choices if c.reason is not None})
    attrs = {"engine": "+".join(names)}
    if reasons:
        attrs["engine_reason"] = "; ".join(reasons)
    return attrs


def engine_parts(config: SweepConfig, engine: str) -> list[tuple[dict[str, Any], Choice]]:
    """Before a sweep runs: the engine each group of its cells gets, with the group's values.

    A group is one combination of the values of the static grid axes (an
    ``evader.kind`` axis, say); the per-episode axes' values (all of a grid axis's,
    the smallest and largest sample of a numeric sampled axis) are in every group's
    check, as they are in its batches.

    Raises:
        ConfigError: an unknown engine, or ``numba`` for a group it cannot run.
    """
    check_engine_name(engine)
    sc = config.scenario
    static = [a for a in config.grid_axes if not a.per_episode(sc)]
    samples = config.samples()
    columns: dict[str, np.ndarray] = {}
    for axis in config.axes:
        if axis in static:
            continue
        for f in axis.fields:
            if axis.dim in samples:
                col = np.asarray(samples[axis.dim])
                if col.dtype != object and col.size:
                    col = np.array([col.min(), col.max()])
            else:
                col = _column(axis.points(), f, sc)
            columns[f] = col
    n = max([1, *(len(c) for c in columns.values())])
    overrides = {f: np.resize(c, n) for f, c in columns.items()}
    parts = []
    for combo in itertools.product(*(a.points() for a in static)):
        values = {f: v for a, v in zip(static, combo, strict=True) for f in a.fields}
        scenario = sc.with_values(values) if values else sc
        setup = build_setup(scenario, overrides or None, n)
        shown = {a.dim: v for a, v in zip(static, combo, strict=True)}
        parts.append((shown, choose(engine, setup)))
    return parts


def describe_engines(parts: list[tuple[dict[str, Any], Choice]]) -> str | None:
    """``engine: numba+numpy (numpy for evader_kind = ...: why)``, or ``None`` for numba only."""
    names = sorted({c.engine for _, c in parts})
    fell_back = [(v, c) for v, c in parts if c.reason is not None]
    if not fell_back:
        return None
    if len(names) == 1:
        reasons = sorted({str(c.reason) for _, c in fell_back})
        return f"engine: {names[0]} ({'; '.join(reasons)})"
    by_reason: dict[str, list[str]] = {}
    for values, c in fell_back:
        cell = ", ".join(f"{k} = {v}" for k, v in values.items())
        by_reason.setdefault(str(c.reason), []).append(cell)
    why = "; ".join(f"numpy for {' and '.join(cells)}: {r}" for r, cells in by_reason.items())
    return f"engine: {'+'.join(names)} ({why})"


def dataset_parts(
    config: SweepConfig,
    groups: list[CellGroup],
    values: dict[str, np.ndarray],
    choices: list[Choice],
) -> DatasetParts:
    """A sweep's result (:func:`simulate_groups`'s ``values``) as parts of its Dataset."""
    cells = np.concatenate([g.cells for g in groups])
    parts = empty_parts(config)
    parts.attrs.update(engine_attrs(choices))
    for key, dtype in result_variables(config.metrics, config.filtered).items():
        grid: np.ndarray = np.zeros(config.size, dtype=dtype)
        grid[cells] = values[key]
        parts.variables[key] = (config.dims, grid.reshape(config.shape))
    names = agent_names(config)
    if PER_AGENT in values and values[PER_AGENT].shape[1] == len(names):
        per = np.zeros((config.size, len(names)))
        per[cells] = values[PER_AGENT]
        shape = (*config.shape, len(names))
        parts.per_agent = (
            (*config.dims, AGENT_DIM),
            per.reshape(shape),
            np.array(names, dtype=object),
        )
    return parts


def run_sweeps(
    configs: list[SweepConfig],
    *,
    workers: int = 1,
    progress: Callable[[int], None] | None = None,
    chunk_size: int | None = None,
    engine: str = "auto",
) -> list[xr.Dataset]:
    """Run several sweeps together (compatible batches merged); one Dataset each."""
    parts = simulate_sweeps(
        configs, workers=workers, progress=progress, chunk_size=chunk_size, engine=engine
    )
    return [p.dataset() for p in parts]


def simulate_sweeps(
    configs: list[SweepConfig],
    *,
    workers: int = 1,
    progress: Callable[[int], None] | None = None,
    chunk_size: int | None = None,
    engine: str = "auto",
) -> list[DatasetParts]:
    """:func:`run_sweeps`, each result as the parts of its Dataset (xarray not imported)."""
    if not isinstance(configs, list | tuple):
        raise ConfigError(f"configs = {configs!r:.60}: expected a list of SweepConfig")
    for i, config in enumerate(configs):
        if not isinstance(config, SweepConfig):
            name = "config" if len(configs) == 1 else f"configs[{i}]"
            raise ConfigError(
                f"{name} = {config!r:.60}: expected a SweepConfig "
                "(SweepConfig.from_toml, aacas.experiments)"
            )
    args.whole("workers", workers, 1)
    args.callback("progress", progress)
    if chunk_size is not None:
        args.whole("chunk_size", chunk_size, 1)
    check_engine_name(engine)
    for config in configs:
        config.check_values()
        config.check_size(config.size)
    total = sum(c.episode_steps for c in configs)
    if total > MAX_EPISODE_STEPS:
        raise ConfigError(
            f"about {total:,} episode-steps ({sum(c.size for c in configs):,} episodes), more "
            f"than {MAX_EPISODE_STEPS:,} for one in-memory run; stream it to a Zarr store "
            "(aacas sweep FILE --out NAME.zarr, tile by tile), or use fewer points, a "
            "shorter t_max or a longer dt"
        )
    jobs = [cell_groups(c) for c in configs]
    choices: list[list[Choice]] = []
    values = simulate_groups(
        jobs,
        workers=workers,
        progress=progress,
        chunk_size=chunk_size,
        engine=engine,
        choices=choices,
    )
    return [
        dataset_parts(c, g, v, ch)
        for c, g, v, ch in zip(configs, jobs, values, choices, strict=True)
    ]


def run_sweep(
    config: SweepConfig,
    *,
    workers: int = 1,
    progress: Callable[[int], None] | None = None,
    chunk_size: int | None = None,
    engine: str = "auto",
) -> xr.Dataset:
    """Run every point of the grid and return the labelled outcomes.

    Args:
        config: the sweep.
        workers: CPUs to use: threads for the compiled engine, processes for numpy
            (results do not depend on it).
        progress: called with the number of episodes that just finished.
        chunk_size: episodes simulated together (default: the engine's).
        engine: ``"auto"``, ``"numpy"`` or ``"numba"`` (see :func:`aacas.engines.game.simulate`).

    Returns:
        A Dataset with one dimension per axis and the variables ``collided``,
        ``outcome`` (0 collision, 1 goal, 2 time-out), ``steps``, ``end_time``,
        ``collision_time`` and ``min_separation``; the config in ``attrs``.
    """
    return run_sweeps(
        [config], workers=workers, progress=progress, chunk_size=chunk_size, engine=engine
    )[0]


def _coord_attrs(axis: Axis, scenario: Scenario) -> dict[str, str]:
    attrs = {"field": axis.field, "units": field_units(axis.field, scenario)}
    if axis.also:
        attrs["also"] = json.dumps(axis.also)
    return attrs


def _coord(axis: Axis, scenario: Scenario) -> Labelled:
    pts = axis.points()
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in pts):
        values: Any = np.array(pts, dtype=float)
    else:
        # Object strings: stored as variable-length UTF-8 (a stable Zarr v3 type).
        values = np.array([str(v) for v in pts], dtype=object)
    return (axis.dim,), values, _coord_attrs(axis, scenario)


#: Attributes of the result variables (CF style), from :mod:`aacas.core.schema`.
VARIABLE_ATTRS: dict[str, dict[str, Any]] = {k: v.attrs for k, v in VARIABLES.items()}


def _version() -> str:
    from aacas.core.version import __version__

    return __version__

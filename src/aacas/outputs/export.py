"""``aacas export`` and ``aacas trajectories``: a sweep's episodes as a table, re-simulated paths.

A selection (:func:`select_cells`) picks cells of a result opened with
:func:`~aacas.sweeps.results.open_result`: one cell (``--cell``, as ``aacas replay``
names it), a slice (``--where AXIS=VALUE``, nearest grid value), the cells of one
outcome (``--outcome``), or all of them (``--all``); cells not computed yet are left
out. :func:`episode_table` gives one row per selected cell: its id (the flat index
of the cell in the result, which also keys its random draws), its coordinates and
every per-episode variable (the outcome by name). :func:`resimulate` re-simulates
the selected cells as batches (one per group of cells that share every static
field) with :func:`aacas.record`, as ``aacas replay`` does for one cell, and
:func:`trajectory_table` lays their paths out in long form: one row per cell, time
and agent.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from aacas.core.atomic import atomic_path, write_error
from aacas.core.errors import ConfigError
from aacas.core.schema import Outcome
from aacas.engines import Trajectories, record
from aacas.outputs.replay import outcome_name, parse_cell, pick_cell
from aacas.scenario.build import build_setup
from aacas.scenario.setup import GameSetup
from aacas.sweeps.results import FALSIFY_GRID, MAP_VARIABLES, Result
from aacas.sweeps.sweep import SAMPLE_DIM, cell_groups

#: ``--trajectories`` and ``aacas trajectories`` re-simulate at most this many cells
#: unless ``--limit`` is given.
MAX_TRAJECTORY_CELLS = 500
#: The table formats, by the output file's suffix.
TABLE_FORMATS = (".csv", ".parquet")
#: The extra that installs what Parquet needs.
PARQUET_EXTRA = "aacas[export]"
#: Store bookkeeping, not per-episode values.
_BOOKKEEPING = ("tile_done", "tile_sha256")
#: The outcomes by name.
OUTCOMES = tuple(o.name.lower() for o in Outcome)


@dataclass(frozen=True)
class Selection:
    """Selected cells of a result.

    Attributes:
        cells: flat (C-order) indices of the cells in the result, ascending.
        dims: the result's cell dims.
        described: the cell or slice selected, in words (empty: every cell; the
            outcome is not named).
        skipped: selected cells left out because they are not computed yet.
    """

    cells: np.ndarray
    dims: tuple[str, ...]
    described: str
    skipped: int


def check_table_path(path: Path, option: str = "--out") -> str:
    """The table format of ``path`` (``.csv`` or ``.parquet``), checked before any work.

    Raises:
        ConfigError: another suffix, or Parquet without pandas and pyarrow.
    """
    suffix = path.suffix.lower()
    if suffix not in TABLE_FORMATS:
        raise ConfigError(
            f"{option} {path}: cannot write a table as {suffix or 'a file without a suffix'}; "
            "use .csv or .parquet"
        )
    if suffix == ".parquet":
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise ConfigError(
                f"{option} {path}: writing Parquet needs pyarrow; install it with "
                f"pip install '{PARQUET_EXTRA}'"
            ) from None
    return suffix


def trajectories_path(out: Path) -> Path:
    """Where ``--trajectories`` writes: ``NAME_trajectories.SUFFIX`` beside ``out``."""
    return out.with_name(f"{out.stem}_trajectories{out.suffix}")


def cell_dims(result: Result, ds: Any) -> tuple[str, ...]:
    """The dims of one cell's values: the outcome's (a worst-case map: ``best_rho``'s)."""
    key = MAP_VARIABLES[0] if result.kind == FALSIFY_GRID else "outcome"
    return tuple(str(d) for d in ds[key].dims)


def _nearest_dim(name: str, dims: Sequence[str]) -> str:
    close = difflib.get_close_matches(name, list(dims), n=1, cutoff=0.0)
    return f"; nearest: {close[0]}" if close else ""


def _where_index(ds: Any, dims: Sequence[str], key: str, raw: str) -> int:
    """The index ``--where KEY=RAW`` picks along ``key`` (nearest value; names exactly)."""
    if key not in dims:
        raise ConfigError(
            f"--where {key}: not an axis of this result{_nearest_dim(key, dims)}; "
            f"axes: {', '.join(dims)}"
        )
    n = int(ds.sizes[key])
    if key == SAMPLE_DIM or key not in ds.coords:
        try:
            i = int(raw)
        except ValueError:
            raise ConfigError(f"--where {key}={raw}: expects an index") from None
        if not 0 <= i < n:
            raise ConfigError(f"--where {key}={raw}: out of range 0-{n - 1}")
        return i
    coord = np.asarray(ds[key].values)
    if np.issubdtype(coord.dtype, np.number):
        try:
            target = float(raw)
        except ValueError:
            raise ConfigError(f"--where {key}={raw}: expects a number") from None
        if not np.isfinite(target):
            raise ConfigError(f"--where {key}={raw}: expects a finite number")
        return int(np.argmin(np.abs(coord.astype(float) - target)))
    names = [str(v) for v in coord]
    if raw not in names:
        raise ConfigError(f"--where {key}={raw}: not a value of the axis; values: {names}")
    return names.index(raw)


def _fmt(value: Any) -> str:
    return f"{value:.6g}" if isinstance(value, float) else str(value)


def check_selection_options(
    cell: Sequence[str] | None,
    where: Sequence[str] | None,
    outcome: str | None,
    every: bool,
) -> None:
    """One way to select, before the store is opened.

    Raises:
        ConfigError: none given, ``--all`` or ``--cell`` with another, an unknown outcome.
    """
    given = [
        name
        for name, on in (
            ("--cell", bool(cell)),
            ("--where", bool(where)),
            ("--outcome", outcome is not None),
            ("--all", every),
        )
        if on
    ]
    if not given:
        raise ConfigError("select cells with --cell, --where, --outcome or --all")
    for alone in ("--all", "--cell"):
        if alone in given and len(given) > 1:
            others = ", ".join(g for g in given if g != alone)
            raise ConfigError(f"{alone} selects on its own; drop {others}")
    if outcome is not None and outcome not in OUTCOMES:
        raise ConfigError(f"--outcome {outcome}: choose from {', '.join(OUTCOMES)}")
    for item in where or []:
        for part in item.split(","):
            if part.strip() and "=" not in part:
                raise ConfigError(f"--where expects AXIS=VALUE, got {part!r}")


def select_cells(
    result: Result,
    ds: Any,
    *,
    cell: Sequence[str] | None = None,
    where: Sequence[str] | None = None,
    outcome: str | None = None,
    every: bool = False,
) -> Selection:
    """The cells of ``ds`` (the result's arrays) that ``--cell``/``--where``/``--outcome`` pick.

    Raises:
        ConfigError: a bad selection (:func:`check_selection_options`), an axis the
            result does not have (the nearest one named), a value that is not one of
            the axis's, ``--outcome`` on a worst-case map, or no cell selected.
    """
    check_selection_options(cell, where, outcome, every)
    dims = cell_dims(result, ds)
    shape = tuple(int(ds.sizes[d]) for d in dims)
    keep = np.ones(shape, dtype=bool)
    words: list[str] = []
    if cell:
        spec = parse_cell(cell)
        for key in spec:
            if key not in dims:
                raise ConfigError(
                    f"--cell {key}: not an axis of this result{_nearest_dim(key, dims)}; "
                    f"axes: {', '.join(dims)}"
                )
        key = MAP_VARIABLES[0] if result.kind == FALSIFY_GRID else "outcome"
        picked = pick_cell(ds[[key]].rename({key: "outcome"}) if key != "outcome" else ds, spec)
        keep[:] = False
        keep[tuple(picked.index[d] for d in dims)] = True
        words.append(picked.describe())
    for item in where or []:
        for key, raw in parse_cell([item]).items():
            i = _where_index(ds, dims, key, raw)
            axis = dims.index(key)
            mask = np.zeros(shape[axis], dtype=bool)
            mask[i] = True
            keep &= mask.reshape([-1 if k == axis else 1 for k in range(len(dims))])
            if key == SAMPLE_DIM or key not in ds.coords:
                words.append(f"{key} = {i}")
            else:
                value = ds[key].values[i]
                value = value.item() if hasattr(value, "item") else value
                text = f"{key} = {_fmt(value)}"
                if isinstance(value, float) and not np.isclose(float(raw), value):
                    text += f" (nearest to {raw})"
                words.append(text)
    if result.kind == FALSIFY_GRID:
        if outcome is not None:
            raise ConfigError(
                f"--outcome: {result.path} is a falsify --grid map (one search per cell, "
                "no episode outcomes); select with --where, --cell or --all"
            )
        done = np.asarray(ds["simulations"].values) >= 0
    else:
        codes = np.asarray(ds["outcome"].values)
        done = codes >= 0
        if outcome is not None:
            keep &= codes == OUTCOMES.index(outcome)
    skipped = int((keep & ~done).sum())
    keep &= done
    cells = np.flatnonzero(keep.ravel())
    described = ", ".join(words)
    if cells.size == 0:
        what = ", ".join([*words, *([f"outcome {outcome}"] if outcome else [])])
        what = f" ({what})" if what else ""
        raise ConfigError(f"{result.path}: the selection{what} holds no computed cell")
    return Selection(cells, dims, described, skipped)


def _columns_of(name: str, da: Any, dims: Sequence[str], cells: np.ndarray) -> dict[str, Any]:
    """A variable's values at ``cells``: one column, or one per entry of its trailing dims."""
    n = int(np.prod([da.sizes[d] for d in dims]))
    da = da.transpose(*dims, ...)
    values = np.asarray(da.values).reshape(n, -1)[cells]
    extra = [str(d) for d in da.dims[len(dims) :]]
    if not extra:
        return {name: values[:, 0]}
    labels: list[str] = []
    for index in np.ndindex(*(da.sizes[d] for d in extra)):
        parts = []
        for d, i in zip(extra, index, strict=True):
            coord = da[d].values[i] if d in da.coords else i
            parts.append(str(coord.item() if hasattr(coord, "item") else coord))
        labels.append(f"{name}[{','.join(parts)}]")
    return {label: values[:, k] for k, label in enumerate(labels)}


def episode_table(result: Result, ds: Any, selection: Selection) -> Any:
    """One row per selected cell (a :class:`pandas.DataFrame`).

    Columns: ``cell`` (its flat index in the result), its coordinates (a sampled
    sweep's ``sample`` index and the sampled values), then every per-cell variable
    in the store's order; ``outcome`` by name (``collision``, ``goal``, ``timeout``).
    A variable with more dims (one value per agent, say) has a column per entry,
    ``name[label]``.
    """
    import pandas as pd

    dims = selection.dims
    cells = selection.cells
    index = np.unravel_index(cells, tuple(int(ds.sizes[d]) for d in dims))
    cols: dict[str, Any] = {"cell": cells.astype(np.int64)}
    for d, i in zip(dims, index, strict=True):
        cols[d] = np.asarray(ds[d].values)[i] if d in ds.coords else i.astype(np.int64)
    for name, coord in ds.coords.items():
        name = str(name)
        if name in cols or coord.ndim != 1 or str(coord.dims[0]) not in dims:
            continue  # a sampled sweep's sampled values: one per sample
        cols[name] = np.asarray(coord.values)[index[dims.index(str(coord.dims[0]))]]
    for name, da in ds.data_vars.items():
        name = str(name)
        if name in _BOOKKEEPING or tuple(str(d) for d in da.dims[: len(dims)]) != dims:
            continue
        cols |= _columns_of(name, da, dims, cells)
    if "outcome" in cols and result.kind != FALSIFY_GRID:
        cols["outcome"] = np.array([outcome_name(int(c)) for c in cols["outcome"]], dtype=object)
    return pd.DataFrame(cols)


@dataclass(frozen=True)
class Resimulated:
    """Selected cells re-simulated: their ids, outcomes and trajectories, batch by batch.

    Attributes:
        cells: each batch's cell ids (flat indices in the result), in its episode order.
        outcomes: each batch's replayed outcome codes.
        trajectories: each batch's recorded states, ``(F, B)`` arrays.
    """

    cells: list[np.ndarray]
    outcomes: list[np.ndarray]
    trajectories: list[Trajectories]

    @property
    def count(self) -> int:
        """How many cells were re-simulated."""
        return sum(len(c) for c in self.cells)

    def outcome_of(self) -> dict[int, int]:
        """Each cell's replayed outcome code."""
        return {
            int(c): int(o)
            for cs, os in zip(self.cells, self.outcomes, strict=True)
            for c, o in zip(cs, os, strict=True)
        }


def check_trajectory_count(selection: Selection, limit: int | None, option: str) -> np.ndarray:
    """The cells to re-simulate: all selected ones up to the cap, or the first ``limit``.

    Raises:
        ConfigError: more than :data:`MAX_TRAJECTORY_CELLS` cells and no ``limit``.
    """
    n = len(selection.cells)
    if limit is None:
        if n > MAX_TRAJECTORY_CELLS:
            raise ConfigError(
                f"{option}: the selection holds {n:,} cells, more than the "
                f"{MAX_TRAJECTORY_CELLS} re-simulated without --limit; give --limit N "
                "(the first N cells) or select fewer"
            )
        return selection.cells
    return selection.cells[:limit]


def resimulate(result: Result, cells: np.ndarray) -> Resimulated:
    """Re-simulate ``cells`` of a sweep, keeping every state (:func:`aacas.record`).

    The cells run as one batch per group of cells that share every static field
    (:func:`~aacas.sweeps.sweep.cell_groups`), each episode numbered by its cell's
    flat index, as the sweep and ``aacas replay`` number it.

    Raises:
        ConfigError: a worst-case map (its cells hold searches, not episodes), or a
            result whose config cannot be read.
    """
    if result.kind == FALSIFY_GRID:
        raise ConfigError(
            f"{result.path}: a falsify --grid map holds one search per cell (its best "
            "decision vector), not an episode to re-simulate; trajectories work on a "
            "sweep's cells"
        )
    config = result.sweep_config()
    groups = cell_groups(config, cells)
    batches: dict[tuple[Any, ...], list[tuple[np.ndarray, GameSetup]]] = {}
    for g in groups:
        setup = build_setup(g.scenario, g.overrides, len(g.cells), episodes=g.cells)
        batches.setdefault(setup.static_key(), []).append((g.cells, setup))
    ids: list[np.ndarray] = []
    codes: list[np.ndarray] = []
    trajs: list[Trajectories] = []
    for members in batches.values():
        merged = GameSetup.concat([m[1] for m in members])
        outcomes, traj = record(merged)
        ids.append(np.concatenate([m[0] for m in members]).astype(np.int64))
        codes.append(np.asarray(outcomes.outcome, dtype=np.int64))
        trajs.append(traj)
    return Resimulated(ids, codes, trajs)


def agent_paths(traj: Trajectories) -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]:
    """``(agent, x, y, heading)`` of every agent, ``(F, B)`` arrays.

    Agents are named as ``trajectory.csv``'s columns: ``evader``, ``pursuer``,
    ``pursuer1``, ..., ``obstacle0``, ... (an obstacle's heading is NaN).
    """
    out = [("evader", traj.evader.x, traj.evader.y, traj.evader.heading)]
    for j, p in enumerate(traj.pursuers):
        out.append(("pursuer" if j == 0 else f"pursuer{j}", p.x, p.y, p.heading))
    for k in range(traj.obstacles_x.shape[2]):
        ox, oy = traj.obstacles_x[:, :, k], traj.obstacles_y[:, :, k]
        out.append((f"obstacle{k}", ox, oy, np.full_like(ox, np.nan)))
    return out


def trajectory_table(sim: Resimulated) -> Any:
    """The re-simulated paths in long form (a :class:`pandas.DataFrame`).

    Columns ``cell, t, agent, x, y, heading`` (m, m, rad; t in s), one row per cell,
    recorded time and agent, ordered by cell, then agent, then time.
    """
    import pandas as pd

    parts: list[dict[str, np.ndarray]] = []
    order: dict[str, int] = {}
    for ids, traj in zip(sim.cells, sim.trajectories, strict=True):
        t = np.broadcast_to(traj.t[:, None], traj.evader.x.shape)
        cell = np.broadcast_to(ids[None, :], traj.evader.x.shape)
        alive = ~np.isnan(traj.evader.x)  # NaN after an episode's end
        for agent, x, y, h in agent_paths(traj):
            order.setdefault(agent, len(order))
            m = alive.T
            parts.append(
                {
                    "cell": cell.T[m],
                    "t": t.T[m],
                    "agent": np.full(int(m.sum()), agent, dtype=object),
                    "x": x.T[m],
                    "y": y.T[m],
                    "heading": h.T[m],
                }
            )
    cols = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    rank = np.array([order[a] for a in cols["agent"]], dtype=np.int64)
    sort = np.lexsort((cols["t"], rank, cols["cell"]))
    return pd.DataFrame({k: v[sort] for k, v in cols.items()}).reset_index(drop=True)


def _write_table(frame: Any, path: Path) -> None:
    if path.suffix.lower() == ".parquet":
        frame.to_parquet(path, index=False)
    else:
        frame.to_csv(path, index=False)


def write_tables(tables: Mapping[Path, Any], option: str = "--out") -> list[Path]:
    """Write each table to its path (CSV or Parquet by the suffix), all or none.

    Each is written beside its place and renamed there once every one is written
    (:func:`~aacas.core.atomic.atomic_path`): on failure none is left, and files
    that were there stay as they were.

    Raises:
        ConfigError: a file cannot be written: one line naming it and why.
    """
    from contextlib import ExitStack

    paths = list(tables)
    current = paths[0]
    try:
        with ExitStack() as stack:
            for path in paths:
                current = path
                tmp = stack.enter_context(atomic_path(path, parents=True))
                _write_table(tables[path], tmp)
    except OSError as exc:
        raise write_error(current, exc, option) from None
    return paths


def title_counts(codes: Sequence[int]) -> str:
    """E.g. ``340 collision`` or ``12 collision, 30 goal``, by outcome."""
    values, counts = np.unique(np.asarray(codes, dtype=int), return_counts=True)
    return ", ".join(f"{k:,} {outcome_name(int(v))}" for v, k in zip(values, counts, strict=True))


__all__ = [
    "MAX_TRAJECTORY_CELLS",
    "OUTCOMES",
    "Resimulated",
    "Selection",
    "agent_paths",
    "check_selection_options",
    "check_table_path",
    "check_trajectory_count",
    "episode_table",
    "resimulate",
    "select_cells",
    "title_counts",
    "trajectories_path",
    "trajectory_table",
    "write_tables",
]

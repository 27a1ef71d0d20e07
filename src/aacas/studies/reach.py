"""Hamilton-Jacobi read-outs on sweeps (``aacas reach``).

The paper's position geometry, start states in air3d coordinates, the value of
every cell of a sweep, and the map of a fixed evader's closed-loop set.

The tables themselves (the air3d game, its solve, the disk cache and the world <-> air3d
transforms) are :mod:`aacas.core.hj`; this module re-exports them.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import math
from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from aacas.core.errors import ConfigError, first_line
from aacas.core.hj import (
    ACCURACIES,
    DEFAULT_DOMAIN,
    INSTALL_HINT,
    MAX_NODES,
    TWO_PI,
    ReachKey,
    ValueTable,
    cache_dir,
    cache_path,
    closed_loop_set,
    game_key,
    hj_version,
    table_policy,
    to_relative,
    to_world,
    unavoidable_set,
)
from aacas.core.kinematics import Array


def position_geometry(n: int = 50, preset_name: str = "paper-v1") -> Any:
    """The paper's position test without its variant axis: the pursuer's start on an n x n grid.

    The evader starts at the origin heading +x toward (20, 0); the pursuer at
    ``(x_p, y_p)``, x in [0, 20], y in [-10, 10], with the preset's lead-point 'aim'
    heading. Returns a :class:`aacas.sweeps.sweep.SweepConfig`.
    """
    from aacas.scenario.presets import preset
    from aacas.sweeps.sweep import Axis, SweepConfig

    return SweepConfig(
        name="position",
        scenario=preset(preset_name),
        axes=[
            Axis(field="pursuer.x", linspace=(0.0, 20.0, n)),
            Axis(field="pursuer.y", linspace=(-10.0, 10.0, n)),
        ],
    )


def turn_bound(agent: Any, path: str) -> Array:
    """The largest turn rate an agent of a batch can command (rad/s), per episode.

    Its ``u_max``; for a kind that steers by heading also at most ``gain * pi`` (the
    heading controller's largest command); a kind that declares ``unbounded_u_max``
    uses that where ``u_max`` is none.

    Raises:
        ConfigError: an unbounded turn rate (``path`` names the agent).
    """
    u = np.asarray(agent.u_max, dtype=float)
    if agent.component.steers == "heading":
        u = np.minimum(u, np.asarray(agent.gain, dtype=float) * math.pi)
    default = getattr(agent.component, "unbounded_u_max", None)
    if default is not None:
        u = np.where(np.isfinite(u), u, float(default))
    if not np.all(np.isfinite(u)):
        raise ConfigError(
            f"{path}.u_max: unbounded turn rate (kind {agent.kind!r}); the game needs a bound"
        )
    return np.asarray(u)


def start_states(config: Any) -> dict[str, Array]:
    """Every cell's start states (``(size,)`` arrays in the sweep's flat C order).

    Keys: the evader's and the first pursuer's ``x``, ``y``, ``heading``, ``speed``,
    ``u_bound`` (:func:`turn_bound`), prefixed ``evader_`` / ``pursuer_``, and
    ``collision_radius``.
    """
    from aacas.scenario.build import build_setup
    from aacas.sweeps.sweep import cell_groups

    names = ("x", "y", "heading", "speed", "u_bound")
    out = {f"{r}_{k}": np.full(config.size, np.nan) for r in ("evader", "pursuer") for k in names}
    out["collision_radius"] = np.full(config.size, np.nan)
    for group in cell_groups(config):
        setup = build_setup(group.scenario, group.overrides, len(group.cells), episodes=group.cells)
        if not setup.pursuers:
            raise ConfigError("pursuers: the read-out needs a pursuer (none is enabled)")
        for role, agent, path in (
            ("evader", setup.evader, "evader"),
            ("pursuer", setup.pursuers[0], "pursuers[0]"),
        ):
            st = agent.state
            for k, v in (("x", st.x), ("y", st.y), ("heading", st.heading), ("speed", st.speed)):
                out[f"{role}_{k}"][group.cells] = v
            out[f"{role}_u_bound"][group.cells] = turn_bound(agent, path)
        out["collision_radius"][group.cells] = setup.collision_radius
    return out


#: Tables listed one by one in a read-out's attributes (beyond: a count).
LISTED_TABLES = 8
#: Games solved together by the capture-time solver in a read-out.
CAPTURE_CHUNK = 16


def relative_starts(st: dict[str, Array]) -> tuple[Array, Array, Array]:
    """:func:`start_states` as air3d states ``(x, y, psi)`` (:func:`to_relative`)."""
    return to_relative(
        *(st[f"evader_{k}"] for k in ("x", "y", "heading")),
        *(st[f"pursuer_{k}"] for k in ("x", "y", "heading")),
    )


def _games(
    st: dict[str, Array], evader_u_max: float | None, pursuer_u_max: float | None
) -> NDArray[np.float64]:
    """Per start, its game ``(v_e, v_p, ue_max, up_max, R)``: the agents' bounds unless given."""
    n = len(st["evader_x"])
    ue = st["evader_u_bound"] if evader_u_max is None else np.full(n, evader_u_max)
    up = st["pursuer_u_bound"] if pursuer_u_max is None else np.full(n, pursuer_u_max)
    return np.stack(
        [st["evader_speed"], st["pursuer_speed"], ue, up, st["collision_radius"]], axis=1
    )


def readout(
    config: Any,
    *,
    horizon: float = 4.75,
    nodes: int | tuple[int, int, int] = 51,
    domain: tuple[float, float, float, float] | str = DEFAULT_DOMAIN,
    accuracy: str = "medium",
    solver: str = "hj_reachability",
    evader_u_max: float | None = None,
    pursuer_u_max: float | None = None,
    max_tables: int | None = None,
    cache: bool = True,
    table: ValueTable | None = None,
    progress: Callable[[int], AbstractContextManager[Callable[[float], None]]] | None = None,
    cells: NDArray[np.int64] | None = None,
) -> Any:
    """``U(T)`` read at every start state of a sweep: an ``xarray.Dataset`` on its dims.

    ``progress(tables)``, if given, is entered around the solves (or cache reads) of
    the tables; the callback it gives is called with the fraction of a table solved
    as each solve advances (after every solver time step), so its calls add up to 1
    per table (a table read from the cache: one call with 1).

    One table per distinct (speeds, turn bounds, collision radius) among the cells;
    the turn bounds are the agents' (:func:`turn_bound`) unless given. ``domain =
    "auto"`` picks one square domain for all of them from their games and start states
    (:func:`aacas.core.capture.auto_domain`).

    With the capture-time solver the read-out also holds the capture time at the start
    (``capture_time``, s; ``inf`` outside ``U(T)``) and ``judged``: whether optimal
    play from the start stays where the table is trusted (:func:`aacas.core.capture.play`;
    a start that is not judged needs a larger domain). Its games are solved
    :data:`CAPTURE_CHUNK` at a time, any number of them, each table cached as soon as
    its batch is solved; with ``cache``, the finished map is cached too
    (``readout-HASH.nc`` beside the tables, by a hash of the sweep, its tables and its
    start states), so that the same read-out again is one file's read.

    ``cells`` (flat indices in C order) reads only those cells (a part of a large sweep,
    on the domain of the whole) and returns their flat arrays in a dict instead of a
    dataset; it is not cached as a map.

    Returns:
        ``value`` (``V`` at the start, NaN outside the table's domain), ``inside``
        and ``unavoidable`` (inside and ``V <= 0``), with the table parameters in
        the attributes.

    Raises:
        ConfigError: more than ``max_tables`` tables needed (default: 8 for
            ``hj_reachability``, no limit for ``capture``), a bad parameter, an
            unbounded turn rate, or the ``[reach]`` extra missing; with ``table``
            given (read it instead of computing one), cells whose game differs.
    """
    from aacas.sweeps.sweep import empty_dataset

    st = start_states(config)
    if cells is not None:
        st = {k: v[cells] for k, v in st.items()}
    size = len(st["evader_x"])
    unique, inverse = np.unique(
        _games(st, evader_u_max, pursuer_u_max), axis=0, return_inverse=True
    )
    inverse = inverse.reshape(-1)
    limit = max_tables if max_tables is not None else (None if solver == "capture" else 8)
    if limit is not None and len(unique) > limit:
        raise ConfigError(
            f"this sweep needs {len(unique)} value tables (one per speed, turn-bound and "
            f"collision-radius combination); at most {limit} (max_tables)"
        )
    x, y, psi = relative_starts(st)
    if isinstance(domain, str):
        if domain != "auto":
            raise ConfigError(f"domain = {domain!r}: give four numbers or 'auto'")
        from aacas.core.capture import auto_domain

        # from every cell of the sweep, so that a store's tiles share one domain
        full = start_states(config) if cells is not None else st
        fx, fy, _ = relative_starts(full)
        every = _games(full, evader_u_max, pursuer_u_max)
        games = [tuple(float(v) for v in row) for row in np.unique(every, axis=0)]
        domain = auto_domain(fx, fy, games, horizon, nodes)  # type: ignore[arg-type]

    def _read_key(row: NDArray[np.float64]) -> ReachKey:
        ve, vp, ue_, up_, radius = (float(v) for v in row)
        return ReachKey(
            ve,
            vp,
            ue_,
            up_,
            radius,
            horizon,
            nodes=nodes,
            domain=domain,
            accuracy=accuracy,
            solver=solver,
        )

    value = np.full(size, np.nan)
    inside = np.zeros(size, dtype=bool)
    extra: dict[str, NDArray[Any]] = {}
    described: list[dict[str, Any]] = []
    table_keys = [_read_key(row) for row in unique]  # bad parameters: refused before any solve
    saved = None
    if solver == "capture" and table is None and cells is None and cache:
        saved = _map_path(config, table_keys, inverse, x, y, psi)
        found_map = _load_map(saved, config)
        if found_map is not None:
            return found_map
    with progress(len(unique)) if progress else nullcontext(None) as advance:
        if solver == "capture" and table is None:
            extra = _capture_readout(table_keys, inverse, x, y, psi, value, inside, cache, advance)
            described = [k.describe() for k in table_keys[:LISTED_TABLES]]
        else:
            for g, row in enumerate(unique):
                done = [0.0]

                def solved(fraction: float, done: list[float] = done) -> None:
                    if advance is not None and fraction > done[0]:
                        advance(fraction - done[0])
                        done[0] = fraction

                found = (
                    table
                    if table is not None
                    else unavoidable_set(key=table_keys[g], cache=cache, progress=solved)
                )
                if table is not None:
                    k = table.key
                    game = (
                        k.evader_speed,
                        k.pursuer_speed,
                        k.evader_u_max,
                        k.pursuer_u_max,
                        k.radius,
                    )
                    if not np.allclose(row, game, rtol=1e-9, atol=0.0):
                        names = ("v_e", "v_p", "ue_max", "up_max", "R")
                        pairs = ", ".join(f"{n} {a:g}" for n, a in zip(names, row, strict=True))
                        raise ConfigError(
                            f"table: computed for another game than these cells' ({pairs})"
                        )
                if len(described) < LISTED_TABLES:
                    described.append(found.key.describe())
                rows = np.flatnonzero(inverse == g)
                v, ins = found.lookup("value", x[rows], y[rows], psi[rows])
                value[rows] = np.where(ins, v, np.nan)
                inside[rows] = ins
                solved(1.0)
    unavoidable = inside & (value <= 0.0)
    if cells is not None:
        return {"value": value, "inside": inside, "unavoidable": unavoidable, **extra}
    ds = empty_dataset(config)
    dims = list(config.dims)
    shape = config.shape
    ds["value"] = (dims, value.reshape(shape))
    ds["value"].attrs.update(
        {"long_name": "air3d value V at the start (V <= 0: capture unavoidable)", "units": "m"}
    )
    ds["inside"] = (dims, inside.reshape(shape))
    ds["inside"].attrs["long_name"] = "start state inside the table's domain"
    ds["unavoidable"] = (dims, unavoidable.reshape(shape))
    ds["unavoidable"].attrs["long_name"] = "start state in U(T): capture within T unavoidable"
    for name, arr in extra.items():
        ds[name] = (dims, arr.reshape(shape))
        ds[name].attrs.update(EXTRA_ATTRS[name])
    first = table_keys[0] if table is None else table.key
    ds.attrs.update(
        {
            "reach_horizon": first.horizon,
            "reach_nodes": list(first.shape),
            "reach_domain": list(first.domain),
            "reach_accuracy": first.accuracy,
            "reach_solver": first.solver,
            "reach_hj_reachability": hj_version(),
            "reach_tables": json.dumps(described),
            "reach_table_count": len(unique),
        }
    )
    if saved is not None:
        from aacas.core.atomic import write_netcdf

        write_netcdf(saved, ds, parents=True)
    return ds


def _map_path(
    config: Any, keys: list[ReachKey], inverse: NDArray[np.int64], x: Array, y: Array, psi: Array
) -> Path:
    """Where a capture read-out's map is cached: a hash of the sweep, its tables and starts."""
    h = hashlib.sha256(config.model_dump_json().encode())
    h.update(json.dumps([k.describe() for k in keys], sort_keys=True).encode())
    for a in (inverse, x, y, psi):
        h.update(np.ascontiguousarray(a).tobytes())
    return cache_dir() / f"readout-{h.hexdigest()[:20]}.nc"


def _load_map(path: Path, config: Any) -> Any:
    """The cached map of ``config``, or None (no file, or a damaged or foreign one)."""
    if not path.is_file():
        return None
    import xarray as xr

    try:
        with xr.open_dataset(path, engine="h5netcdf") as f:
            ds = f.load()
    except (OSError, ValueError):
        return None
    if tuple(ds["unavoidable"].shape) != tuple(config.shape):
        return None
    return ds


#: Attributes of the capture-time solver's read-out variables.
EXTRA_ATTRS: dict[str, dict[str, str]] = {
    "capture_time": {
        "long_name": "capture time T* at the start (inf: not within the horizon)",
        "units": "s",
    },
    "judged": {
        "long_name": "optimal play from the start stays where the table is trusted "
        "(else the domain is too small to judge it)"
    },
}


def _capture_readout(
    keys: list[ReachKey],
    inverse: NDArray[np.int64],
    x: Array,
    y: Array,
    psi: Array,
    value: NDArray[np.float64],
    inside: NDArray[np.bool_],
    cache: bool,
    advance: Callable[[float], None] | None,
) -> dict[str, NDArray[Any]]:
    """The capture-time solver's read-out, :data:`CAPTURE_CHUNK` games per batch."""
    from aacas.core import capture

    ttc = np.full(len(x), np.inf)
    judged = np.zeros(len(x), dtype=bool)
    ckeys = [capture.CaptureKey.from_reach_key(k) for k in keys]
    for lo in range(0, len(ckeys), CAPTURE_CHUNK):
        chunk = ckeys[lo : lo + CAPTURE_CHUNK]
        done = [0.0]

        def solved(fraction: float, done: list[float] = done, n: int = len(chunk)) -> None:
            if advance is not None and fraction > done[0]:
                advance(n * (fraction - done[0]))
                done[0] = fraction

        tables = capture.capture_tables(chunk, cache=cache, progress=solved)
        for g, found in enumerate(tables, start=lo):
            rows = np.flatnonzero(inverse == g)
            v, ins = found.lookup(x[rows], y[rows], psi[rows])
            value[rows] = np.where(ins, v, np.nan)
            inside[rows] = ins
            ttc[rows] = np.where(
                ins, capture.start_capture_time(found, x[rows], y[rows], psi[rows]), np.nan
            )
            judged[rows] = ins & capture.play(found, x[rows], y[rows], psi[rows]).judged
        solved(1.0)
    return {"capture_time": ttc, "judged": judged}


def closed_loop_readout(
    config: Any,
    ds: Any,
    policy: str,
    *,
    horizon: float = 4.75,
    nodes: int = 51,
    progress: Callable[[float], None] | None = None,
) -> Any:
    """A sweep's map of the closed-loop set of the evader ``policy`` (one game for all cells).

    Where the optimal pursuer catches the fixed relative-state evader ``policy``
    within ``T``, read at every start state of ``config``, like :func:`readout`.

    Args:
        config: the sweep.
        ds: :func:`readout`'s map of ``U(T)`` for ``config``; the game (speeds, turn
            bounds, radius, grid) is its one table's.
        policy: ``"hj_optimal"`` (the optimal evader of that ``U(T)`` table, cached
            under its name) or ``"module:function"``: ``u_e = f(x, y, psi)`` (rad/s),
            traceable by JAX, computed afresh (not cached).
        horizon: the horizon ``T`` (s) of the read-out.
        nodes: the read-out's grid nodes per axis.
        progress: called with the fraction (0 to 1) of the closed-loop solve done, as
            it advances (not called where the table is read from the cache).

    Returns:
        :func:`readout`'s variables for the closed-loop set; ``reach_policy`` in the
        attributes.

    Raises:
        ConfigError: the cells play more than one game, or ``policy`` is neither
            ``hj_optimal`` nor a function that can be imported.
    """
    tables = json.loads(ds.attrs["reach_tables"])
    if len(tables) != 1:
        raise ConfigError(
            f"--evader-policy: the sweep's cells play {len(tables)} games; a closed-loop set "
            "is one game's"
        )
    t = tables[0]
    if "solver" in t:
        raise ConfigError(
            "--evader-policy: a closed-loop set needs the hj_reachability solver "
            "(--solver hj_reachability)"
        )
    key = game_key(
        t["evader_speed"],
        t["pursuer_speed"],
        t["evader_u_max"],
        t["pursuer_u_max"],
        radius=t["radius"],
        horizon=t["horizon"],
        nodes=tuple(t["nodes"]),
        domain=tuple(t["domain"]),
        accuracy=t["accuracy"],
    )
    if policy == "hj_optimal":
        fn = table_policy(unavoidable_set(key=key))
        name = "hj_optimal-evader"
    else:
        module, _, attr = policy.partition(":")
        if not module or not attr:
            raise ConfigError(f"--evader-policy {policy}: give hj_optimal or module:function")
        try:
            fn = getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as exc:
            raise ConfigError(f"--evader-policy {policy}: {first_line(exc)}") from None
        if not callable(fn):
            raise ConfigError(f"--evader-policy {policy}: not a function")
        name = None  # a user's function: computed afresh, not cached under its name
    closed = closed_loop_set(fn, replace(key, policy=""), name=name, progress=progress)
    out = readout(config, table=closed, horizon=horizon, nodes=nodes)
    out.attrs["reach_policy"] = policy
    out["unavoidable"].attrs["long_name"] = (
        f"start state where the optimal pursuer catches {policy} within T"
    )
    return out


__all__ = [
    "ACCURACIES",
    "CAPTURE_CHUNK",
    "EXTRA_ATTRS",
    "LISTED_TABLES",
    "MAX_NODES",
    "TWO_PI",
    "DEFAULT_DOMAIN",
    "INSTALL_HINT",
    "ReachKey",
    "ValueTable",
    "cache_dir",
    "cache_path",
    "closed_loop_readout",
    "closed_loop_set",
    "game_key",
    "hj_version",
    "position_geometry",
    "readout",
    "relative_starts",
    "start_states",
    "turn_bound",
    "table_policy",
    "to_relative",
    "to_world",
    "unavoidable_set",
]

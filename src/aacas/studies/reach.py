"""Hamilton-Jacobi read-outs on sweeps (``aacas reach``).

The paper's position geometry, start states in air3d coordinates, the value of
every cell of a sweep, and the map of a fixed evader's closed-loop set.

The tables themselves (the air3d game, its solve, the disk cache and the world <-> air3d
transforms) are :mod:`aacas.core.hj`; this module re-exports them.
"""

from __future__ import annotations

import importlib
import json
import math
from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext
from dataclasses import replace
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


def readout(
    config: Any,
    *,
    horizon: float = 4.75,
    nodes: int | tuple[int, int, int] = 51,
    domain: tuple[float, float, float, float] = DEFAULT_DOMAIN,
    accuracy: str = "medium",
    solver: str = "hj_reachability",
    evader_u_max: float | None = None,
    pursuer_u_max: float | None = None,
    max_tables: int = 8,
    cache: bool = True,
    table: ValueTable | None = None,
    progress: Callable[[int], AbstractContextManager[Callable[[float], None]]] | None = None,
) -> Any:
    """``U(T)`` read at every start state of a sweep: an ``xarray.Dataset`` on its dims.

    ``progress(tables)``, if given, is entered around the solves (or cache reads) of
    the tables; the callback it gives is called with the fraction of a table solved
    as each solve advances (after every solver time step), so its calls add up to 1
    per table (a table read from the cache: one call with 1).

    One table per distinct (speeds, turn bounds, collision radius) among the cells;
    the turn bounds are the agents' (:func:`turn_bound`) unless given.

    Returns:
        ``value`` (``V`` at the start, NaN outside the table's domain), ``inside``
        and ``unavoidable`` (inside and ``V <= 0``), with the table parameters in
        the attributes.

    Raises:
        ConfigError: more than ``max_tables`` tables needed, a bad parameter, an
            unbounded turn rate, or the ``[reach]`` extra missing; with ``table``
            given (read it instead of computing one), cells whose game differs.
    """
    from aacas.sweeps.sweep import empty_dataset

    st = start_states(config)
    ue = st["evader_u_bound"] if evader_u_max is None else np.full(config.size, evader_u_max)
    up = st["pursuer_u_bound"] if pursuer_u_max is None else np.full(config.size, pursuer_u_max)
    keys = np.stack(
        [st["evader_speed"], st["pursuer_speed"], ue, up, st["collision_radius"]], axis=1
    )
    unique, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    if len(unique) > max_tables:
        raise ConfigError(
            f"this sweep needs {len(unique)} value tables (one per speed, turn-bound and "
            f"collision-radius combination); at most {max_tables} (max_tables)"
        )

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

    x, y, psi = to_relative(
        st["evader_x"],
        st["evader_y"],
        st["evader_heading"],
        st["pursuer_x"],
        st["pursuer_y"],
        st["pursuer_heading"],
    )
    value = np.full(config.size, np.nan)
    inside = np.zeros(config.size, dtype=bool)
    tables = []
    table_keys = [_read_key(row) for row in unique]  # bad parameters: refused before any solve
    with progress(len(unique)) if progress else nullcontext(None) as advance:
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
                game = (k.evader_speed, k.pursuer_speed, k.evader_u_max, k.pursuer_u_max, k.radius)
                if not np.allclose(row, game, rtol=1e-9, atol=0.0):
                    names = ("v_e", "v_p", "ue_max", "up_max", "R")
                    pairs = ", ".join(f"{n} {a:g}" for n, a in zip(names, row, strict=True))
                    raise ConfigError(
                        f"table: computed for another game than these cells' ({pairs})"
                    )
            tables.append(found)
            rows = np.flatnonzero(inverse == g)
            v, ins = found.lookup("value", x[rows], y[rows], psi[rows])
            value[rows] = np.where(ins, v, np.nan)
            inside[rows] = ins
            solved(1.0)
    ds = empty_dataset(config)
    dims = list(config.dims)
    shape = config.shape
    ds["value"] = (dims, value.reshape(shape))
    ds["value"].attrs.update(
        {"long_name": "air3d value V at the start (V <= 0: capture unavoidable)", "units": "m"}
    )
    ds["inside"] = (dims, inside.reshape(shape))
    ds["inside"].attrs["long_name"] = "start state inside the table's domain"
    ds["unavoidable"] = (dims, (inside & (value <= 0.0)).reshape(shape))
    ds["unavoidable"].attrs["long_name"] = "start state in U(T): capture within T unavoidable"
    first = tables[0].key
    ds.attrs.update(
        {
            "reach_horizon": first.horizon,
            "reach_nodes": list(first.shape),
            "reach_domain": list(first.domain),
            "reach_accuracy": first.accuracy,
            "reach_solver": first.solver,
            "reach_hj_reachability": hj_version(),
            "reach_tables": json.dumps([t.key.describe() for t in tables]),
        }
    )
    return ds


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
    "start_states",
    "turn_bound",
    "table_policy",
    "to_relative",
    "to_world",
    "unavoidable_set",
]

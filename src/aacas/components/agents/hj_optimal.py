"""The Hamilton-Jacobi optimal players of the air3d game (kind ``"hj_optimal"``, both roles).

Both read a value table of :mod:`aacas.studies.reach` (computed once per parameter set, then
loaded from the cache) at the current relative state ``(x, y, psi)`` (the pursuer in
the evader's frame, :func:`aacas.studies.reach.to_relative`):

- the pursuer turns by ``u_p = -up_max sign(S_p)`` (``+up_max`` on a tie), ``S_p =
  dV/dpsi``; outside the table's domain it flies pure pursuit, ``gain * wrap(LOS -
  heading)`` clipped to ``up_max``;
- the evader turns by ``u_e = +ue_max`` iff ``S_e = y V_x - x V_y - V_psi >= 0``,
  else ``-ue_max``, against the nearest obstacle; outside the domain (or with nothing
  to avoid) it turns toward its goal with its heading controller, clipped to ``ue_max``.

The tables are those of ``U(T)``: each player is optimal against the optimal other.
Every field that determines a table is static: one batch per value. A ``u_max`` of
none means ``2 pi`` (the bound of the paper's gain-2 heading laws) for these kinds.
The per-step math is in small pure functions of arrays (:func:`pursuer_turn_rate`,
:func:`evader_turn_rate`, :func:`fallback_turn_rate`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, Literal

import numba as nb
import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, Field, model_validator

from aacas.components.base import (
    MAX_RATE,
    STRICT,
    CompiledRule,
    Evader,
    EvaderConfig,
    EvaderView,
    Memory,
    Params,
    Position,
    Positive,
    Pursuer,
    PursuerConfig,
    PursuerView,
    Rate,
    register,
)
from aacas.components.rows import obstacle_velocity
from aacas.core.errors import ConfigError
from aacas.core.hj import (
    ACCURACIES,
    DEFAULT_DOMAIN,
    SOLVERS,
    TWO_PI,
    ReachKey,
    ValueTable,
    to_relative,
    unavoidable_set,
)
from aacas.core.kinematics import Array, heading_rate
from aacas.core.tables import grid_names, grid_tables, interp3
from aacas.core.units import Speed

Accuracy = Literal["low", "medium", "high", "very_high"]
Solver = Literal["hj_reachability", "capture"]
_X0, _X1, _Y0, _Y1 = DEFAULT_DOMAIN


# ---- the per-step math ----------------------------------------------------------------
def pursuer_turn_rate(s_p: Array, up_max: Array) -> Array:
    """The optimal pursuer's turn rate (rad/s): ``-up_max sign(S_p)``, ``+up_max`` at 0."""
    return np.where(s_p > 0.0, -up_max, up_max)


def evader_turn_rate(s_e: Array, ue_max: Array) -> Array:
    """The optimal evader's turn rate (rad/s): ``+ue_max`` iff ``S_e >= 0``."""
    return np.where(s_e >= 0.0, ue_max, -ue_max)


def fallback_turn_rate(desired: Array, heading: Array, gain: Array, u_max: Array) -> Array:
    """``gain * wrap(desired - heading)`` clipped to ``u_max`` (rad/s): outside the table."""
    return heading_rate(desired, heading, gain, u_max)


# ---- tables per batch -----------------------------------------------------------------
#: Key columns of the prepared parameters, in :class:`ReachKey` order.
KEY_COLUMNS = (
    "hj_ve",
    "hj_vp",
    "hj_ue",
    "hj_up",
    "hj_radius",
    "hj_horizon",
    "hj_nodes",
    "hj_x_min",
    "hj_x_max",
    "hj_y_min",
    "hj_y_max",
    "hj_accuracy",
    "hj_solver",
)


def _key(row: NDArray[np.float64]) -> ReachKey:
    return ReachKey(
        float(row[0]),
        float(row[1]),
        float(row[2]),
        float(row[3]),
        radius=float(row[4]),
        horizon=float(row[5]),
        nodes=int(row[6]),
        domain=(float(row[7]), float(row[8]), float(row[9]), float(row[10])),
        accuracy=ACCURACIES[int(row[11])],
        solver=SOLVERS[int(row[12])],
    )


def table_groups(params: Params) -> list[tuple[NDArray[np.intp] | None, ValueTable]]:
    """The table of each group of rows with the same key (``None``: every row)."""
    keys = np.stack([np.asarray(params[c], dtype=float) for c in KEY_COLUMNS], axis=1)
    if len(keys) == 0 or bool(np.all(keys == keys[0])):
        row = keys[0] if len(keys) else None
        return [] if row is None else [(None, unavoidable_set(key=_key(row)))]
    unique, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    return [
        (np.flatnonzero(inverse == g), unavoidable_set(key=_key(row)))
        for g, row in enumerate(unique)
    ]


def lookup(
    params: Params, name: str, x: Array, y: Array, psi: Array
) -> tuple[Array, NDArray[np.bool_]]:
    """Table ``name`` of each row's key at ``(x, y, psi)``: values and whether inside."""
    out = np.zeros(len(x))
    inside = np.zeros(len(x), dtype=bool)
    for rows, table in table_groups(params):
        if rows is None:
            return table.lookup(name, x, y, psi)
        out[rows], inside[rows] = table.lookup(name, x[rows], y[rows], psi[rows])
    return out, inside


def _bound(u_max: NDArray[Any]) -> Array:
    u = np.asarray(u_max, dtype=float)
    return np.where(np.isfinite(u), u, TWO_PI)


def _table_columns(
    columns: Mapping[str, NDArray[Any]],
    ve: NDArray[Any],
    vp: NDArray[Any],
    ue: NDArray[Any],
    up: NDArray[Any],
) -> dict[str, Array]:
    accuracy = np.array([ACCURACIES.index(str(a)) for a in columns["accuracy"]], dtype=float)
    solver = np.array([SOLVERS.index(str(a)) for a in columns["solver"]], dtype=float)
    values = (
        ve,
        vp,
        ue,
        up,
        columns["radius"],
        columns["horizon"],
        columns["nodes"],
        columns["table_x_min"],
        columns["table_x_max"],
        columns["table_y_min"],
        columns["table_y_max"],
        accuracy,
        solver,
    )
    out = {c: np.asarray(v, dtype=float) for c, v in zip(KEY_COLUMNS, values, strict=True)}
    out["hj_gain"] = np.asarray(columns["gain"], dtype=float)
    return out


_RADIUS = Field(2.0, description="the table's collision radius R (m)")
_HORIZON = Field(4.75, gt=0, le=1e4, description="the table's horizon T (s)")
_NODES = Field(51, ge=5, le=301, description="the table's nodes per axis (-)")
_ACCURACY: Any = Field(
    "medium", description="the table's solver accuracy: low, medium, high, very_high"
)
_SOLVER: Any = Field(
    "hj_reachability",
    description="the table's solver: hj_reachability (JAX), or capture (compiled, no JAX)",
)
_U_MAX = Field(
    TWO_PI, description="turn-rate bound (rad/s), also the table's; none = 2 pi for this kind"
)
_TABLE_FIELDS = frozenset(
    {
        "radius",
        "horizon",
        "nodes",
        "table_x_min",
        "table_x_max",
        "table_y_min",
        "table_y_max",
        "accuracy",
        "solver",
        "speed",
        "u_max",
    }
)


class _TableFields(BaseModel):
    """The value table's parameters, shared by both kinds' configs (its key must be valid)."""

    model_config = STRICT

    radius: Positive = _RADIUS
    horizon: float = _HORIZON
    nodes: int = _NODES
    table_x_min: Position = Field(_X0, description="the table's domain: least x (m)")
    table_x_max: Position = Field(_X1, description="the table's domain: largest x (m)")
    table_y_min: Position = Field(_Y0, description="the table's domain: least y (m)")
    table_y_max: Position = Field(_Y1, description="the table's domain: largest y (m)")
    accuracy: Accuracy = _ACCURACY
    solver: Solver = _SOLVER

    def _check_key(self, ve: float, vp: float, ue: float, up: float) -> None:
        try:
            ReachKey(
                ve,
                vp,
                ue,
                up,
                radius=self.radius,
                horizon=self.horizon,
                nodes=self.nodes,
                domain=(self.table_x_min, self.table_x_max, self.table_y_min, self.table_y_max),
                accuracy=self.accuracy,
                solver=self.solver,
            )
        except ConfigError as exc:
            raise ValueError(f"the value table: {exc}") from None


# ---- the pursuer ----------------------------------------------------------------------
@nb.njit(inline="always", error_model="numpy")
def _pursuer_row(s, ints, i, W, A, P, M, E, T):  # type: ignore[no-untyped-def]
    """The pursuer ``A``'s turn rate against the evader ``E``: the table's sign, else a chase."""
    c = s[E[3] + i]
    sn = s[E[4] + i]
    dx = s[A[0] + i] - s[E[0] + i]
    dy = s[A[1] + i] - s[E[1] + i]
    x = c * dx + sn * dy
    y = -sn * dx + c * dy
    # The table's psi axis is periodic: no wrap needed.
    s_p, inside = interp3(T[0], T[1], T[2], T[3], T[4], x, y, s[A[2] + i] - s[E[2] + i])
    up = s[P[0] + i]
    if inside:
        u = -up if s_p > 0.0 else up
    else:  # pure pursuit: gain times the angle from the heading to the line of sight
        hx = s[A[3] + i]
        hy = s[A[4] + i]
        u = s[P[1] + i] * math.atan2(hy * dx - hx * dy, -(hx * dx + hy * dy))
        u = -up if u < -up else (up if u > up else u)
    return u, 0.0, 0.0


def _static_key(static: Mapping[str, Any], ve: float, vp: float, ue: Any, up: Any) -> ReachKey:
    """The table key of one batch's static field values."""
    return ReachKey(
        float(ve),
        float(vp),
        TWO_PI if ue is None else float(ue),
        TWO_PI if up is None else float(up),
        radius=float(static["radius"]),
        horizon=float(static["horizon"]),
        nodes=int(static["nodes"]),
        domain=(
            float(static["table_x_min"]),
            float(static["table_x_max"]),
            float(static["table_y_min"]),
            float(static["table_y_max"]),
        ),
        accuracy=str(static["accuracy"]),
        solver=str(static["solver"]),
    )


class HjOptimalPursuerConfig(_TableFields, PursuerConfig):
    """The HJ-optimal pursuer: its own speed and bound, and the table's other parameters."""

    kind: str = Field("hj_optimal", description="which component steers this agent")
    u_max: Rate | None = _U_MAX
    evader_speed: Speed = Field(4.0, description="the table's evader speed v_e (m/s)")
    evader_u_max: float = Field(
        TWO_PI, gt=0, le=MAX_RATE, description="the table's evader turn-rate bound ue_max (rad/s)"
    )

    @model_validator(mode="after")
    def _valid_table(self) -> HjOptimalPursuerConfig:
        self._check_key(self.evader_speed, self.speed, self.evader_u_max, self.u_max or TWO_PI)
        return self


@register
class HjOptimalPursuer(Pursuer):
    """Bang-bang turns from the air3d value table (pure pursuit outside its domain)."""

    kind = "hj_optimal"
    Config = HjOptimalPursuerConfig
    steers = "turn_rate"
    static_fields = _TABLE_FIELDS | {"evader_speed", "evader_u_max"}
    #: A ``u_max`` of none means this bound (rad/s).
    unbounded_u_max = TWO_PI
    compiled = CompiledRule(row=_pursuer_row, params=("hj_up", "hj_gain"), tables=grid_names("s_p"))

    def tables(self, static: Mapping[str, Any]) -> dict[str, NDArray[Any]]:
        """The switching function ``S_p`` on its grid, for the compiled rule."""
        st = dict(static)
        key = _static_key(st, st["evader_speed"], st["speed"], st["evader_u_max"], st["u_max"])
        table = unavoidable_set(key=key)
        return grid_tables("s_p", table.grid, table.dv_dpsi)

    def prepare(self, columns: Mapping[str, NDArray[Any]]) -> dict[str, Array]:
        """The table key per row (own speed and bound included); computes the tables now."""
        params = _table_columns(
            columns,
            columns["evader_speed"],
            columns["speed"],
            columns["evader_u_max"],
            _bound(columns["u_max"]),
        )
        table_groups(params)  # compute or load before the batch runs (and workers fork)
        return params

    def command(self, view: PursuerView, params: Params, memory: Memory) -> tuple[Array, Memory]:
        """Turn rate (rad/s) ``-up_max sign(S_p)``; pure pursuit outside the table."""
        p, e = view.agent, view.target
        x, y, psi = to_relative(e.x, e.y, e.heading, p.x, p.y, p.heading)
        s_p, inside = lookup(params, "dv_dpsi", x, y, psi)
        up = params["hj_up"]
        los = np.arctan2(e.y - p.y, e.x - p.x)
        chase = fallback_turn_rate(los, p.heading, params["hj_gain"], up)
        return np.where(inside, pursuer_turn_rate(s_p, up), chase), memory


# ---- the evader -----------------------------------------------------------------------
@nb.njit(inline="always", error_model="numpy")
def _evader_row(s, ints, i, W, A, P, M, X, T):  # type: ignore[no-untyped-def]
    """The evader ``A``'s turn rate: the table's sign against the nearest obstacle, else home."""
    ue = s[P[0] + i]
    c = s[A[3] + i]
    sn = s[A[4] + i]
    gx = s[W[1] + i] - s[A[0] + i]
    gy = s[W[2] + i] - s[A[1] + i]
    home = s[P[1] + i] * math.atan2(c * gy - sn * gx, c * gx + sn * gy)
    home = -ue if home < -ue else (ue if home > ue else home)
    best = math.inf
    x = 0.0
    y = 0.0
    psi = 0.0
    for k in range(len(X)):
        o = X[k]
        d = s[o[5] + i]
        if d < best:
            best = d
            dx = s[o[0] + i] - s[A[0] + i]
            dy = s[o[1] + i] - s[A[1] + i]
            x = c * dx + sn * dy
            y = -sn * dx + c * dy
            vx, vy = obstacle_velocity(s, i, W, o)
            psi = math.atan2(c * vy - sn * vx, c * vx + sn * vy)
    s_e, inside = interp3(T[0], T[1], T[2], T[3], T[4], x, y, psi)
    u = (ue if s_e >= 0.0 else -ue) if inside else home
    return u, 0.0, 0.0


class HjOptimalEvaderConfig(_TableFields, EvaderConfig):
    """The HJ-optimal evader: its own speed and bound, and the table's other parameters."""

    kind: str = Field("hj_optimal", description="which component steers this agent")
    u_max: Rate | None = _U_MAX
    pursuer_speed: Speed = Field(4.0, description="the table's pursuer speed v_p (m/s)")
    pursuer_u_max: float = Field(
        TWO_PI,
        gt=0,
        le=MAX_RATE,
        description="the table's pursuer turn-rate bound up_max (rad/s)",
    )

    @model_validator(mode="after")
    def _valid_table(self) -> HjOptimalEvaderConfig:
        self._check_key(self.speed, self.pursuer_speed, self.u_max or TWO_PI, self.pursuer_u_max)
        return self


@register
class HjOptimalEvader(Evader):
    """Bang-bang turns from the air3d value table against the nearest obstacle.

    The pursuer's heading is read from its ground velocity (exact without wind).
    """

    kind = "hj_optimal"
    Config = HjOptimalEvaderConfig
    steers = "turn_rate"
    static_fields = _TABLE_FIELDS | {"pursuer_speed", "pursuer_u_max"}
    #: A ``u_max`` of none means this bound (rad/s).
    unbounded_u_max = TWO_PI
    compiled = CompiledRule(row=_evader_row, params=("hj_ue", "hj_gain"), tables=grid_names("s_e"))

    def tables(self, static: Mapping[str, Any]) -> dict[str, NDArray[Any]]:
        """The switching function ``S_e`` on its grid, for the compiled rule."""
        st = dict(static)
        key = _static_key(st, st["speed"], st["pursuer_speed"], st["u_max"], st["pursuer_u_max"])
        table = unavoidable_set(key=key)
        return grid_tables("s_e", table.grid, table.s_e)

    def prepare(self, columns: Mapping[str, NDArray[Any]]) -> dict[str, Array]:
        """The table key per row (own speed and bound included); computes the tables now."""
        params = _table_columns(
            columns,
            columns["speed"],
            columns["pursuer_speed"],
            _bound(columns["u_max"]),
            columns["pursuer_u_max"],
        )
        table_groups(params)
        return params

    def command(self, view: EvaderView, params: Params, memory: Memory) -> tuple[Array, Memory]:
        """Turn rate (rad/s) ``+-ue_max`` by the sign of ``S_e``; toward the goal outside."""
        a, o = view.agent, view.obstacles
        ue = params["hj_ue"]
        toward_goal = fallback_turn_rate(
            np.arctan2(view.goal.dy, view.goal.dx), a.heading, params["hj_gain"], ue
        )
        if o.distance.shape[1] == 0:
            return toward_goal, memory
        rows = np.arange(len(a.x))
        k = np.argmin(o.distance, axis=1)
        # e = p_evader - p_obstacle: the obstacle sits at p_evader - e.
        px, py = a.x - o.ex[rows, k], a.y - o.ey[rows, k]
        theta_p = np.arctan2(o.vy[rows, k], o.vx[rows, k])
        x, y, psi = to_relative(a.x, a.y, a.heading, px, py, theta_p)
        s_e, inside = lookup(params, "s_e", x, y, psi)
        return np.where(inside, evader_turn_rate(s_e, ue), toward_goal), memory


__all__ = [
    "HjOptimalEvader",
    "HjOptimalEvaderConfig",
    "HjOptimalPursuer",
    "HjOptimalPursuerConfig",
    "evader_turn_rate",
    "fallback_turn_rate",
    "lookup",
    "pursuer_turn_rate",
    "table_groups",
]

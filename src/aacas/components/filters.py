"""Safety filters on the evader's turn rate: control barrier functions and an HJ filter.

A filter sits between the evader's rule and its Euler step. The rule's command
becomes a nominal turn rate ``u_nom`` (``gain * wrap(desired - heading)`` for a rule
that steers by heading, else the rule's turn rate), clipped to the filter's bound
``w`` (the evader's ``u_max``; without one :data:`CBF_TURN_PER_STEP` ``/ dt`` for the
barrier filters, so that ``w dt = 0.5``, and ``2 pi`` for ``hj``). The filter then
changes it as little as it must (``docs/safety-filters.md``):

- ``hocbf_distance``: a second-order barrier on ``h = |D|^2 - R^2``;
- ``collision_cone``: the collision-cone barrier (C3BF), relative degree 1;
- ``hj``: least restrictive: ``u_nom`` while the air3d value ``V > margin``, else the
  HJ-optimal evader's turn.

Each barrier gives one linear constraint ``a u >= b`` on the turn rate, against the
obstacle nearest the evader (pursuers, then scripted obstacles; the first of equal
distances). The QP ``min (u - u_nom)^2`` s.t. ``a u >= b``, ``|u| <= w`` is solved
exactly by a clip (:func:`qp_clip`); where it has no solution the filter turns by
``w sign(a)`` and counts an infeasible step.

Notation: evader position ``p_e``, heading ``theta``, speed ``v``, velocity ``v_e``
(wind included), ``n = (-sin theta, cos theta)``, so that ``dv_e/dt = v u n``;
obstacle ``p_o``, velocity ``v_o``, acceleration ``a_o``. The formulas are plain
arithmetic shared by the batched numpy functions and the compiled row functions
(:func:`hocbf_constraint`, :func:`cone_constraint`); :func:`reference_filter` is a
plain scalar version for tests.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numba as nb
import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, Field, model_validator

from aacas.core.batching import concat, take
from aacas.core.errors import ConfigError
from aacas.core.hj import ACCURACIES, DEFAULT_DOMAIN, TWO_PI, ReachKey, to_relative, unavoidable_set
from aacas.core.kinematics import Array
from aacas.core.tables import grid_names, grid_tables, interp3, interpolate, read_grid
from aacas.core.units import STRICT, NonNegative, Positive, Rate

FilterKind = Literal["hocbf_distance", "collision_cone", "hj"]
#: Without an evader ``u_max``, a barrier filter's bound is this turn per step (rad) over dt.
CBF_TURN_PER_STEP = 0.5
#: The ``hj`` filter's default value margin, in cells of its table's position grid.
HJ_MARGIN_CELLS = 1.25


def hj_margin(nodes: int, domain: tuple[float, float, float, float] = DEFAULT_DOMAIN) -> float:
    """The ``hj`` filter's default margin (m): :data:`HJ_MARGIN_CELLS` grid cells.

    The value read from a table is off by up to about a cell's width, and the error
    adds up along a filtered trajectory; on the 91^3 table of the position test (0.4 m
    cells) half a metre keeps every start outside ``U(T)`` free of collisions within
    ``T`` (``docs/safety-filters.md``), where 0.25 m does not.
    """
    spacing = max((domain[1] - domain[0]), (domain[3] - domain[2])) / (nodes - 1)
    return HJ_MARGIN_CELLS * spacing


#: Guards divisions in the cone barrier (m, m/s): inside the disc, or no relative motion.
TINY = 1e-9


class FilterConfig(BaseModel):
    """A safety filter on the evader's turn rate (``[scenario.evader.filter]``)."""

    model_config = STRICT

    kind: FilterKind = Field(
        description="which filter: hocbf_distance, collision_cone, or hj, the least-restrictive one"
    )
    radius: Positive | None = Field(
        None, description="the radius R the filter keeps clear (m); none = collision_radius"
    )
    margin: NonNegative | None = Field(
        None,
        description=(
            "barrier kinds: added to the radius, none = 0; hj: the value margin epsilon, "
            "none = 1.25 cells of the table's position grid (m)"
        ),
    )
    alpha1: Rate = Field(2.0, description="hocbf_distance: class-K gain of h (1/s)")
    alpha2: Rate = Field(2.0, description="hocbf_distance: class-K gain of psi1 (1/s)")
    gamma: Rate = Field(1.0, description="collision_cone: class-K gain of h (1/s)")
    robust: bool = Field(
        False,
        description=(
            "barrier kinds: bound each pursuer's unknown acceleration by v_p u_p (worst case) "
            "instead of taking it as 0"
        ),
    )
    pursuer_speed: Rate = Field(4.0, description="hj: the table's pursuer speed v_p (m/s)")
    pursuer_u_max: float = Field(
        TWO_PI, gt=0, le=1e3, description="hj: the table's pursuer turn-rate bound (rad/s)"
    )
    horizon: float = Field(4.75, gt=0, le=1e4, description="hj: the table's horizon T (s)")
    nodes: int = Field(51, ge=5, le=301, description="hj: the table's nodes per axis (-)")
    accuracy: Literal["low", "medium", "high", "very_high"] = Field(
        "medium", description="hj: the table's solver accuracy"
    )

    @model_validator(mode="after")
    def _hj_table(self) -> FilterConfig:
        if self.kind == "hj":
            try:
                ReachKey(
                    4.0,
                    self.pursuer_speed,
                    TWO_PI,
                    self.pursuer_u_max,
                    radius=self.radius or 2.0,
                    horizon=self.horizon,
                    nodes=self.nodes,
                    accuracy=self.accuracy,
                )
            except ConfigError as exc:
                raise ValueError(f"the value table: {exc}") from None
        return self


#: Filter fields that change the code path or the tables: one batch per value.
STATIC_FILTER_FIELDS = frozenset(
    {"kind", "robust", "pursuer_speed", "pursuer_u_max", "horizon", "nodes", "accuracy"}
)
#: Per-episode fields of each kind (others keep their values but do nothing).
PER_EPISODE = ("radius", "margin", "alpha1", "alpha2", "gamma")


def static_fields(config: FilterConfig) -> frozenset[str]:
    """The static fields of a filter config (the ``hj`` table's radius too)."""
    return STATIC_FILTER_FIELDS | ({"radius"} if config.kind == "hj" else frozenset())


# ---- the math: plain arithmetic, for numpy arrays and compiled scalars ------------------
def hocbf_constraint(  # type: ignore[no-untyped-def]
    dx, dy, dvx, dvy, aox, aoy, amax, v, nx, ny, radius, alpha1, alpha2
):
    """The HOCBF on ``h = |D|^2 - R^2`` as ``(a, b)`` of ``a u >= b``.

    ``D = p_e - p_o = (dx, dy)`` (m), ``D_v = v_e - v_o`` (m/s), ``a_o`` (m/s^2); the
    robust term ``2 |D| amax`` bounds an unknown ``2 D.a_o`` with ``|a_o| <= amax``.
    ``h' = 2 D.D_v``, ``h'' = 2 |D_v|^2 + 2 D.(v u n - a_o)``, ``psi1 = h' + alpha1 h``;
    ``psi1' + alpha2 psi1 >= 0`` gives ``a = 2 v D.n`` and
    ``b = -2 |D_v|^2 + 2 D.a_o + 2 |D| amax - (alpha1 + alpha2) h' - alpha1 alpha2 h``.
    """
    d2 = dx * dx + dy * dy
    h = d2 - radius * radius
    hd = 2.0 * (dx * dvx + dy * dvy)
    a = 2.0 * v * (dx * nx + dy * ny)
    b = (
        -2.0 * (dvx * dvx + dvy * dvy)
        + 2.0 * (dx * aox + dy * aoy)
        + 2.0 * np.sqrt(d2) * amax
        - (alpha1 + alpha2) * hd
        - alpha1 * alpha2 * h
    )
    return a, b


def cone_constraint(  # type: ignore[no-untyped-def]
    dx, dy, dvx, dvy, aox, aoy, amax, v, nx, ny, radius, gamma
):
    """The collision-cone barrier (C3BF) as ``(a, b)`` of ``a u >= b``.

    Arguments as :func:`hocbf_constraint` (``D = p_e - p_o``, ``D_v = v_e - v_o``). With
    ``D_r = -D``, ``v_r = -D_v``, ``s = sqrt(|D_r|^2 - R^2)``: ``h = D_r.v_r + s |v_r|``,
    ``w = D_r + s v_r / |v_r|``, ``L_f h = |v_r|^2 + |v_r| D_r.v_r / s + w.a_o - |w| amax``,
    ``L_g h = -v n.w``; ``a = L_g h``, ``b = -L_f h - gamma h``. ``s`` and ``|v_r|`` are
    floored at :data:`TINY` where they divide.
    """
    rx = -dx
    ry = -dy
    vx = -dvx
    vy = -dvy
    s = np.sqrt(np.maximum(rx * rx + ry * ry - radius * radius, 0.0))
    vr = np.sqrt(vx * vx + vy * vy)
    dv = rx * vx + ry * vy
    h = dv + s * vr
    k = s / np.maximum(vr, TINY)
    wx = rx + k * vx
    wy = ry + k * vy
    lf = vr * vr + vr * dv / np.maximum(s, TINY) + (wx * aox + wy * aoy)
    lf = lf - np.sqrt(wx * wx + wy * wy) * amax
    a = -v * (nx * wx + ny * wy)
    b = -lf - gamma * h
    return a, b


def hocbf_value(dx, dy, dvx, dvy, radius, alpha1):  # type: ignore[no-untyped-def]
    """``(h, psi1)`` of the HOCBF (m^2, m^2/s): its start needs both ``>= 0``."""
    h = dx * dx + dy * dy - radius * radius
    return h, 2.0 * (dx * dvx + dy * dvy) + alpha1 * h


def cone_value(dx, dy, dvx, dvy, radius):  # type: ignore[no-untyped-def]
    """``h`` of the cone barrier (m^2/s): ``>= 0`` iff ``v_r`` is outside the collision cone."""
    s = np.sqrt(np.maximum(dx * dx + dy * dy - radius * radius, 0.0))
    return dx * dvx + dy * dvy + s * np.sqrt(dvx * dvx + dvy * dvy)


def qp_clip(u_nom: Array, a: Array, b: Array, w: Array) -> tuple[Array, NDArray[np.bool_]]:
    """The exact solution of ``min (u - u_nom)^2`` s.t. ``a u >= b``, ``|u| <= w``.

    The feasible set is an interval ``I``: ``[max(-w, b/a), w]`` for ``a > 0``,
    ``[-w, min(w, b/a)]`` for ``a < 0``, ``[-w, w]`` or empty for ``a = 0`` (``b <= 0``
    or not). The solution is ``u_nom`` clipped to ``I``; where ``I`` is empty,
    ``w sign(a)``.

    Returns:
        The turn rates (rad/s) and where the constraint was infeasible.
    """
    q = b / np.where(a != 0.0, a, 1.0)
    lo = np.where(a > 0.0, np.maximum(-w, q), -w)
    hi = np.where(a < 0.0, np.minimum(w, q), w)
    bad = (lo > hi) | ((a == 0.0) & (b > 0.0))
    u = np.minimum(np.maximum(u_nom, lo), hi)
    return np.where(bad, w * np.sign(a), u), bad


_hocbf_row = nb.njit(inline="always", error_model="numpy")(hocbf_constraint)
_cone_row = nb.njit(inline="always", error_model="numpy")(cone_constraint)


@nb.njit(inline="always", error_model="numpy")
def qp_clip_row(u_nom, a, b, w):  # type: ignore[no-untyped-def]
    """:func:`qp_clip` for one row: ``(u, 1.0 if infeasible else 0.0)``."""
    q = b / a if a != 0.0 else 0.0
    lo = (q if q > -w else -w) if a > 0.0 else -w
    hi = (q if q < w else w) if a < 0.0 else w
    bad = lo > hi or (a == 0.0 and b > 0.0)
    u = lo if u_nom < lo else (hi if u_nom > hi else u_nom)
    if bad:
        return (w if a > 0.0 else (-w if a < 0.0 else 0.0)), 1.0
    return u, 0.0


# ---- what a batch carries ----------------------------------------------------------------
class FilterStatic:
    """A filter's batch-wide settings: its kind and, for ``hj``, the table key."""

    __slots__ = ("kind", "table")

    def __init__(self, kind: str, table: ReachKey | None = None) -> None:
        self.kind = kind
        self.table = table

    def key(self) -> tuple[Any, ...]:
        """What two batches must share to run together."""
        return (self.kind, self.table)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, FilterStatic) and self.key() == other.key()

    def __hash__(self) -> int:
        return hash(self.key())

    def __repr__(self) -> str:
        return f"FilterStatic({self.kind!r}, {self.table!r})"


@dataclass(frozen=True)
class EvaderFilter:
    """The evader's filter in ``B`` episodes, ``(B,)`` arrays (``amax``: ``(B, K)``).

    Attributes:
        static: the kind (and the ``hj`` table's key), shared by the batch.
        radius: the radius kept clear, ``R`` (plus ``margin`` for the barriers) (m).
        margin: the ``hj`` value margin (m); 0 for the barriers.
        bound: the turn-rate bound ``w`` (rad/s).
        alpha1: HOCBF gain (1/s).
        alpha2: HOCBF gain (1/s).
        gamma: cone gain (1/s).
        amax: per obstacle, the bound on its unknown acceleration (m/s^2): ``v_p u_p`` for
            a pursuer with ``robust``, else 0 (a scripted obstacle's is known exactly).
    """

    static: FilterStatic
    radius: Array
    margin: Array
    bound: Array
    alpha1: Array
    alpha2: Array
    gamma: Array
    amax: Array

    @property
    def kind(self) -> str:
        """The filter's kind."""
        return self.static.kind

    def take(self, index: NDArray[np.intp]) -> EvaderFilter:
        """Rows ``index``."""
        return take(self, index)

    @staticmethod
    def concat(parts: list[EvaderFilter]) -> EvaderFilter:
        """One filter over the episodes of ``parts`` (they must share ``static``)."""
        return concat(parts)


def pursuer_bound(component: Any, gain: Array, u_max: Array) -> Array:
    """A pursuer's turn-rate bound ``u_p`` (rad/s) for the robust barriers.

    Its ``u_max``; for a kind that steers by heading at most ``gain * pi`` too (its
    heading controller's largest command); where ``u_max`` is none, a kind's
    ``unbounded_u_max`` (``2 pi`` for ``hj_optimal``), else ``inf`` (then no bound
    holds, and every step against that pursuer is infeasible). As
    :func:`aacas.studies.reach.turn_bound`, without its error.
    """
    u = np.asarray(u_max, dtype=float)
    if component.steers == "heading":
        u = np.minimum(u, np.asarray(gain, dtype=float) * math.pi)
    default = getattr(component, "unbounded_u_max", None)
    if default is not None:
        u = np.where(np.isfinite(u), u, float(default))
    return np.asarray(u, dtype=float)


def filter_setup(
    config: FilterConfig,
    columns: Mapping[str, Array],
    *,
    n: int,
    dt: float,
    collision_radius: Array,
    evader: Any,
    evader_config: Any,
    pursuers: tuple[Any, ...],
    n_paths: int,
) -> EvaderFilter:
    """The batch's filter from its config and per-episode columns.

    Args:
        config: the filter's config.
        columns: per-episode values of :data:`PER_EPISODE` (NaN: none), ``(n,)``.
        n: episodes.
        dt: the step (s).
        collision_radius: the scenario's collision radius per episode (m).
        evader: the evader's :class:`aacas.components.base.Agent`.
        evader_config: the evader's config (its speed and ``u_max`` key an ``hj`` table).
        pursuers: the active pursuers' agents.
        n_paths: scripted obstacles.

    Raises:
        ConfigError: an ``hj`` filter whose table would differ between episodes.
    """
    radius = np.asarray(columns["radius"], dtype=float)
    radius = np.where(np.isnan(radius), collision_radius, radius)
    margin = np.asarray(columns["margin"], dtype=float)
    u_max = np.asarray(evader.u_max, dtype=float)
    table = None
    if config.kind == "hj":
        margin = np.where(np.isnan(margin), hj_margin(config.nodes, DEFAULT_DOMAIN), margin)
        bound = np.where(np.isfinite(u_max), u_max, TWO_PI)
        speed = np.asarray(evader.state.speed, dtype=float)
        for name, values in (("speed", speed), ("u_max", bound), ("filter.radius", radius)):
            if len(values) and np.any(values != values[0]):
                raise ConfigError(
                    f"evader.{name}: the hj filter's table needs one value per batch "
                    "(do not vary it within a batch)"
                )
        table = ReachKey(
            float(evader_config.speed),
            config.pursuer_speed,
            float(bound[0]) if n else TWO_PI,
            config.pursuer_u_max,
            radius=float(radius[0]) if n else float(config.radius or 2.0),
            horizon=config.horizon,
            nodes=config.nodes,
            domain=DEFAULT_DOMAIN,
            accuracy=config.accuracy,
        )
        amax = np.zeros((n, len(pursuers) + n_paths))
    else:
        margin = np.where(np.isnan(margin), 0.0, margin)
        radius = radius + margin
        margin = np.zeros(n)
        bound = np.where(np.isfinite(u_max), u_max, CBF_TURN_PER_STEP / dt)
        amax = np.zeros((n, len(pursuers) + n_paths))
        if config.robust:
            for j, p in enumerate(pursuers):
                amax[:, j] = p.state.speed * pursuer_bound(p.component, p.gain, p.u_max)
    ones = np.ones(n)
    return EvaderFilter(
        FilterStatic(config.kind, table),
        radius,
        margin,
        bound,
        ones * config.alpha1 if "alpha1" not in columns else np.asarray(columns["alpha1"], float),
        ones * config.alpha2 if "alpha2" not in columns else np.asarray(columns["alpha2"], float),
        ones * config.gamma if "gamma" not in columns else np.asarray(columns["gamma"], float),
        amax,
    )


def filter_tables(flt: EvaderFilter) -> dict[str, NDArray[Any]]:
    """The ``hj`` filter's tables: ``V`` on its grid and ``S_e`` (none for the barriers)."""
    key = flt.static.table
    if key is None:
        return {}
    table = unavoidable_set(key=key)
    out = grid_tables("hj_value", table.grid, table.value)
    out["hj_s_e"] = table.s_e
    return {k: np.ascontiguousarray(v) for k, v in out.items()}


#: The compiled ``hj`` filter's tables, in the order of its ``T`` tuple.
HJ_TABLES = (*grid_names("hj_value"), "hj_s_e")


# ---- numpy ------------------------------------------------------------------------------
def apply(
    flt: EvaderFilter,
    u_nom: Array,
    evader: Any,
    obstacles: Any,
    accel: tuple[Array, Array],
    wind: tuple[Array, Array] | None,
    tables: Mapping[str, NDArray[Any]],
) -> tuple[Array, NDArray[np.bool_]]:
    """The filtered turn rates (rad/s) of a batch, and where the constraint was infeasible.

    Args:
        flt: the filter.
        u_nom: nominal turn rates (rad/s), ``(B,)``.
        evader: the evader (:class:`aacas.core.kinematics.Unicycle`) at the start of the step.
        obstacles: what it sees (:class:`aacas.components.base.Obstacles`), ``(B, K)``.
        accel: the obstacles' known accelerations ``(ax, ay)`` (m/s^2), ``(B, K)``.
        wind: the wind ``(x, y)`` (m/s) or ``None``.
        tables: :func:`filter_tables`.
    """
    w = flt.bound
    u_nom = np.clip(u_nom, -w, w)
    n, k = obstacles.distance.shape
    if k == 0:
        return u_nom, np.zeros(n, dtype=bool)
    rows = np.arange(n)
    j = np.argmin(obstacles.distance, axis=1)
    dx, dy = obstacles.ex[rows, j], obstacles.ey[rows, j]
    ovx, ovy = obstacles.vx[rows, j], obstacles.vy[rows, j]
    if flt.kind == "hj":
        theta_p = np.arctan2(ovy, ovx)
        x, y, psi = to_relative(evader.x, evader.y, evader.heading, evader.x - dx, evader.y - dy,
                                theta_p)  # fmt: skip
        grid, value = read_grid(tables, "hj_value")
        v, inside = interpolate(grid, value, x, y, psi)
        s_e, _ = interpolate(grid, tables["hj_s_e"], x, y, psi)
        act = inside & (v <= flt.margin)
        return np.where(act, np.where(s_e >= 0.0, w, -w), u_nom), np.zeros(n, dtype=bool)
    v = evader.speed
    evx, evy = v * evader.cos, v * evader.sin
    if wind is not None:
        evx, evy = evx + wind[0], evy + wind[1]
    args = (dx, dy, evx - ovx, evy - ovy, accel[0][rows, j], accel[1][rows, j],
            flt.amax[rows, j], v, -evader.sin, evader.cos, flt.radius)  # fmt: skip
    if flt.kind == "hocbf_distance":
        a, b = hocbf_constraint(*args, flt.alpha1, flt.alpha2)
    else:
        a, b = cone_constraint(*args, flt.gamma)
    return qp_clip(u_nom, a, b, w)


# ---- compiled rows -------------------------------------------------------------------------
@nb.njit(inline="always", error_model="numpy")
def _nearest(s, i, W, A, X):  # type: ignore[no-untyped-def]
    """The nearest obstacle: ``D = p_e - p_o``, its velocity, known acceleration and ``amax``.

    ``X`` holds per obstacle ``(OX, OY, VA, VB, OSPD, D, MODE, AX, AY, AMAX)``: the engine's
    obstacle tuple, then the fields of its acceleration (-1: none) and acceleration bound.
    """
    best = math.inf
    dx = 0.0
    dy = 0.0
    vx = 0.0
    vy = 0.0
    ax = 0.0
    ay = 0.0
    am = 0.0
    for k in range(len(X)):
        o = X[k]
        d = s[o[5] + i]
        if d < best:
            best = d
            dx = s[A[0] + i] - s[o[0] + i]
            dy = s[A[1] + i] - s[o[1] + i]
            if o[6] == 1:
                vx = s[o[4] + i] * s[o[2] + i]
                vy = s[o[4] + i] * s[o[3] + i]
                if W[8]:
                    vx = vx + s[W[4] + i]
                    vy = vy + s[W[5] + i]
            else:
                vx = s[o[2] + i]
                vy = s[o[3] + i]
            ax = 2.0 * s[o[7] + i] if o[7] >= 0 else 0.0
            ay = 2.0 * s[o[8] + i] if o[8] >= 0 else 0.0
            am = s[o[9] + i]
    return dx, dy, vx, vy, ax, ay, am


@nb.njit(inline="always", error_model="numpy")
def _evader_velocity(s, i, W, A):  # type: ignore[no-untyped-def]
    vx = s[A[5] + i] * s[A[3] + i]
    vy = s[A[5] + i] * s[A[4] + i]
    if W[8]:
        return vx + s[W[4] + i], vy + s[W[5] + i]
    return vx, vy


@nb.njit(inline="always", error_model="numpy")
def hocbf_row(s, i, W, A, F, X, u):  # type: ignore[no-untyped-def]
    """The HOCBF filter on one row: ``(u, infeasible)``.

    ``F = (RADIUS, MARGIN, BOUND, ALPHA1, ALPHA2, GAMMA)`` field offsets; ``u`` is the
    nominal turn rate, already clipped to the bound.
    """
    dx, dy, ovx, ovy, ax, ay, am = _nearest(s, i, W, A, X)
    evx, evy = _evader_velocity(s, i, W, A)
    a, b = _hocbf_row(dx, dy, evx - ovx, evy - ovy, ax, ay, am, s[A[5] + i], -s[A[4] + i],
                      s[A[3] + i], s[F[0] + i], s[F[3] + i], s[F[4] + i])  # fmt: skip
    return qp_clip_row(u, a, b, s[F[2] + i])


@nb.njit(inline="always", error_model="numpy")
def cone_row(s, i, W, A, F, X, u):  # type: ignore[no-untyped-def]
    """The collision-cone filter on one row: ``(u, infeasible)`` (as :func:`hocbf_row`)."""
    dx, dy, ovx, ovy, ax, ay, am = _nearest(s, i, W, A, X)
    evx, evy = _evader_velocity(s, i, W, A)
    a, b = _cone_row(dx, dy, evx - ovx, evy - ovy, ax, ay, am, s[A[5] + i], -s[A[4] + i],
                     s[A[3] + i], s[F[0] + i], s[F[5] + i])  # fmt: skip
    return qp_clip_row(u, a, b, s[F[2] + i])


@nb.njit(inline="always", error_model="numpy")
def hj_row(s, i, W, A, F, X, u, T):  # type: ignore[no-untyped-def]
    """The HJ filter on one row: ``(u, 0.0)``; ``T`` = :data:`HJ_TABLES`."""
    dx, dy, ovx, ovy, _ax, _ay, _am = _nearest(s, i, W, A, X)
    c = s[A[3] + i]
    sn = s[A[4] + i]
    # The obstacle in the evader's frame (air3d x, y) and its heading relative to it.
    x = -(c * dx + sn * dy)
    y = -(-sn * dx + c * dy)
    psi = math.atan2(c * ovy - sn * ovx, c * ovx + sn * ovy)
    v, inside = interp3(T[0], T[1], T[2], T[3], T[4], x, y, psi)
    if inside and v <= s[F[1] + i]:
        s_e, _ = interp3(T[5], T[1], T[2], T[3], T[4], x, y, psi)
        w = s[F[2] + i]
        return (w if s_e >= 0.0 else -w), 0.0
    return u, 0.0


#: The compiled row function of each kind, and whether it reads tables.
ROWS: dict[str, tuple[Any, bool]] = {
    "hocbf_distance": (hocbf_row, False),
    "collision_cone": (cone_row, False),
    "hj": (hj_row, True),
}


# ---- a plain scalar reference (tests) ------------------------------------------------------
def reference_filter(
    kind: str,
    u_nom: float,
    evader: tuple[float, float, float, float],
    obstacle: tuple[float, float, float, float, float, float],
    *,
    radius: float,
    bound: float,
    alpha1: float = 2.0,
    alpha2: float = 2.0,
    gamma: float = 1.0,
    amax: float = 0.0,
    wind: tuple[float, float] = (0.0, 0.0),
) -> tuple[float, bool]:
    """One barrier filter step written out with ``math`` only (no shared code).

    Args:
        kind: ``hocbf_distance`` or ``collision_cone``.
        u_nom: nominal turn rate (rad/s).
        evader: ``(x, y, heading, speed)`` (m, rad, m/s).
        obstacle: ``(x, y, vx, vy, ax, ay)`` (m, m/s, m/s^2).
        radius: R (m).
        bound: w (rad/s).
        alpha1: the HOCBF's gain of h (1/s).
        alpha2: the HOCBF's gain of psi1 (1/s).
        gamma: the cone's gain (1/s).
        amax: the robust acceleration bound (m/s^2).
        wind: the wind (m/s).

    Returns:
        The turn rate and whether the constraint was infeasible.
    """
    ex, ey, th, v = evader
    ox, oy, ovx, ovy, oax, oay = obstacle
    evx = v * math.cos(th) + wind[0]
    evy = v * math.sin(th) + wind[1]
    nx, ny = -math.sin(th), math.cos(th)
    if kind == "hocbf_distance":
        d = (ex - ox, ey - oy)
        dv = (evx - ovx, evy - ovy)
        h = d[0] ** 2 + d[1] ** 2 - radius**2
        hdot = 2 * (d[0] * dv[0] + d[1] * dv[1])
        # h'' = 2|Dv|^2 + 2 D.(v u n - a_o); worst case of -2 D.a_o is -2|D| amax.
        lg = 2 * v * (d[0] * nx + d[1] * ny)
        lf2 = 2 * (dv[0] ** 2 + dv[1] ** 2) - 2 * (d[0] * oax + d[1] * oay)
        lf2 -= 2 * math.hypot(*d) * amax
        rhs = -(lf2 + (alpha1 + alpha2) * hdot + alpha1 * alpha2 * h)
    else:
        r = (ox - ex, oy - ey)
        vr = (ovx - evx, ovy - evy)
        nr = math.hypot(*vr)
        s = math.sqrt(max(r[0] ** 2 + r[1] ** 2 - radius**2, 0.0))
        h = r[0] * vr[0] + r[1] * vr[1] + s * nr
        w_vec = (r[0] + s * vr[0] / max(nr, TINY), r[1] + s * vr[1] / max(nr, TINY))
        lf = nr**2 + nr * (r[0] * vr[0] + r[1] * vr[1]) / max(s, TINY)
        lf += w_vec[0] * oax + w_vec[1] * oay - math.hypot(*w_vec) * amax
        lg = -v * (nx * w_vec[0] + ny * w_vec[1])
        rhs = -lf - gamma * h
    # a u >= rhs on [-bound, bound]
    lo, hi = -bound, bound
    if lg > 0:
        lo = max(lo, rhs / lg)
    elif lg < 0:
        hi = min(hi, rhs / lg)
    elif rhs > 0:
        return 0.0, True
    if lo > hi:
        return math.copysign(bound, lg), True
    return min(max(u_nom, lo), hi), False


__all__ = [
    "ACCURACIES",
    "CBF_TURN_PER_STEP",
    "EvaderFilter",
    "FilterConfig",
    "FilterStatic",
    "HJ_MARGIN_CELLS",
    "HJ_TABLES",
    "ROWS",
    "apply",
    "cone_constraint",
    "cone_value",
    "filter_setup",
    "filter_tables",
    "hocbf_constraint",
    "hj_margin",
    "hocbf_value",
    "pursuer_bound",
    "qp_clip",
    "qp_clip_row",
    "reference_filter",
    "static_fields",
]

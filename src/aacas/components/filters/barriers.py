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
from typing import Any, Literal

import numba as nb
import numpy as np
from numpy.typing import NDArray
from pydantic import Field, model_validator

from aacas.components.filters.base import FilterConfig
from aacas.components.rows import agent_velocity, obstacle_velocity
from aacas.core.errors import ConfigError
from aacas.core.hj import ACCURACIES, DEFAULT_DOMAIN, TWO_PI, ReachKey
from aacas.core.kinematics import Array
from aacas.core.units import NonNegative, Rate, Speed

FilterKind = Literal["hocbf_distance", "collision_cone", "hj"]
#: Without an evader ``u_max``, a barrier filter's bound is this turn per step (rad) over dt.
CBF_TURN_PER_STEP = 0.5
#: The ``hj`` filter's default value margin, in cells of its table's position grid; also
#: the least margin validated against the HJ-optimal pursuer (51^3, 71^3 and 91^3 tables).
HJ_MARGIN_CELLS = 1.5


def hj_margin(nodes: int, domain: tuple[float, float, float, float] = DEFAULT_DOMAIN) -> float:
    """The ``hj`` filter's default margin (m): :data:`HJ_MARGIN_CELLS` grid cells.

    The value read from a table is off by up to about a cell's width (trilinear
    interpolation of a value whose position gradient is at most 1), and the error adds
    up along a filtered trajectory that switches at ``V = margin`` many times. On the
    position test with eight pursuer headings against the HJ-optimal pursuer
    (``benchmarks/hj_filter.py --headings 8``), 1.5 cells keeps every start beyond a
    band of ``U(T)``'s boundary free of collisions within ``T`` on 51^3, 71^3 and 91^3
    tables, where 1.25 cells does not on 51^3 (``docs/safety-filters.md``).
    """
    spacing = max((domain[1] - domain[0]), (domain[3] - domain[2])) / (nodes - 1)
    return HJ_MARGIN_CELLS * spacing


def check_hj_margin(margin: Array, nodes: int, allowed: bool) -> None:
    """Refuse an ``hj`` margin below the validated :func:`hj_margin` unless ``allowed``.

    Raises:
        ConfigError: naming ``evader.filter.margin``, the least validated value and the
            switch that accepts a smaller one.
    """
    least = hj_margin(nodes)
    m = np.asarray(margin, dtype=float)
    low = m[np.isfinite(m) & (m < least * (1.0 - 1e-9))]
    if len(low) and not allowed:
        raise ConfigError(
            f"evader.filter.margin = {float(low.min()):g} m: below {least:.4g} m, the least "
            f"margin validated for a {nodes}^3 table ({HJ_MARGIN_CELLS:g} cells of its "
            "grid); set evader.filter.small_margin = true to use it anyway"
        )


#: Guards divisions in the cone barrier (m, m/s): inside the disc, or no relative motion.
TINY = 1e-9


class BuiltinFilterConfig(FilterConfig):
    """The built-in filters' config: ``hocbf_distance``, ``collision_cone`` and ``hj`` share it.

    Fields a kind does not use keep their values and do nothing.
    """

    kind: FilterKind = Field(
        description="which filter: hocbf_distance, collision_cone, or hj, the least-restrictive one"
    )
    margin: NonNegative | None = Field(
        None,
        description=(
            "barrier kinds: added to the radius, none = 0; hj: the value margin epsilon, "
            "none = 1.5 cells of the table's position grid, also the least accepted (m)"
        ),
    )
    small_margin: bool = Field(
        False,
        description=(
            "hj: accept a margin below 1.5 cells of the table's grid, the least validated "
            "against the HJ-optimal pursuer"
        ),
    )
    alpha1: Rate = Field(2.0, description="hocbf_distance: class-K gain of h (1/s)")
    alpha2: Rate = Field(2.0, description="hocbf_distance: class-K gain of psi1 (1/s)")
    gamma: Rate = Field(1.0, description="collision_cone: class-K gain of h (1/s)")
    tie_break: Literal["left", "none"] = Field(
        "left",
        description=(
            "barrier kinds: where the constraint is infeasible and the turn rate cannot "
            "change it (the obstacle dead ahead or behind), 'left' turns left at the full "
            "bound, 'none' flies straight"
        ),
    )
    robust: bool = Field(
        False,
        description=(
            "barrier kinds: bound each pursuer's unknown acceleration by v_p u_p (worst case) "
            "instead of taking it as 0"
        ),
    )
    pursuer_speed: Speed = Field(4.0, description="hj: the table's pursuer speed v_p (m/s)")
    pursuer_u_max: float = Field(
        TWO_PI, gt=0, le=1e3, description="hj: the table's pursuer turn-rate bound (rad/s)"
    )
    horizon: float = Field(4.75, gt=0, le=1e4, description="hj: the table's horizon T (s)")
    nodes: int = Field(51, ge=5, le=301, description="hj: the table's nodes per axis (-)")
    accuracy: Literal["low", "medium", "high", "very_high"] = Field(
        "medium", description="hj: the table's solver accuracy"
    )
    solver: Literal["hj_reachability", "capture"] = Field(
        "hj_reachability",
        description="hj: the table's solver: hj_reachability (JAX), or capture (compiled, no JAX)",
    )

    @model_validator(mode="after")
    def _hj_table(self) -> BuiltinFilterConfig:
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
                    solver=self.solver,
                )
            except ConfigError as exc:
                raise ValueError(f"the value table: {exc}") from None
            if self.margin is not None:
                try:
                    check_hj_margin(np.asarray([self.margin]), self.nodes, self.small_margin)
                except ConfigError as exc:
                    raise ValueError(str(exc).removeprefix("evader.filter.")) from None
        return self


#: Filter fields that change the code path or the tables: one batch per value.
STATIC_FILTER_FIELDS = frozenset(
    {
        "kind",
        "robust",
        "pursuer_speed",
        "pursuer_u_max",
        "horizon",
        "nodes",
        "accuracy",
        "solver",
        "small_margin",
    }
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


def qp_clip(
    u_nom: Array, a: Array, b: Array, w: Array, tie: Array | float = 0.0
) -> tuple[Array, NDArray[np.bool_]]:
    """The exact solution of ``min (u - u_nom)^2`` s.t. ``a u >= b``, ``|u| <= w``.

    The feasible set is an interval ``I``: ``[max(-w, b/a), w]`` for ``a > 0``,
    ``[-w, min(w, b/a)]`` for ``a < 0``, ``[-w, w]`` or empty for ``a = 0`` (``b <= 0``
    or not). The solution is ``u_nom`` clipped to ``I``; where ``I`` is empty,
    ``w sign(a)``, and ``tie * w`` where ``a = 0`` (``tie`` 1: turn left, 0: straight).

    Returns:
        The turn rates (rad/s) and where the constraint was infeasible.
    """
    q = b / np.where(a != 0.0, a, 1.0)
    lo = np.where(a > 0.0, np.maximum(-w, q), -w)
    hi = np.where(a < 0.0, np.minimum(w, q), w)
    bad = (lo > hi) | ((a == 0.0) & (b > 0.0))
    u = np.minimum(np.maximum(u_nom, lo), hi)
    side = np.where(a > 0.0, 1.0, np.where(a < 0.0, -1.0, tie))
    return np.where(bad, w * side, u), bad


_hocbf_row = nb.njit(inline="always", error_model="numpy")(hocbf_constraint)
_cone_row = nb.njit(inline="always", error_model="numpy")(cone_constraint)


@nb.njit(inline="always", error_model="numpy")
def qp_clip_row(u_nom, a, b, w, tie=0.0):  # type: ignore[no-untyped-def]
    """:func:`qp_clip` for one row: ``(u, 1.0 if infeasible else 0.0)``."""
    q = b / a if a != 0.0 else 0.0
    lo = (q if q > -w else -w) if a > 0.0 else -w
    hi = (q if q < w else w) if a < 0.0 else w
    bad = lo > hi or (a == 0.0 and b > 0.0)
    u = lo if u_nom < lo else (hi if u_nom > hi else u_nom)
    if bad:
        return (w if a > 0.0 else (-w if a < 0.0 else tie * w)), 1.0
    return u, 0.0


def barrier_bound(u_max: Array, dt: float) -> Array:
    """A barrier filter's turn-rate bound ``w`` (rad/s).

    The evader's ``u_max``, else :data:`CBF_TURN_PER_STEP` ``/ dt``.
    """
    u = np.asarray(u_max, dtype=float)
    return np.where(np.isfinite(u), u, CBF_TURN_PER_STEP / dt)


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


def barrier_setup(
    config: Any, columns: Mapping[str, Array], context: Any
) -> tuple[dict[str, Array], dict[str, Any]]:
    """A barrier filter's parameters: ``radius`` (plus ``margin``), ``bound``, ``tie``, ``amax``.

    ``amax`` per obstacle: ``v_p u_p`` (:func:`pursuer_bound`) for a pursuer with
    ``robust``, else 0 (a scripted obstacle's acceleration is known exactly).
    """
    n = context.n
    radius = np.asarray(columns["radius"], dtype=float)
    radius = np.where(np.isnan(radius), context.collision_radius, radius)
    margin = np.asarray(columns["margin"], dtype=float)
    radius = radius + np.where(np.isnan(margin), 0.0, margin)
    amax = np.zeros((n, context.n_obstacles))
    if config.robust:
        for j, p in enumerate(context.pursuers):
            amax[:, j] = p.state.speed * pursuer_bound(p.component, p.gain, p.u_max)
    params = {"radius": radius, "bound": barrier_bound(context.evader.u_max, context.dt)}
    params["tie"] = np.full(n, 1.0 if getattr(config, "tie_break", "none") == "left" else 0.0)
    params["amax"] = amax
    return params, {"robust": bool(config.robust)}


#: What :func:`barrier_inputs` gives: the eleven arrays the barriers' math takes first.
BarrierInputs = tuple[Array, Array, Array, Array, Array, Array, Array, Array, Array, Array, Array]


# ---- compiled rows -------------------------------------------------------------------------
@nb.njit(inline="always", error_model="numpy")
def nearest_row(s, i, W, A, X):  # type: ignore[no-untyped-def]
    """The nearest obstacle of row ``i``: ``D = p_e - p_o``, its velocity and acceleration.

    ``X`` as :class:`aacas.components.filters.base.FilterRule` describes it. Returns
    ``(dx, dy, vx, vy, ax, ay, k)``: ``k`` the obstacle's index (the first of equal
    distances), for its per-obstacle parameters ``X[k][9:]``.
    """
    best = math.inf
    kbest = 0
    for k in range(len(X)):
        d = s[X[k][5] + i]
        if d < best:
            best = d
            kbest = k
    o = X[kbest]
    dx = s[A[0] + i] - s[o[0] + i]
    dy = s[A[1] + i] - s[o[1] + i]
    vx, vy = obstacle_velocity(s, i, W, o)
    ax = 2.0 * s[o[7] + i] if o[7] >= 0 else 0.0
    ay = 2.0 * s[o[8] + i] if o[8] >= 0 else 0.0
    return dx, dy, vx, vy, ax, ay, kbest


@nb.njit(inline="always", error_model="numpy")
def hocbf_row(s, i, W, A, F, X, u):  # type: ignore[no-untyped-def]
    """The HOCBF filter on one row: ``(u, infeasible)``.

    ``F = (RADIUS, BOUND, ALPHA1, ALPHA2, TIE)``; ``X[k][9]`` the obstacle's ``amax``; ``u`` the
    nominal turn rate, already clipped to the bound.
    """
    dx, dy, ovx, ovy, ax, ay, k = nearest_row(s, i, W, A, X)
    evx, evy = agent_velocity(s, i, W, A)
    a, b = _hocbf_row(dx, dy, evx - ovx, evy - ovy, ax, ay, s[X[k][9] + i], s[A[5] + i],
                      -s[A[4] + i], s[A[3] + i], s[F[0] + i], s[F[2] + i], s[F[3] + i])  # fmt: skip
    return qp_clip_row(u, a, b, s[F[1] + i], s[F[4] + i])


@nb.njit(inline="always", error_model="numpy")
def cone_row(s, i, W, A, F, X, u):  # type: ignore[no-untyped-def]
    """The cone filter on one row: ``(u, infeasible)``; ``F = (RADIUS, BOUND, GAMMA, TIE)``."""
    dx, dy, ovx, ovy, ax, ay, k = nearest_row(s, i, W, A, X)
    evx, evy = agent_velocity(s, i, W, A)
    a, b = _cone_row(dx, dy, evx - ovx, evy - ovy, ax, ay, s[X[k][9] + i], s[A[5] + i],
                     -s[A[4] + i], s[A[3] + i], s[F[0] + i], s[F[2] + i])  # fmt: skip
    return qp_clip_row(u, a, b, s[F[1] + i], s[F[3] + i])


def barrier_inputs(view: Any, params: Mapping[str, Array]) -> BarrierInputs:
    """The barrier arguments of the nearest obstacle, as :func:`hocbf_constraint` takes them.

    ``(dx, dy, dvx, dvy, aox, aoy, amax, v, nx, ny, radius)`` for a batch
    (:class:`aacas.components.filters.base.FilterView`), with ``params["amax"]`` per obstacle.
    """
    obs = view.obstacles
    rows = np.arange(len(view.u_nom))
    j = view.nearest()
    evx, evy = view.velocity
    e = view.evader
    return (obs.ex[rows, j], obs.ey[rows, j], evx - obs.vx[rows, j], evy - obs.vy[rows, j],
            view.accel[0][rows, j], view.accel[1][rows, j], params["amax"][rows, j], e.speed,
            -e.sin, e.cos, params["radius"])  # fmt: skip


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
    tie_break: str = "none",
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
        tie_break: ``"left"``: an infeasible constraint that the turn rate cannot change
            turns left at the bound; ``"none"``: straight.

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
        return (bound if tie_break == "left" else 0.0), True
    if lo > hi:
        return math.copysign(bound, lg), True
    return min(max(u_nom, lo), hi), False


__all__ = [
    "ACCURACIES",
    "BuiltinFilterConfig",
    "CBF_TURN_PER_STEP",
    "HJ_MARGIN_CELLS",
    "TINY",
    "barrier_bound",
    "barrier_inputs",
    "barrier_setup",
    "cone_constraint",
    "cone_row",
    "cone_value",
    "check_hj_margin",
    "hj_margin",
    "hocbf_constraint",
    "hocbf_row",
    "hocbf_value",
    "nearest_row",
    "pursuer_bound",
    "qp_clip",
    "qp_clip_row",
    "reference_filter",
]

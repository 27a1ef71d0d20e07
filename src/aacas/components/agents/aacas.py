"""The AACAS evader: a hybrid go-to-goal / orbit vector-field planner (kind ``"aacas"``).

The planner is a pure function of the agent's state, what it observes of the
obstacles, its orbit memory and its clock; it returns a desired heading and the
updated memory. Its rules are those of the original implementation (mirrored in
``docs/reproduction.md``):

- goal frame: the direction to the goal is +y; an obstacle is *close* if it lies
  ahead (``forward > ignore_behind``) and nearer than ``r_safe``;
- no close obstacle: head for the goal;
- close: orbit it (:func:`aacas.components.fields.orbit_field`) in a direction ``w`` decided
  when it becomes close after more than ``orbit_change_wait`` not close, from the
  predicted lateral offset; with several close obstacles, each one's unit field is
  weighted by ``1 / d`` and summed.

Variants choose the laws for ``r_safe`` and ``k_conv`` (:mod:`aacas.components.fields`).
This module holds the whole component: its parameters, the numpy rule and the
compiled engine's rule.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import replace
from typing import Any, Literal

import numba as nb
import numpy as np
from numba.extending import overload
from numpy.typing import NDArray
from pydantic import Field, field_validator, model_validator

from aacas.components.base import (
    MAX_RATE,
    CompiledRule,
    Evader,
    EvaderConfig,
    EvaderView,
    Memory,
    NonNegative,
    Params,
    Position,
    Positive,
    register,
)
from aacas.components.fields import (
    CONVERGENCE_LAWS,
    RADIUS_LAWS,
    RADIUS_LAWS_NEEDING_U_MAX,
    convergence_gain,
    orbit_field,
    safety_radius,
)
from aacas.components.rows import obstacle_velocity
from aacas.core.errors import ConfigError
from aacas.core.kinematics import Array
from aacas.core.trig import exp_neg_array

Variant = Literal["original", "convergence", "radius", "both"]
Rules = Literal["v1", "v2"]
VARIANTS: tuple[str, ...] = ("original", "convergence", "radius", "both")


def variant_laws(
    variant: str, rules: str, radius_law: str | None = None, convergence_law: str | None = None
) -> tuple[str, str]:
    """(radius law, convergence law) of a variant under a code version's rules.

    ``original`` uses constant laws, ``convergence`` the rules' convergence law,
    ``radius`` the rules' radius law, ``both`` both; explicit laws override.
    """
    radius = rules if variant in ("radius", "both") else "constant"
    convergence = rules if variant in ("convergence", "both") else "constant"
    return radius_law or radius, convergence_law or convergence


class AacasConfig(EvaderConfig):
    """The AACAS evader: start state, goal, heading controller and planner parameters."""

    kind: str = Field("aacas", description="which component steers this agent")
    variant: Variant = Field("original", description="AACAS variant")
    rules: Rules = Field("v1", description="which code version's adaptive rules the variant uses")
    radius_law: str | None = Field(
        None, description="override the variant's radius law: a name in fields.RADIUS_LAWS"
    )
    convergence_law: str | None = Field(
        None,
        description="override the variant's convergence law: a name in fields.CONVERGENCE_LAWS",
    )
    r_min: Positive = Field(5.0, description="minimum / constant safety radius (m)")
    k_conv: float = Field(0.01, ge=0, le=MAX_RATE, description="constant convergence gain (1/m^2)")
    velocity_avoid_mod: float = Field(
        1.75,
        ge=-MAX_RATE,
        le=MAX_RATE,
        description="lateral-velocity weight of the orbit-direction prediction (s/s)",
    )
    ignore_behind: Position = Field(-1.5, description="ignore obstacles with forward <= this (m)")
    orbit_change_wait: NonNegative = Field(0.1, description="wait before a new orbit decision (s)")
    refresh_last_close: bool = Field(
        True,
        description="refresh the last-close time on every close step, as the original, or only "
        "when a decision is made",
    )

    @field_validator("radius_law")
    @classmethod
    def _known_radius_law(cls, value: str | None) -> str | None:
        if value is not None and value not in RADIUS_LAWS:
            raise ValueError(f"unknown radius law; laws are: {', '.join(RADIUS_LAWS)}")
        return value

    @field_validator("convergence_law")
    @classmethod
    def _known_convergence_law(cls, value: str | None) -> str | None:
        if value is not None and value not in CONVERGENCE_LAWS:
            raise ValueError(f"unknown convergence law; laws are: {', '.join(CONVERGENCE_LAWS)}")
        return value

    @property
    def laws(self) -> tuple[str, str]:
        """The (radius law, convergence law) in effect."""
        return variant_laws(self.variant, self.rules, self.radius_law, self.convergence_law)

    @model_validator(mode="after")
    def _u_max_for_law(self) -> AacasConfig:
        radius = self.laws[0]
        if radius in RADIUS_LAWS_NEEDING_U_MAX and self.u_max is None:
            raise ValueError(
                f"radius law {radius!r} (variant {self.variant!r}, rules {self.rules!r}) needs "
                "evader.u_max to be set"
            )
        return self


def _laws(
    variant: np.ndarray, rules: np.ndarray, radius: np.ndarray, convergence: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per-episode (radius law, convergence law) names from the variant and overrides."""
    factors = [
        np.unique(c.astype(str), return_inverse=True) for c in (variant, rules, radius, convergence)
    ]
    shape = tuple(len(u) for u, _ in factors)
    combined = np.ravel_multi_index(tuple(i for _, i in factors), shape)
    keys, inverse = np.unique(combined, return_inverse=True)
    out_r = np.empty(len(keys), dtype=object)
    out_c = np.empty(len(keys), dtype=object)
    for i, key in enumerate(keys):
        v, ru, r, c = (
            str(u[j]) for (u, _), j in zip(factors, np.unravel_index(key, shape), strict=True)
        )
        out_r[i], out_c[i] = variant_laws(
            v, ru, None if r == "None" else r, None if c == "None" else c
        )
    return out_r[inverse], out_c[inverse]


def _coefficients(
    names: np.ndarray, registry: Mapping[str, Any], what: str, *args: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    a = np.empty(len(names))
    b = np.empty(len(names))
    for name in np.unique(names.astype(str)):
        if name not in registry:
            raise ConfigError(
                f"evader.{what}: unknown law {name!r}; laws are: {', '.join(registry)}"
            )
        rows = names == name
        ca, cb = registry[str(name)](*(x[rows] for x in args))
        a[rows] = ca
        b[rows] = cb
    return a, b


def aacas_heading(
    view: EvaderView,
    params: Params,
    memory: Memory,
) -> tuple[Array, Memory]:
    """Desired heading (rad) of the AACAS planner for a batch, and the new memory.

    Args:
        view: what the evaders see; ``view.agent.speed`` is also the planner's ``vmax``.
        params: the per-episode parameters of :meth:`Aacas.prepare`.
        memory: orbit memory, ``direction`` (+1 clockwise, -1 counter-clockwise, 0 never
            decided) and ``last_close`` (the clock at the last close step, ``-inf``
            if never), each ``(B, K)``.
    """
    agent, goal, obstacles, clock = view.agent, view.goal, view.obstacles, view.t
    vmax = agent.speed[:, None]
    # Goal frame: +y along the unit vector (ux, uy) to the goal; lateral (+x) = right.
    ux = (goal.dx / goal.distance)[:, None]
    uy = (goal.dy / goal.distance)[:, None]
    ex, ey = obstacles.ex, obstacles.ey  # e = p_agent - c; the obstacle is at -e
    forward = -(ex * ux + ey * uy)
    distance = obstacles.distance

    r_safe = safety_radius(
        params["radius_floor"][:, None], params["radius_mult"][:, None], vmax, obstacles.speed
    )
    close = (forward > params["ignore_behind"][:, None]) & (distance < r_safe)
    last = memory["last_close"]
    wait = params["orbit_change_wait"][:, None]
    decide = close & (clock[:, None] - last > wait)

    direction = memory["direction"]
    if decide.any():
        # Few rows decide at a time: predict only there.
        rows = np.flatnonzero(decide.any(axis=1))
        rux, ruy = ux[rows], uy[rows]
        vx, vy = obstacles.vx[rows], obstacles.vy[rows]
        lateral = -(ex[rows] * ruy - ey[rows] * rux)
        v_forward = vx * rux + vy * ruy
        v_lateral = vx * ruy - vy * rux
        t_y = forward[rows] / (vmax[rows] - v_forward)
        lateral_pred = lateral + params["velocity_avoid_mod"][rows, None] * v_lateral * t_y
        # NaN >= 0 is False: an undefined prediction orbits counter-clockwise, as coded.
        direction = direction.copy()
        direction[rows] = np.where(
            decide[rows], np.where(lateral_pred >= 0.0, 1.0, -1.0), direction[rows]
        )
    refresh = params["refresh_last_close"]
    stamp = close if refresh.all() else np.where(refresh[:, None] != 0.0, close, decide)
    new_memory = {"direction": direction, "last_close": np.where(stamp, clock[:, None], last)}

    if not close.any():
        return np.arctan2(goal.dy, goal.dx), new_memory
    k1 = params["conv_k1"]
    k_conv = convergence_gain(
        params["conv_k0"][:, None], k1[:, None], distance if k1.any() else None
    )
    ox, oy = orbit_field(ex, ey, r_safe, k_conv, direction, norm_sq=obstacles.distance_sq)
    if ox.shape[1] == 1:
        # One obstacle: the field's direction is all that matters.
        dx, dy = ox[:, 0], oy[:, 0]
        any_close: NDArray[np.bool_] = close[:, 0]
    else:
        # Each close obstacle's field scaled to unit length (vmax drops out of the
        # direction), weighted by 1 / distance, summed.
        weight = np.where(close, 1.0 / (np.sqrt(ox * ox + oy * oy) * distance), 0.0)
        dx = (ox * weight).sum(axis=1)
        dy = (oy * weight).sum(axis=1)
        any_close = np.asarray(close.any(axis=1))
    return (
        np.arctan2(np.where(any_close, dy, goal.dy), np.where(any_close, dx, goal.dx)),
        new_memory,
    )


# ---- the compiled rule -------------------------------------------------------------------
# P = (FLOOR, MULT, K0, K1, VAM, IB, WAIT, REFRESH); per obstacle M = (W, LAST, DEC, KG);
# per obstacle X = (OX, OY, VA, VB, OSPD, D, MODE); W = (T, GX, GY, GD, ...);
# A = (X, Y, H, C, S, V, R): see aacas.engines.compiled.


@nb.njit(inline="always", error_model="numpy")
def _gain(s, i, P, kg):  # type: ignore[no-untyped-def]
    """Convergence gain ``k0 + k1 exp(-d)`` (just ``k0`` for the fixed law, ``k1 = 0``)."""
    k1 = s[P[3] + i]
    return s[P[2] + i] + k1 * s[kg + i] if k1 != 0.0 else s[P[2] + i]


@nb.njit(inline="always", error_model="numpy")
def _radius(s, i, P, v, ospd):  # type: ignore[no-untyped-def]
    floor = s[P[0] + i]
    m = s[P[1] + i] * (v + ospd)
    return floor if floor >= m else m


@nb.njit(inline="always", error_model="numpy")
def _geometry(s, i, W, A, o):  # type: ignore[no-untyped-def]
    """``(ex, ey, ex^2 + ey^2, gx, gy, ux, uy, forward)`` of row ``i`` and obstacle ``o``."""
    x = s[A[0] + i]
    y = s[A[1] + i]
    ex = x - s[o[0] + i]
    ey = y - s[o[1] + i]
    gx = s[W[1] + i] - x
    gy = s[W[2] + i] - y
    ux = gx / s[W[3] + i]
    uy = gy / s[W[3] + i]
    return ex, ey, ex * ex + ey * ey, gx, gy, ux, uy, -(ex * ux + ey * uy)


@nb.njit(inline="always", error_model="numpy")
def _memory(s, i, W, A, P, m, o):  # type: ignore[no-untyped-def]
    """Orbit test and memory for one obstacle: ``(close, decide, field x, field y)``."""
    ex, ey, d2, gx, gy, ux, uy, forward = _geometry(s, i, W, A, o)
    r = _radius(s, i, P, s[A[5] + i], s[o[4] + i])
    t = s[W[0] + i]
    last = s[m[1] + i]
    close = (forward > s[P[5] + i]) & (s[o[5] + i] < r)
    decide = close & (t - last > s[P[6] + i])
    stamp = close if s[P[7] + i] != 0.0 else decide
    s[m[1] + i] = t if stamp else last
    s[m[2] + i] = 1.0 if decide else 0.0
    w = s[m[0] + i]
    gamma = _gain(s, i, P, m[3]) * (r * r - d2)
    return close, decide, gamma * ex + w * ey, gamma * ey - w * ex


@nb.njit(inline="always", error_model="numpy")
def _row_one(s, ints, i, W, A, P, M, X):  # type: ignore[no-untyped-def]
    """:func:`_row` for one obstacle: its field's direction is all that matters."""
    close, decide, fx, fy = _memory(s, i, W, A, P, M[0], X[0])
    x = s[A[0] + i]
    y = s[A[1] + i]
    gx = s[W[1] + i] - x
    gy = s[W[2] + i] - y
    return (fx if close else gx), (fy if close else gy), (1.0 if decide else 0.0)


def _obstacles(s, i, W, A, P, M, X):  # type: ignore[no-untyped-def]
    """``(tx, ty, any close, any decides)``: the weighted sum of the close obstacles' fields.

    Compiled only (:func:`_obstacles_unrolled`): written out term by term for the
    game's number of obstacles.
    """
    raise NotImplementedError("compiled only")


#: One obstacle's term of :func:`_obstacles`, in the order of the sum (obstacle 0 first).
_TERM = """
    close, decide, fx, fy = _memory(s, i, W, A, P, M[{k}], X[{k}])
    wgt = 1.0 / (math.sqrt(fx * fx + fy * fy) * s[X[{k}][5] + i]) if close else 0.0
    tx += fx * wgt
    ty += fy * wgt
    anyc = anyc | close
    anyd = anyd | decide"""


#: Most obstacles for which :func:`_obstacles` is written out term by term.
UNROLL_MAX = 8


def _obstacles_loop(s, i, W, A, P, M, X):  # type: ignore[no-untyped-def]
    """:func:`_obstacles` as a loop (more than :data:`UNROLL_MAX` obstacles)."""
    tx = 0.0
    ty = 0.0
    anyc = False
    anyd = False
    for k in range(len(X)):
        close, decide, fx, fy = _memory(s, i, W, A, P, M[k], X[k])
        wgt = 1.0 / (math.sqrt(fx * fx + fy * fy) * s[X[k][5] + i]) if close else 0.0
        tx += fx * wgt
        ty += fy * wgt
        anyc = anyc | close
        anyd = anyd | decide
    return tx, ty, anyc, anyd


@overload(_obstacles, inline="always")
def _obstacles_unrolled(s, i, W, A, P, M, X):  # type: ignore[no-untyped-def]
    """The sum over the obstacles written out term by term for ``len(X)`` obstacles.

    A loop ``for k in range(len(X))`` reads ``M[k]`` and ``X[k]`` by a run-time index;
    LLVM unrolls it (and then vectorises the kernel's loop over rows) only while its
    body is small: with 4 obstacles it did not, and the planner's pass over the rows
    ran scalar, a switch on ``k`` for every offset. Written out, every offset is a
    constant. The terms are added in the loop's order, so the sums are the same bits.
    Beyond :data:`UNROLL_MAX` obstacles the loop is kept: LLVM's time to compile the
    written-out sum grows faster than its length (about 30 s for 8 obstacles, 4 min
    for 16, in a test's small function on the loaded 2-core machine).
    """
    if len(X) > UNROLL_MAX:
        return _obstacles_loop
    src = "def impl(s, i, W, A, P, M, X):\n    tx = 0.0\n    ty = 0.0\n    anyc = False\n"
    src += "    anyd = False" + "".join(_TERM.format(k=k) for k in range(len(X)))
    src += "\n    return tx, ty, anyc, anyd\n"
    scope = {"_memory": _memory, "math": math}
    exec(compile(src, f"<aacas._obstacles, {len(X)} obstacles>", "exec"), scope)
    return scope["impl"]


@nb.njit(inline="always", error_model="numpy")
def _row(s, ints, i, W, A, P, M, X):  # type: ignore[no-untyped-def]
    """Vector pass: orbit tests, memory and the target vector; flags rows that must decide."""
    tx, ty, anyc, anyd = _obstacles(s, i, W, A, P, M, X)
    gx = s[W[1] + i] - s[A[0] + i]
    gy = s[W[2] + i] - s[A[1] + i]
    return (tx if anyc else gx), (ty if anyc else gy), (1.0 if anyd else 0.0)


@nb.njit(inline="always", error_model="numpy")
def _direction(s, i, W, A, P, o):  # type: ignore[no-untyped-def]
    """The orbit direction decided for obstacle ``o``: the predicted lateral offset's sign."""
    ex, ey, d2, gx, gy, ux, uy, forward = _geometry(s, i, W, A, o)
    lateral = -(ex * uy - ey * ux)
    vx, vy = obstacle_velocity(s, i, W, o)
    v_forward = vx * ux + vy * uy
    v_lateral = vx * uy - vy * ux
    t_y = forward / (s[A[5] + i] - v_forward)
    lateral_pred = lateral + s[P[4] + i] * v_lateral * t_y
    return 1.0 if lateral_pred >= 0.0 else -1.0


@nb.njit(inline="always", error_model="numpy")
def _rare_one(s, ints, i, W, A, P, M, X):  # type: ignore[no-untyped-def]
    """:func:`_rare` for one obstacle."""
    m = M[0]
    o = X[0]
    w = _direction(s, i, W, A, P, o)
    s[m[0] + i] = w
    ex, ey, d2, gx, gy, ux, uy, forward = _geometry(s, i, W, A, o)
    r = _radius(s, i, P, s[A[5] + i], s[o[4] + i])
    gamma = _gain(s, i, P, m[3]) * (r * r - d2)
    return gamma * ex + w * ey, gamma * ey - w * ex, 0.0


@nb.njit(inline="always", error_model="numpy")
def _rare(s, ints, i, W, A, P, M, X):  # type: ignore[no-untyped-def]
    """Scalar pass over the flagged rows: new orbit directions, then the target vector."""
    tx = 0.0
    ty = 0.0
    for k in range(len(X)):
        m = M[k]
        o = X[k]
        if s[m[2] + i] != 0.0:
            s[m[0] + i] = _direction(s, i, W, A, P, o)
        ex, ey, d2, gx, gy, ux, uy, forward = _geometry(s, i, W, A, o)
        r = _radius(s, i, P, s[A[5] + i], s[o[4] + i])
        close = (forward > s[P[5] + i]) & (s[o[5] + i] < r)
        if close:
            w = s[m[0] + i]
            gamma = _gain(s, i, P, m[3]) * (r * r - d2)
            fx = gamma * ex + w * ey
            fy = gamma * ey - w * ex
            wgt = 1.0 / (math.sqrt(fx * fx + fy * fy) * s[o[5] + i])
            tx += fx * wgt
            ty += fy * wgt
    return tx, ty, 0.0


@nb.njit(inline="always", error_model="numpy")
def _prep(s, rows, P, M, X):  # type: ignore[no-untyped-def]
    """``exp(-d)`` of every obstacle's distance, vectorised (the adaptive gain's term).

    Skipped when no row has ``k1 != 0``: :func:`_gain` reads it only there.
    """
    adaptive = False
    for i in range(rows):
        adaptive = adaptive | (s[P[3] + i] != 0.0)
    if adaptive:
        for k in range(len(X)):
            d = X[k][5]
            kg = M[k][3]
            exp_neg_array(s[d : d + rows], s[kg : kg + rows])


_PARAMS = (
    "radius_floor",
    "radius_mult",
    "conv_k0",
    "conv_k1",
    "velocity_avoid_mod",
    "ignore_behind",
    "orbit_change_wait",
    "refresh_last_close",
)
_MEMORY = (("direction", 0.0), ("last_close", -math.inf), ("decide", 0.0), ("kgain", 0.0))
#: The rule for one obstacle; the general one differs only in its row and rare passes.
_ONE = CompiledRule(
    row=_row_one, params=_PARAMS, memory=_MEMORY, per_obstacle=True, rare=_rare_one, prep=_prep
)


@register
class Aacas(Evader):
    """AACAS hybrid vector field: go to the goal, orbit close obstacles (the paper's planner)."""

    kind = "aacas"
    Config = AacasConfig
    compiled = replace(_ONE, row=_row, rare=_rare, one=_ONE)

    def prepare(self, columns: Mapping[str, NDArray[Any]]) -> dict[str, Array]:
        """Law coefficients and planner parameters per episode (:mod:`aacas.components.fields`)."""
        radius_law, convergence_law = _laws(
            columns["variant"], columns["rules"], columns["radius_law"], columns["convergence_law"]
        )
        u_max = np.asarray(columns["u_max"], dtype=float)
        missing = np.isin(radius_law.astype(str), list(RADIUS_LAWS_NEEDING_U_MAX)) & ~np.isfinite(
            u_max
        )
        if missing.any():
            law = radius_law[np.argmax(missing)]
            raise ConfigError(f"radius law {law!r} needs evader.u_max to be set")
        r_min = np.asarray(columns["r_min"], dtype=float)
        floor, mult = _coefficients(radius_law, RADIUS_LAWS, "radius_law", r_min, u_max)
        k_conv = np.asarray(columns["k_conv"], dtype=float)
        k0, k1 = _coefficients(convergence_law, CONVERGENCE_LAWS, "convergence_law", k_conv)
        return {
            "radius_floor": floor,
            "radius_mult": mult,
            "conv_k0": k0,
            "conv_k1": k1,
            "velocity_avoid_mod": np.asarray(columns["velocity_avoid_mod"], dtype=float),
            "ignore_behind": np.asarray(columns["ignore_behind"], dtype=float),
            "orbit_change_wait": np.asarray(columns["orbit_change_wait"], dtype=float),
            "refresh_last_close": np.asarray(columns["refresh_last_close"], dtype=bool).astype(
                float
            ),
        }

    def memory(self, n: int, n_obstacles: int) -> Memory:
        """Orbit memory per obstacle: no direction decided, never close."""
        return {
            "direction": np.zeros((n, n_obstacles)),
            "last_close": np.full((n, n_obstacles), -np.inf),
        }

    def command(self, view: EvaderView, params: Params, memory: Memory) -> tuple[Array, Memory]:
        """Desired heading (rad), see :func:`aacas_heading`."""
        return aacas_heading(view, params, memory)


__all__ = ["Aacas", "AacasConfig", "VARIANTS", "aacas_heading", "variant_laws"]

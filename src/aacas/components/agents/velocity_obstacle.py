"""A velocity-obstacle evader: the sampled heading nearest the goal outside every cone.

Kind ``"velocity_obstacle"`` (an *evader* kind; the safety *filter* of the same name,
:mod:`aacas.components.filters.velocity_obstacle`, lives in the filter registry, so
the two names never meet). Each step, for every sensed agent ``k`` at ``D = p_e - p_k``
with ground velocity ``v_k``, the collision cone of Fiorini & Shiller (1998) with the
protected radius ``R`` is the set of relative velocities ``w = v_e - v_k`` whose ray
``D + w t`` (``t >= 0``) meets the disc ``|.| < R``; truncated at ``horizon`` it keeps
only those that meet it by ``t = horizon``. The evader flies at its own constant speed
``v``, so a heading ``theta`` gives ``v_e = v [cos theta, sin theta]``. It tries the goal
direction and ``candidates`` headings evenly spaced over the full circle
(``2 pi j / candidates``, absolute) and flies, among those whose velocity lies outside
every cone, the one nearest the goal direction (the goal direction itself where it is
free); this is the idea behind BlueSky's SSD conflict resolution.

The cone test is the filter's closed-form first contact
(:func:`aacas.components.filters.velocity_obstacle.time_to_collision`): ``w`` is in the
truncated cone of ``k`` iff its first contact ``t_k <= horizon``. Inside a protected
disc (``|D| <= R``, first contact 0 for every ``w``) the cone is taken as the half-plane
of closing velocities (``D . w < 0``): a velocity that opens the range counts as free,
so the evader leaves a disc it has entered instead of treating every heading alike.

No free heading: it flies the candidate whose first contact (the earliest over the
agents) is latest; ties (for instance every contact at 0) go to the candidate nearest
the goal direction, then to the goal direction, then to the lowest grid index.

Decision period (``period``, s): as a DAA system's conflict detection and resolution
runs at an interval (BlueSky's ``asas_dt``, 1 s by default; DAIDALUS on each surveillance
update, typically 1 Hz), the evader decides anew only once ``period`` seconds have
passed since its last decision (:data:`PERIOD_SLACK` of slack: clocks are sums of
steps) and holds the heading it chose in between (per-episode memory: the decision's
clock ``t_decide``, ``-inf`` before the first, and the heading). ``period = 0`` decides
every step.

The evader's velocity is its air velocity: an evader's view carries no wind, so in a
wind the relative velocities are off by the wind (none in the paper's games). The
heading chosen is steered by the evader's heading controller (``gain``, ``u_max``), so
it flies the chosen velocity only after the turn.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from typing import Any

import numba as nb
import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from aacas.components.base import (
    MAX_LENGTH,
    CompiledRule,
    Evader,
    EvaderConfig,
    EvaderView,
    Memory,
    Params,
    register,
)
from aacas.components.filters.velocity_obstacle import _contact_row, time_to_collision
from aacas.components.rows import obstacle_velocity, wrap_near
from aacas.core.kinematics import Array
from aacas.core.trig import atan2

#: ``horizon = none`` (an untruncated cone) as a number: larger than any finite contact.
UNTRUNCATED = sys.float_info.max
#: The ranking score of the goal direction: above any grid heading's cosine to it.
GOAL_SCORE = 2.0
#: Slack (s) of the decision test ``t - t_decide >= period``: clocks are sums of steps.
PERIOD_SLACK = 1e-9
#: The default decision period (s): 10 Hz, ten of the default 0.01 s steps.
DEFAULT_PERIOD = 0.1


class VelocityObstacleEvaderConfig(EvaderConfig):
    """The velocity-obstacle evader: the base evader fields, ``R``, the horizon, the grid."""

    kind: str = Field("velocity_obstacle", description="which component steers this agent")
    radius: float = Field(
        5.0, gt=0, le=MAX_LENGTH, description="protected radius R of every cone (m)"
    )
    horizon: float | None = Field(
        5.0,
        gt=0,
        le=1e4,
        description="truncate the cones here: contacts later than this are free (s); "
        "none = untruncated",
    )
    candidates: int = Field(
        72,
        ge=4,
        le=3600,
        description="headings tried besides the goal direction, evenly over the circle (-); static",
    )
    period: float = Field(
        DEFAULT_PERIOD,
        ge=0.0,
        le=60.0,
        description="decide anew once this long since the last decision, holding the "
        "heading chosen in between (s); 0: every step",
    )


def grid(n: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``cos`` and ``sin`` of the grid headings ``2 pi j / n``, ``j = 0 .. n - 1``."""
    theta = 2.0 * math.pi * np.arange(n) / n
    return np.cos(theta), np.sin(theta)


def first_contact(ex: Array, ey: Array, wx: Array, wy: Array, radius: Array) -> Array:
    """First contact (s) of the relative motion ``D + w t`` with the disc; the cone test.

    :func:`time_to_collision`, except inside the disc (``|D| <= R``), where a closing
    ``w`` (``D . w < 0``) gives 0 and any other ``inf``.
    """
    t = time_to_collision(ex, ey, wx, wy, radius)
    inside = ex * ex + ey * ey - radius * radius <= 0.0
    return np.where(inside & (ex * wx + ey * wy >= 0.0), math.inf, t)


def choose(
    cos: Array, sin: Array, score: Array, first: Array, horizon: Array
) -> tuple[Array, Array, NDArray[np.bool_]]:
    """The heading chosen among candidates, ``(B, C)`` each: ``(cos, sin, free)``, ``(B,)``.

    ``score`` ranks the candidates (larger nearer the goal), ``first`` is each one's
    earliest first contact over the agents; a candidate is free if ``first > horizon``.
    """
    rows = np.arange(len(score))
    free = first > horizon[:, None]
    feasible: NDArray[np.bool_] = np.asarray(free.any(axis=1))
    pick_free = np.argmax(np.where(free, score, -math.inf), axis=1)
    latest = first.max(axis=1, keepdims=True)
    pick_late = np.argmax(np.where(first == latest, score, -math.inf), axis=1)
    pick = np.where(feasible, pick_free, pick_late)
    return cos[rows, pick], sin[rows, pick], feasible


def vo_heading(view: EvaderView, params: Params) -> Array:
    """Desired heading (rad) of the velocity-obstacle evader for a batch (see the module)."""
    goal, o, v = view.goal, view.obstacles, view.agent.speed
    ux, uy = goal.dx / goal.distance, goal.dy / goal.distance
    out = np.arctan2(goal.dy, goal.dx)
    if o.ex.shape[1] == 0:
        return out
    radius, horizon = params["radius"], params["horizon"]
    first = first_contact(
        o.ex, o.ey, (v * ux)[:, None] - o.vx, (v * uy)[:, None] - o.vy, radius[:, None]
    ).min(axis=1)
    blocked = np.flatnonzero(~(first > horizon))
    if len(blocked) == 0:
        return out
    gc, gs = view.tables["cos"], view.tables["sin"]
    b = blocked
    cos = np.concatenate([ux[b, None], np.broadcast_to(gc, (len(b), len(gc)))], axis=1)
    sin = np.concatenate([uy[b, None], np.broadcast_to(gs, (len(b), len(gs)))], axis=1)
    score = cos * ux[b, None] + sin * uy[b, None]
    score[:, 0] = GOAL_SCORE
    vb = v[b, None, None]
    firsts = first_contact(
        o.ex[b, None, :],
        o.ey[b, None, :],
        vb * cos[:, :, None] - o.vx[b, None, :],
        vb * sin[:, :, None] - o.vy[b, None, :],
        radius[b, None, None],
    ).min(axis=2)
    c, s, _ = choose(cos, sin, score, firsts, horizon[b])
    out[b] = np.arctan2(s, c)
    return out


def due(t: Array, t_decide: Array, period: Array) -> NDArray[np.bool_]:
    """Whether a row decides anew at clock ``t`` (s): ``t - t_decide >= period``, with slack."""
    return np.asarray(t - t_decide + PERIOD_SLACK >= period)


def hold(view: EvaderView, params: Params, memory: Memory, decide: Any) -> tuple[Array, Memory]:
    """Decide where due (``decide(view, params, memory) -> (heading, memory)``), else hold.

    ``memory`` holds ``t_decide`` (s) and ``heading`` (rad) besides the rule's own fields,
    which are kept unchanged on the rows that hold.
    """
    now = due(view.t, memory["t_decide"], params["period"])
    own = {k: m for k, m in memory.items() if k not in ("t_decide", "heading")}
    heading, new = decide(view, params, own)
    out = {k: np.where(now, m, own[k]) for k, m in new.items()}
    heading = np.where(now, heading, memory["heading"])
    out["heading"] = heading
    out["t_decide"] = np.where(now, view.t, memory["t_decide"])
    return heading, out


# ---- the compiled rule -------------------------------------------------------------------
# P = (RADIUS, HORIZON, PERIOD); M = (T_DECIDE, HX, HY); T = (cos, sin) of the grid; per
# obstacle X = (OX, OY, VA, VB, OSPD, D, MODE); W = (T, GX, GY, GD, ...);
# A = (X, Y, H, C, S, V, R): see aacas.engines.compiled. The row pass holds the last
# decision's target vector (HX, HY), or flags the row when a decision is due; the rare pass
# decides.


@nb.njit(inline="always", error_model="numpy")
def _first_row(s, i, W, A, X, evx, evy, radius):  # type: ignore[no-untyped-def]
    """The earliest first contact over the agents of the velocity ``(evx, evy)`` (s)."""
    first = math.inf
    for k in range(len(X)):
        o = X[k]
        ovx, ovy = obstacle_velocity(s, i, W, o)
        dx = s[A[0] + i] - s[o[0] + i]
        dy = s[A[1] + i] - s[o[1] + i]
        wx = evx - ovx
        wy = evy - ovy
        t = _contact_row(dx, dy, wx, wy, radius)
        inside = dx * dx + dy * dy - radius * radius <= 0.0
        t = math.inf if (inside and dx * wx + dy * wy >= 0.0) else t
        first = t if t < first else first
    return first


@nb.njit(inline="always", error_model="numpy")
def _free(s, i, W, A, X, evx, evy, radius, horizon):  # type: ignore[no-untyped-def]
    """Whether the velocity ``(evx, evy)`` is outside every cone (:func:`_first_row`'s test).

    The same arithmetic, stopping at the first cone that holds it.
    """
    for k in range(len(X)):
        o = X[k]
        ovx, ovy = obstacle_velocity(s, i, W, o)
        dx = s[A[0] + i] - s[o[0] + i]
        dy = s[A[1] + i] - s[o[1] + i]
        wx = evx - ovx
        wy = evy - ovy
        c = dx * dx + dy * dy - radius * radius
        b = dx * wx + dy * wy
        if c <= 0.0:  # inside: the half-plane of closing velocities
            if b < 0.0:
                return False
            continue
        if b >= 0.0:
            continue
        a = wx * wx + wy * wy
        disc = b * b - a * c
        if disc <= 0.0:
            continue
        if not ((-b - math.sqrt(disc)) / a > horizon):
            return False
    return True


@nb.njit(inline="always", error_model="numpy")
def _closing_inside(s, i, W, A, X, evx, evy, radius):  # type: ignore[no-untyped-def]
    """Whether ``(evx, evy)`` closes on an agent whose disc the evader is in: first contact 0."""
    for k in range(len(X)):
        o = X[k]
        ovx, ovy = obstacle_velocity(s, i, W, o)
        dx = s[A[0] + i] - s[o[0] + i]
        dy = s[A[1] + i] - s[o[1] + i]
        if dx * dx + dy * dy - radius * radius <= 0.0 and dx * (evx - ovx) + dy * (evy - ovy) < 0.0:
            return True
    return False


@nb.njit(inline="always", error_model="numpy")
def _row(s, ints, i, W, A, P, M, X, T):  # type: ignore[no-untyped-def]
    """Hold the last decision's target vector, or flag the row for :func:`_rare`."""
    if s[W[0] + i] - s[M[0] + i] + PERIOD_SLACK >= s[P[2] + i]:
        return 0.0, 0.0, 1.0
    return s[M[1] + i], s[M[2] + i], 0.0


@nb.njit(inline="always", error_model="numpy")
def walk_next(ca, sa, cb, sb, a, b, ux, uy):  # type: ignore[no-untyped-def]
    """Which frontier index is nearer the goal direction: ``(index, score, take_a)``.

    ``a`` steps down the grid and ``b`` up; the higher score wins, a tie the lower index.
    """
    score_a = ca * ux + sa * uy
    score_b = cb * ux + sb * uy
    take_a = score_a > score_b or (score_a == score_b and a < b)
    return (a, score_a, True) if take_a else (b, score_b, False)


@nb.njit(inline="always", error_model="numpy")
def walk_start(ux, uy, n):  # type: ignore[no-untyped-def]
    """The grid indices just below and above the goal direction (mod ``n``)."""
    g = atan2(uy, ux)  # within ulps of math.atan2: an index off by one walks alike
    g = g + 2.0 * math.pi if g < 0.0 else g
    lo = int(math.floor(g * n / (2.0 * math.pi))) % n
    return lo, (lo + 1) % n


@nb.njit(inline="always", error_model="numpy")
def walk_step(a, b, took_a, n):  # type: ignore[no-untyped-def]
    """The frontier after taking ``a`` (it steps down) or ``b`` (up), mod ``n``."""
    if took_a:
        return (a - 1 if a > 0 else n - 1), b
    return a, (b + 1 if b < n - 1 else 0)


@nb.njit(error_model="numpy")
def walk_order(gc, gs, ux, uy):  # type: ignore[no-untyped-def]
    """The indices of the grid ``(gc, gs)`` in the walk's order (goal direction ``(ux, uy)``).

    The walk merges the two runs down and up from the goal direction by score
    (``cos . ux + sin . uy``, the higher first, a tie the lower index), so it visits
    the grid by score, the higher first, then the lower index; scans in index order rely
    on that (tested).
    """
    n = gc.shape[0]
    out = np.empty(n, dtype=np.int64)
    a, b = walk_start(ux, uy, n)
    for k in range(n):
        j, _score, took_a = walk_next(gc[a], gs[a], gc[b], gs[b], a, b, ux, uy)
        a, b = walk_step(a, b, took_a, n)
        out[k] = j
    return out


#: Angular margin (rad) of the walk's skip: a heading skipped is this far inside a
#: half-plane (cos changes by ~EPS^2 / 2 = 5e-13 of |D| v, far above rounding).
SKIP_MARGIN = 1e-6


@nb.njit(inline="always", error_model="numpy")
def _skip(s, i, W, A, X, v, g, radius):  # type: ignore[no-untyped-def]
    """Half-width (rad) of a heading interval around ``g`` surely blocked, ``-1``: none.

    Inside a disc (``|D|^2 <= R^2``) the cone is the half-plane ``D . w < 0``, on the
    circle of headings the arc within ``acos(-kappa)`` of the line of sight to the agent,
    ``kappa = D . v_k / (v |D|)``; every heading within that less ``|g - psi|`` (psi:
    the line of sight) and :data:`SKIP_MARGIN` of ``g`` is blocked. ``inf``: every
    heading is blocked (``kappa > 1``, with margin) and closing on an agent in its disc.
    """
    width = -1.0
    for k in range(len(X)):
        o = X[k]
        dx = s[A[0] + i] - s[o[0] + i]
        dy = s[A[1] + i] - s[o[1] + i]
        if dx * dx + dy * dy - radius * radius > 0.0:
            continue
        dist = math.sqrt(dx * dx + dy * dy)
        if dist == 0.0 or v <= 0.0:
            continue
        ovx, ovy = obstacle_velocity(s, i, W, o)
        kappa = (dx * ovx + dy * ovy) / (v * dist)
        if kappa > 1.0 + 1e-9:
            return math.inf
        if kappa <= -1.0:
            continue
        # acos(-kappa) and the line of sight by the polynomial atan2 (a few ulps)
        beta = atan2(math.sqrt(1.0 - kappa * kappa), -kappa) if kappa < 1.0 else math.pi
        off = abs(wrap_near(g - atan2(-dy, -dx)))
        w = beta - off - SKIP_MARGIN
        width = w if w > width else width
    return width


@nb.njit(inline="always", error_model="numpy")
def _decide(s, i, W, A, P, X, T):  # type: ignore[no-untyped-def]
    """The search (:func:`choose` on one row), nearest the goal direction first.

    The goal direction if it is free (its vector to the goal). Else the grid is walked
    outward from it in the order of :func:`choose`'s ranking (score, then the lower
    index), so the first free heading is the one chosen; the headings :func:`_skip`
    finds surely blocked (the nearest the goal, on both sides) are stepped over. Only if
    none is free, a second walk finds the latest first contact.
    """
    gx = s[W[1] + i] - s[A[0] + i]
    gy = s[W[2] + i] - s[A[1] + i]
    gd = s[W[3] + i]
    ux = gx / gd
    uy = gy / gd
    v = s[A[5] + i]
    radius = s[P[0] + i]
    horizon = s[P[1] + i]
    if _free(s, i, W, A, X, v * ux, v * uy, radius, horizon):
        return gx, gy
    gc = T[0]
    gs = T[1]
    n = gc.shape[0]
    a0, b0 = walk_start(ux, uy, n)
    g = atan2(uy, ux)
    g = g + 2.0 * math.pi if g < 0.0 else g
    width = _skip(s, i, W, A, X, v, g, radius)
    if width == math.inf:  # every first contact 0: the fallback keeps the goal direction
        return ux, uy
    below = 0
    above = 0
    f = g - 2.0 * math.pi * a0 / n  # from the grid heading below
    if width > 0.0 and 0.0 <= f < 2.0 * math.pi / n:
        x = (width - f) * n / (2.0 * math.pi)
        below = int(x) if x > 0.0 else 0
        x = (width + f) * n / (2.0 * math.pi) - 1.0
        above = int(x) if x > 0.0 else 0
    if below + above < n:
        a = (a0 - below) % n
        b = (b0 + above) % n
        for _ in range(n - below - above):
            j, _score, took_a = walk_next(gc[a], gs[a], gc[b], gs[b], a, b, ux, uy)
            a, b = walk_step(a, b, took_a, n)
            if _free(s, i, W, A, X, v * gc[j], v * gs[j], radius, horizon):
                return gc[j], gs[j]
    # none free: the latest first contact, the first in the walk's order among equals
    # (a heading closing on an agent whose disc the evader is in has first contact 0:
    # never later than the goal direction's, so not computed)
    late_c, late_s = ux, uy
    late_t = _first_row(s, i, W, A, X, v * ux, v * uy, radius)
    a, b = a0, b0
    for _ in range(n):
        j, _score, took_a = walk_next(gc[a], gs[a], gc[b], gs[b], a, b, ux, uy)
        a, b = walk_step(a, b, took_a, n)
        if _closing_inside(s, i, W, A, X, v * gc[j], v * gs[j], radius):
            continue
        first = _first_row(s, i, W, A, X, v * gc[j], v * gs[j], radius)
        if first > late_t:
            late_c, late_s, late_t = gc[j], gs[j], first
    return late_c, late_s


@nb.njit(inline="always", error_model="numpy")
def _rare(s, ints, i, W, A, P, M, X, T):  # type: ignore[no-untyped-def]
    """A decision (:func:`_decide`), kept in the memory with its clock."""
    a, b = _decide(s, i, W, A, P, X, T)
    s[M[0] + i] = s[W[0] + i]
    s[M[1] + i] = a
    s[M[2] + i] = b
    return a, b, 0.0


@register
class VelocityObstacleEvader(Evader):
    """Flies the sampled heading nearest the goal whose velocity leaves every collision cone."""

    kind = "velocity_obstacle"
    Config = VelocityObstacleEvaderConfig
    static_fields = frozenset({"candidates"})
    compiled = CompiledRule(
        row=_row,
        params=("radius", "horizon", "period"),
        memory=(("t_decide", -math.inf), ("hx", 0.0), ("hy", 0.0)),
        rare=_rare,
        tables=("cos", "sin"),
    )

    def prepare(self, columns: Mapping[str, NDArray[Any]]) -> dict[str, Array]:
        """``radius`` (m), ``horizon`` (s; none: :data:`UNTRUNCATED`), ``period`` (s)."""
        horizon = np.asarray(columns["horizon"], dtype=float)
        return {
            "radius": np.asarray(columns["radius"], dtype=float),
            "horizon": np.where(np.isnan(horizon), UNTRUNCATED, horizon),
            "period": np.asarray(columns["period"], dtype=float),
        }

    def memory(self, n: int, n_obstacles: int) -> Memory:
        """No decision yet: made at ``-inf``."""
        return {"t_decide": np.full(n, -np.inf), "heading": np.zeros(n)}

    def tables(self, static: Mapping[str, Any]) -> dict[str, NDArray[Any]]:
        """``cos`` and ``sin`` of the grid headings (:func:`grid`)."""
        c, s = grid(int(static["candidates"]))
        return {"cos": c, "sin": s}

    def command(self, view: EvaderView, params: Params, memory: Memory) -> tuple[Array, Memory]:
        """Desired heading (rad), see :func:`vo_heading`, decided every period (:func:`hold`)."""
        return hold(view, params, memory, lambda v, p, m: (vo_heading(v, p), m))


__all__ = [
    "DEFAULT_PERIOD",
    "GOAL_SCORE",
    "PERIOD_SLACK",
    "UNTRUNCATED",
    "VelocityObstacleEvader",
    "VelocityObstacleEvaderConfig",
    "choose",
    "due",
    "first_contact",
    "grid",
    "hold",
    "vo_heading",
    "walk_order",
]

"""DAIDALUS-style horizontal direction bands: fly the conflict-free track nearest the goal.

Kind ``"daidalus_bands"``, after NASA's DAIDALUS (Munoz et al.; RTCA DO-365): each step,
for the goal direction and ``tracks`` track angles evenly spaced over the circle
(``2 pi j / tracks``, absolute), the ownship flying that track at its constant speed is
checked against every sensed agent on its current velocity: the track is *banded*
(conflicted) if the straight-line encounter loses well clear within ``lookahead``
seconds, by the horizontal ``WCV_TAUMOD`` test the DAA metrics use
(:func:`aacas.components.monitors.wcv`, thresholds DTHR = ``distance`` and TTHR = ``tau``,
defaults those of the ``[well_clear]`` table). With ``s`` the relative position and
``v`` the relative velocity of the track, the loss of well clear starts at
(:func:`wcv_entry`)

- ``0`` if ``wcv(s, v)`` holds now;
- never if the range is not closing (``s . v >= 0``) or the closest approach misses by
  more than DTHR (``|s|^2 |v|^2 - (s . v)^2 > DTHR^2 |v|^2``);
- else at the first root of ``|s + v t|^2 - DTHR^2 + TTHR (s + v t) . v = 0``, the time
  at which ``tau_mod`` falls to TTHR (before the distance test's entry, which it never
  follows), ``t = 2 c / (-b + sqrt(b^2 - 4 a c))`` with ``a = |v|^2``,
  ``b = 2 s . v + TTHR |v|^2`` and ``c = |s|^2 + TTHR s . v - DTHR^2``;

and the track is banded if that time is ``<= lookahead``.

Choice, with hysteresis (per-episode memory ``choice``: 0 the goal direction, ``j + 1``
grid track ``j``, -1 none yet): the best track is the free one nearest the goal
direction (the goal direction itself where it is free; ties to the lower index). The
evader keeps its current track while it stays free and lies no more than
``hysteresis`` rad further from the goal direction than the best; otherwise it takes
the best. With every track banded it flies the one whose loss of well clear starts
latest; ties (for instance every track inside DTHR already, all at 0) go to the one
with the largest closest approach within the look-ahead, then the nearest the goal.

Decision period (``period``, s; per-episode memory ``t_decide`` and ``heading``): as
DAIDALUS runs on each surveillance update (typically 1 Hz), the evader decides anew only
once ``period`` seconds have passed since its last decision and holds the track it chose
in between (see :func:`aacas.components.agents.velocity_obstacle.hold`); ``period = 0``
decides every step.

What it is not: there are no vertical, ground-speed or vertical-speed bands, no
alerting levels (every band is one conflict level), no DTA logic, no sensor
uncertainty mitigation, and no recovery bands beyond the fallback above (DAIDALUS'
recovery bands use reduced collision-avoidance thresholds and a stability time).
Tracks are sampled on a grid rather than computed as intervals, and the hysteresis
is a direction threshold, not DAIDALUS' time-based hysteresis and persistence. The
ownship velocity is its air velocity (an evader's view carries no wind).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import fields
from typing import Any

import numba as nb
import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from aacas.components.agents.velocity_obstacle import (
    DEFAULT_PERIOD,
    GOAL_SCORE,
    PERIOD_SLACK,
    grid,
    hold,
    walk_next,
    walk_start,
    walk_step,
)
from aacas.components.base import (
    CompiledRule,
    Evader,
    EvaderConfig,
    EvaderView,
    Memory,
    Obstacles,
    Params,
    register,
)
from aacas.components.monitors import MAX_TAU, WellClear, wcv
from aacas.components.rows import obstacle_velocity
from aacas.core.kinematics import Array

_WC = WellClear.model_fields


class DaidalusBandsConfig(EvaderConfig):
    """The DAIDALUS-bands evader: the base evader fields, the well-clear test, the grid."""

    kind: str = Field("daidalus_bands", description="which component steers this agent")
    distance: float = Field(
        _WC["distance"].default, gt=0, le=1e6, description=_WC["distance"].description
    )
    tau: float = Field(_WC["tau"].default, ge=0.0, le=MAX_TAU, description=_WC["tau"].description)
    lookahead: float = Field(
        5.0, gt=0, le=1e4, description="a track is banded if it loses well clear by then (s)"
    )
    tracks: int = Field(
        72,
        ge=4,
        le=3600,
        description="track angles tried besides the goal direction, evenly over the circle "
        "(-); static",
    )
    hysteresis: float = Field(
        0.1,
        ge=0.0,
        le=math.pi,
        description="keep the current free track unless the best is nearer the goal "
        "direction by more than this (rad)",
    )
    period: float = Field(
        DEFAULT_PERIOD,
        ge=0.0,
        le=60.0,
        description="decide anew once this long since the last decision, holding the "
        "track chosen in between (s); 0: every step",
    )


def wcv_entry(sx: Array, sy: Array, vx: Array, vy: Array, dthr: Array, tthr: Array) -> Array:
    """When (s) the straight-line encounter ``s + v t`` first loses well clear; ``inf`` never.

    ``s``: relative position (m), ``v``: relative velocity (m/s), the ownship's minus the
    other's; DTHR (m), TTHR (s). See the module for the closed form.
    """
    ss = sx * sx + sy * sy
    sv = sx * vx + sy * vy
    vv = vx * vx + vy * vy
    d2 = dthr * dthr
    b = 2.0 * sv + tthr * vv
    c = ss + tthr * sv - d2
    later = (sv < 0.0) & (ss * vv - sv * sv <= d2 * vv)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = 2.0 * c / (-b + np.sqrt(np.maximum(b * b - 4.0 * vv * c, 0.0)))
    return np.where(wcv(sx, sy, vx, vy, dthr, tthr), 0.0, np.where(later, t, math.inf))


def closest_approach(sx: Array, sy: Array, vx: Array, vy: Array, lookahead: Array) -> Array:
    """The smallest ``|s + v t|`` (m) for ``0 <= t <= lookahead``."""
    sv = sx * vx + sy * vy
    vv = vx * vx + vy * vy
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.clip(np.where(vv > 0.0, -sv / vv, 0.0), 0.0, lookahead)
    return np.hypot(sx + vx * t, sy + vy * t)


def _offset(c: Array, s: Array, ux: Array, uy: Array) -> Array:
    """The angle (rad, in [0, pi]) between the track ``(c, s)`` and the goal direction."""
    return np.arctan2(np.abs(c * uy - s * ux), c * ux + s * uy)


def bands(o: Obstacles, v: Array, params: Params, cos: Array, sin: Array) -> tuple[Array, Array]:
    """Entry time into loss of well clear (s) of each candidate track, ``(B, C)``.

    ``o``: the other agents as the evader sees them, ``(B, K)``; ``v``: its speed (m/s);
    ``cos``, ``sin``: the tracks' directions, ``(B, C)``. Also returns the closest
    approach (m) within the look-ahead, the fallback's second key. A track is banded
    where the time is ``<= lookahead``.
    """
    if o.ex.shape[1] == 0:
        inf = np.full(cos.shape, math.inf)
        return inf, inf
    wx = v[:, None, None] * cos[:, :, None] - o.vx[:, None, :]
    wy = v[:, None, None] * sin[:, :, None] - o.vy[:, None, :]
    sx, sy = o.ex[:, None, :], o.ey[:, None, :]
    t = wcv_entry(sx, sy, wx, wy, params["distance"][:, None, None], params["tau"][:, None, None])
    ca = closest_approach(sx, sy, wx, wy, params["lookahead"][:, None, None])
    return t.min(axis=2), ca.min(axis=2)


def daidalus_heading(view: EvaderView, params: Params, memory: Memory) -> tuple[Array, Memory]:
    """Desired heading (rad) of the DAIDALUS-bands evader for a batch, and the new memory."""
    goal = view.goal
    ux, uy = goal.dx / goal.distance, goal.dy / goal.distance
    gc, gs = view.tables["cos"], view.tables["sin"]
    look, hyst = params["lookahead"], params["hysteresis"]
    choice = memory["choice"].astype(np.int64)
    j = np.maximum(choice - 1, 0)
    track = choice >= 1
    # candidate 0 is the goal direction, candidate 1 the current track (any where none)
    two_c = np.stack([ux, np.where(track, gc[j], ux)], axis=1)
    two_s = np.stack([uy, np.where(track, gs[j], uy)], axis=1)
    o, v = view.obstacles, view.agent.speed
    t2, _ = bands(o, v, params, two_c, two_s)
    goal_free = t2[:, 0] > look
    cur_free = track & (t2[:, 1] > look)
    cur_off = np.where(track, _offset(two_c[:, 1], two_s[:, 1], ux, uy), 0.0)
    keep = cur_free & (cur_off <= hyst)
    new = np.where(goal_free, np.where(keep, choice, 0), choice)
    heading = np.where(goal_free & keep, np.arctan2(two_s[:, 1], two_c[:, 1]), 0.0)
    heading = np.where(goal_free & ~keep, np.arctan2(goal.dy, goal.dx), heading)
    b = np.flatnonzero(~goal_free)
    if len(b):
        n = len(gc)
        cos = np.concatenate([ux[b, None], np.broadcast_to(gc, (len(b), n))], axis=1)
        sin = np.concatenate([uy[b, None], np.broadcast_to(gs, (len(b), n))], axis=1)
        score = cos * ux[b, None] + sin * uy[b, None]
        score[:, 0] = GOAL_SCORE
        sub = Obstacles(*(getattr(o, f.name)[b] for f in fields(Obstacles)))
        t, ca = bands(sub, v[b], {k: p[b] for k, p in params.items()}, cos, sin)
        free = t > look[b, None]
        feasible = free.any(axis=1)
        best = np.argmax(np.where(free, score, -math.inf), axis=1)
        rows = np.arange(len(b))
        best_off = _offset(cos[rows, best], sin[rows, best], ux[b], uy[b])
        best_off = np.where(best == 0, 0.0, best_off)
        stay = cur_free[b] & (cur_off[b] <= best_off + hyst[b])
        pick = np.where(stay, choice[b], best)
        # none free: latest entry, then the largest closest approach, then the score
        late = t == t.max(axis=1, keepdims=True)
        wide = late & (ca == np.where(late, ca, -math.inf).max(axis=1, keepdims=True))
        fallback = np.argmax(np.where(wide, score, -math.inf), axis=1)
        pick = np.where(feasible, pick, fallback)
        new[b] = pick
        heading[b] = np.arctan2(sin[rows, pick], cos[rows, pick])
    return heading, {"choice": new.astype(float)}


# ---- the compiled rule -------------------------------------------------------------------
# P = (DTHR, TTHR, LOOKAHEAD, HYSTERESIS, PERIOD); M = (CHOICE, T_DECIDE, HX, HY);
# T = (cos, sin) of the grid; per obstacle X = (OX, OY, VA, VB, OSPD, D, MODE): see
# aacas.engines.compiled. The row pass holds the last decision's target vector (HX, HY),
# or flags the row when a decision is due; the rare pass decides.

_wcv_row = nb.njit(inline="always", error_model="numpy")(wcv)


@nb.njit(inline="always", error_model="numpy")
def _entry_row(sx, sy, vx, vy, dthr, tthr):  # type: ignore[no-untyped-def]
    """:func:`wcv_entry` for one pair."""
    if _wcv_row(sx, sy, vx, vy, dthr, tthr):
        return 0.0
    ss = sx * sx + sy * sy
    sv = sx * vx + sy * vy
    vv = vx * vx + vy * vy
    d2 = dthr * dthr
    if not ((sv < 0.0) & (ss * vv - sv * sv <= d2 * vv)):
        return math.inf
    b = 2.0 * sv + tthr * vv
    c = ss + tthr * sv - d2
    disc = b * b - 4.0 * vv * c
    return 2.0 * c / (-b + math.sqrt(disc if disc > 0.0 else 0.0))


@nb.njit(inline="always", error_model="numpy")
def _track_row(s, i, W, A, P, X, c, sn):  # type: ignore[no-untyped-def]
    """Earliest entry (s) and smallest closest approach (m) over the agents of a track."""
    v = s[A[5] + i]
    first = math.inf
    near = math.inf
    look = s[P[2] + i]
    for k in range(len(X)):
        o = X[k]
        ovx, ovy = obstacle_velocity(s, i, W, o)
        sx = s[A[0] + i] - s[o[0] + i]
        sy = s[A[1] + i] - s[o[1] + i]
        wx = v * c - ovx
        wy = v * sn - ovy
        t = _entry_row(sx, sy, wx, wy, s[P[0] + i], s[P[1] + i])
        first = t if t < first else first
        sv = sx * wx + sy * wy
        vv = wx * wx + wy * wy
        tc = -sv / vv if vv > 0.0 else 0.0
        tc = 0.0 if tc < 0.0 else (look if tc > look else tc)
        d = math.hypot(sx + wx * tc, sy + wy * tc)
        near = d if d < near else near
    return first, near


@nb.njit(inline="always", error_model="numpy")
def _inside(s, i, A, X, dthr):  # type: ignore[no-untyped-def]
    """Whether an agent is within DTHR: then every track has lost well clear (entry 0)."""
    for k in range(len(X)):
        sx = s[A[0] + i] - s[X[k][0] + i]
        sy = s[A[1] + i] - s[X[k][1] + i]
        if sx * sx + sy * sy <= dthr * dthr:
            return True
    return False


@nb.njit(inline="always", error_model="numpy")
def _free(s, i, W, A, X, v, c, sn, dthr, tthr, look):  # type: ignore[no-untyped-def]
    """Whether track ``(c, sn)`` is free: :func:`_track_row`'s entry ``> look``, no approach.

    The same arithmetic, stopping at the first agent that bands it.
    """
    for k in range(len(X)):
        o = X[k]
        ovx, ovy = obstacle_velocity(s, i, W, o)
        sx = s[A[0] + i] - s[o[0] + i]
        sy = s[A[1] + i] - s[o[1] + i]
        if not (_entry_row(sx, sy, v * c - ovx, v * sn - ovy, dthr, tthr) > look):
            return False
    return True


@nb.njit(inline="always", error_model="numpy")
def _entry(s, i, W, A, X, v, c, sn, dthr, tthr):  # type: ignore[no-untyped-def]
    """:func:`_track_row`'s earliest entry (s), without the closest approach."""
    first = math.inf
    for k in range(len(X)):
        o = X[k]
        ovx, ovy = obstacle_velocity(s, i, W, o)
        sx = s[A[0] + i] - s[o[0] + i]
        sy = s[A[1] + i] - s[o[1] + i]
        t = _entry_row(sx, sy, v * c - ovx, v * sn - ovy, dthr, tthr)
        first = t if t < first else first
    return first


#: Relative margin of the fallback's test on squared approaches: far above their rounding.
NEAR_MARGIN = 1e-12


@nb.njit(inline="always", error_model="numpy")
def _near(s, i, W, A, X, v, c, sn, look, exact):  # type: ignore[no-untyped-def]
    """:func:`_track_row`'s smallest closest approach (m), bit for bit, if ``exact``.

    Else the smallest square (m^2) of the same points, without a ``hypot``. Also whether
    the track closes on no agent: then every agent is nearest now (``s + w 0`` is ``s``),
    and every such track has the same approach, bit for bit.
    """
    near = math.inf
    still = True
    for k in range(len(X)):
        o = X[k]
        ovx, ovy = obstacle_velocity(s, i, W, o)
        sx = s[A[0] + i] - s[o[0] + i]
        sy = s[A[1] + i] - s[o[1] + i]
        wx = v * c - ovx
        wy = v * sn - ovy
        sv = sx * wx + sy * wy
        vv = wx * wx + wy * wy
        closing = sv < 0.0 and vv > 0.0
        still = still and not closing
        if not exact and not closing:
            d = sx * sx + sy * sy
        else:
            tc = -sv / vv if vv > 0.0 else 0.0
            tc = 0.0 if tc < 0.0 else (look if tc > look else tc)
            px = sx + wx * tc
            py = sy + wy * tc
            d = math.hypot(px, py) if exact else px * px + py * py
        near = d if d < near else near
    return near, still


#: Relative size (of ``|s|^2``) by which a closing track surely approaches the one agent
#: closer than now: ten times NEAR_MARGIN, far above the rounding of the squares.
FAR_MARGIN = 1e-11


@nb.njit(inline="always", error_model="numpy")
def _still_one(s, i, W, A, X, v, ux, uy, look, gc, gs):  # type: ignore[no-untyped-def]
    """The fallback's choice within DTHR of the one agent, without the closest approaches.

    Every entry is 0, so the choice is the largest approach, first in the walk's order.
    A track that does not close on the agent (``s . w >= 0``, :func:`_near`'s ``still``)
    has the present distance as its approach, bit for bit; one that closes approaches
    closer by ``tc |s . w| = min((s . w)^2 / |w|^2, look |s . w|)`` at least, which
    where it exceeds FAR_MARGIN ``|s|^2`` makes its approach surely the smaller. So where
    every closing track does and some track is still, the choice is the goal direction if
    it is still, else the still track of the highest score (then the lower index: the
    walk's order, :func:`walk_order`): ``late_j`` (0 the goal direction, ``j + 1`` track
    ``j``). Else -1: the scan decides. The same arithmetic as :func:`_near`.
    """
    o = X[0]
    ovx, ovy = obstacle_velocity(s, i, W, o)
    sx = s[A[0] + i] - s[o[0] + i]
    sy = s[A[1] + i] - s[o[1] + i]
    tiny = FAR_MARGIN * (sx * sx + sy * sy)
    best = -1
    best_score = -math.inf
    for j in range(-1, gc.shape[0]):
        c = ux if j < 0 else gc[j]
        sn = uy if j < 0 else gs[j]
        wx = v * c - ovx
        wy = v * sn - ovy
        sv = sx * wx + sy * wy
        vv = wx * wx + wy * wy
        if sv < 0.0 and vv > 0.0:
            if sv * sv <= tiny * vv or -sv * look <= tiny:
                return -1
        else:
            score = GOAL_SCORE if j < 0 else c * ux + sn * uy
            if score > best_score:
                best = j + 1
                best_score = score
    return best


@nb.njit(inline="always", error_model="numpy")
def _off_row(c, sn, ux, uy):  # type: ignore[no-untyped-def]
    return math.atan2(abs(c * uy - sn * ux), c * ux + sn * uy)


@nb.njit(inline="always", error_model="numpy")
def _row(s, ints, i, W, A, P, M, X, T):  # type: ignore[no-untyped-def]
    """Hold the last decision's target vector, or flag the row for :func:`_rare`."""
    if s[W[0] + i] - s[M[1] + i] + PERIOD_SLACK >= s[P[4] + i]:
        return 0.0, 0.0, 1.0
    return s[M[2] + i], s[M[3] + i], 0.0


@nb.njit(inline="always", error_model="numpy")
def _decide(s, i, W, A, P, M, X, T):  # type: ignore[no-untyped-def]
    """One decision: the target vector, and the new choice into ``M``.

    The goal direction free: keep the current track (hysteresis) or take the goal. Else
    the walk outward from it, hysteresis, or (only if no track is free) the fallback.
    """
    gd = s[W[3] + i]
    ux = (s[W[1] + i] - s[A[0] + i]) / gd
    uy = (s[W[2] + i] - s[A[1] + i]) / gd
    v = s[A[5] + i]
    dthr = s[P[0] + i]
    tthr = s[P[1] + i]
    look = s[P[2] + i]
    hyst = s[P[3] + i]
    gc = T[0]
    gs = T[1]
    inside = _inside(s, i, A, X, dthr)
    choice = int(s[M[0] + i])
    if not inside and _free(s, i, W, A, X, v, ux, uy, dthr, tthr, look):
        if choice >= 1:
            c = gc[choice - 1]
            sn = gs[choice - 1]
            if _free(s, i, W, A, X, v, c, sn, dthr, tthr, look) and _off_row(c, sn, ux, uy) <= hyst:
                return c, sn
        s[M[0] + i] = 0.0
        return ux, uy
    n = gc.shape[0]
    best = -1
    if not inside:  # within DTHR of an agent every track is banded
        a, b = walk_start(ux, uy, n)
        for _ in range(n):
            j, _score, took_a = walk_next(gc[a], gs[a], gc[b], gs[b], a, b, ux, uy)
            a, b = walk_step(a, b, took_a, n)
            if _free(s, i, W, A, X, v, gc[j], gs[j], dthr, tthr, look):
                best = j
                break
    if best < 0:
        # every track banded: the latest entry, then the largest closest approach, then
        # the walk's order (the goal direction first, then the score, then the lower
        # index: :func:`walk_order`), as the largest key of a scan in index order (no
        # walk: its branches are unpredictable). The approach only where the entry ties,
        # and only where it may beat the best so far; within DTHR every entry is 0.
        # The approaches are compared by their squares where these differ by more than
        # NEAR_MARGIN (then so surely do the hypots), else by the hypots themselves.
        late_j = (
            _still_one(s, i, W, A, X, v, ux, uy, look, gc, gs) if inside and len(X) == 1 else -1
        )
        if late_j >= 0:
            s[M[0] + i] = float(late_j)
            return (ux, uy) if late_j == 0 else (gc[late_j - 1], gs[late_j - 1])
        late_j = 0
        late_t = 0.0 if inside else _entry(s, i, W, A, X, v, ux, uy, dthr, tthr)
        late_q, late_still = _near(s, i, W, A, X, v, ux, uy, look, False)
        late_ca = -1.0  # the exact approach of late_j, once needed
        late_score = GOAL_SCORE
        for j in range(n):
            c = gc[j]
            sn = gs[j]
            t = 0.0 if inside else _entry(s, i, W, A, X, v, c, sn, dthr, tthr)
            if t < late_t:
                continue
            q, still = _near(s, i, W, A, X, v, c, sn, look, False)
            ca = -1.0
            if not (t > late_t or q > late_q * (1.0 + NEAR_MARGIN)):
                if q < late_q * (1.0 - NEAR_MARGIN):
                    continue
                if not (still and late_still):
                    if late_ca < 0.0:
                        lc, ls = (ux, uy) if late_j == 0 else (gc[late_j - 1], gs[late_j - 1])
                        late_ca, _ = _near(s, i, W, A, X, v, lc, ls, look, True)
                    ca, _ = _near(s, i, W, A, X, v, c, sn, look, True)
                    if ca < late_ca:
                        continue
                if ca < 0.0 or ca == late_ca:  # the same key: the walk's order decides
                    score = c * ux + sn * uy
                    if not (score > late_score):
                        continue
                    late_j, late_q, late_still, late_score = j + 1, q, still, score
                    continue
            late_j, late_t, late_q, late_still, late_ca = j + 1, t, q, still, ca
            late_score = c * ux + sn * uy
        s[M[0] + i] = float(late_j)
        if late_j == 0:
            return ux, uy
        return gc[late_j - 1], gs[late_j - 1]
    if choice >= 1 and choice != best + 1:
        c = gc[choice - 1]
        sn = gs[choice - 1]
        off_best = _off_row(gc[best], gs[best], ux, uy)
        free = _free(s, i, W, A, X, v, c, sn, dthr, tthr, look)
        if free and _off_row(c, sn, ux, uy) <= off_best + hyst:
            return c, sn
    s[M[0] + i] = float(best + 1)
    return gc[best], gs[best]


@nb.njit(inline="always", error_model="numpy")
def _rare(s, ints, i, W, A, P, M, X, T):  # type: ignore[no-untyped-def]
    """A decision (:func:`_decide`), kept in the memory with its clock."""
    a, b = _decide(s, i, W, A, P, M, X, T)
    s[M[1] + i] = s[W[0] + i]
    s[M[2] + i] = a
    s[M[3] + i] = b
    return a, b, 0.0


@register
class DaidalusBands(Evader):
    """Flies the track nearest the goal outside DAIDALUS-style horizontal direction bands."""

    kind = "daidalus_bands"
    Config = DaidalusBandsConfig
    static_fields = frozenset({"tracks"})
    compiled = CompiledRule(
        row=_row,
        params=("distance", "tau", "lookahead", "hysteresis", "period"),
        memory=(("choice", -1.0), ("t_decide", -math.inf), ("hx", 0.0), ("hy", 0.0)),
        rare=_rare,
        tables=("cos", "sin"),
    )

    def prepare(self, columns: Mapping[str, NDArray[Any]]) -> dict[str, Array]:
        """DTHR ``distance`` (m), TTHR ``tau``, ``lookahead``, ``period`` (s), ``hysteresis``."""
        names = ("distance", "tau", "lookahead", "hysteresis", "period")
        return {k: np.asarray(columns[k], dtype=float) for k in names}

    def tables(self, static: Mapping[str, Any]) -> dict[str, NDArray[Any]]:
        """``cos`` and ``sin`` of the grid tracks (:func:`~.velocity_obstacle.grid`)."""
        c, s = grid(int(static["tracks"]))
        return {"cos": c, "sin": s}

    def memory(self, n: int, n_obstacles: int) -> Memory:
        """The current choice: -1, none yet; no decision yet (made at ``-inf``)."""
        return {"choice": np.full(n, -1.0), "t_decide": np.full(n, -np.inf), "heading": np.zeros(n)}

    def command(self, view: EvaderView, params: Params, memory: Memory) -> tuple[Array, Memory]:
        """Desired heading (rad) and the new choice (:func:`daidalus_heading`), every period."""
        return hold(view, params, memory, daidalus_heading)


__all__ = [
    "DaidalusBands",
    "DaidalusBandsConfig",
    "bands",
    "closest_approach",
    "daidalus_heading",
    "wcv_entry",
]

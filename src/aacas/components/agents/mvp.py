"""The Modified Voltage Potential conflict resolution (kind ``"mvp"``), horizontal only.

MVP (Eby 1994) is the conflict resolution that BlueSky flies by default
(``bluesky/traffic/asas/mvp.py``, Hoekstra and Ellerbroek 2016). Each step, for every
obstacle the evader senses, flying straight on at constant velocity:

- ``r = p_e - p_o`` (m) and ``w = v_e - v_o`` (m/s), the evader's position and velocity
  relative to the obstacle; ``v_e`` is the evader's air velocity ``speed (cos, sin)``
  (the view carries no wind), ``v_o`` the obstacle's ground velocity;
- the time of closest approach ``tcpa = -(r . w) / |w|^2`` (s), with ``|w|^2`` floored
  at ``1e-6 m^2/s^2`` as BlueSky's detection does, the miss vector at CPA
  ``m = r + w tcpa`` (m) and the miss distance ``dcpa = |m|``;
- a *conflict* (``detection = "cpa"``, the default) is ``0 < tcpa < lookahead`` and
  ``dcpa < r_pz``; ``detection = "los"`` is BlueSky's state-based detection instead:
  ``dcpa < r_pz`` and the loss of separation ``[tcpa - h, tcpa + h]``,
  ``h = sqrt(r_pz^2 - dcpa^2) / |w|``, starts before ``lookahead`` and ends after 0
  (it includes an intrusion in progress, with ``tcpa <= 0``);
- each conflict pushes the evader's velocity along the unit miss vector ``m / dcpa``
  by ``(R - dcpa) / |tcpa|`` (m/s), ``R = r_pz * resofach``: the velocity change that
  moves the CPA to the edge of the enlarged zone. With ``erratum`` (BlueSky's
  default) and the obstacle outside that zone (``R < |r|``, ``dcpa < |r|``), the
  push is ``(R / c - dcpa) / |tcpa|`` with ``c = cos(asin(R / |r|) - asin(dcpa / |r|))``,
  BlueSky's factor against grazing the zone (computed as the identity
  ``c = sqrt((1 - a^2)(1 - b^2)) + a b``, ``a = R / |r|``, ``b = dcpa / |r|``);
- a head-on conflict, ``dcpa <= dcpa_min`` (BlueSky: 10 m), has no miss direction:
  as BlueSky does, it then uses the direction perpendicular to the line of sight,
  ``(r_y, -r_x) / |r|`` (an obstacle straight ahead is passed on its right: the
  evader turns left), and ``dcpa_min`` for ``dcpa`` in the erratum's branch;
  ``dcpa = 0`` exactly is such a case for every ``dcpa_min >= 0``;
- ``|tcpa|`` is floored at :data:`TCPA_MIN` (only ``"los"`` can reach 0).

The pushes of all conflicts are summed and added to ``v_e``; the evader steers by
heading toward the new velocity, ``atan2``: it flies at constant speed, so the push
turns it and never changes its speed (BlueSky's heading-only resolution, ``RMETHH
HDG``). With no conflict it heads for its goal; a new velocity of exactly zero keeps
the current heading. It is memoryless (no BlueSky ``resumenav``: the evader turns
back to its goal as soon as the conflict is solved) and, unlike BlueSky's cooperative
traffic, only the evader resolves.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, Literal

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
from aacas.components.rows import obstacle_velocity
from aacas.core.kinematics import Array

#: Floor of ``|w|^2`` (m^2/s^2), BlueSky's detection's.
W2_MIN = 1e-6
#: Floor of ``|tcpa|`` (s) in the push.
TCPA_MIN = 1e-9


class MvpConfig(EvaderConfig):
    """The MVP evader: BlueSky's Modified Voltage Potential resolution, horizontal."""

    kind: str = Field("mvp", description="which component steers this agent")
    lookahead: float = Field(
        5.0, gt=0, le=1e4, description="conflicts later than this do not count (s)"
    )
    r_pz: float = Field(
        5.0, gt=0, le=MAX_LENGTH, description="protected-zone radius: conflict if dcpa < this (m)"
    )
    resofach: float = Field(
        1.05,
        gt=0,
        le=100,
        description="resolution factor: the push aims at r_pz times this; BlueSky's 1.05 (-)",
    )
    dcpa_min: float = Field(
        0.01,
        ge=0,
        le=MAX_LENGTH,
        description="head-on below this miss distance: push across the line of sight; "
        "BlueSky's is 10 m at r_pz = 9260 m (m)",
    )
    erratum: bool = Field(
        True, description="BlueSky's factor against grazing the zone, for obstacles outside it"
    )
    detection: Literal["cpa", "los"] = Field(
        "cpa",
        description="conflict test: 0 < tcpa < lookahead ('cpa') or BlueSky's loss of "
        "separation within lookahead ('los')",
    )


def mvp_pushes(
    ex: Array,
    ey: Array,
    wx: Array,
    wy: Array,
    distance: Array,
    params: Params,
) -> tuple[Array, Array, NDArray[np.bool_]]:
    """Each obstacle's MVP push (m/s) and conflict flag, broadcast over any shape.

    Args:
        ex: x of ``r = p_e - p_o`` (m).
        ey: y of ``r`` (m).
        wx: x of ``w = v_e - v_o`` (m/s).
        wy: y of ``w`` (m/s).
        distance: ``|r|`` (m).
        params: ``r_pz``, ``lookahead``, ``resofach``, ``dcpa_min``, ``erratum`` and
            ``los`` (1.0 for ``detection = "los"``), broadcastable against ``ex``.

    Returns:
        ``(px, py, conflict)``: the push, 0 where there is no conflict.
    """
    r_pz, lookahead = params["r_pz"], params["lookahead"]
    w2 = wx * wx + wy * wy
    w2 = np.where(w2 < W2_MIN, W2_MIN, w2)
    tcpa = -(ex * wx + ey * wy) / w2
    mx = ex + wx * tcpa
    my = ey + wy * tcpa
    dcpa = np.sqrt(mx * mx + my * my)
    inside = dcpa < r_pz
    half = np.sqrt(np.where(inside, r_pz * r_pz - dcpa * dcpa, 0.0) / w2)
    los = (tcpa - half < lookahead) & (tcpa + half > 0.0)
    cpa = (tcpa > 0.0) & (tcpa < lookahead)
    conflict = inside & np.where(params["los"] != 0.0, los, cpa)
    rz = r_pz * params["resofach"]
    dmin = params["dcpa_min"]
    head = dcpa <= dmin
    used = np.where(head, dmin, dcpa)
    dist = np.where(distance > 0.0, distance, 1.0)
    miss = np.where(head, 1.0, dcpa)
    ux = np.where(head, ey / dist, mx / miss)
    uy = np.where(head, -ex / dist, my / miss)
    outside = (params["erratum"] != 0.0) & (rz < distance) & (used < distance)
    a = np.where(outside, rz / dist, 0.0)
    b = np.where(outside, used / dist, 0.0)
    c = np.sqrt((1.0 - a * a) * (1.0 - b * b)) + a * b
    size = np.where(outside, rz / c - used, rz - dcpa)
    t = np.abs(tcpa)
    scale = np.where(conflict, size / np.where(t < TCPA_MIN, TCPA_MIN, t), 0.0)
    return scale * ux, scale * uy, conflict


def mvp_heading(view: EvaderView, params: Params) -> Array:
    """Desired heading (rad) of the MVP evader for a batch (see the module's docstring)."""
    agent, goal, obs = view.agent, view.goal, view.obstacles
    vx = agent.speed * agent.cos
    vy = agent.speed * agent.sin
    if obs.ex.shape[1] == 0:
        return np.arctan2(goal.dy, goal.dx)
    p = {k: v[:, None] for k, v in params.items()}
    px, py, conflict = mvp_pushes(
        obs.ex, obs.ey, vx[:, None] - obs.vx, vy[:, None] - obs.vy, obs.distance, p
    )
    nx = vx + px.sum(axis=1)
    ny = vy + py.sum(axis=1)
    zero = (nx == 0.0) & (ny == 0.0)
    nx = np.where(zero, agent.cos, nx)
    ny = np.where(zero, agent.sin, ny)
    anyc = conflict.any(axis=1)
    return np.arctan2(np.where(anyc, ny, goal.dy), np.where(anyc, nx, goal.dx))


# ---- the compiled rule -------------------------------------------------------------------
# P = (R_PZ, LOOKAHEAD, RESOFACH, DCPA_MIN, ERRATUM, LOS); per obstacle
# X = (OX, OY, VA, VB, OSPD, D, MODE); W = (T, GX, GY, GD, ...); A = (X, Y, H, C, S, V, R):
# see aacas.engines.compiled. The arithmetic is mvp_pushes' in the same order.


@nb.njit(inline="always", error_model="numpy")
def _push(s, i, W, A, P, o, vx, vy):  # type: ignore[no-untyped-def]
    """One obstacle's push ``(px, py, conflict)``: :func:`mvp_pushes` for one row.

    Written as selects, without branches, so that the loop over rows vectorises.
    """
    r_pz = s[P[0] + i]
    lookahead = s[P[1] + i]
    ex = s[A[0] + i] - s[o[0] + i]
    ey = s[A[1] + i] - s[o[1] + i]
    ovx, ovy = obstacle_velocity(s, i, W, o)
    wx = vx - ovx
    wy = vy - ovy
    distance = s[o[5] + i]
    w2 = wx * wx + wy * wy
    w2 = W2_MIN if w2 < W2_MIN else w2
    tcpa = -(ex * wx + ey * wy) / w2
    mx = ex + wx * tcpa
    my = ey + wy * tcpa
    dcpa = math.sqrt(mx * mx + my * my)
    inside = dcpa < r_pz
    half = math.sqrt((r_pz * r_pz - dcpa * dcpa if inside else 0.0) / w2)
    los = (tcpa - half < lookahead) & (tcpa + half > 0.0)
    cpa = (tcpa > 0.0) & (tcpa < lookahead)
    conflict = inside & (los if s[P[5] + i] != 0.0 else cpa)
    rz = r_pz * s[P[2] + i]
    dmin = s[P[3] + i]
    head = dcpa <= dmin
    used = dmin if head else dcpa
    dist = distance if distance > 0.0 else 1.0
    miss = 1.0 if head else dcpa
    ux = ey / dist if head else mx / miss
    uy = -ex / dist if head else my / miss
    outside = (s[P[4] + i] != 0.0) & (rz < distance) & (used < distance)
    a = rz / dist if outside else 0.0
    b = used / dist if outside else 0.0
    c = math.sqrt((1.0 - a * a) * (1.0 - b * b)) + a * b
    size = rz / c - used if outside else rz - dcpa
    t = abs(tcpa)
    scale = size / (TCPA_MIN if t < TCPA_MIN else t) if conflict else 0.0
    return scale * ux, scale * uy, conflict


@nb.njit(inline="always", error_model="numpy")
def _row(s, ints, i, W, A, P, M, X):  # type: ignore[no-untyped-def]
    """Target vector: the pushed velocity where some obstacle conflicts, else the goal."""
    vx = s[A[5] + i] * s[A[3] + i]
    vy = s[A[5] + i] * s[A[4] + i]
    sx = 0.0
    sy = 0.0
    anyc = False
    for k in range(len(X)):
        px, py, conflict = _push(s, i, W, A, P, X[k], vx, vy)
        sx += px
        sy += py
        anyc = anyc | conflict
    nx = vx + sx
    ny = vy + sy
    zero = (nx == 0.0) & (ny == 0.0)
    nx = s[A[3] + i] if zero else nx
    ny = s[A[4] + i] if zero else ny
    gx = s[W[1] + i] - s[A[0] + i]
    gy = s[W[2] + i] - s[A[1] + i]
    return (nx if anyc else gx), (ny if anyc else gy), 0.0


_PARAMS = ("r_pz", "lookahead", "resofach", "dcpa_min", "erratum", "los")


@register
class Mvp(Evader):
    """Modified Voltage Potential (BlueSky's default resolution), horizontal, heading only."""

    kind = "mvp"
    Config = MvpConfig
    compiled = CompiledRule(row=_row, params=_PARAMS)

    def prepare(self, columns: Mapping[str, NDArray[Any]]) -> dict[str, Array]:
        """The numeric fields, ``erratum`` as 0/1 and ``los`` (1 for ``detection = "los"``)."""
        out = {k: np.asarray(columns[k], dtype=float) for k in _PARAMS[:4]}
        out["erratum"] = np.asarray(columns["erratum"], dtype=bool).astype(float)
        out["los"] = (np.asarray(columns["detection"]).astype(str) == "los").astype(float)
        return out

    def command(self, view: EvaderView, params: Params, memory: Memory) -> tuple[Array, Memory]:
        """Desired heading (rad), see :func:`mvp_heading`."""
        return mvp_heading(view, params), memory


__all__ = ["Mvp", "MvpConfig", "TCPA_MIN", "W2_MIN", "mvp_heading", "mvp_pushes"]

"""Model-predictive path-integral control: a sampling MPC evader (kind ``"mppi"``).

After Williams et al. (2016, "Aggressive driving with model predictive path integral
control", ICRA; 2017, "Information theoretic MPC for model-based reinforcement
learning", ICRA). Every step of the game the rule

1. shifts the previous plan ``U`` (``horizon_steps`` turn rates, one per ``dt_plan``
   seconds) forward by the time elapsed since it was made, linearly interpolated
   between its knots and holding its last value (with ``dt == dt_plan`` this is the
   classic shift by one step); the result is the nominal sequence ``n_h``;
2. rolls out ``samples + 2`` turn-rate sequences over the horizon with the ownship's
   unicycle (its airspeed, Euler steps of ``dt_plan`` as the engine moves, positions
   with the old heading; no wind: an evader does not see it) against a constant-velocity
   prediction of every obstacle it senses (``view.obstacles``):

   - candidate 0: the nominal itself;
   - candidates ``1 .. samples``: the nominal plus a random ramp,
     ``n_h + sigma (a_j + (b_j - a_j) tau_h)`` with ``tau_h = h / (H - 1)``, clipped to
     ``[-u_max, u_max]``; ``(a_j, b_j)`` are two independent standard normals;
   - candidate ``samples + 1``: the goal-seeking feedback law flown in closed loop
     through the rollout, ``u = clip(gain wrap(beta - heading), u_max)`` with ``beta``
     the goal's bearing now (an ancillary controller: it lets a zero-noise MPPI find
     its goal);

3. costs each rollout
   ``C = w_goal mean_h |p_h - goal| + sum_h sum_k [w_sep max(0, r_safe - d_hk)^2
   + w_collision (d_hk < r_collide)]`` over the rollout's positions ``p_h`` and predicted
   separations ``d_hk`` at the plan times ``(h + 1) dt_plan``, ``h = 0 .. H - 1`` (the
   mean distance, not the final one: a final-distance cost circles the goal);
4. averages the candidates' (clipped) sequences with the softmax weights
   ``w_j = exp(-(C_j - min C) / temperature)`` (MPPI's lambda), keeps the average as the
   new plan and flies its first turn rate (``steers = "turn_rate"``).

With ``replan > 0`` (default :data:`DEFAULT_REPLAN`, 0.1 s: once per default plan step,
10 Hz) it replans only once ``replan`` seconds have passed since the last plan (1e-9 s
of slack) and flies the shifted plan in between: the compiled row pass holds, its
``rare`` pass replans. ``replan = 0`` replans every step of the game.

There is no control-cost term (the information-theoretic ``gamma u^T Sigma^-1 eps``):
the weights come from the state costs alone.

Randomness (keyed, the same bits on every engine, any batch): an agent has 64
independent uniform streams per step, so each perturbed candidate ``j`` (1-based) takes
one Box-Muller pair from its streams ``2 (j - 1)`` and ``2 (j - 1) + 1``
(:func:`aacas.components.noise.normal_pair`; both outputs, ``(a_j, b_j)``): two numbers
per sequence, a ramp between its first and last perturbation, instead of ``H`` white
ones. Hence ``samples <= 32``. The compiled rule draws the same streams with
:func:`aacas.components.noise.normal_pair_row` from the row's key and step.

Memory (per episode): ``plan``, ``(B, 32)`` turn rates (rad/s) of which the first
``horizon_steps`` are used (the engines' memory width cannot depend on a config field),
and ``t_plan``, the clock (s) the plan was made at (``-inf``: none yet, the nominal is 0).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numba as nb
import numpy as np
from numpy.typing import NDArray
from pydantic import Field, model_validator

from aacas.components.base import (
    MAX_RATE,
    CompiledRule,
    Evader,
    EvaderConfig,
    EvaderView,
    Memory,
    NonNegative,
    Params,
    Positive,
    Rate,
    register,
)
from aacas.components.noise import normal_pair, normal_pair_row
from aacas.components.rows import clip, obstacle_velocity, wrap_near
from aacas.core.kinematics import Array
from aacas.core.kinematics import wrap_near as wrap_near_array
from aacas.core.trig import atan2, sincos

#: Most perturbed sequences per step: two of the agent's 64 streams each.
MAX_SAMPLES = 32
#: Most plan steps (the width of the plan memory).
MAX_HORIZON = 32
#: The default turn-rate bound (rad/s): what gain 2 with a wrapped heading error allows.
MPPI_U_MAX = 2.0 * math.pi
#: The default replanning period (s): once per plan step (the default ``dt_plan``), as
#: receding-horizon MPPI is run, the plan's first knot flown until the next.
DEFAULT_REPLAN = 0.1


class MppiConfig(EvaderConfig):
    """The MPPI evader: sampling MPC of the turn rate against constant-velocity predictions."""

    kind: str = Field("mppi", description="which component steers this agent")
    u_max: Rate | None = Field(
        MPPI_U_MAX,
        description="turn-rate bound (rad/s), also the rollouts' bound; must be set",
    )
    samples: int = Field(
        16,
        ge=1,
        le=MAX_SAMPLES,
        description="perturbed turn-rate sequences rolled out per step, besides the nominal "
        "and the goal-seeking one (-); static",
    )
    horizon_steps: int = Field(
        15, ge=1, le=MAX_HORIZON, description="plan steps of dt_plan in a rollout (-); static"
    )
    dt_plan: float = Field(0.1, gt=0, le=1.0, description="plan step (s)")
    temperature: float = Field(
        0.5, gt=0, le=1e6, description="MPPI's lambda, the softmax temperature (cost units)"
    )
    sigma: float = Field(
        1.5, ge=0, le=MAX_RATE, description="exploration noise of the turn rate (rad/s)"
    )
    w_goal: NonNegative = Field(
        1.0, description="weight of the rollout's final distance to the goal (cost/m)"
    )
    w_sep: NonNegative = Field(
        2.0,
        description="weight of the squared intrusion into r_safe, per plan step and "
        "obstacle (cost/m^2)",
    )
    w_collision: NonNegative = Field(
        100.0, description="cost of each plan step with an obstacle inside r_collide (cost units)"
    )
    r_safe: Positive = Field(6.0, description="separation below which the rollout pays (m)")
    replan: NonNegative = Field(
        DEFAULT_REPLAN,
        description="replan when at least this long since the last plan, flying the plan "
        "in between (s); 0: every step",
    )
    r_collide: Positive = Field(
        2.5, description="protected radius of the rollout's collision cost (m)"
    )

    @model_validator(mode="after")
    def _bounded(self) -> MppiConfig:
        if self.u_max is None:
            raise ValueError("u_max: the mppi evader needs a turn-rate bound (rad/s)")
        if self.u_max * self.dt_plan > math.pi:
            raise ValueError("u_max * dt_plan must be at most pi (one plan step turns < pi)")
        return self


# ---- the numpy rule ------------------------------------------------------------------------
#: Slack (s) of the replanning test ``t - t_plan >= replan``: clocks that are sums of steps.
REPLAN_SLACK = 1e-9


def _shifted(plan: Array, f: Array, horizon: int, h: Array) -> Array:
    """Plan values at fractional knots ``h + f`` (linear, the last knot held), ``(B, n)``."""
    q = h[None, :] + f[:, None]
    expired = q >= horizon - 1
    k = np.floor(np.where(expired, 0.0, q))
    r = np.where(expired, 0.0, q - k)
    ki = k.astype(np.intp)
    rows = np.arange(len(f))[:, None]
    inner = (1.0 - r) * plan[rows, ki] + r * plan[rows, np.minimum(ki + 1, horizon - 1)]
    return np.where(expired, plan[:, horizon - 1][:, None], inner)


def _step_cost(
    x: Array, y: Array, rx: Array, ry: Array, vx: Array, vy: Array, tau: Array, params: Params
) -> Array:
    """One plan step's separation cost of positions ``(x, y)`` (relative to the start)."""
    cost = np.zeros_like(x)
    ws, wc = params["w_sep"][:, None], params["w_collision"][:, None]
    rs, rc = params["r_safe"][:, None], params["r_collide"][:, None]
    for k in range(rx.shape[1]):
        dx = x - (rx[:, k, None] + vx[:, k, None] * tau)
        dy = y - (ry[:, k, None] + vy[:, k, None] * tau)
        d = np.sqrt(dx * dx + dy * dy)
        g = np.maximum(rs - d, 0.0)
        cost = cost + (ws * g * g + np.where(d < rc, wc, 0.0))
    return cost


def mppi_sequences(
    view: EvaderView, params: Params, nominal: Array
) -> tuple[Array, Array, Array, Array]:
    """The candidates of one MPPI step: their sequences, costs and softmax weights.

    Args:
        view: what the evaders see.
        params: :meth:`Mppi.prepare`'s per-episode parameters.
        nominal: the nominal sequence, ``(B, H)`` (rad/s).

    Returns:
        ``(u, cost, weight, mean)``: the candidates' clipped turn-rate sequences
        ``(B, samples + 2, H)`` (rad/s; the nominal, the perturbed ones, the goal-seeking
        one), their rollout costs and weights ``(B, samples + 2)``, and the weighted
        mean sequence ``(B, H)`` (rad/s).
    """
    n, H = nominal.shape
    S = int(params["samples"][0])
    C = S + 1
    dtp = params["dt_plan"][:, None]
    sig = params["sigma"][:, None]
    um = params["u_max"][:, None]
    speed = view.agent.speed[:, None]
    # (a_j, b_j): candidate 0 is the nominal (no noise), j >= 1 a Box-Muller pair each.
    a = np.zeros((n, C))
    b = np.zeros((n, C))
    base = 64 * view.rng.base
    for j in range(S):
        a[:, j + 1], b[:, j + 1] = normal_pair(
            view.rng.key, view.rng.step, base + 2 * j, base + 2 * j + 1
        )
    o = view.obstacles
    rx, ry = -o.ex, -o.ey  # each obstacle relative to the evader (m)
    gx, gy = view.goal.dx[:, None], view.goal.dy[:, None]
    # the goal-seeking candidate: the heading controller toward the goal's bearing now
    bearing = np.arctan2(gy, gx)
    gain = params["gain"][:, None]
    wgh = params["w_goal"][:, None] / H
    x = np.zeros((n, C + 1))
    y = np.zeros((n, C + 1))
    th = np.repeat(view.agent.heading[:, None], C + 1, axis=1)
    cost = np.zeros((n, C + 1))
    u_seq = np.empty((n, C + 1, H))
    for h in range(H):
        tau_h = h / (H - 1) if H > 1 else 0.0
        u = np.empty((n, C + 1))
        u[:, :C] = np.clip(nominal[:, h, None] + sig * (a + (b - a) * tau_h), -um, um)
        u[:, C:] = np.clip(gain * wrap_near_array(bearing - th[:, C:]), -um, um)
        u_seq[:, :, h] = u
        x = x + speed * np.cos(th) * dtp
        y = y + speed * np.sin(th) * dtp
        th = wrap_near_array(th + u * dtp)
        tau = (h + 1) * dtp
        cost = cost + _step_cost(x, y, rx, ry, o.vx, o.vy, tau, params)
        cost = cost + wgh * np.sqrt((gx - x) * (gx - x) + (gy - y) * (gy - y))
    lowest = cost.min(axis=1)[:, None]
    w = np.exp(-(cost - lowest) / params["temperature"][:, None])
    # Sums in candidate order, as the compiled rule adds them.
    num = np.zeros((n, H))
    den = np.zeros((n, 1))
    for j in range(C + 1):
        num = num + w[:, j, None] * u_seq[:, j, :]
        den = den + w[:, j, None]
    return u_seq, cost, w, num / den


def mppi_plan(view: EvaderView, params: Params, memory: Memory) -> tuple[Array, Memory]:
    """MPPI's turn rate (rad/s) for a batch, and the new memory (see the module docstring).

    Args:
        view: what the evaders see (pose, goal, obstacles, clock, random streams).
        params: :meth:`Mppi.prepare`'s per-episode parameters.
        memory: ``plan`` ``(B, 32)`` (rad/s) and ``t_plan`` ``(B,)`` (s).
    """
    n = len(view.t)
    if n == 0:
        return np.zeros(0), memory
    H = int(params["horizon_steps"][0])
    plan, t_plan = memory["plan"], memory["t_plan"]
    elapsed = view.t - t_plan
    f = elapsed / params["dt_plan"]
    due = elapsed + REPLAN_SLACK >= params["replan"]
    hold = _shifted(plan, f, H, np.zeros(1))[:, 0]
    if not due.any():
        return hold, memory
    nominal = _shifted(plan, f, H, np.arange(H, dtype=float))
    mean = mppi_sequences(view, params, nominal)[3]
    new_plan = plan.copy()
    new_plan[:, :H] = np.where(due[:, None], mean, plan[:, :H])
    new_t = np.where(due, view.t, t_plan)
    return np.where(due, mean[:, 0], hold), {"plan": new_plan, "t_plan": new_t}


# ---- the compiled rule -------------------------------------------------------------------
# P = _PARAMS below; M = (plan0, ..., plan31, t_plan); X[k] = (OX, OY, VA, VB, OSPD, D, MODE);
# W = (T, GX, GY, GD, WX, WY, STEP, KEY, WIND); A = (X, Y, H, C, S, V, R): see
# aacas.engines.compiled. The row pass holds the plan, or flags the row for the rare pass,
# which replans. Its scratch (one allocation per replanning row): the candidates' noise
# pairs, states and costs (samples + 2 each), the nominal (H) and the obstacles' relative
# positions and velocities (4 K).


@nb.njit(inline="always", error_model="numpy")
def _knot(s, i, M, H, q):  # type: ignore[no-untyped-def]
    """The plan at fractional knot ``q >= 0`` (linear, its last knot held)."""
    if q >= H - 1:
        return s[M[H - 1] + i]
    k = int(q)
    r = q - k
    return (1.0 - r) * s[M[k] + i] + r * s[M[k + 1] + i]


@nb.njit(inline="always", error_model="numpy")
def _pen(dx, dy, rs, rc, ws, wc):  # type: ignore[no-untyped-def]
    """One obstacle's cost at one plan step: ``w_sep max(0, r_safe - d)^2 + w_col [d < r_col]``."""
    d = math.sqrt(dx * dx + dy * dy)
    g = rs - d
    g = g if g > 0.0 else 0.0
    return ws * g * g + (wc if d < rc else 0.0)


@nb.njit(inline="always", error_model="numpy")
def _row(s, ints, i, W, A, P, M, X):  # type: ignore[no-untyped-def]
    """Hold the plan (its value now), or flag the row for :func:`_rare` to replan."""
    elapsed = s[W[0] + i] - s[M[MAX_HORIZON] + i]
    if elapsed + REPLAN_SLACK >= s[P[12] + i]:
        return 0.0, 0.0, 1.0
    return _knot(s, i, M, int(s[P[1] + i]), elapsed / s[P[2] + i]), 0.0, 0.0


@nb.njit(inline="always", error_model="numpy")
def _rare(s, ints, i, W, A, P, M, X):  # type: ignore[no-untyped-def]
    """MPPI's new plan for row ``i`` (as :func:`mppi_plan`) into ``M``, and its first rate."""
    S = int(s[P[0] + i])
    H = int(s[P[1] + i])
    dtp = s[P[2] + i]
    lam = s[P[3] + i]
    sig = s[P[4] + i]
    wgh = s[P[5] + i] / H
    ws = s[P[6] + i]
    wc = s[P[7] + i]
    rs = s[P[8] + i]
    rc = s[P[9] + i]
    gain = s[P[10] + i]
    um = s[P[11] + i]
    K = len(X)
    C = S + 1
    G = S + 2  # every candidate: C sampled around the nominal, then the goal-seeking one
    buf = np.empty(6 * G + H + 4 * K)
    a = buf[0:G]
    b = buf[G : 2 * G]
    x = buf[2 * G : 3 * G]
    y = buf[3 * G : 4 * G]
    th = buf[4 * G : 5 * G]
    cost = buf[5 * G : 6 * G]
    nom = buf[6 * G : 6 * G + H]
    ob = buf[6 * G + H :]
    t = s[W[0] + i]
    f = (t - s[M[MAX_HORIZON] + i]) / dtp
    for h in range(H):
        nom[h] = _knot(s, i, M, H, h + f)
    key = ints[W[7] + i]
    step = ints[W[6] + i]
    a[0] = 0.0
    b[0] = 0.0
    for j in range(S):
        a[j + 1], b[j + 1] = normal_pair_row(key, step, A[6] + 2 * j, A[6] + 2 * j + 1)
    x0 = s[A[0] + i]
    y0 = s[A[1] + i]
    v = s[A[5] + i]
    for k in range(K):
        o = X[k]
        vx, vy = obstacle_velocity(s, i, W, o)
        ob[4 * k] = s[o[0] + i] - x0
        ob[4 * k + 1] = s[o[1] + i] - y0
        ob[4 * k + 2] = vx
        ob[4 * k + 3] = vy
    gx = s[W[1] + i] - x0
    gy = s[W[2] + i] - y0
    bearing = atan2(gy, gx)
    h0 = s[A[2] + i]
    for j in range(C):
        x[j] = 0.0
        y[j] = 0.0
        th[j] = h0
        cost[j] = 0.0
    # the goal-seeking candidate (scalar: its own loop-carried state)
    xg = 0.0
    yg = 0.0
    thg = h0
    costg = 0.0
    for h in range(H):
        tau_h = h / (H - 1) if H > 1 else 0.0
        nh = nom[h]
        tau = (h + 1) * dtp
        for j in range(C):
            u = clip(nh + sig * (a[j] + (b[j] - a[j]) * tau_h), um)
            sn, cs = sincos(th[j])
            x[j] = x[j] + v * cs * dtp
            y[j] = y[j] + v * sn * dtp
            th[j] = wrap_near(th[j] + u * dtp)
        ug = clip(gain * wrap_near(bearing - thg), um)
        sn, cs = sincos(thg)
        xg = xg + v * cs * dtp
        yg = yg + v * sn * dtp
        thg = wrap_near(thg + ug * dtp)
        for k in range(K):
            ox = ob[4 * k] + ob[4 * k + 2] * tau
            oy = ob[4 * k + 1] + ob[4 * k + 3] * tau
            for j in range(C):
                cost[j] = cost[j] + _pen(x[j] - ox, y[j] - oy, rs, rc, ws, wc)
            costg = costg + _pen(xg - ox, yg - oy, rs, rc, ws, wc)
        for j in range(C):
            dx = gx - x[j]
            dy = gy - y[j]
            cost[j] = cost[j] + wgh * math.sqrt(dx * dx + dy * dy)
        costg = costg + wgh * math.sqrt((gx - xg) * (gx - xg) + (gy - yg) * (gy - yg))
    cost[C] = costg
    lowest = math.inf
    for j in range(G):
        lowest = cost[j] if cost[j] < lowest else lowest
    den = 0.0
    for j in range(G):
        cost[j] = math.exp(-(cost[j] - lowest) / lam)  # now the weight
        den = den + cost[j]
    # the goal-seeking candidate's sequence again (its headings replayed), then the mean
    thg = h0
    u0 = 0.0
    for h in range(H):
        tau_h = h / (H - 1) if H > 1 else 0.0
        nh = nom[h]
        num = 0.0
        for j in range(C):
            num = num + cost[j] * clip(nh + sig * (a[j] + (b[j] - a[j]) * tau_h), um)
        ug = clip(gain * wrap_near(bearing - thg), um)
        thg = wrap_near(thg + ug * dtp)
        num = num + cost[C] * ug
        mean = num / den
        s[M[h] + i] = mean
        if h == 0:
            u0 = mean
    s[M[MAX_HORIZON] + i] = t
    return u0, 0.0, 0.0


_PARAMS = (
    "samples",
    "horizon_steps",
    "dt_plan",
    "temperature",
    "sigma",
    "w_goal",
    "w_sep",
    "w_collision",
    "r_safe",
    "r_collide",
    "gain",
    "u_max",
    "replan",
)
_MEMORY = tuple((f"plan{h}", 0.0) for h in range(MAX_HORIZON)) + (("t_plan", -math.inf),)


@register
class Mppi(Evader):
    """MPPI: sampled turn-rate sequences, softmax-weighted by rollout cost (sampling MPC)."""

    kind = "mppi"
    Config = MppiConfig
    steers = "turn_rate"
    static_fields = frozenset({"samples", "horizon_steps"})
    compiled = CompiledRule(row=_row, params=_PARAMS, memory=_MEMORY, rare=_rare)

    def prepare(self, columns: Mapping[str, NDArray[Any]]) -> dict[str, Array]:
        """The rule's parameters per episode, with the base fields ``gain`` and ``u_max``."""
        return {name: np.asarray(columns[name], dtype=float) for name in _PARAMS}

    def memory(self, n: int, n_obstacles: int) -> Memory:
        """No plan yet: a zero plan made at ``-inf``."""
        return {"plan": np.zeros((n, MAX_HORIZON)), "t_plan": np.full(n, -np.inf)}

    def command(self, view: EvaderView, params: Params, memory: Memory) -> tuple[Array, Memory]:
        """Turn rate (rad/s), see :func:`mppi_plan`."""
        return mppi_plan(view, params, memory)


__all__ = [
    "DEFAULT_REPLAN",
    "MAX_HORIZON",
    "MAX_SAMPLES",
    "Mppi",
    "MppiConfig",
    "mppi_plan",
    "mppi_sequences",
]

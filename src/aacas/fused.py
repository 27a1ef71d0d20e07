"""The compiled engine: the whole game step fused into numba loops.

Same rules, same order of floating-point operations as the numpy engine
(:mod:`aacas.game`), for the game the paper plays: one pursuer, no scripted obstacles,
turn steps below pi (``gain * pi * dt < pi``). Every step runs five scalar loops over
the working rows (planner, evader step, aim point, pursuer step, end checks) and four
vectorised ones for the transcendental functions (:mod:`aacas.trig`). A row whose
episode ends is refilled with the next episode at once; when none are left the
finished rows are compacted away.

Results agree with the numpy engine outcome for outcome (the paper's maps cell for
cell, ``tests/test_fused.py`` and ``tests/test_paper.py``); trajectories differ in the
last bits because ``sin``, ``cos`` and ``atan2`` are polynomial approximations
(within 1 and 3 ulp of glibc) rather than glibc's.

The kernel returns every few hundred thousand episode-steps so that progress is
reported and Ctrl-C is honoured; its state lives in arrays the caller keeps.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numba as nb
import numpy as np

from aacas.game import GameSetup, Outcomes, clock_table
from aacas.kinematics import Unicycle
from aacas.trig import atan2_array, sincos_array

# Columns of the per-episode parameter table.
EV, GX, GY, EGAIN, EUMAX, FLOOR, MULT, K0, K1, VAM, IB, WAIT, REFRESH = range(13)
PV, LEAD, PGAIN, PUMAX, CRAD, GRAD = range(13, 19)
N_PARAMS = 19
# Rows of the working state (float64, one column per working row).
(X, Y, HEAD, COS, SIN, QX, QY, QH, QC, QS, W, LAST, D, GD, MSEP, TY, TX, ANG, X0, Y0, QX0,
 QY0) = range(22)  # fmt: skip
N_STATE = 22
#: Episode-steps per call of the kernel (about 20-50 ms): progress and Ctrl-C granularity.
STEPS_PER_CALL = 1 << 19
#: Default working rows: fastest of 256-2,048 on the development machine (its state stays in L1/L2).
DEFAULT_ROWS = 256

#: Fewest episodes worth a process of their own (forking costs about 10-20 ms).
MIN_EPISODES_PER_WORKER = 1024

_TWO_PI = 2.0 * math.pi


def unsupported(setup: GameSetup) -> str | None:
    """Why the compiled engine cannot run ``setup`` (``None`` if it can)."""
    if setup.pursuer is None:
        return "it needs a pursuer"
    if setup.paths is not None:
        return "it does not model scripted obstacles"
    gains = np.concatenate([setup.evader_gain, setup.pursuer_gain])
    if float(np.max(gains, initial=0.0)) * math.pi * setup.dt >= math.pi:
        return "a turn step can reach pi (gain * pi * dt >= pi)"
    return None


@nb.njit(inline="always", error_model="numpy")
def _wrap_near(a: float) -> float:
    """``aacas.kinematics.wrap_near`` for one angle (bit for bit)."""
    r = a + math.pi
    if r < 0.0:
        r = r + _TWO_PI
    elif r >= _TWO_PI:
        r = r - _TWO_PI
    return r - math.pi


@nb.njit(inline="always", error_model="numpy")
def _clip(u: float, u_max: float) -> float:
    if u < -u_max:
        return -u_max
    if u > u_max:
        return u_max
    return u


@nb.njit(error_model="numpy", cache=True)
def _load(par, init, limit, e, i, state, ints):  # type: ignore[no-untyped-def]
    """Start episode ``e`` in working row ``i``."""
    for k in range(10):
        state[k, i] = init[e, k]
    state[W, i] = 0.0
    state[LAST, i] = -math.inf
    ex = state[X, i] - state[QX, i]
    ey = state[Y, i] - state[QY, i]
    state[D, i] = math.sqrt(ex * ex + ey * ey)
    gx = par[e, GX] - state[X, i]
    gy = par[e, GY] - state[Y, i]
    state[GD, i] = math.sqrt(gx * gx + gy * gy)
    state[MSEP, i] = state[D, i]
    ints[0, i] = e
    ints[1, i] = 0
    ints[2, i] = limit[e]
    ints[3, i] = 1


@nb.njit(error_model="numpy", cache=True)
def _fill(par, init, limit, state, ints):  # type: ignore[no-untyped-def]
    """Start episodes 0, 1, ... in every working row."""
    for i in range(state.shape[1]):
        _load(par, init, limit, i, i, state, ints)


@nb.njit(error_model="numpy", cache=True)
def _move(  # type: ignore[no-untyped-def]
    par, ids, rows, ang, x, y, h, c, s, speed, gain, u_max, dt, swept, x0, y0
):
    """Turn-rate command toward heading ``ang`` and one Euler step, for one agent."""
    for i in range(rows):
        e = ids[i]
        u = _clip(_wrap_near(ang[i] - h[i]) * par[e, gain], par[e, u_max])
        if swept:
            x0[i] = x[i]
            y0[i] = y[i]
        v = par[e, speed]
        x[i] = x[i] + v * c[i] * dt
        y[i] = y[i] + v * s[i] * dt
        h[i] = _wrap_near(h[i] + u * dt)


@nb.njit(error_model="numpy", cache=True)
def _advance(  # type: ignore[no-untyped-def]
    par,
    init,
    limit,
    clock,
    dt,
    swept,
    state,
    ints,
    ctl,
    max_steps,
    outcome,
    steps_out,
    msep_out,
    final,
):
    """Run at most ``max_steps`` steps; ``ctl`` = [next episode, rows, finished this call]."""
    n = par.shape[0]
    x, y, h, c, s = state[X], state[Y], state[HEAD], state[COS], state[SIN]
    qx, qy, qh, qc, qs = state[QX], state[QY], state[QH], state[QC], state[QS]
    w, last, d, gd, msep = state[W], state[LAST], state[D], state[GD], state[MSEP]
    ty, tx, ang = state[TY], state[TX], state[ANG]
    ids, st, lim, alive = ints[0], ints[1], ints[2], ints[3]
    nxt = ctl[0]
    rows = ctl[1]
    finished = 0
    for _ in range(max_steps):
        if rows == 0:
            break
        # 1. Planner: desired evader heading as atan2(ty, tx); orbit memory.
        for i in range(rows):
            e = ids[i]
            t = clock[st[i]]
            ex = x[i] - qx[i]
            ey = y[i] - qy[i]
            d2 = ex * ex + ey * ey
            gx = par[e, GX] - x[i]
            gy = par[e, GY] - y[i]
            ux = gx / gd[i]
            uy = gy / gd[i]
            forward = -(ex * ux + ey * uy)
            ev = par[e, EV]
            pv = par[e, PV]
            m = par[e, MULT] * (ev + pv)
            floor = par[e, FLOOR]
            r = floor if floor >= m else m
            close = (forward > par[e, IB]) and (d[i] < r)
            decide = close and (t - last[i] > par[e, WAIT])
            if decide:
                lateral = -(ex * uy - ey * ux)
                vx = pv * qc[i]
                vy = pv * qs[i]
                v_forward = vx * ux + vy * uy
                v_lateral = vx * uy - vy * ux
                t_y = forward / (ev - v_forward)
                lateral_pred = lateral + par[e, VAM] * v_lateral * t_y
                w[i] = 1.0 if lateral_pred >= 0.0 else -1.0
            stamp = close if par[e, REFRESH] != 0.0 else decide
            if stamp:
                last[i] = t
            if close:
                k1 = par[e, K1]
                k = par[e, K0] + k1 * math.exp(-d[i]) if k1 != 0.0 else par[e, K0]
                gamma = k * (r * r - d2)
                tx[i] = gamma * ex + w[i] * ey
                ty[i] = gamma * ey - w[i] * ex
            else:
                tx[i] = gx
                ty[i] = gy
        atan2_array(ty[:rows], tx[:rows], ang[:rows])
        # 2. Evader: heading-rate command and Euler step (position with the old heading).
        _move(par, ids, rows, ang, x, y, h, c, s, EV, EGAIN, EUMAX, dt, swept, state[X0], state[Y0])
        sincos_array(h[:rows], s[:rows], c[:rows])
        # 3. Pursuer: heading to the lead point ahead of the moved evader.
        for i in range(rows):
            e = ids[i]
            dx = x[i] - qx[i]
            dy = y[i] - qy[i]
            reach = par[e, LEAD] * math.sqrt(dx * dx + dy * dy)
            tx[i] = (x[i] + reach * c[i]) - qx[i]
            ty[i] = (y[i] + reach * s[i]) - qy[i]
        atan2_array(ty[:rows], tx[:rows], ang[:rows])
        # 4. Pursuer: command and Euler step.
        _move(par, ids, rows, ang, qx, qy, qh, qc, qs, PV, PGAIN, PUMAX, dt, swept, state[QX0],
              state[QY0])  # fmt: skip
        sincos_array(qh[:rows], qs[:rows], qc[:rows])
        # 5. End checks; finished rows take the next episode or leave.
        dead = 0
        for i in range(rows):
            if alive[i] == 0:
                dead += 1
                continue
            e = ids[i]
            st[i] += 1
            ex = x[i] - qx[i]
            ey = y[i] - qy[i]
            d[i] = math.sqrt(ex * ex + ey * ey)
            gx = par[e, GX] - x[i]
            gy = par[e, GY] - y[i]
            gd[i] = math.sqrt(gx * gx + gy * gy)
            nearest = d[i]
            if swept:
                rx0 = state[X0, i] - state[QX0, i]
                ry0 = state[Y0, i] - state[QY0, i]
                drx = ex - rx0
                dry = ey - ry0
                dd = drx * drx + dry * dry
                tau = -(rx0 * drx + ry0 * dry) / dd if dd > 0.0 else 0.0
                tau = 0.0 if tau < 0.0 else (1.0 if tau > 1.0 else tau)
                within = math.hypot(rx0 + tau * drx, ry0 + tau * dry)
                nearest = within if within < nearest else nearest
            if nearest < msep[i]:
                msep[i] = nearest
            code = -1
            if st[i] >= lim[i]:
                code = 2
            if gd[i] < par[e, GRAD]:
                code = 1
            if nearest < par[e, CRAD]:
                code = 0
            if code < 0:
                continue
            outcome[e] = code
            steps_out[e] = st[i]
            msep_out[e] = msep[i]
            final[e, 0] = x[i]
            final[e, 1] = y[i]
            final[e, 2] = h[i]
            final[e, 3] = qx[i]
            final[e, 4] = qy[i]
            final[e, 5] = qh[i]
            finished += 1
            if nxt < n:
                _load(par, init, limit, nxt, i, state, ints)
                nxt += 1
            else:
                alive[i] = 0
                dead += 1
        if dead > 0 and (dead * 8 >= rows or dead == rows):
            k = 0
            for i in range(rows):
                if alive[i] != 0:
                    if k != i:
                        for f in range(N_STATE):
                            state[f, k] = state[f, i]
                        for f in range(4):
                            ints[f, k] = ints[f, i]
                    k += 1
            rows = k
    ctl[0] = nxt
    ctl[1] = rows
    ctl[2] = finished


def warm_up() -> None:
    """Load (or compile) the kernels now, e.g. before forking worker processes."""
    f = np.zeros((0, N_PARAMS))
    init = np.zeros((0, 10))
    limit = np.zeros(0, dtype=np.int64)
    state = np.zeros((N_STATE, 0))
    ints = np.zeros((4, 0), dtype=np.int64)
    _fill(f, init, limit, state, ints)
    ctl = np.zeros(3, dtype=np.int64)
    for swept in (False, True):
        _advance(
            f, init, limit, np.zeros(1), 0.01, swept, state, ints, ctl, 0,
            np.zeros(0, dtype=np.int8), np.zeros(0, dtype=np.int32), np.zeros(0), np.zeros((0, 6)),
        )  # fmt: skip


def _tables(setup: GameSetup) -> tuple[np.ndarray, np.ndarray]:
    """The per-episode parameter table ``(B, N_PARAMS)`` and initial states ``(B, 10)``."""
    p, e, q = setup.planner, setup.evader, setup.pursuer
    assert q is not None
    columns = {
        EV: e.speed,
        GX: setup.goal_x,
        GY: setup.goal_y,
        EGAIN: setup.evader_gain,
        EUMAX: setup.evader_u_max,
        FLOOR: p.radius_floor,
        MULT: p.radius_mult,
        K0: p.conv_k0,
        K1: p.conv_k1,
        VAM: p.velocity_avoid_mod,
        IB: p.ignore_behind,
        WAIT: p.orbit_change_wait,
        REFRESH: p.refresh_last_close.astype(float),
        PV: q.speed,
        LEAD: setup.pursuer_lead,
        PGAIN: setup.pursuer_gain,
        PUMAX: setup.pursuer_u_max,
        CRAD: setup.collision_radius,
        GRAD: setup.goal_radius,
    }
    table = np.empty((setup.n, N_PARAMS))
    for k, v in columns.items():
        table[:, k] = v
    init = np.stack([e.x, e.y, e.heading, e.cos, e.sin, q.x, q.y, q.heading, q.cos, q.sin], 1)
    return table, np.ascontiguousarray(init, dtype=float)


def rollout(
    setup: GameSetup,
    rows: int = DEFAULT_ROWS,
    progress: Callable[[int], None] | None = None,
) -> Outcomes:
    """Roll out every episode of ``setup`` with the compiled kernel (one process).

    Args:
        setup: the batch; :func:`unsupported` must return ``None`` for it.
        rows: working rows (episodes simulated together).
        progress: called with the number of episodes that just finished.
    """
    reason = unsupported(setup)
    if reason is not None:
        raise ValueError(f"the numba engine cannot run this game: {reason}")
    n = setup.n
    clock = clock_table(setup.dt, float(np.max(setup.t_max)))
    limit = np.searchsorted(clock, setup.t_max, side="right").astype(np.int64)
    table, init = _tables(setup)
    outcome = np.full(n, -1, dtype=np.int8)
    steps = np.zeros(n, dtype=np.int32)
    msep = np.full(n, np.nan)
    final = np.full((n, 6), np.nan)
    b = max(1, min(rows, n))
    state = np.zeros((N_STATE, b))
    ints = np.zeros((4, b), dtype=np.int64)
    if n:
        _fill(table, init, limit, state, ints)
    ctl = np.array([min(b, n), min(b, n), 0], dtype=np.int64)
    while ctl[1] > 0:
        max_steps = max(1, STEPS_PER_CALL // int(ctl[1]))
        _advance(
            table, init, limit, clock, setup.dt, setup.swept, state, ints, ctl, max_steps,
            outcome, steps, msep, final,
        )  # fmt: skip
        if progress is not None and ctl[2]:
            progress(int(ctl[2]))
    end = clock[steps]
    q = setup.pursuer
    assert q is not None
    return Outcomes(
        outcome,
        steps,
        end,
        np.where(outcome == 0, end, np.nan),
        msep,
        Unicycle.at(final[:, 0], final[:, 1], final[:, 2], setup.evader.speed.copy()),
        Unicycle.at(final[:, 3], final[:, 4], final[:, 5], q.speed.copy()),
    )


__all__ = ["DEFAULT_ROWS", "MIN_EPISODES_PER_WORKER", "rollout", "unsupported", "warm_up"]

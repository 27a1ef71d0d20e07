"""The compiled engine: the whole game step fused into numba loops.

Same rules, same order of floating-point operations as the numpy engine
(:mod:`aacas.game`), for the game the paper plays: one pursuer, no scripted obstacles,
turn steps below pi (``gain * pi * dt < pi``).

Layout: the working rows (at most :data:`ROWS` episodes simulated together) live in
one flat float64 array, field ``k`` of row ``i`` at ``k * ROWS + i``. Each episode's
parameters are copied next to its state when it starts, and every branch of the rules
is written as a select, so that LLVM vectorises the loops over rows (AVX2: four rows
per instruction) without runtime alias checks. A step is a short sequence of such
loops (planner, evader step, aim point, pursuer step, end checks), the vectorised
transcendental functions of :mod:`aacas.trig`, and two scalar passes for the rare
work: choosing a new orbit direction (only rows that must) and finishing episodes. A
row whose episode ends takes the next one at once; when none are left the finished
rows are compacted away.

Results agree with the numpy engine outcome for outcome (the paper's maps cell for
cell, ``tests/test_fused.py`` and ``tests/test_paper.py``); trajectories differ in the
last bits because ``sin``, ``cos``, ``atan2`` and ``exp`` are polynomial
approximations (within 1, 1, 3 and 1 ulp of glibc) rather than glibc's.

The kernel returns every few hundred thousand episode-steps so that progress is
reported and Ctrl-C is honoured; its state lives in arrays the caller keeps. It
releases the GIL, so threads run it in parallel (:func:`rollout`).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor, wait
from dataclasses import dataclass

import numba as nb
import numpy as np

from aacas.game import GameSetup, Outcomes, clock_table
from aacas.kinematics import Unicycle
from aacas.trig import atan2_array, exp_neg_array, sincos_array

#: Working rows per thread (a compile-time constant of the kernels). On the development
#: machine 32-512 rows ran within 11 % of each other (44-49 M episode-steps/s on one
#: thread); at 128 the whole working state (45 KB) stays in the L1 cache.
ROWS = 128
DEFAULT_ROWS = ROWS
# Fields of a working row. The first N_TABLE are copied from the episode's table row
# when it starts: initial state, then parameters (R is the orbit radius).
(X, Y, HEAD, COS, SIN, QX, QY, QH, QC, QS,
 EV, GX, GY, EGAIN, EUMAX, R, K0, K1, VAM, IB, WAIT, REFRESH, PV, LEAD, PGAIN, PUMAX, CRAD,
 GRAD) = range(28)  # fmt: skip
N_TABLE = 28
(W, LAST, D, GD, MSEP, T, TX, TY, ANG, X0, Y0, QX0, QY0, NEAR, CODE, DECIDE,
 KGAIN) = range(N_TABLE, N_TABLE + 17)  # fmt: skip
N_FIELDS = N_TABLE + 17
# Integer fields of a working row.
ID, STEP, LIM, ALIVE = range(4)
N_INTS = 4
#: Episode-steps per call of the kernel (about 20-50 ms): progress and Ctrl-C granularity.
STEPS_PER_CALL = 1 << 19

#: Fewest episodes worth a thread of their own.
MIN_EPISODES_PER_THREAD = 256

_TWO_PI = 2.0 * math.pi
_B = ROWS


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
    """``aacas.kinematics.wrap_near`` for one angle (bit for bit), branch-free."""
    r = a + math.pi
    r = r + _TWO_PI if r < 0.0 else (r - _TWO_PI if r >= _TWO_PI else r)
    return r - math.pi


@nb.njit(inline="always", error_model="numpy")
def _clip(u: float, u_max: float) -> float:
    return -u_max if u < -u_max else (u_max if u > u_max else u)


@nb.njit(error_model="numpy", cache=True)
def _load(table, limit, clock, e, i, s, ints):  # type: ignore[no-untyped-def]
    """Start episode ``e`` in working row ``i``."""
    for k in range(N_TABLE):
        s[k * _B + i] = table[e, k]
    s[W * _B + i] = 0.0
    s[LAST * _B + i] = -math.inf
    ex = s[X * _B + i] - s[QX * _B + i]
    ey = s[Y * _B + i] - s[QY * _B + i]
    d = math.sqrt(ex * ex + ey * ey)
    s[D * _B + i] = d
    gx = s[GX * _B + i] - s[X * _B + i]
    gy = s[GY * _B + i] - s[Y * _B + i]
    s[GD * _B + i] = math.sqrt(gx * gx + gy * gy)
    s[MSEP * _B + i] = d
    s[T * _B + i] = clock[0]
    ints[ID * _B + i] = e
    ints[STEP * _B + i] = 0
    ints[LIM * _B + i] = limit[e]
    ints[ALIVE * _B + i] = 1


@nb.njit(error_model="numpy", cache=True)
def _compact(s, ints, rows):  # type: ignore[no-untyped-def]
    """Move the live rows of ``[0, rows)`` to the front, in order; return their count."""
    k = 0
    for i in range(rows):
        if ints[ALIVE * _B + i] != 0:
            if k != i:
                for f in range(N_FIELDS):
                    s[f * _B + k] = s[f * _B + i]
                for f in range(N_INTS):
                    ints[f * _B + k] = ints[f * _B + i]
            k += 1
    return k


@nb.njit(error_model="numpy", cache=True, nogil=True)
def _top_up(table, limit, clock, order, s, ints, ctl):  # type: ignore[no-untyped-def]
    """Compact the working rows, then start queued episodes in the free ones.

    ``ctl`` is as in :func:`_advance`.
    """
    rows = _compact(s, ints, ctl[1])
    nxt = ctl[0]
    while rows < ctl[5] and nxt < ctl[3]:
        _load(table, limit, clock, order[nxt], rows, s, ints)
        rows += 1
        nxt += 1
    ctl[0] = nxt
    ctl[1] = rows


@nb.njit(inline="always", error_model="numpy")
def _field(s, k, rows):  # type: ignore[no-untyped-def]
    """Field ``k`` of the first ``rows`` working rows (a view)."""
    return s[k * _B : k * _B + rows]


@nb.njit(inline="always", error_model="numpy")
def _geometry(s, i):  # type: ignore[no-untyped-def]
    """Row ``i``'s planner geometry: ``(ex, ey, ex^2 + ey^2, gx, gy, ux, uy, forward)``.

    Obstacle-to-evader offset, the goal vector and its unit vector, and how far the
    obstacle lies ahead along it.
    """
    x = s[X * _B + i]
    y = s[Y * _B + i]
    ex = x - s[QX * _B + i]
    ey = y - s[QY * _B + i]
    gx = s[GX * _B + i] - x
    gy = s[GY * _B + i] - y
    ux = gx / s[GD * _B + i]
    uy = gy / s[GD * _B + i]
    return ex, ey, ex * ex + ey * ey, gx, gy, ux, uy, -(ex * ux + ey * uy)


@nb.njit(inline="always", error_model="numpy")
def _gain(s, i):  # type: ignore[no-untyped-def]
    """Convergence gain ``k0 + k1 exp(-d)`` (just ``k0`` for the fixed law, ``k1 = 0``)."""
    k1 = s[K1 * _B + i]
    return s[K0 * _B + i] + k1 * s[KGAIN * _B + i] if k1 != 0.0 else s[K0 * _B + i]


@nb.njit(inline="always", error_model="numpy")
def _plan(s, rows):  # type: ignore[no-untyped-def]
    """Planner, vector pass: orbit test, orbit memory and the target vector (TX, TY).

    KGAIN must hold ``exp(-D)``. Rows that must choose a new orbit direction are
    flagged in DECIDE for :func:`_plan_rare`.
    """
    for i in range(rows):
        ex, ey, d2, gx, gy, ux, uy, forward = _geometry(s, i)
        r = s[R * _B + i]
        t = s[T * _B + i]
        last = s[LAST * _B + i]
        close = (forward > s[IB * _B + i]) & (s[D * _B + i] < r)
        decide = close & (t - last > s[WAIT * _B + i])
        stamp = close if s[REFRESH * _B + i] != 0.0 else decide
        s[LAST * _B + i] = t if stamp else last
        s[DECIDE * _B + i] = 1.0 if decide else 0.0
        w = s[W * _B + i]
        gamma = _gain(s, i) * (r * r - d2)
        s[TX * _B + i] = gamma * ex + w * ey if close else gx
        s[TY * _B + i] = gamma * ey - w * ex if close else gy


@nb.njit(inline="always", error_model="numpy")
def _plan_rare(s, rows):  # type: ignore[no-untyped-def]
    """Planner, scalar pass over the flagged rows: a new orbit direction, then TX, TY."""
    for i in range(rows):
        if s[DECIDE * _B + i] == 0.0:
            continue
        ex, ey, d2, gx, gy, ux, uy, forward = _geometry(s, i)
        ev = s[EV * _B + i]
        pv = s[PV * _B + i]
        lateral = -(ex * uy - ey * ux)
        vx = pv * s[QC * _B + i]
        vy = pv * s[QS * _B + i]
        v_forward = vx * ux + vy * uy
        v_lateral = vx * uy - vy * ux
        t_y = forward / (ev - v_forward)
        lateral_pred = lateral + s[VAM * _B + i] * v_lateral * t_y
        w = 1.0 if lateral_pred >= 0.0 else -1.0
        s[W * _B + i] = w
        r = s[R * _B + i]
        gamma = _gain(s, i) * (r * r - d2)
        s[TX * _B + i] = gamma * ex + w * ey
        s[TY * _B + i] = gamma * ey - w * ex


@nb.njit(inline="always", error_model="numpy")
def _move(s, rows, dt, swept, x, y, h, c, sn, speed, gain, u_max, x0, y0):  # type: ignore[no-untyped-def]
    """Turn-rate command toward heading ANG and one Euler step, for one agent."""
    if swept:
        for i in range(rows):
            s[x0 * _B + i] = s[x * _B + i]
            s[y0 * _B + i] = s[y * _B + i]
    for i in range(rows):
        head = s[h * _B + i]
        u = _clip(_wrap_near(s[ANG * _B + i] - head) * s[gain * _B + i], s[u_max * _B + i])
        v = s[speed * _B + i]
        s[x * _B + i] = s[x * _B + i] + v * s[c * _B + i] * dt
        s[y * _B + i] = s[y * _B + i] + v * s[sn * _B + i] * dt
        s[h * _B + i] = _wrap_near(head + u * dt)


@nb.njit(inline="always", error_model="numpy")
def _aim(s, rows):  # type: ignore[no-untyped-def]
    """The pursuer's target vector: the lead point ahead of the (moved) evader."""
    for i in range(rows):
        x = s[X * _B + i]
        y = s[Y * _B + i]
        qx = s[QX * _B + i]
        qy = s[QY * _B + i]
        dx = x - qx
        dy = y - qy
        reach = s[LEAD * _B + i] * math.sqrt(dx * dx + dy * dy)
        s[TX * _B + i] = (x + reach * s[COS * _B + i]) - qx
        s[TY * _B + i] = (y + reach * s[SIN * _B + i]) - qy


@nb.njit(inline="always", error_model="numpy")
def _measure(s, ints, clock, rows, swept):  # type: ignore[no-untyped-def]
    """End checks, vector passes: clock, separation, goal distance, outcome code."""
    for i in range(rows):
        k = ints[STEP * _B + i] + ints[ALIVE * _B + i]  # a finished row keeps its clock
        ints[STEP * _B + i] = k
        s[T * _B + i] = clock[k]
        x = s[X * _B + i]
        y = s[Y * _B + i]
        ex = x - s[QX * _B + i]
        ey = y - s[QY * _B + i]
        d = math.sqrt(ex * ex + ey * ey)
        s[D * _B + i] = d
        s[NEAR * _B + i] = d
        gx = s[GX * _B + i] - x
        gy = s[GY * _B + i] - y
        s[GD * _B + i] = math.sqrt(gx * gx + gy * gy)
    if swept:  # closest approach within the step (hypot: a libm call, scalar)
        for i in range(rows):
            ex = s[X * _B + i] - s[QX * _B + i]
            ey = s[Y * _B + i] - s[QY * _B + i]
            rx0 = s[X0 * _B + i] - s[QX0 * _B + i]
            ry0 = s[Y0 * _B + i] - s[QY0 * _B + i]
            drx = ex - rx0
            dry = ey - ry0
            dd = drx * drx + dry * dry
            tau = -(rx0 * drx + ry0 * dry) / dd if dd > 0.0 else 0.0
            tau = 0.0 if tau < 0.0 else (1.0 if tau > 1.0 else tau)
            within = math.hypot(rx0 + tau * drx, ry0 + tau * dry)
            if within < s[NEAR * _B + i]:
                s[NEAR * _B + i] = within
    for i in range(rows):
        nearest = s[NEAR * _B + i]
        msep = s[MSEP * _B + i]
        s[MSEP * _B + i] = nearest if nearest < msep else msep
        code = 2.0 if ints[STEP * _B + i] >= ints[LIM * _B + i] else -1.0
        code = 1.0 if s[GD * _B + i] < s[GRAD * _B + i] else code
        code = 0.0 if nearest < s[CRAD * _B + i] else code
        s[CODE * _B + i] = code


@nb.njit(error_model="numpy", cache=True, nogil=True)
def _advance(  # type: ignore[no-untyped-def]
    table, limit, clock, order, dt, swept, s, ints, ctl, max_steps, outcome, steps_out,
    msep_out, final,
):  # fmt: skip
    """Run at most ``max_steps`` steps of the episodes ``order`` (indices into the tables).

    ``ctl`` = [position in ``order`` of the next episode to start, working rows,
    episodes finished by this call, episodes in ``order``, 1 if more may be queued,
    most working rows (at most :data:`ROWS`)].
    Results are written at each episode's index. With more to come, the call returns
    at the end of the first step that leaves a row without an episode to start.
    """
    n = ctl[3]
    more = ctl[4] != 0
    hungry = False
    nxt = ctl[0]
    rows = ctl[1]
    finished = 0
    for _ in range(max_steps):
        if rows == 0:
            break
        # 1. Planner: desired evader heading as atan2(ty, tx); orbit memory.
        exp_neg_array(_field(s, D, rows), _field(s, KGAIN, rows))
        _plan(s, rows)
        _plan_rare(s, rows)
        atan2_array(_field(s, TY, rows), _field(s, TX, rows), _field(s, ANG, rows))
        # 2. Evader: heading-rate command and Euler step (position with the old heading).
        _move(s, rows, dt, swept, X, Y, HEAD, COS, SIN, EV, EGAIN, EUMAX, X0, Y0)
        sincos_array(_field(s, HEAD, rows), _field(s, SIN, rows), _field(s, COS, rows))
        # 3. Pursuer: heading to the lead point ahead of the moved evader.
        _aim(s, rows)
        atan2_array(_field(s, TY, rows), _field(s, TX, rows), _field(s, ANG, rows))
        # 4. Pursuer: command and Euler step.
        _move(s, rows, dt, swept, QX, QY, QH, QC, QS, PV, PGAIN, PUMAX, QX0, QY0)
        sincos_array(_field(s, QH, rows), _field(s, QS, rows), _field(s, QC, rows))
        # 5. End checks; finished rows take the next episode or leave.
        _measure(s, ints, clock, rows, swept)
        dead = 0
        for i in range(rows):
            if ints[ALIVE * _B + i] == 0:
                dead += 1
                continue
            code = s[CODE * _B + i]
            if code < 0.0:
                continue
            e = ints[ID * _B + i]
            outcome[e] = int(code)
            steps_out[e] = ints[STEP * _B + i]
            msep_out[e] = s[MSEP * _B + i]
            for k, f in enumerate((X, Y, HEAD, QX, QY, QH)):
                final[e, k] = s[f * _B + i]
            finished += 1
            if nxt < n:
                _load(table, limit, clock, order[nxt], i, s, ints)
                nxt += 1
            else:
                ints[ALIVE * _B + i] = 0
                dead += 1
                hungry = more
        if dead > 0 and (dead * 8 >= rows or dead == rows):
            rows = _compact(s, ints, rows)
        if hungry:
            break
    ctl[0] = nxt
    ctl[1] = rows
    ctl[2] = finished


def warm_up() -> None:
    """Load (or compile) the kernels now, e.g. before forking processes or starting threads."""
    table = np.zeros((0, N_TABLE))
    limit = np.zeros(0, dtype=np.int64)
    clock = np.zeros(1)
    order = np.zeros(0, dtype=np.int64)
    s = np.zeros(N_FIELDS * ROWS)
    ints = np.zeros(N_INTS * ROWS, dtype=np.int64)
    ctl = np.zeros(6, dtype=np.int64)
    _top_up(table, limit, clock, order, s, ints, ctl)
    for swept in (False, True):
        _advance(
            table, limit, clock, order, 0.01, swept, s, ints, ctl, 0,
            np.zeros(0, dtype=np.int8), np.zeros(0, dtype=np.int32), np.zeros(0), np.zeros((0, 6)),
        )  # fmt: skip


def _table(setup: GameSetup) -> np.ndarray:
    """Per-episode table ``(n, N_TABLE)``: initial state, then parameters."""
    p, e, q = setup.planner, setup.evader, setup.pursuer
    assert q is not None
    m = p.radius_mult * (e.speed + q.speed)
    radius = np.where(p.radius_floor >= m, p.radius_floor, m)  # as the planner takes it
    columns = {
        X: e.x, Y: e.y, HEAD: e.heading, COS: e.cos, SIN: e.sin,
        QX: q.x, QY: q.y, QH: q.heading, QC: q.cos, QS: q.sin,
        EV: e.speed, GX: setup.goal_x, GY: setup.goal_y, EGAIN: setup.evader_gain,
        EUMAX: setup.evader_u_max, R: radius, K0: p.conv_k0, K1: p.conv_k1,
        VAM: p.velocity_avoid_mod, IB: p.ignore_behind, WAIT: p.orbit_change_wait,
        REFRESH: p.refresh_last_close.astype(float), PV: q.speed, LEAD: setup.pursuer_lead,
        PGAIN: setup.pursuer_gain, PUMAX: setup.pursuer_u_max, CRAD: setup.collision_radius,
        GRAD: setup.goal_radius,
    }  # fmt: skip
    table = np.empty((setup.n, N_TABLE))
    for k, v in columns.items():
        table[:, k] = v
    return table


@dataclass(frozen=True)
class _Job:
    """What every thread of one rollout shares: the tables and the result arrays."""

    table: np.ndarray
    limit: np.ndarray
    clock: np.ndarray
    dt: float
    swept: bool
    rows: int
    block: int
    outcome: np.ndarray
    steps: np.ndarray
    msep: np.ndarray
    final: np.ndarray

    def drive(
        self,
        claim: Callable[[int], tuple[int, int]],
        report: Callable[[int], None],
        stop: threading.Event,
    ) -> None:
        """Roll out episodes taken from ``claim`` in blocks until it runs dry.

        ``claim(k)`` hands out ``(start, stop)``: episodes ``start..stop-1``, at most
        ``k`` of them, not yet taken (none when none are left). The kernel releases
        the GIL; a set ``stop`` ends the loop within one call.
        """
        n = self.table.shape[0]
        b = max(1, min(self.rows, n, ROWS))
        block = max(b, self.block)
        queue = np.empty(b + block, dtype=np.int64)
        s = np.zeros(N_FIELDS * ROWS)
        ints = np.zeros(N_INTS * ROWS, dtype=np.int64)
        ctl = np.array([0, 0, 0, 0, 1, b], dtype=np.int64)  # see _advance
        while not stop.is_set():
            queued = int(ctl[3] - ctl[0])
            if ctl[4] and queued < b:
                queue[:queued] = queue[ctl[0] : ctl[3]]
                start, stop_ = claim(len(queue) - queued)
                queue[queued : queued + stop_ - start] = np.arange(start, stop_)
                ctl[0], ctl[3] = 0, queued + stop_ - start
                ctl[4] = stop_ > start
            _top_up(self.table, self.limit, self.clock, queue, s, ints, ctl)
            if ctl[1] == 0:
                break
            max_steps = max(1, STEPS_PER_CALL // int(ctl[1]))
            _advance(
                self.table, self.limit, self.clock, queue, self.dt, self.swept, s, ints, ctl,
                max_steps, self.outcome, self.steps, self.msep, self.final,
            )  # fmt: skip
            if ctl[2]:
                report(int(ctl[2]))


class _Claims:
    """Episode indices ``0..n-1`` handed out in blocks to the threads that ask (thread-safe)."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.next = 0
        self.lock = threading.Lock()

    def __call__(self, k: int) -> tuple[int, int]:
        with self.lock:
            start = self.next
            self.next = min(self.n, start + k)
            return start, self.next


def _run_threads(job: _Job, threads: int, progress: Callable[[int], None] | None) -> None:
    """Every thread takes blocks of episodes until none are left; this thread is one."""
    claims = _Claims(job.table.shape[0])
    done = [0] * threads
    reported = 0
    stop = threading.Event()

    def forward() -> None:
        nonlocal reported
        total = sum(done)
        if progress is not None and total > reported:
            progress(total - reported)
        reported = total

    def counter(w: int) -> Callable[[int], None]:
        def count(k: int) -> None:
            done[w] += k  # each thread its own slot

        return count

    def own(k: int) -> None:
        done[0] += k
        forward()

    warm_up()  # load before several threads ask for the kernels at once
    with ThreadPoolExecutor(threads - 1) as pool:
        futures = [pool.submit(job.drive, claims, counter(w), stop) for w in range(1, threads)]
        try:
            job.drive(claims, own, stop)
            pending = set(futures)
            while pending:
                _, pending = wait(pending, timeout=0.05)
                forward()
        finally:
            stop.set()  # on an error or Ctrl-C here, the others stop within one call
        for f in futures:
            f.result()
    forward()


def rollout(
    setup: GameSetup,
    rows: int = DEFAULT_ROWS,
    progress: Callable[[int], None] | None = None,
    threads: int = 1,
) -> Outcomes:
    """Roll out every episode of ``setup`` with the compiled kernel.

    Args:
        setup: the batch; :func:`unsupported` must return ``None`` for it.
        rows: working rows per thread (episodes simulated together), at most
            :data:`ROWS`.
        progress: called (in this thread) with the number of episodes that just finished.
        threads: threads to split the episodes over; the kernel releases the GIL, so
            they run in parallel. Results do not depend on it.
    """
    reason = unsupported(setup)
    if reason is not None:
        raise ValueError(f"the numba engine cannot run this game: {reason}")
    n = setup.n
    clock = clock_table(setup.dt, float(np.max(setup.t_max)))
    limit = np.searchsorted(clock, setup.t_max, side="right").astype(np.int64)
    threads = max(1, min(threads, n))
    job = _Job(
        _table(setup), limit, clock, setup.dt, setup.swept, rows, _block(n, threads),
        np.full(n, -1, dtype=np.int8), np.zeros(n, dtype=np.int32), np.full(n, np.nan),
        np.full((n, 6), np.nan),
    )  # fmt: skip
    if threads == 1 and n:
        job.drive(_Claims(n), progress or _ignore, threading.Event())
    elif n:
        _run_threads(job, threads, progress)
    end = clock[job.steps]
    q = setup.pursuer
    assert q is not None
    final = job.final
    return Outcomes(
        job.outcome,
        job.steps,
        end,
        np.where(job.outcome == 0, end, np.nan),
        job.msep,
        Unicycle.at(final[:, 0], final[:, 1], final[:, 2], setup.evader.speed.copy()),
        Unicycle.at(final[:, 3], final[:, 4], final[:, 5], q.speed.copy()),
    )


def _block(n: int, threads: int) -> int:
    """Episodes a thread claims at a time: all of them alone, else about 1/64 of its share."""
    return n if threads <= 1 else max(1, n // (64 * threads))


def _ignore(k: int) -> None:
    pass


__all__ = ["DEFAULT_ROWS", "ROWS", "MIN_EPISODES_PER_THREAD", "rollout", "unsupported", "warm_up"]

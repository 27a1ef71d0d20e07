"""Batched rollout of the evader-pursuer game and its outcomes.

One step, for every live episode at once (the original's order):

1. the evader observes the obstacles' current states (the pursuer, then any
   scripted obstacles at its current time) and moves;
2. the pursuer observes the evader's *new* state and moves;
3. ``t += dt`` (each episode's clock is the running floating-point sum of ``dt``
   over its own steps, read from a table);
4. end checks with the new ``t``, in order: collision (separation strictly below the
   collision radius) -> failure; goal (distance below the goal radius) -> success;
   ``t > t_max`` -> time-out, counted as a success but reported on its own.

Episodes run in a working batch of ``chunk_size`` rows. When enough of them have
finished, their rows are refilled with episodes not yet started (each episode has its
own step counter, so rows need not be in step); once none are left, finished rows are
compacted away. Work per episode-step is therefore the same whatever the batch
composition, and finished episodes stop costing work. ``workers > 1`` splits the
episodes over processes.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, wait
from dataclasses import dataclass, fields, is_dataclass
from enum import IntEnum
from typing import Any

import numpy as np
from numpy.typing import NDArray

from aacas.errors import ConfigError
from aacas.evaders import AacasParams, Goal, Obstacles, OrbitMemory, aacas_heading
from aacas.kinematics import Array, Unicycle, euler_step, heading_rate
from aacas.obstacles import PolynomialPaths
from aacas.processes import default_workers, process_context
from aacas.pursuers import lead_point_heading

Mask = NDArray[np.bool_]

#: Default number of episodes simulated together (keeps the working set in cache).
DEFAULT_CHUNK = 8192
#: Fewest episodes worth a process of their own in :func:`simulate` (numpy engine).
MIN_EPISODES_PER_WORKER = 2048


class Outcome(IntEnum):
    """How an episode ended."""

    COLLISION = 0
    GOAL = 1
    TIMEOUT = 2


@dataclass(frozen=True)
class GameSetup:
    """Everything a batch of ``B`` episodes needs; numeric fields are ``(B,)`` arrays.

    Attributes:
        evader: initial evader states (its speed is also the planner's ``vmax``).
        goal_x: goal x (m).
        goal_y: goal y (m).
        evader_gain: heading-controller gain (1/s).
        evader_u_max: evader turn-rate bound (rad/s), ``inf`` for unbounded.
        planner: AACAS planner parameters.
        pursuer: initial pursuer states, or ``None`` for a game without a pursuer.
        pursuer_lead: lead factor of the aim point.
        pursuer_gain: pursuer heading-controller gain (1/s).
        pursuer_u_max: pursuer turn-rate bound (rad/s), ``inf`` for unbounded.
        paths: scripted obstacles, or ``None``.
        collision_radius: collision when the separation is strictly below this (m).
        goal_radius: goal reached when the distance is strictly below this (m).
        t_max: time limit (s).
        dt: step (s), shared by the batch.
        swept: also test the closest approach within each step for collision.
    """

    evader: Unicycle
    goal_x: Array
    goal_y: Array
    evader_gain: Array
    evader_u_max: Array
    planner: AacasParams
    pursuer: Unicycle | None
    pursuer_lead: Array
    pursuer_gain: Array
    pursuer_u_max: Array
    paths: PolynomialPaths | None
    collision_radius: Array
    goal_radius: Array
    t_max: Array
    dt: float
    swept: bool = False

    @property
    def n(self) -> int:
        """Number of episodes ``B``."""
        return int(self.evader.x.shape[0])

    @property
    def n_obstacles(self) -> int:
        """Number of obstacles the evader sees (pursuer included)."""
        return (self.pursuer is not None) + (self.paths.count if self.paths is not None else 0)

    @staticmethod
    def concat(setups: list[GameSetup]) -> GameSetup:
        """One batch of the episodes of ``setups`` (their static fields must agree)."""
        if len(setups) == 1:
            return setups[0]
        return _concat(setups)

    def take(self, index: NDArray[np.intp]) -> GameSetup:
        """The episodes ``index`` of this batch."""
        values = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray):
                v = v[index]
            elif hasattr(v, "take"):
                v = v.take(index)
            values[f.name] = v
        return GameSetup(**values)


def _concat(items: list[Any]) -> Any:
    first = items[0]
    values: dict[str, Any] = {}
    for f in fields(first):
        parts = [getattr(item, f.name) for item in items]
        v = parts[0]
        if isinstance(v, np.ndarray):
            values[f.name] = np.concatenate(parts)
        elif v is None or isinstance(v, float | bool | int):
            if any(p != v for p in parts):
                raise ValueError(f"cannot merge batches that differ in {f.name}")
            values[f.name] = v
        else:
            values[f.name] = _concat(parts)
    return type(first)(**values)


@dataclass(frozen=True)
class Outcomes:
    """Per-episode results of a batch, ``(B,)`` arrays.

    Attributes:
        outcome: :class:`Outcome` codes (int8).
        steps: steps taken (int32).
        end_time: time (s) at the end of the episode.
        collision_time: time (s) of the collision, NaN if none.
        min_separation: smallest distance (m) from the evader to any obstacle, over the
            initial state and every step end (and within steps for a swept check).
        evader: final evader states.
        pursuer: final pursuer states (``None`` without a pursuer).
    """

    outcome: NDArray[np.int8]
    steps: NDArray[np.int32]
    end_time: Array
    collision_time: Array
    min_separation: Array
    evader: Unicycle
    pursuer: Unicycle | None

    @property
    def collided(self) -> NDArray[np.bool_]:
        """True where the episode ended in a collision."""
        return self.outcome == Outcome.COLLISION


@dataclass(frozen=True)
class Trajectories:
    """Recorded states, ``(T + 1, B)`` arrays, NaN after an episode has ended.

    Attributes:
        t: times (s), ``(T + 1,)``.
        evader: evader states over time.
        pursuer: pursuer states over time (``None`` without a pursuer).
        obstacles_x: scripted obstacles' x (m), ``(T + 1, B, K)``.
        obstacles_y: scripted obstacles' y (m), ``(T + 1, B, K)``.
    """

    t: Array
    evader: Unicycle
    pursuer: Unicycle | None
    obstacles_x: Array
    obstacles_y: Array


def clock_table(dt: float, t_max: float) -> Array:
    """Times after 0, 1, 2, ... steps: the running sum of ``dt``, past ``t_max``."""
    n = int(math.ceil(t_max / dt)) + 3
    return np.concatenate([[0.0], np.add.accumulate(np.full(n, dt))])


def step_count_limit(dt: float, t_max: float) -> int:
    """Steps until the running sum of ``dt`` first exceeds ``t_max`` (1501 for 0.01, 15)."""
    return int(np.searchsorted(clock_table(dt, t_max), t_max, side="right"))


def initial_pursuer_heading(setup: GameSetup) -> Array:
    """Heading (rad) that points each pursuer at its initial aim point."""
    assert setup.pursuer is not None
    return lead_point_heading(setup.evader, setup.pursuer.x, setup.pursuer.y, setup.pursuer_lead)


# ---- the rollout --------------------------------------------------------------------------


@dataclass(frozen=True)
class _Geometry:
    """The evader relative to its obstacles, ``(B, K)``, and to its goal."""

    ex: Array
    ey: Array
    distance_sq: Array
    distance: Array
    goal: Goal

    def take(self, rows: NDArray[np.intp]) -> _Geometry:
        g = self.goal
        return _Geometry(
            self.ex[rows],
            self.ey[rows],
            self.distance_sq[rows],
            self.distance[rows],
            Goal(g.dx[rows], g.dy[rows], g.distance[rows]),
        )


def _geometry(evader: Unicycle, ox: Array, oy: Array, goal_x: Array, goal_y: Array) -> _Geometry:
    """Separations from obstacles at ``(ox, oy)`` and the goal (computed once per step)."""
    ex = evader.x[:, None] - ox
    ey = evader.y[:, None] - oy
    d2 = ex * ex + ey * ey
    gx = goal_x - evader.x
    gy = goal_y - evader.y
    return _Geometry(ex, ey, d2, np.sqrt(d2), Goal(gx, gy, np.sqrt(gx * gx + gy * gy)))


def _closest_approach(
    x0: Array, y0: Array, x1: Array, y1: Array, ox0: Array, oy0: Array, ox1: Array, oy1: Array
) -> Array:
    """Smallest separation (m) within a step when both move linearly, ``(B, K)``."""
    rx0 = x0[:, None] - ox0
    ry0 = y0[:, None] - oy0
    drx = (x1[:, None] - ox1) - rx0
    dry = (y1[:, None] - oy1) - ry0
    dd = drx * drx + dry * dry
    tau = np.clip(np.where(dd > 0.0, -(rx0 * drx + ry0 * dry) / dd, 0.0), 0.0, 1.0)
    return np.hypot(rx0 + tau * drx, ry0 + tau * dry)


class _Batch:
    """The working rows of a rollout: episode ids, their state and parameters."""

    def __init__(self, setup: GameSetup, rows: NDArray[np.intp], clock: Array) -> None:
        self.setup = setup
        self.ids = rows.copy()
        self.s = setup.take(rows)
        self.evader = self.s.evader
        self.pursuer = self.s.pursuer
        self.memory = OrbitMemory.empty(len(rows), setup.n_obstacles)
        self.steps = np.zeros(len(rows), dtype=np.int64)
        self.limit = np.searchsorted(clock, self.s.t_max, side="right")
        self.finished = np.zeros(len(rows), dtype=bool)
        self.geo = self._start(self.evader, self.pursuer, self.s, float(clock[0]))
        self.min_sep = _nearest(self.geo.distance).copy()

    @staticmethod
    def _start(evader: Unicycle, pursuer: Unicycle | None, s: GameSetup, t: float) -> _Geometry:
        ox, oy = _positions(pursuer, s.paths, np.full(evader.x.shape, t))
        return _geometry(evader, ox, oy, s.goal_x, s.goal_y)

    def refill(self, rows: NDArray[np.intp], ids: NDArray[np.intp], clock: Array) -> None:
        """Start the episodes ``ids`` in the working rows ``rows``."""
        new = self.setup.take(ids)
        _put(self.s, rows, new)
        _put(self.evader, rows, new.evader)
        if self.pursuer is not None and new.pursuer is not None:
            _put(self.pursuer, rows, new.pursuer)
        self.ids[rows] = ids
        self.memory.direction[rows] = 0.0
        self.memory.last_close[rows] = -np.inf
        self.steps[rows] = 0
        self.limit[rows] = np.searchsorted(clock, new.t_max, side="right")
        self.finished[rows] = False
        geo = self._start(new.evader, new.pursuer, new, float(clock[0]))
        _put(self.geo, rows, geo)
        self.min_sep[rows] = _nearest(geo.distance)

    def keep(self, rows: NDArray[np.intp]) -> None:
        """Drop every working row not in ``rows``."""
        self.ids = self.ids[rows]
        self.s = self.s.take(rows)
        self.evader = self.evader.take(rows)
        self.pursuer = None if self.pursuer is None else self.pursuer.take(rows)
        self.memory = self.memory.take(rows)
        self.steps = self.steps[rows]
        self.limit = self.limit[rows]
        self.finished = self.finished[rows]
        self.geo = self.geo.take(rows)
        self.min_sep = self.min_sep[rows]


def _put(target: Any, rows: NDArray[np.intp], source: Any) -> None:
    """Write ``source``'s rows into ``target[rows]``, field by field (in place)."""
    for f in fields(target):
        a = getattr(target, f.name)
        b = getattr(source, f.name)
        if isinstance(a, np.ndarray):
            a[rows] = b
        elif is_dataclass(a):
            _put(a, rows, b)


def _nearest(sep: Array) -> Array:
    if sep.shape[1] == 1:
        return sep[:, 0]
    return sep.min(axis=1) if sep.shape[1] else np.full(sep.shape[0], np.inf)


def _positions(
    pursuer: Unicycle | None, paths: PolynomialPaths | None, t: Array
) -> tuple[Array, Array]:
    """Obstacle positions (m) at each episode's time ``t``, ``(B, K)``."""
    xs: list[Array] = []
    ys: list[Array] = []
    if pursuer is not None:
        xs.append(pursuer.x[:, None])
        ys.append(pursuer.y[:, None])
    if paths is not None:
        px, py = paths.position(t)
        xs.append(px)
        ys.append(py)
    if not xs:
        return np.zeros((len(t), 0)), np.zeros((len(t), 0))
    if len(xs) == 1:
        return xs[0], ys[0]
    return np.concatenate(xs, axis=1), np.concatenate(ys, axis=1)


def _observe(b: _Batch, t: Array) -> Obstacles:
    """What the evader sees of the obstacles at the start of the step, ``(B, K)``."""
    parts: list[tuple[Array, ...]] = []
    p = b.pursuer
    if p is not None:
        parts.append(((p.speed * p.cos)[:, None], (p.speed * p.sin)[:, None], p.speed[:, None]))
    if b.s.paths is not None:
        vx, vy = b.s.paths.velocity(t)
        parts.append((vx, vy, np.sqrt(vx * vx + vy * vy)))
    if not parts:
        empty = np.zeros((len(t), 0))
        parts.append((empty, empty, empty))
    if len(parts) > 1:
        parts = [tuple(np.concatenate(c, axis=1) for c in zip(*parts, strict=True))]
    vx, vy, speed = parts[0]
    g = b.geo
    return Obstacles(g.ex, g.ey, g.distance_sq, g.distance, vx, vy, speed)


@dataclass(frozen=True)
class _Flags:
    """What holds for a whole setup and lets a step skip work."""

    evader_clip: bool
    pursuer_clip: bool
    adaptive_convergence: bool
    any_refresh_off: bool
    small_turn: bool

    @staticmethod
    def of(s: GameSetup) -> _Flags:
        gains = [s.evader_gain] + ([s.pursuer_gain] if s.pursuer is not None else [])
        max_turn = max(float(np.max(g, initial=0.0)) for g in gains) * math.pi * s.dt
        return _Flags(
            evader_clip=bool(np.isfinite(s.evader_u_max).any()),
            pursuer_clip=bool(np.isfinite(s.pursuer_u_max).any()),
            adaptive_convergence=bool(np.any(s.planner.conv_k1 != 0.0)),
            any_refresh_off=not bool(np.all(s.planner.refresh_last_close)),
            small_turn=max_turn < math.pi,
        )


def _step(b: _Batch, clock: Array, dt: float, flags: _Flags) -> tuple[Mask, Mask, Mask]:
    """Advance every working row one step; return (collided, reached, timed out)."""
    s = b.s
    t = clock.take(b.steps, mode="clip")
    evader, pursuer = b.evader, b.pursuer
    desired, b.memory = aacas_heading(
        evader,
        b.geo.goal,
        _observe(b, t),
        b.memory,
        t,
        s.planner,
        adaptive_convergence=flags.adaptive_convergence,
        any_refresh_off=flags.any_refresh_off,
    )
    u = heading_rate(
        desired, evader.heading, s.evader_gain, s.evader_u_max if flags.evader_clip else None
    )
    new_evader = euler_step(evader, u, dt, small_turn=flags.small_turn)
    new_pursuer = pursuer
    if pursuer is not None:
        aim = lead_point_heading(new_evader, pursuer.x, pursuer.y, s.pursuer_lead)
        up = heading_rate(
            aim, pursuer.heading, s.pursuer_gain, s.pursuer_u_max if flags.pursuer_clip else None
        )
        new_pursuer = euler_step(pursuer, up, dt, small_turn=flags.small_turn)
    b.steps += 1
    t_new = clock.take(b.steps, mode="clip")

    ox, oy = _positions(new_pursuer, s.paths, t_new)
    geo = _geometry(new_evader, ox, oy, s.goal_x, s.goal_y)
    nearest = _nearest(geo.distance)
    if s.swept:
        ox0, oy0 = _positions(pursuer, s.paths, t)
        within = _closest_approach(evader.x, evader.y, new_evader.x, new_evader.y, ox0, oy0, ox, oy)
        nearest = np.minimum(nearest, _nearest(within))
    b.evader, b.pursuer, b.geo = new_evader, new_pursuer, geo
    np.minimum(b.min_sep, nearest, out=b.min_sep)
    collided = nearest < s.collision_radius
    reached = geo.goal.distance < s.goal_radius
    return collided, reached, b.steps >= b.limit


class _Results:
    """Full-size result arrays, filled as episodes finish."""

    def __init__(self, setup: GameSetup) -> None:
        n = setup.n
        self.outcome = np.full(n, -1, dtype=np.int8)
        self.steps = np.zeros(n, dtype=np.int32)
        self.end_time = np.full(n, np.nan)
        self.collision_time = np.full(n, np.nan)
        self.min_separation = np.full(n, np.nan)
        self.evader = _final_states(setup.evader)
        self.pursuer = None if setup.pursuer is None else _final_states(setup.pursuer)

    def store(
        self, b: _Batch, done: NDArray[np.bool_], code: NDArray[np.int8], clock: Array
    ) -> None:
        ids = b.ids[done]
        steps = b.steps[done]
        code = code[done]
        end = clock[steps]
        self.outcome[ids] = code
        self.steps[ids] = steps
        self.end_time[ids] = end
        self.collision_time[ids] = np.where(code == Outcome.COLLISION, end, np.nan)
        self.min_separation[ids] = b.min_sep[done]
        _store_state(self.evader, ids, b.evader, done)
        if self.pursuer is not None and b.pursuer is not None:
            _store_state(self.pursuer, ids, b.pursuer, done)

    def outcomes(self) -> Outcomes:
        def done(u: Unicycle) -> Unicycle:
            return Unicycle.at(u.x, u.y, u.heading, u.speed)

        return Outcomes(
            self.outcome,
            self.steps,
            self.end_time,
            self.collision_time,
            self.min_separation,
            done(self.evader),
            None if self.pursuer is None else done(self.pursuer),
        )


def _final_states(initial: Unicycle) -> Unicycle:
    nan = np.full(initial.x.shape, np.nan)
    return Unicycle(
        nan.copy(), nan.copy(), nan.copy(), initial.speed.copy(), nan.copy(), nan.copy()
    )


def _store_state(
    target: Unicycle, ids: NDArray[np.intp], state: Unicycle, where: Mask | None = None
) -> None:
    """Write the poses of ``state`` (its rows ``where``, default all) to ``target[ids]``."""
    for name in ("x", "y", "heading"):
        values = getattr(state, name)
        getattr(target, name)[ids] = values if where is None else values[where]


def _rollout(
    setup: GameSetup,
    chunk_size: int,
    progress: Callable[[int], None] | None,
    frames: list[tuple[Array, ...]] | None = None,
) -> Outcomes:
    """Run every episode of ``setup`` in one working batch of at most ``chunk_size`` rows."""
    clock = clock_table(setup.dt, float(np.max(setup.t_max)))
    flags = _Flags.of(setup)
    results = _Results(setup)
    n = setup.n
    if n == 0:
        return results.outcomes()
    first = min(n, chunk_size) if frames is None else n
    b = _Batch(setup, np.arange(first), clock)
    pending = first
    refill_at = max(1, len(b.ids) // 16)
    if frames is not None:
        frames.append(_frame(b, clock))
    with np.errstate(all="ignore"):
        while len(b.ids):
            collided, reached, timeout = _step(b, clock, setup.dt, flags)
            if frames is not None:
                frames.append(_frame(b, clock))
            done = (collided | reached | timeout) & ~b.finished
            if not done.any():
                continue
            code = np.full(len(done), Outcome.TIMEOUT, dtype=np.int8)
            code[reached] = Outcome.GOAL
            code[collided] = Outcome.COLLISION
            results.store(b, done, code, clock)
            b.finished |= done
            if progress is not None:
                progress(int(done.sum()))
            n_finished = int(b.finished.sum())
            if frames is not None:
                if n_finished == len(b.ids):
                    break
                continue
            if pending < n and n_finished >= refill_at:
                rows = np.flatnonzero(b.finished)[: n - pending]
                b.refill(rows, np.arange(pending, pending + len(rows)), clock)
                pending += len(rows)
            elif pending >= n and (n_finished * 8 >= len(b.ids) or n_finished == len(b.ids)):
                b.keep(np.flatnonzero(~b.finished))
    return results.outcomes()


def _frame(b: _Batch, clock: Array) -> tuple[Array, ...]:
    n = len(b.ids)
    nan = np.full(n, np.nan)
    ox, oy = (
        (np.zeros((n, 0)), np.zeros((n, 0)))
        if b.s.paths is None
        else b.s.paths.position(clock[b.steps])
    )
    p = b.pursuer
    return (
        b.evader.x.copy(),
        b.evader.y.copy(),
        b.evader.heading.copy(),
        nan if p is None else p.x.copy(),
        nan if p is None else p.y.copy(),
        nan if p is None else p.heading.copy(),
        ox,
        oy,
    )


# ---- public entry points ------------------------------------------------------------------


def simulate(
    setup: GameSetup,
    *,
    chunk_size: int | None = None,
    workers: int = 1,
    progress: Callable[[int], None] | None = None,
    engine: str = "auto",
) -> Outcomes:
    """Roll out every episode of ``setup`` to its end and return the outcomes.

    Args:
        setup: the batch.
        chunk_size: rows of the working batch (episodes simulated together); the
            engine's default if ``None`` (8,192 for numpy; 128 per thread, also the
            most, for the compiled engine).
        workers: how many CPUs to split the episodes over: threads for the compiled
            engine (its kernel releases the GIL), processes for numpy. Results do not
            depend on it.
        progress: called with the number of episodes that just finished.
        engine: ``"numpy"``, ``"numba"`` (the compiled engine, :mod:`aacas.fused`) or
            ``"auto"`` (numba where it is installed and models the game).
    """
    engine = resolve_engine(engine, setup)
    if setup.n == 0:
        return _Results(setup).outcomes()
    if chunk_size is None:
        chunk_size = DEFAULT_CHUNK if engine == "numpy" else _fused().DEFAULT_ROWS
    if engine == "numba":
        # The compiled kernel releases the GIL: threads, no processes to start.
        threads = max(1, min(workers, setup.n // _fused().MIN_EPISODES_PER_THREAD))
        return _fused().rollout(setup, chunk_size, progress, threads)
    # Below a few thousand episodes per process, starting processes costs more than
    # it saves (benchmarks/throughput.py).
    workers = max(1, min(workers, setup.n // MIN_EPISODES_PER_WORKER))
    if workers == 1:
        return _rollout(setup, chunk_size, progress)
    return _parallel(setup, chunk_size, workers, progress)


ENGINES = ("auto", "numpy", "numba")


def _fused() -> Any:
    import aacas.fused

    return aacas.fused


def numba_available() -> bool:
    """Whether the compiled engine can be imported (numba installed and working)."""
    try:
        _fused()
    except ImportError:
        return False
    return True


def resolve_engine(engine: str, setup: GameSetup) -> str:
    """The engine that runs ``setup``: ``"numpy"`` or ``"numba"``.

    Raises:
        ConfigError: for an unknown engine, or ``"numba"`` where it cannot run.
    """
    if engine not in ENGINES:
        raise ConfigError(f"engine: unknown engine {engine!r}; choose from {', '.join(ENGINES)}")
    if engine == "numpy":
        return engine
    if not numba_available():
        if engine == "numba":
            raise ConfigError("engine: numba is not installed (pip install numba)")
        return "numpy"
    reason = _fused().unsupported(setup)
    if reason is None:
        return "numba"
    if engine == "numba":
        raise ConfigError(f"engine: the numba engine cannot run this game: {reason}")
    return "numpy"


def record(setup: GameSetup) -> tuple[Outcomes, Trajectories]:
    """Roll out a (small) batch and keep every state; for plots and single episodes."""
    frames: list[tuple[Array, ...]] = []
    out = _rollout(setup, max(1, setup.n), None, frames=frames)
    stacked = [np.stack(col) for col in zip(*frames, strict=True)]
    steps = np.arange(len(frames))[:, None]
    ended = steps > out.steps[None, :]
    for a in stacked:
        a[ended if a.ndim == 2 else np.broadcast_to(ended[..., None], a.shape)] = np.nan
    ex, ey, eth, px, py, pth, ox, oy = stacked
    t = clock_table(setup.dt, float(np.max(setup.t_max)))[: len(frames)]
    evader = Unicycle(
        ex, ey, eth, np.broadcast_to(setup.evader.speed, ex.shape), np.cos(eth), np.sin(eth)
    )
    pursuer = None
    if setup.pursuer is not None:
        pursuer = Unicycle(
            px, py, pth, np.broadcast_to(setup.pursuer.speed, px.shape), np.cos(pth), np.sin(pth)
        )
    return out, Trajectories(t, evader, pursuer, ox, oy)


# ---- processes ----------------------------------------------------------------------------

_COUNTER: Any = None


def _init_worker(counter: Any) -> None:
    global _COUNTER
    _COUNTER = counter


def _count(k: int) -> None:
    with _COUNTER.get_lock():
        _COUNTER.value += k


def _work(setup: GameSetup, chunk_size: int) -> Outcomes:
    return _rollout(setup, chunk_size, _count if _COUNTER is not None else None)


def _parallel(
    setup: GameSetup,
    chunk_size: int,
    workers: int,
    progress: Callable[[int], None] | None,
) -> Outcomes:
    """Split the episodes over this process and ``workers - 1`` forked ones (numpy engine).

    The split is interleaved (episode ``i`` goes to part ``i % workers``) for balance.
    """
    ctx = process_context()
    counter = ctx.Value("q", 0)
    parts = [np.arange(w, setup.n, workers) for w in range(workers)]
    results = _Results(setup)
    reported = [0]

    def forward(k: int) -> None:
        # Episodes finished here, plus those the other processes have counted so far.
        if progress is None:
            return
        others = counter.value
        progress(k + others - reported[0])
        reported[0] = others

    with ProcessPoolExecutor(
        workers - 1, mp_context=ctx, initializer=_init_worker, initargs=(counter,)
    ) as pool:
        futures = [pool.submit(_work, setup.take(idx), chunk_size) for idx in parts[1:]]
        outs = [_rollout(setup.take(parts[0]), chunk_size, forward)]
        pending = set(futures)
        while pending:
            _, pending = wait(pending, timeout=0.05)
            forward(0)
        outs += [f.result() for f in futures]
    forward(0)
    for idx, part in zip(parts, outs, strict=True):
        for name in ("outcome", "steps", "end_time", "collision_time", "min_separation"):
            getattr(results, name)[idx] = getattr(part, name)
        _store_state(results.evader, idx, part.evader)
        if results.pursuer is not None and part.pursuer is not None:
            _store_state(results.pursuer, idx, part.pursuer)
    return results.outcomes()


__all__ = [
    "DEFAULT_CHUNK",
    "GameSetup",
    "Outcome",
    "Outcomes",
    "Trajectories",
    "clock_table",
    "default_workers",
    "process_context",
    "initial_pursuer_heading",
    "record",
    "simulate",
    "step_count_limit",
]

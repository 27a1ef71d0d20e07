"""The numpy engine: the game step as array operations over a working batch; runs every game.

One step, for every live episode at once (the original's order):

1. the evader observes the other agents' current states (the pursuers, then the
   scripted obstacles at its current time); its component's rule gives a command;
   it moves;
2. each pursuer observes the evader's *new* state; its rule gives a command; it moves;
3. ``t += dt``;
4. end checks (:mod:`aacas.engines.batch`).

Episodes run in a working batch of ``chunk_size`` rows. When enough of them have
finished, their rows are refilled with episodes not yet started (each episode has
its own step counter, so rows need not be in step); once none are left, finished
rows are compacted away. ``workers > 1`` splits the episodes over processes.

Each component's tables (:meth:`aacas.components.base.Component.tables`) are computed once
per batch, before the first step, and handed to its rule in ``view.tables``.
"""

from __future__ import annotations

import math
import os
import signal
from collections.abc import Callable, Mapping
from concurrent.futures import ProcessPoolExecutor, wait
from dataclasses import dataclass, fields, is_dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from aacas.components.base import (
    Agent,
    EvaderView,
    Goal,
    Memory,
    Obstacles,
    PursuerView,
    Randoms,
)
from aacas.components.disturbances.base import GustView
from aacas.components.filters.base import FilterView
from aacas.components.monitors import Tracker, wcv
from aacas.components.sensors.base import Truth
from aacas.core.errors import AacasError, ComponentError, first_line
from aacas.core.kinematics import Array, Unicycle, euler_step, heading_rate, wrap_angle
from aacas.core.obstacles import PolynomialPaths
from aacas.core.processes import die_with_parent, process_context
from aacas.core.schema import Outcomes
from aacas.engines.batch import (
    COMPACT_FRACTION,
    REFILL_FRACTION,
    Results,
    clock_table,
    end_codes,
    first_hit,
    merge_parts,
    step_limits,
    store_pose,
)
from aacas.scenario.setup import GameSetup, Tables

Mask = NDArray[np.bool_]

#: Default number of episodes simulated together (keeps the working set in cache).
DEFAULT_CHUNK = 8192
#: Fewest episodes worth a process of their own in :func:`simulate`.
MIN_EPISODES_PER_WORKER = 2048


def supports(setup: GameSetup) -> str | None:
    """The numpy engine runs every game."""
    return None


@dataclass(frozen=True)
class _Geometry:
    """The evader relative to the other agents, ``(B, K)``, and to its goal."""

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
    """Separations from agents at ``(ox, oy)`` and the goal (computed once per step)."""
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


def _positions(
    pursuers: list[Unicycle], paths: PolynomialPaths | None, t: Array
) -> tuple[Array, Array]:
    """Other agents' positions (m) at each episode's time ``t``, ``(B, K)``."""
    xs: list[Array] = [p.x[:, None] for p in pursuers]
    ys: list[Array] = [p.y[:, None] for p in pursuers]
    if paths is not None:
        px, py = paths.position(t)
        xs.append(px)
        ys.append(py)
    if not xs:
        return np.zeros((len(t), 0)), np.zeros((len(t), 0))
    if len(xs) == 1:
        return xs[0], ys[0]
    return np.concatenate(xs, axis=1), np.concatenate(ys, axis=1)


def _violation(
    evader: Unicycle, pursuers: list[Unicycle], s: GameSetup, t: Array, geo: _Geometry
) -> NDArray[np.bool_]:
    """Loss of well clear with any agent (:func:`aacas.components.monitors.wcv`), ``(B,)``.

    Relative ground velocities, wind included (a zero wind changes no comparison).
    """
    assert s.well_clear is not None
    wx, wy = s.wind_x, s.wind_y
    vxs: list[Array] = [(p.speed * p.cos + wx)[:, None] for p in pursuers]
    vys: list[Array] = [(p.speed * p.sin + wy)[:, None] for p in pursuers]
    if s.paths is not None:
        px, py = s.paths.velocity(t)
        vxs.append(px)
        vys.append(py)
    if not vxs:
        return np.zeros(len(t), dtype=bool)
    vx = np.concatenate(vxs, axis=1) if len(vxs) > 1 else vxs[0]
    vy = np.concatenate(vys, axis=1) if len(vys) > 1 else vys[0]
    rvx = (evader.speed * evader.cos + wx)[:, None] - vx
    rvy = (evader.speed * evader.sin + wy)[:, None] - vy
    wc = s.well_clear
    lost = wcv(geo.ex, geo.ey, rvx, rvy, wc[:, 0:1], wc[:, 1:2])
    return np.asarray(lost[:, 0] if lost.shape[1] == 1 else lost.any(axis=1))


def _tracker(
    evader: Unicycle, pursuers: list[Unicycle], s: GameSetup, t: float, geo: _Geometry
) -> Tracker | None:
    """The DAA metrics at the start states (``None`` without a ``well_clear`` table)."""
    if s.well_clear is None:
        return None
    ts = np.full(len(s.goal_x), t)
    lost = _violation(evader, pursuers, s, ts, geo)
    return Tracker.start(_nearest(geo.distance), lost, s.well_clear[:, 2], ts)


def _nearest(sep: Array) -> Array:
    if sep.shape[1] == 1:
        return sep[:, 0]
    return sep.min(axis=1) if sep.shape[1] else np.full(sep.shape[0], np.inf)


def wind_of(s: GameSetup, flags: StepFlags) -> tuple[Array, Array, Array] | None:
    """The disturbance rates of every aircraft (``None`` where the setup has no wind)."""
    if not flags.wind:
        return None
    return s.wind_x, s.wind_y, np.zeros_like(s.wind_x)


class WorkingBatch:
    """The working rows of a rollout: episode ids, their state, memory and parameters."""

    def __init__(self, setup: GameSetup, rows: NDArray[np.intp], clock: Array) -> None:
        self.setup = setup
        self.ids = rows.copy()
        self.s = setup.take(rows)
        self.evader = self.s.evader.state
        self.pursuers = [p.state for p in self.s.pursuers]
        k = setup.n_obstacles
        self.emem = self.s.evader.component.memory(len(rows), k)
        self.pmem = [p.component.memory(len(rows), 1) for p in self.s.pursuers]
        self.steps = np.zeros(len(rows), dtype=np.int64)
        self.infeasible = np.zeros(len(rows), dtype=np.int32)
        self.limit = step_limits(clock, self.s.t_max)
        self.finished = np.zeros(len(rows), dtype=bool)
        self.geo = self._start(self.evader, self.pursuers, self.s, float(clock[0]))
        self.agent_sep = self.geo.distance.copy()
        #: The turn rates (rad/s) of the last step run with ``commands`` (:func:`step`).
        self.applied: tuple[Array, tuple[Array, ...]] | None = None
        self.daa = _tracker(self.evader, self.pursuers, self.s, float(clock[0]), self.geo)
        sensor, turb = self.s.sensor, self.s.turbulence
        self.sense = None if sensor is None else sensor.memory(len(rows), k)
        self.turb = None if turb is None else turb.memory(self.s.key)

    @staticmethod
    def _start(evader: Unicycle, pursuers: list[Unicycle], s: GameSetup, t: float) -> _Geometry:
        ox, oy = _positions(pursuers, s.paths, np.full(evader.x.shape, t))
        return _geometry(evader, ox, oy, s.goal_x, s.goal_y)

    def refill(
        self,
        rows: NDArray[np.intp],
        ids: NDArray[np.intp],
        clock: Array,
        source: GameSetup | None = None,
    ) -> None:
        """Start the episodes ``ids`` in the working rows ``rows``.

        ``source``: the new episodes themselves (one per row; ``ids`` then only label
        them), instead of the episodes ``ids`` of the batch's own setup.
        """
        new = self.setup.take(ids) if source is None else source
        _put(self.s, rows, new)
        _put(self.evader, rows, new.evader.state)
        for p, q in zip(self.pursuers, new.pursuers, strict=True):
            _put(p, rows, q.state)
        k = self.setup.n_obstacles
        _put_memory(self.emem, rows, new.evader.component.memory(len(rows), k))
        for mem, q in zip(self.pmem, new.pursuers, strict=True):
            _put_memory(mem, rows, q.component.memory(len(rows), 1))
        self.ids[rows] = ids
        self.steps[rows] = 0
        self.infeasible[rows] = 0
        self.limit[rows] = step_limits(clock, new.t_max)
        self.finished[rows] = False
        geo = self._start(new.evader.state, [q.state for q in new.pursuers], new, float(clock[0]))
        _put(self.geo, rows, geo)
        self.agent_sep[rows] = geo.distance
        if self.daa is not None:
            new_daa = _tracker(
                new.evader.state, [q.state for q in new.pursuers], new, float(clock[0]), geo
            )
            assert new_daa is not None
            self.daa.put(rows, new_daa)
        if self.sense is not None:
            _put_memory(self.sense, rows, new.sensor.memory(len(rows), k))
        if self.turb is not None:
            _put_memory(self.turb, rows, new.turbulence.memory(new.key))

    def keep(self, rows: NDArray[np.intp]) -> None:
        """Drop every working row not in ``rows``."""
        self.ids = self.ids[rows]
        self.s = self.s.take(rows)
        self.evader = self.evader.take(rows)
        self.pursuers = [p.take(rows) for p in self.pursuers]
        self.emem = {k: v[rows] for k, v in self.emem.items()}
        self.pmem = [{k: v[rows] for k, v in m.items()} for m in self.pmem]
        self.steps = self.steps[rows]
        self.infeasible = self.infeasible[rows]
        self.limit = self.limit[rows]
        self.finished = self.finished[rows]
        self.geo = self.geo.take(rows)
        self.agent_sep = self.agent_sep[rows]
        if self.daa is not None:
            self.daa = self.daa.take(rows)
        if self.sense is not None:
            self.sense = {k: v[rows] for k, v in self.sense.items()}
        if self.turb is not None:
            self.turb = {k: v[rows] for k, v in self.turb.items()}


def _put(target: Any, rows: NDArray[np.intp], source: Any) -> None:
    """Write ``source``'s rows into ``target[rows]``, field by field (in place)."""
    if target is None:
        return
    if isinstance(target, Agent):
        _put(target.state, rows, source.state)
        target.gain[rows] = source.gain
        target.u_max[rows] = source.u_max
        for k, v in target.params.items():
            v[rows] = source.params[k]
        return
    for f in fields(target):
        _put_value(getattr(target, f.name), rows, getattr(source, f.name))


def _put_value(a: Any, rows: NDArray[np.intp], b: Any) -> None:
    """Write ``b``'s rows into the array, mapping, tuple or dataclass ``a`` (static: skip)."""
    if isinstance(a, np.ndarray):
        a[rows] = b
    elif isinstance(a, Mapping):
        for k, v in a.items():
            _put_value(v, rows, b[k])
    elif isinstance(a, tuple):
        for x, y in zip(a, b, strict=True):
            _put_value(x, rows, y)
    elif is_dataclass(a) and not isinstance(a, type):
        _put(a, rows, b)


def _put_memory(target: Memory, rows: NDArray[np.intp], source: Memory) -> None:
    for k, v in target.items():
        v[rows] = source[k]


def observe(b: WorkingBatch, t: Array, wind: tuple[Array, Array, Array] | None) -> Obstacles:
    """What the evader sees of the other agents at the start of the step, ``(B, K)``."""
    vxs: list[Array] = []
    vys: list[Array] = []
    speeds: list[Array] = []
    for p in b.pursuers:
        vx, vy = p.speed * p.cos, p.speed * p.sin
        if wind is not None:
            vx, vy = vx + wind[0], vy + wind[1]
        vxs.append(vx[:, None])
        vys.append(vy[:, None])
        speeds.append(p.speed[:, None])
    if b.s.paths is not None:
        vx, vy = b.s.paths.velocity(t)
        vxs.append(vx)
        vys.append(vy)
        speeds.append(np.sqrt(vx * vx + vy * vy))
    if not vxs:
        empty = np.zeros((len(t), 0))
        vxs, vys, speeds = [empty], [empty], [empty]

    def cat(parts: list[Array]) -> Array:
        return parts[0] if len(parts) == 1 else np.concatenate(parts, axis=1)

    g = b.geo
    return Obstacles(g.ex, g.ey, g.distance_sq, g.distance, cat(vxs), cat(vys), cat(speeds))


def _with_gusts(obstacles: Obstacles, gusts: list[tuple[Array, Array] | None]) -> Obstacles:
    """The obstacles with each pursuer's gust added to its ground velocity."""
    vx = obstacles.vx.copy()
    vy = obstacles.vy.copy()
    for j, gust in enumerate(gusts):
        if gust is None:  # a scripted disturbance moves one aircraft only
            continue
        gx, gy = gust
        vx[:, j] = vx[:, j] + gx
        vy[:, j] = vy[:, j] + gy
    return replace(obstacles, vx=vx, vy=vy)


def _moved(
    wind: tuple[Array, Array, Array] | None,
    gusts: list[tuple[Array, Array] | None] | None,
    a: int,
) -> tuple[Array, Array, Array] | None:
    """Agent ``a``'s disturbance rates: the wind, plus its gust with turbulence."""
    if gusts is None or gusts[a] is None:
        return wind
    gx, gy = gusts[a]  # type: ignore[misc]
    if wind is None:
        return gx, gy, np.zeros_like(gx)
    return wind[0] + gx, wind[1] + gy, wind[2]


def _sensed(b: WorkingBatch, t: Array, dt: float, truth: Obstacles) -> Obstacles:
    """What the evader's sensor makes of the true ``truth`` (:mod:`aacas.components.sensors`)."""
    assert b.sense is not None
    s = b.s
    ox, oy = _positions(b.pursuers, s.paths, t)
    seen = Truth(ox, oy, truth.vx, truth.vy, truth.speed, truth.distance, s.key, b.steps, dt)
    x, y, vx, vy, speed = s.sensor.observe(seen, b.sense)
    ex = b.evader.x[:, None] - x
    ey = b.evader.y[:, None] - y
    d2 = ex * ex + ey * ey
    return Obstacles(ex, ey, d2, np.sqrt(d2), vx.copy(), vy.copy(), speed.copy())


@dataclass(frozen=True)
class StepFlags:
    """What holds for a whole setup and lets a step skip work without changing any result.

    Attributes:
        small_turn: no turn step reaches pi, so the cheaper wrap is exact.
        wind: some episode has wind (adding a zero wind changes no bit).
        clip: per agent (evader, then pursuers): some episode bounds its turn rate
            (clipping to ``inf`` changes nothing).
    """

    small_turn: bool
    wind: bool
    clip: tuple[bool, ...]

    @staticmethod
    def of(s: GameSetup) -> StepFlags:
        """The flags of a setup."""
        agents = [s.evader, *s.pursuers]
        steers = [a.component.steers for a in agents]
        max_turn = max(float(np.max(a.gain, initial=0.0)) for a in agents) * math.pi * s.dt
        if s.filter is not None:  # the filter's turn rates are bounded by its own bound
            max_turn = max(max_turn, float(np.max(s.filter.bound, initial=0.0)) * s.dt)
        # A bounded turn per step keeps headings within [-2 pi, 2 pi] before the wrap,
        # where the cheaper wrap is the original's bit for bit.
        return StepFlags(
            small_turn=max_turn < math.pi and all(x == "heading" for x in steers),
            wind=bool(np.any(s.wind_x != 0.0) or np.any(s.wind_y != 0.0)),
            clip=tuple(bool(np.isfinite(a.u_max).any()) for a in agents),
        )


def _run_rule(name: str, comp: Any, b: WorkingBatch, *args: Any) -> tuple[Array, Any]:
    """An agent rule's ``comp.command(*args)``, ``(values, memory)``, checked.

    Raises:
        ComponentError: the rule raised, or gave something other than one finite number
            per working row (naming the agent, its kind and class, and the episode).
    """
    cls = type(comp)
    who = f"{name} (kind {comp.kind!r}, {cls.__module__}.{cls.__name__})"
    try:
        out = comp.command(*args)
    except AacasError:
        raise
    except Exception as exc:  # noqa: BLE001 - a user rule that fails: name it
        raise ComponentError(f"{who}: its rule raised {first_line(exc)}") from exc
    if not (isinstance(out, tuple) and len(out) == 2):
        raise ComponentError(f"{who}: its rule returned {type(out).__name__}, not (values, memory)")
    value, memory = out
    n = len(b.steps)
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ComponentError(
            f"{who}: its rule returned {type(value).__name__} values, not numbers"
        ) from None
    if arr.shape not in ((n,), ()):
        raise ComponentError(f"{who}: its rule returned shape {arr.shape}, not ({n},)")
    bad = ~np.isfinite(arr)
    if bad.any():
        row = int(np.flatnonzero(np.broadcast_to(bad, (n,)))[0])
        first = float(np.broadcast_to(arr, (n,))[row])
        raise ComponentError(
            f"{who}: its rule gave {first!r} in episode {int(b.ids[row])} at step "
            f"{int(b.steps[row])}; a command must be a finite number"
        )
    return arr if arr.shape else np.full(n, float(arr)), memory


def _command(agent: Agent, heading: Array, value: Array, clipped: bool) -> Array:
    """The agent's turn rate (rad/s) from its rule's output, clipped to its ``u_max``."""
    comp = agent.component
    clip = agent.u_max if clipped else None
    if comp.steers == "heading":
        if not getattr(comp, "bounded_heading", True):
            value = wrap_angle(value)
        return heading_rate(value, heading, agent.gain, clip)
    u = np.asarray(value, dtype=float)
    return u if clip is None else np.clip(u, -clip, clip)


def tables_of(setup: GameSetup) -> Tables:
    """Every agent's tables for the batch: :meth:`aacas.scenario.setup.GameSetup.tables`."""
    return setup.tables()


#: Turn rates (rad/s, ``(B,)``) given from outside for the evader and each pursuer, in
#: place of their rules' (``None``: the agent's own rule), as :func:`step` takes them.
Commands = tuple[Array | None, tuple[Array | None, ...]]


def _given(agent: Agent, u: Array) -> Array:
    """A turn rate (rad/s) given from outside, clipped to the agent's ``u_max``."""
    return np.clip(np.asarray(u, dtype=float), -agent.u_max, agent.u_max)


def step(
    b: WorkingBatch,
    clock: Array,
    dt: float,
    flags: StepFlags,
    tables: Tables,
    commands: Commands | None = None,
) -> tuple[Mask, Mask, Mask, Array]:
    """Advance every working row one step; return (collided, reached, timed out, separations).

    ``commands``: turn rates that replace some agents' rules (:mod:`aacas.engines.stepper`);
    the turn rates applied are then left in ``b.applied``.
    """
    s = b.s
    t = clock.take(b.steps, mode="clip")
    wind = wind_of(s, flags)
    evader = b.evader
    given = None if commands is None else commands[0]
    gusts: list[tuple[Array, Array] | None] | None = None
    if b.turb is not None:  # each aircraft's gust this step, from its state at the start
        headings = tuple((a.cos, a.sin) for a in [evader, *b.pursuers])
        gust_view = GustView(t, s.key, b.steps, dt, headings)
        gusts = s.turbulence.gusts(gust_view, b.turb)
    if given is None:
        obstacles = observe(b, t, wind)
        if gusts is not None:
            obstacles = _with_gusts(obstacles, gusts[1:])
        if b.sense is not None:
            obstacles = _sensed(b, t, dt, obstacles)
        view = EvaderView(evader, b.geo.goal, obstacles, t, Randoms(s.key, b.steps, 0), tables[0])
        value, b.emem = _run_rule(
            "evader",
            s.evader.component,
            b,
            view,
            s.evader.params,
            b.emem,
        )
        u = _command(s.evader, evader.heading, value, flags.clip[0])
        if s.filter is not None:  # it sees the obstacles as the evader does
            u = _filtered(b, u, obstacles, wind, tables[-1])
    else:
        u = _given(s.evader, given)
    new_evader = euler_step(evader, u, dt, _moved(wind, gusts, 0), small_turn=flags.small_turn)
    old = b.pursuers
    new: list[Unicycle] = []
    applied: list[Array] = []
    for j, (agent, p) in enumerate(zip(s.pursuers, old, strict=True)):
        given = None if commands is None else commands[1][j]
        if given is None:
            rng = Randoms(s.key, b.steps, j + 1)
            pview = PursuerView(
                p, new_evader, t, rng, None if wind is None else wind[:2], tables[j + 1]
            )
            value, b.pmem[j] = _run_rule(
                f"pursuers[{j}]",
                agent.component,
                b,
                pview,
                agent.params,
                b.pmem[j],
            )
            up = _command(agent, p.heading, value, flags.clip[j + 1])
        else:
            up = _given(agent, given)
        if commands is not None:
            applied.append(up)
        new.append(euler_step(p, up, dt, _moved(wind, gusts, j + 1), small_turn=flags.small_turn))
    if commands is not None:
        b.applied = (u, tuple(applied))
    if b.turb is not None:
        s.turbulence.advance(gust_view, b.turb)
    b.steps += 1
    t_new = clock.take(b.steps, mode="clip")

    ox, oy = _positions(new, s.paths, t_new)
    geo = _geometry(new_evader, ox, oy, s.goal_x, s.goal_y)
    sep = geo.distance
    if s.swept:
        ox0, oy0 = _positions(old, s.paths, t)
        within = _closest_approach(evader.x, evader.y, new_evader.x, new_evader.y, ox0, oy0, ox, oy)
        sep = np.minimum(sep, within)
    b.evader, b.pursuers, b.geo = new_evader, new, geo
    np.minimum(b.agent_sep, sep, out=b.agent_sep)
    nearest = _nearest(sep)
    if b.daa is not None:
        assert s.well_clear is not None
        lost = _violation(new_evader, new, s, t_new, geo)
        b.daa.update(nearest, lost, s.well_clear[:, 2], t_new)
    collided = nearest < s.collision_radius
    reached = geo.goal.distance < s.goal_radius
    return collided, reached, b.steps >= b.limit, sep


def _filtered(
    b: WorkingBatch,
    u: Array,
    obstacles: Obstacles,
    wind: tuple[Array, Array, Array] | None,
    tables: Mapping[str, NDArray[Any]],
) -> Array:
    """The evader's turn rates after its safety filter; counts infeasible steps."""
    s = b.s
    assert s.filter is not None
    n = len(u)
    ax, ay = np.zeros((n, len(b.pursuers))), np.zeros((n, len(b.pursuers)))
    if s.paths is not None:
        c = s.paths.coeffs
        if c.shape[2] > 2:  # p = c0 + c1 t + c2 t^2: a = 2 c2
            ax = np.concatenate([ax, 2.0 * c[:, :, 2, 0]], axis=1)
            ay = np.concatenate([ay, 2.0 * c[:, :, 2, 1]], axis=1)
        else:
            ax = np.concatenate([ax, np.zeros(c.shape[:2])], axis=1)
            ay = np.concatenate([ay, np.zeros(c.shape[:2])], axis=1)
    w = None if wind is None else (wind[0], wind[1])
    flt = s.filter
    u = np.clip(u, -flt.bound, flt.bound)
    if obstacles.distance.shape[1] == 0:  # nothing to keep clear of
        return u
    view = FilterView(u, b.evader, obstacles, (ax, ay), w, tables)
    u, bad = flt.component.apply(view, flt.params, tables)
    b.infeasible += np.asarray(bad, dtype=bool)
    return np.asarray(u, dtype=float)


def _store(
    results: Results, b: WorkingBatch, done: Mask, code: NDArray[np.int8], sep: Array, clock: Array
) -> None:
    ids = b.ids[done]
    agent_sep = b.agent_sep[done]
    values: dict[str, np.ndarray] = {
        "outcome": code[done],
        "steps": b.steps[done],
        "min_separation": _nearest(agent_sep),
        "agent_min_separation": agent_sep,
        "collided_with": first_hit(sep[done], b.s.collision_radius[done]),
        "filter_infeasible_steps": b.infeasible[done],
    }
    if b.daa is not None:
        values.update(b.daa.values(done, b.s.dt))
    results.store(ids, values, clock)
    store_pose(results.evader, ids, b.evader, done)
    for target, p in zip(results.pursuers, b.pursuers, strict=True):
        store_pose(target, ids, p, done)


def rollout(
    setup: GameSetup,
    chunk_size: int,
    progress: Callable[[int], None] | None,
    frames: list[tuple[Any, ...]] | None = None,
    tables: Tables | None = None,
    stride: int = 1,
) -> Outcomes:
    """Run every episode of ``setup`` in one working batch of at most ``chunk_size`` rows.

    ``tables``: every agent's tables (:func:`tables_of`), computed here if not given.
    ``frames``: where given, the states at step 0, every ``stride``-th step and the last.
    """
    if tables is None:
        tables = tables_of(setup)
    clock = clock_table(setup.dt, float(np.max(setup.t_max, initial=setup.dt)))
    flags = StepFlags.of(setup)
    results = Results(setup)
    n = setup.n
    if n == 0:
        return results.outcomes()
    first = min(n, chunk_size) if frames is None else n
    b = WorkingBatch(setup, np.arange(first), clock)
    pending = first
    refill_at = max(1, len(b.ids) // REFILL_FRACTION)
    if frames is not None:
        frames.append(_frame(b, clock))
    steps = 0
    with np.errstate(all="ignore"):
        while len(b.ids):
            collided, reached, timeout, sep = step(b, clock, setup.dt, flags, tables)
            steps += 1
            done = (collided | reached | timeout) & ~b.finished
            if frames is not None and (steps % stride == 0 or bool((b.finished | done).all())):
                frames.append(_frame(b, clock))
            if not done.any():
                continue
            _store(results, b, done, end_codes(collided, reached, timeout), sep, clock)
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
            elif pending >= n and (
                n_finished * COMPACT_FRACTION >= len(b.ids) or n_finished == len(b.ids)
            ):
                b.keep(np.flatnonzero(~b.finished))
    return results.outcomes()


def _frame(b: WorkingBatch, clock: Array) -> tuple[Any, ...]:
    n = len(b.ids)
    ox, oy = (
        (np.zeros((n, 0)), np.zeros((n, 0)))
        if b.s.paths is None
        else b.s.paths.position(clock[b.steps])
    )
    e = b.evader
    return (
        (e.x.copy(), e.y.copy(), e.heading.copy()),
        tuple((p.x.copy(), p.y.copy(), p.heading.copy()) for p in b.pursuers),
        ox,
        oy,
    )


# ---- processes ----------------------------------------------------------------------------

_COUNTER: Any = None


def _init_worker(counter: Any, parent: int) -> None:
    global _COUNTER
    _COUNTER = counter
    die_with_parent(parent)
    # A forked worker must not run the CLI's SIGTERM handler: the parent reports.
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _count(k: int) -> None:
    with _COUNTER.get_lock():
        _COUNTER.value += k


def _work(setup: GameSetup, chunk_size: int, tables: Tables) -> Outcomes:
    return rollout(setup, chunk_size, _count if _COUNTER is not None else None, tables=tables)


def run(
    setup: GameSetup,
    chunk_size: int | None,
    workers: int,
    progress: Callable[[int], None] | None,
) -> Outcomes:
    """Run ``setup`` on ``workers`` processes (fewer for small batches)."""
    chunk = DEFAULT_CHUNK if chunk_size is None else chunk_size
    # Below a few thousand episodes per process, starting processes costs more than
    # it saves (benchmarks/throughput.py).
    workers = max(1, min(workers, setup.n // MIN_EPISODES_PER_WORKER))
    tables = tables_of(setup)  # once for the batch, whatever the processes
    if workers == 1:
        return rollout(setup, chunk, progress, tables=tables)
    return _parallel(setup, chunk, workers, progress, tables)


def _parallel(
    setup: GameSetup,
    chunk_size: int,
    workers: int,
    progress: Callable[[int], None] | None,
    tables: Tables,
) -> Outcomes:
    """Split the episodes over this process and ``workers - 1`` forked ones.

    The split is interleaved (episode ``i`` goes to part ``i % workers``) for balance.
    """
    ctx = process_context()
    counter = ctx.Value("q", 0)
    parts = [np.arange(w, setup.n, workers) for w in range(workers)]
    reported = [0]

    def forward(k: int) -> None:
        # Episodes finished here, plus those the other processes have counted so far.
        if progress is None:
            return
        others = counter.value
        progress(k + others - reported[0])
        reported[0] = others

    with ProcessPoolExecutor(
        workers - 1, mp_context=ctx, initializer=_init_worker, initargs=(counter, os.getpid())
    ) as pool:
        futures = [pool.submit(_work, setup.take(idx), chunk_size, tables) for idx in parts[1:]]
        outs = [rollout(setup.take(parts[0]), chunk_size, forward, tables=tables)]
        pending = set(futures)
        while pending:
            _, pending = wait(pending, timeout=0.05)
            forward(0)
        outs += [f.result() for f in futures]
    forward(0)
    return merge_parts(Results(setup), list(zip(parts, outs, strict=True)))


__all__ = [
    "DEFAULT_CHUNK",
    "StepFlags",
    "Tables",
    "WorkingBatch",
    "observe",
    "rollout",
    "run",
    "step",
    "supports",
    "tables_of",
    "wind_of",
]

"""The compiled engine: the game step fused into numba loops, composed from the components' rules.

For each *game signature* (the evader's kind, the pursuers' kinds and their compiled
parameters, the number of scripted obstacles) the engine writes a small kernel module once, from
one template (:data:`_TEMPLATE`): the step loop, the Euler moves, the clock, the
end checks and the refill of finished rows, around the components' compiled rules
(:class:`aacas.components.base.CompiledRule`), which it imports and numba inlines. The
module is written to the user cache directory under a hash of its text and of the
component modules' sources, and numba caches its machine code beside it, so a game
compiles once per install.

Layout: the working rows (at most :data:`ROWS` episodes simulated together) live in
one flat float64 array, field ``k`` of row ``i`` at ``k * ROWS + i``, and one int64
array (episode id, step, step limit, alive, random key). Each episode's parameters
are copied next to its state when it starts, and every rule is written as a
select, so that LLVM vectorises the loops over rows without runtime alias checks.
The tuples a rule receives hold field offsets (already times ``ROWS``), integer
constants of the kernel:

- ``W = (T, GX, GY, GD, WX, WY, STEP, KEY, WIND)``: the clock, the goal and its
  distance, the wind (float fields; -1 without wind), the step counter and random
  key (int fields), and 1 if the game has wind (a constant);
- ``A = (X, Y, H, C, S, V, R)``: the agent's pose, ``cos``/``sin`` of its heading, speed,
  and (a constant, not an offset) the base of its random streams: a rule draws
  ``uniform_row(ints[W[7] + i], ints[W[6] + i], A[6] + stream)``, the numbers its
  numpy rule gets from ``view.rng.uniform(stream)``;
- ``P``: the rule's parameters, in the order of ``CompiledRule.params``;
- ``M``: its memory fields (a tuple per obstacle for ``per_obstacle`` memory);
- ``X``: for an evader, one ``(OX, OY, VA, VB, OSPD, D, MODE)`` per obstacle
  (position, velocity terms, speed, distance from the evader; read the ground
  velocity with :func:`obstacle_velocity`); for a pursuer, the evader's ``A`` after
  its move (its ground velocity: :func:`agent_velocity`);
- ``T`` (only for a rule that declares ``CompiledRule.tables``): its tables, a tuple
  of read-only arrays in the declared order. They are arguments of the kernel
  (``advance(..., hit, TE, TP0, ...)``, one tuple per agent with tables), not
  constants compiled into it: other contents of the same dtypes and dimensions run
  the same machine code, from numba's cache too, and a game without tables gets the
  kernel text it had before tables existed.

A row rule returns ``(a, b, rare)``: the target vector ``(a, b)`` whose direction is
the desired heading (``steers = "heading"``), or the turn rate ``a`` (rad/s,
``"turn_rate"``); ``rare = 1`` asks for the component's scalar ``rare`` pass on
that row. Results agree with the numpy engine outcome for outcome; trajectories
differ in the last bits because ``sin``, ``cos``, ``atan2`` and ``exp`` are the
polynomial approximations of :mod:`aacas.core.trig`.

The kernel returns every few hundred thousand episode-steps so that progress is
reported and Ctrl-C is honoured; its state lives in arrays the caller keeps. It
releases the GIL, so threads run it in parallel.
"""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import math
import os
import sys
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from aacas.components.rows import (
    agent_velocity,
    obstacle_velocity,
    uniform_row,
)
from aacas.core.atomic import write_text
from aacas.core.schema import Outcomes
from aacas.engines import extras
from aacas.engines.batch import Results, clock_table, step_limits
from aacas.scenario.setup import GameSetup

#: Working rows per thread (a compile-time constant of the kernels). On the development
#: machine 32-512 rows ran within 11 % of each other; at 128 the working state of the
#: paper's game stays in the L1 cache.
ROWS = 128
DEFAULT_ROWS = ROWS
#: Episode-steps per call of the kernel (about 20-50 ms): progress and Ctrl-C granularity.
STEPS_PER_CALL = 1 << 19
#: Fewest episodes worth a thread of their own.
MIN_EPISODES_PER_THREAD = 256
#: Most pursuers and scripted obstacles a kernel is built for.
MAX_PURSUERS = 8
MAX_OBSTACLES = 8
# Integer fields of a working row.
ID, STEP, LIM, ALIVE, KEY = range(5)
N_INTS = 5

_TWO_PI = 2.0 * math.pi
_B = ROWS


# ---- what the engine runs ------------------------------------------------------------------
def supports(setup: GameSetup) -> str | None:
    """Why the compiled engine cannot run ``setup`` (``None`` if it can), naming the cause."""
    agents = [("evader", setup.evader)] + [
        (f"pursuers[{j}]", p) for j, p in enumerate(setup.pursuers)
    ]
    for name, agent in agents:
        comp = agent.component
        if comp.compiled is None:
            return (
                f"{name} (kind {comp.kind!r}, {type(comp).__module__}.{type(comp).__name__}) "
                "has no compiled rule"
            )
        if comp.steers == "heading":
            if float(np.max(agent.gain, initial=0.0)) * math.pi * setup.dt >= math.pi:
                return f"{name}: a turn step can reach pi (gain * pi * dt >= pi)"
        elif agent is setup.evader and setup.filter is not None:
            pass  # the filter's bound applies (checked below)
        elif not float(np.max(agent.u_max, initial=0.0)) * setup.dt < math.pi:
            return f"{name}: a turn-rate rule needs u_max * dt < pi"
    flt = setup.filter
    if flt is not None:
        fc = flt.component
        if fc.compiled is None:
            return (
                f"evader.filter (kind {fc.kind!r}, {type(fc).__module__}.{type(fc).__name__}) "
                "has no compiled rule"
            )
        if not float(np.max(flt.bound, initial=0.0)) * setup.dt < math.pi:
            return "evader.filter: its turn-rate bound needs bound * dt < pi"
    for name, part in (("evader.sensor", setup.sensor), ("turbulence", setup.turbulence)):
        if part is not None and part.component.compiled is None:
            pc = part.component
            return (
                f"{name} (kind {pc.kind!r}, {type(pc).__module__}.{type(pc).__name__}) "
                "has no compiled rule"
            )
    if not setup.pursuers and setup.paths is None:
        return "a game without other agents (nothing to avoid)"
    if len(setup.pursuers) > MAX_PURSUERS:
        return f"more than {MAX_PURSUERS} pursuers"
    if setup.paths is not None:
        if setup.paths.count > MAX_OBSTACLES:
            return f"more than {MAX_OBSTACLES} scripted obstacles"
        if setup.paths.coeffs.shape[2] > 3:
            return "scripted paths of degree above 2"
    return None


# ---- the kernel template -------------------------------------------------------------------
_TEMPLATE = '''"""Generated by aacas.engines.compiled for one game signature; do not edit."""
import math
import numba as nb
import numpy as np
from numpy import inf, nan
from aacas.components.rows import move
from aacas.core.trig import atan2_array, sincos_array
{imports}

_B = {B}
TABLE_FIELDS = np.array({table_fields}, dtype=np.int64)
MEM_FIELDS = np.array({mem_fields}, dtype=np.int64)
MEM_INIT = np.array({mem_init}, dtype=np.float64)
N_FIELDS = {n_fields}
N_FINAL = {n_final}
N_AGENTS = {n_agents}
ID, STEP, LIM, ALIVE, KEY = 0, {B}, {B2}, {B3}, {B4}


@nb.njit(inline="always", error_model="numpy")
def _observe(s, clock, i, t):
    """Positions, velocities and distances of the other agents at time t."""
{observe}


@nb.njit(error_model="numpy", cache=True)
def _load(table, keys, limit, clock, e, i, s, ints):
    for k in range(TABLE_FIELDS.shape[0]):
        s[TABLE_FIELDS[k] + i] = table[e, k]
    for k in range(MEM_FIELDS.shape[0]):
        s[MEM_FIELDS[k] + i] = MEM_INIT[k]
    t = clock[0]
    s[{T} + i] = t
    _observe(s, clock, i, t)
{load_seps}
    ints[ID + i] = e
    ints[STEP + i] = 0
    ints[LIM + i] = limit[e]
    ints[ALIVE + i] = 1
    ints[KEY + i] = keys[e]


@nb.njit(error_model="numpy", cache=True)
def _compact(s, ints, rows):
    k = 0
    for i in range(rows):
        if ints[ALIVE + i] != 0:
            if k != i:
                for f in range(N_FIELDS):
                    s[f * _B + k] = s[f * _B + i]
                for f in range(5):
                    ints[f * _B + k] = ints[f * _B + i]
            k += 1
    return k


@nb.njit(error_model="numpy", cache=True, nogil=True)
def top_up(table, keys, limit, clock, order, s, ints, ctl):
    rows = _compact(s, ints, ctl[1])
    nxt = ctl[0]
    while rows < ctl[5] and nxt < ctl[3]:
        _load(table, keys, limit, clock, order[nxt], rows, s, ints)
        rows += 1
        nxt += 1
    ctl[0] = nxt
    ctl[1] = rows


@nb.njit(inline="always", error_model="numpy")
def _measure(s, ints, clock, rows, swept):
    """End checks: clock, separations, goal distance, outcome code; the rows that ended.

    The clock is a pass of its own (scalar: the table lookup), so that the positions
    and distances are vector passes. Returns how many rows ended this step or are idle.
    """
    for i in range(rows):
        k = ints[STEP + i] + ints[ALIVE + i]  # a finished row keeps its clock
        ints[STEP + i] = k
        s[{T} + i] = clock[k]
    for i in range(rows):
        t = s[{T} + i]
{measure}
    if swept:  # closest approach within the step (hypot: a libm call, scalar)
        for i in range(rows):
{swept}
    ends = 0
    for i in range(rows):
{finish}
        ends += 1 if (code >= 0.0) | (ints[ALIVE + i] == 0) else 0
    return ends


@nb.njit(error_model="numpy", cache=True, nogil=True)
def advance(table, keys, limit, clock, order, dt, swept, s, ints, ctl, max_steps,
            outcome, steps_out, msep_out, final, ams, hit{outputs}{tables}):
    n = ctl[3]
    more = ctl[4] != 0
    hungry = False
    nxt = ctl[0]
    rows = ctl[1]
    finished = 0
    for _ in range(max_steps):
        if rows == 0:
            break
{step}
        ends = _measure(s, ints, clock, rows, swept)
        dead = 0
        if ends > 0:  # most steps end no episode
            for i in range(rows):
                if ints[ALIVE + i] == 0:
                    dead += 1
                    continue
                code = s[{CODE} + i]
                if code < 0.0:
                    continue
                e = ints[ID + i]
                outcome[e] = int(code)
                steps_out[e] = ints[STEP + i]
                msep_out[e] = s[{MSEP} + i]
{store}
                finished += 1
                if nxt < n:
                    _load(table, keys, limit, clock, order[nxt], i, s, ints)
                    nxt += 1
                else:
                    ints[ALIVE + i] = 0
                    dead += 1
                    hungry = more
        if dead > 0 and (dead * 8 >= rows or dead == rows):
            rows = _compact(s, ints, rows)
        if hungry:
            break
    ctl[0] = nxt
    ctl[1] = rows
    ctl[2] = finished
'''


@dataclass
class _Fields:
    """Allocates the flat state's fields; ``table`` fields are copied in at an episode's start."""

    count: int = 0

    def __post_init__(self) -> None:
        self.table: list[int] = []
        self.memory: list[tuple[int, float]] = []

    def new(self, table: bool = False) -> int:
        k = self.count * ROWS
        self.count += 1
        if table:
            self.table.append(k)
        return k


def _ref(fn: Callable[..., Any], alias: str, imports: list[str]) -> str:
    """Import line for a component's numba function under ``alias``."""
    py = getattr(fn, "py_func", fn)
    imports.append(f"from {py.__module__} import {py.__name__} as {alias}")
    return alias


def _rule_modules(fn: Callable[..., Any]) -> set[str]:
    """The modules of a numba rule and of every numba function it calls, recursively."""
    out: set[str] = set()
    todo = [fn]
    seen: set[int] = set()
    while todo:
        py = getattr(todo.pop(), "py_func", None)
        if py is None or id(py) in seen:
            continue
        seen.add(id(py))
        out.add(py.__module__)
        todo += [py.__globals__.get(name) for name in py.__code__.co_names]
    return out


def _sources(setup: GameSetup) -> str:
    """Hash input: the source of every module whose rules a kernel inlines."""
    mods = {type(setup.evader.component).__module__}
    mods |= {type(p.component).__module__ for p in setup.pursuers}
    mods |= {"aacas.core.trig", "aacas.core.random", "aacas.components.rows", __name__}
    if setup.filter is not None:
        mods |= _rule_modules(setup.filter.component.compiled.row)
    if extras.active(setup):
        mods.add(extras.__name__)
    if setup.sensor is not None and setup.sensor.component.compiled is not None:
        mods |= _rule_modules(setup.sensor.component.compiled.row)
    if setup.turbulence is not None and setup.turbulence.component.compiled is not None:
        rule = setup.turbulence.component.compiled
        for fn in (rule.gust, rule.init, rule.advance):
            mods |= _rule_modules(fn) if fn is not None else set()
    parts = []
    for m in sorted(mods):
        try:
            parts.append(inspect.getsource(sys.modules[m]))
        except (OSError, TypeError, KeyError):
            parts.append(m)
    return "\n".join(parts)


@dataclass
class Kernel:
    """A built kernel for one game signature and how to fill its table.

    ``tables``: the kernel's trailing arguments, one ``(agent, names)`` per agent whose
    rule declares tables (agent 0 the evader, ``j + 1`` pursuer ``j``, -1 the evader's
    safety filter). ``filtered``: the kernel has a safety filter (and its output).
    """

    module: Any
    columns: list[tuple[str, Any]]  # table column k: (what, how) for _table
    n_final: int
    n_agents: int
    tables: list[tuple[int, tuple[str, ...]]]
    filtered: bool = False

    def table_args(self, setup: GameSetup) -> tuple[tuple[np.ndarray, ...], ...]:
        """The tables of ``setup``'s batch as the kernel takes them (computed once here)."""
        given = setup.tables()
        return tuple(tuple(given[a][name] for name in names) for a, names in self.tables)


def _build(
    setup: GameSetup,
) -> tuple[str, list[tuple[str, Any]], int, int, list[tuple[int, tuple[str, ...]]]]:
    """The kernel source for ``setup``'s signature, its table columns, output sizes, tables.

    The tables are the kernel's trailing arguments, ``(agent, names)`` each: agent 0
    is the evader, ``j + 1`` pursuer ``j``.
    """
    f = _Fields()
    cols: list[tuple[str, Any]] = []

    def tab(what: str, how: Any) -> int:
        k = f.new(table=True)
        cols.append((what, how))
        return k

    wind = _has_wind(setup)
    T = f.new()
    GX, GY = tab("goal_x", None), tab("goal_y", None)
    GD = f.new()
    WX, WY = (tab("wind_x", None), tab("wind_y", None)) if wind else (-1, -1)
    CRAD, GRAD = tab("collision_radius", None), tab("goal_radius", None)
    TX, TY, ANG, CODE, RARE = (f.new() for _ in range(5))
    W = (T, GX, GY, GD, WX, WY, STEP * ROWS, KEY * ROWS, int(wind))
    imports: list[str] = []

    def agent(prefix: str, which: Any) -> tuple[tuple[int, ...], tuple[int, int], tuple[int, int]]:
        A = tuple(tab(f"{prefix}.{q}", which) for q in ("x", "y", "heading", "cos", "sin", "speed"))
        A = (*A, 64 * (0 if which is None else which + 1))  # random stream base
        G = (tab(f"{prefix}.gain", which), tab(f"{prefix}.u_max", which))
        start = (f.new(), f.new())
        return A, G, start

    def params(prefix: str, names: tuple[str, ...], which: Any) -> tuple[int, ...]:
        return tuple(tab(f"{prefix}.params.{p}", which) for p in names)

    def memory(rule: Any, per: int) -> Any:
        def one() -> tuple[int, ...]:
            out = []
            for _, init in rule.memory:
                k = f.new()
                f.memory.append((k, init))
                out.append(k)
            return tuple(out)

        return tuple(one() for _ in range(per)) if rule.per_obstacle else one()

    n_o = setup.paths.count if setup.paths is not None else 0
    K = len(setup.pursuers) + n_o
    erule = setup.evader.component.compiled
    if K == 1 and erule.one is not None:
        erule = erule.one
    targs: list[tuple[int, tuple[str, ...]]] = []

    def tables(rule: Any, agent: int, name: str) -> str:
        """``", NAME"``: the rule's table argument, if it declares tables."""
        if not rule.tables:
            return ""
        targs.append((agent, tuple(rule.tables)))
        return f", {name}"

    TE = tables(erule, 0, "TE")
    AE, GE, SE = agent("evader", None)
    PE = params("evader", erule.params, None)
    ME = memory(erule, K)
    # Per agent the evader sees: distance now, separation this step (swept: within it),
    # smallest separation so far. With one agent the last two are the totals.
    one = K == 1
    NEAR = f.new() if not one else -1
    MSEP = f.new() if not one else -1
    obs: list[tuple[int, ...]] = []
    pursuers = []
    for j, p in enumerate(setup.pursuers):
        rule = p.component.compiled
        A, G, S0 = agent(f"pursuers[{j}]", j)
        P = params(f"pursuers[{j}]", p.component.compiled_params(p.params), j)
        M = memory(rule, 1)
        obs.append((A[0], A[1], A[3], A[4], A[5], f.new(), 1))
        pursuers.append((p, rule, A, G, S0, P, M))
    paths = []
    for m in range(n_o):
        C = tuple(tab(f"path{m}.{q}{d}", (m, d, qi)) for qi, q in enumerate("xy") for d in range(3))
        OX, OY, OVX, OVY, OSPD, D, OX0, OY0 = (f.new() for _ in range(8))
        obs.append((OX, OY, OVX, OVY, OSPD, D, 0))
        paths.append((C, OX, OY, OVX, OVY, OSPD, D, OX0, OY0))
    XO = tuple(obs)
    XV = XO  # the evader's view: the truth, unless it senses or there is turbulence
    ext = None
    if extras.active(setup):

        def state(init: float) -> int:
            k = f.new()
            f.memory.append((k, init))
            return k

        agents = [AE] + [q[2] for q in pursuers]
        ext = extras.emit(setup, f.new, state, tab, W, AE, agents, obs, ROWS)
        XV = ext.xv
        imports += ext.imports
    flt = setup.filter
    targs_filter: list[tuple[int, tuple[str, ...]]] = []
    if flt is not None:
        # The filter's parameters, each obstacle's acceleration fields and parameters, the
        # bound, its count. It sees the obstacles as the evader does (XV: sensed, with gusts).
        frule = flt.component.compiled
        FP = tuple(tab(f"filter.{q}", "filter") for q in frule.params)
        FB = (
            FP[frule.params.index("bound")]
            if "bound" in frule.params
            else tab("filter.bound", "filter")
        )
        per = [
            tuple(tab(f"filter.{q}[{k}]", "filter") for q in frule.per_obstacle) for k in range(K)
        ]
        FI = f.new()
        f.memory.append((FI, 0.0))
        accel = [(-1, -1)] * len(pursuers) + [(q[0][2], q[0][5]) for q in paths]
        FX = tuple((*o, *acc, *pk) for o, acc, pk in zip(XV, accel, per, strict=True))
    dists = [o[5] for o in obs]
    nears = [f.new() for _ in dists]
    ams = [f.new() for _ in dists]
    if one:
        NEAR, MSEP = nears[0], ams[0]
    # DAA metrics (only with a well_clear table): thresholds, then what each row tracks.
    daa = setup.well_clear is not None
    if daa:
        WD, WT, WN = (tab(f"well_clear[{c}]", ("well_clear", c)) for c in range(3))
        TCA, LOWT, LOWN, NMN, INS = (f.new() for _ in range(5))
        others = [(A[0], A[1], A[5], A[3], A[4], True) for _p, _r, A, *_rest in pursuers]
        others += [(q[1], q[2], q[3], q[4], -1, False) for q in paths]
        lost = _wcv_lines(AE, WX, WY, wind, others, WD, WT)

    def ind(lines: list[str], n: int) -> str:
        return "\n".join(" " * n + line for line in lines) if lines else " " * n + "pass"

    # observe: positions and velocities of scripted obstacles, every distance, at time t
    ob = [f"x = s[{AE[0]} + i]", f"y = s[{AE[1]} + i]"]
    for _p, _r, A, *_rest in pursuers:
        D = next(o[5] for o in obs if o[0] == A[0])
        ob += [
            f"ex = x - s[{A[0]} + i]",
            f"ey = y - s[{A[1]} + i]",
            f"s[{D} + i] = math.sqrt(ex * ex + ey * ey)",
        ]
    for C, OX, OY, OVX, OVY, OSPD, D, _X0, _Y0 in paths:
        cx, cy = C[:3], C[3:]
        ob += [
            f"s[{OX} + i] = s[{cx[0]} + i] + s[{cx[1]} + i] * t + s[{cx[2]} + i] * (t * t)",
            f"s[{OY} + i] = s[{cy[0]} + i] + s[{cy[1]} + i] * t + s[{cy[2]} + i] * (t * t)",
            f"vx = s[{cx[1]} + i] + 2.0 * s[{cx[2]} + i] * t",
            f"vy = s[{cy[1]} + i] + 2.0 * s[{cy[2]} + i] * t",
            f"s[{OVX} + i] = vx",
            f"s[{OVY} + i] = vy",
            f"s[{OSPD} + i] = math.sqrt(vx * vx + vy * vy)",
            f"ex = x - s[{OX} + i]",
            f"ey = y - s[{OY} + i]",
            f"s[{D} + i] = math.sqrt(ex * ex + ey * ey)",
        ]
    ob += [
        f"gx = s[{GX} + i] - x",
        f"gy = s[{GY} + i] - y",
        f"s[{GD} + i] = math.sqrt(gx * gx + gy * gy)",
    ]
    load_seps = [f"s[{a} + i] = s[{d} + i]" for a, d in zip(ams, dists, strict=True)]
    if not one:
        load_seps.append(f"s[{MSEP} + i] = " + _min_expr([f"s[{d} + i]" for d in dists]))
    if daa:
        load_seps += [f"nearest = {_min_expr([f's[{d} + i]' for d in dists])}", *lost]
        load_seps += [
            f"s[{TCA} + i] = t",
            f"s[{LOWT} + i] = t if lost else nan",
            f"s[{LOWN} + i] = 0.0",
            f"ins = 1.0 if nearest < s[{WN} + i] else 0.0",
            f"s[{INS} + i] = ins",
            f"s[{NMN} + i] = ins",
        ]

    # the step
    st: list[str] = [] if ext is None else list(ext.pre)
    if ext is not None:
        load_seps += ext.load
    e_row = _ref(erule.row, "E_ROW", imports)
    if erule.prep is not None:
        st.append(f"{_ref(erule.prep, 'E_PREP', imports)}(s, rows, {PE}, {ME}, {XV}{TE})")
    rare = erule.rare is not None
    st += [
        *(["n_rare = 0"] if rare else []),
        "for i in range(rows):",
        f"    a, b, r = {e_row}(s, ints, i, {W}, {AE}, {PE}, {ME}, {XV}{TE})",
        f"    s[{TX} + i] = a",
        f"    s[{TY} + i] = b",
        f"    s[{RARE} + i] = r",
        *(["    n_rare += 1 if r != 0.0 else 0"] if rare else []),
    ]
    if rare:
        # Only the flagged rows, found by a scan that stops at the last of them: a loop
        # over every row with the rule inside a branch is vectorised by LLVM into masked
        # loads and stores of the whole rare rule for every row, every step.
        e_rare = _ref(erule.rare, "E_RARE", imports)
        st += [
            "i = 0",
            "for _r in range(n_rare):",
            f"    while s[{RARE} + i] == 0.0:",
            "        i += 1",
            f"    a, b, r = {e_rare}(s, ints, i, {W}, {AE}, {PE}, {ME}, {XV}{TE})",
            f"    s[{TX} + i] = a",
            f"    s[{TY} + i] = b",
            "    i += 1",
        ]

    def steer(
        heading: bool, A: tuple[int, ...], G: tuple[int, int], S0: tuple[int, int], a: int = 0
    ) -> None:
        if heading:
            st.append(
                f"atan2_array(s[{TY}:{TY} + rows], s[{TX}:{TX} + rows], s[{ANG}:{ANG} + rows])"
            )
        if ext is not None and ext.gusts is not None and ext.gusts[a] is not None:
            st.append(
                f"move_gust(s, rows, dt, swept, {heading}, {A}, {G}, {W}, "
                f"{ANG if heading else TX}, {S0}, {ext.gusts[a]})"
            )
        else:
            ang = ANG if heading else TX
            st.append(f"move(s, rows, dt, swept, {heading}, {A}, {G}, {W}, {ang}, {S0})")
        st.append(
            f"sincos_array(s[{A[2]}:{A[2]} + rows], s[{A[4]}:{A[4]} + rows], "
            f"s[{A[3]}:{A[3]} + rows])"
        )

    if flt is None:
        steer(setup.evader.component.steers == "heading", AE, GE, SE)
    else:  # the nominal turn rate, clipped to the filter's bound, then the filter
        F_ROW = _ref(frule.row, "F_ROW", imports)
        imports.append("from aacas.components.rows import clip, wrap_near")
        TF = ""
        if frule.tables:
            targs_filter.append((-1, tuple(frule.tables)))
            TF = ", TF"
        if setup.evader.component.steers == "heading":
            st.append(
                f"atan2_array(s[{TY}:{TY} + rows], s[{TX}:{TX} + rows], s[{ANG}:{ANG} + rows])"
            )
            nominal = f"wrap_near(s[{ANG} + i] - s[{AE[2]} + i]) * s[{GE[0]} + i]"
        else:
            nominal = f"s[{TX} + i]"
        st += [
            "for i in range(rows):",
            f"    u = clip({nominal}, s[{FB} + i])",
            f"    u, bad = {F_ROW}(s, i, {W}, {AE}, {FP}, {FX}, u{TF})",
            f"    s[{TX} + i] = u",
            f"    s[{FI} + i] = s[{FI} + i] + bad",
        ]
        steer(False, AE, GE, SE)
    for j, (p, rule, A, G, S0, P, M) in enumerate(pursuers):
        row = _ref(rule.row, f"P{j}_ROW", imports)
        TP = tables(rule, j + 1, f"TP{j}")
        st += [
            "for i in range(rows):",
            f"    a, b, r = {row}(s, ints, i, {W}, {A}, {P}, {M}, {AE}{TP})",
            f"    s[{TX} + i] = a",
            f"    s[{TY} + i] = b",
        ]
        steer(p.component.steers == "heading", A, G, S0, j + 1)
    if ext is not None:
        st += ext.post

    # measure: positions at the new time, then nearest, min separations and codes
    me: list[str] = []
    for _C, OX, OY, _OVX, _OVY, _OSPD, _D, OX0, OY0 in paths:
        me += ["if swept:", f"    s[{OX0} + i] = s[{OX} + i]", f"    s[{OY0} + i] = s[{OY} + i]"]
    me.append("_observe(s, clock, i, t)")
    me += [f"s[{n} + i] = s[{d} + i]" for n, d in zip(nears, dists, strict=True)]
    if not one:
        me += [f"s[{NEAR} + i] = " + _min_expr([f"s[{d} + i]" for d in dists])]
    sw: list[str] = [f"x0 = s[{SE[0]} + i]", f"y0 = s[{SE[1]} + i]"]
    sw += [f"x1 = s[{AE[0]} + i]", f"y1 = s[{AE[1]} + i]"]
    pairs = [(q[4][0], q[4][1], q[2][0], q[2][1]) for q in pursuers]
    pairs += [(q[7], q[8], q[1], q[2]) for q in paths]
    for (ox0, oy0, ox1, oy1), N in zip(pairs, nears, strict=True):
        sw += [
            f"rx0 = x0 - s[{ox0} + i]",
            f"ry0 = y0 - s[{oy0} + i]",
            f"drx = (x1 - s[{ox1} + i]) - rx0",
            f"dry = (y1 - s[{oy1} + i]) - ry0",
            "dd = drx * drx + dry * dry",
            "tau = -(rx0 * drx + ry0 * dry) / dd if dd > 0.0 else 0.0",
            "tau = 0.0 if tau < 0.0 else (1.0 if tau > 1.0 else tau)",
            "within = math.hypot(rx0 + tau * drx, ry0 + tau * dry)",
            f"if within < s[{N} + i]:",
            f"    s[{N} + i] = within",
        ]
        if not one:
            sw += [f"if within < s[{NEAR} + i]:", f"    s[{NEAR} + i] = within"]
    fin = [f"nearest = s[{NEAR} + i]"]
    if daa:  # before the smallest separation is updated
        fin += [f"t = s[{T} + i]", f"s[{TCA} + i] = t if nearest < s[{MSEP} + i] else s[{TCA} + i]"]
        fin += lost
        fin += [
            f"lowt = s[{LOWT} + i]",
            f"s[{LOWT} + i] = t if lost and lowt != lowt else lowt",
            f"s[{LOWN} + i] = s[{LOWN} + i] + 1.0 if lost else s[{LOWN} + i]",
            f"ins = 1.0 if nearest < s[{WN} + i] else 0.0",
            f"s[{NMN} + i] = s[{NMN} + i] + 1.0 if ins > s[{INS} + i] else s[{NMN} + i]",
            f"s[{INS} + i] = ins",
        ]
    for a, n in zip(ams, nears, strict=True):
        fin.append(f"s[{a} + i] = s[{n} + i] if s[{n} + i] < s[{a} + i] else s[{a} + i]")
    if not one:
        fin += [f"msep = s[{MSEP} + i]", f"s[{MSEP} + i] = nearest if nearest < msep else msep"]
    fin += [
        "code = 2.0 if ints[STEP + i] >= ints[LIM + i] else -1.0",
        f"code = 1.0 if s[{GD} + i] < s[{GRAD} + i] else code",
        f"code = 0.0 if nearest < s[{CRAD} + i] else code",
        f"s[{CODE} + i] = code",
    ]
    finals = [AE[0], AE[1], AE[2]] + [q for p in pursuers for q in p[2][:3]]
    if daa:  # after the poses: t_closest, lowc_time, steps in LoWC, NMAC entries
        finals += [TCA, LOWT, LOWN, NMN]
    store = [f"final[e, {k}] = s[{q} + i]" for k, q in enumerate(finals)]
    store += [f"ams[e, {k}] = s[{a} + i]" for k, a in enumerate(ams)]
    # The agent hit: the first one strictly inside the collision radius this step.
    store.append("h = -1")
    for k, n in reversed(list(enumerate(nears))):
        store.append(f"h = {k} if s[{n} + i] < s[{CRAD} + i] else h")
    store.append("hit[e] = h")
    if flt is not None:
        store.append(f"finf[e] = int(s[{FI} + i])")
    targs += targs_filter
    src = _TEMPLATE.format(
        imports="\n".join(imports),
        B=ROWS,
        B2=2 * ROWS,
        B3=3 * ROWS,
        B4=4 * ROWS,
        table_fields=f.table,
        mem_fields=[k for k, _ in f.memory] or "[0][:0]",
        mem_init=[v for _, v in f.memory] or "[0.0][:0]",
        n_fields=f.count,
        n_final=len(finals),
        n_agents=K,
        T=T,
        CODE=CODE,
        MSEP=MSEP,
        observe=ind(ob, 4),
        load_seps=ind(load_seps, 4),
        measure=ind(me, 8),
        swept=ind(sw, 12),
        finish=ind(fin, 8),
        step=ind(st, 8),
        store=ind(store, 16),
        outputs="" if flt is None else ", finf",
        tables="".join(
            ", TE" if a == 0 else (", TF" if a == -1 else f", TP{a - 1}") for a, _ in targs
        ),
    )
    return src, cols, len(finals), K, targs


def _wcv_lines(
    AE: tuple[int, ...],
    WX: int,
    WY: int,
    wind: bool,
    others: list[tuple[int, int, int, int, int, bool]],
    WD: int,
    WT: int,
) -> list[str]:
    """Row code setting ``lost``: loss of well clear with any agent (``monitors.wcv``).

    ``others``: per agent ``(X, Y, a, b, c, moving)``: its position, and either its
    speed, ``cos`` and ``sin`` fields (``moving``, a pursuer) or its velocity fields
    ``a``, ``b`` (a scripted obstacle). The operations are the numpy engine's, in order.
    """

    def velocity(v: int, c: int, sn: int) -> tuple[str, str]:
        if wind:
            return (
                f"(s[{v} + i] * s[{c} + i] + s[{WX} + i])",
                f"(s[{v} + i] * s[{sn} + i] + s[{WY} + i])",
            )
        return f"(s[{v} + i] * s[{c} + i])", f"(s[{v} + i] * s[{sn} + i])"

    evx, evy = velocity(AE[5], AE[3], AE[4])
    out = [
        f"wd2 = s[{WD} + i] * s[{WD} + i]",
        f"wtt = s[{WT} + i]",
        f"wex = {evx}",
        f"wey = {evy}",
        "lost = False",
    ]
    for x, y, a, b, c, moving in others:
        ox, oy = velocity(a, b, c) if moving else (f"s[{a} + i]", f"s[{b} + i]")
        out += [
            f"wsx = s[{AE[0]} + i] - s[{x} + i]",
            f"wsy = s[{AE[1]} + i] - s[{y} + i]",
            f"wvx = wex - {ox}",
            f"wvy = wey - {oy}",
            "wss = wsx * wsx + wsy * wsy",
            "wsv = wsx * wvx + wsy * wvy",
            "wvv = wvx * wvx + wvy * wvy",
            "lost = lost | (wss <= wd2) | ((wsv < 0.0) & (wss * wvv - wsv * wsv <= wd2 * wvv)"
            " & (wss - wd2 <= -wtt * wsv))",
        ]
    return out


def _has_wind(setup: GameSetup) -> bool:
    """Some episode has wind (the kernel without wind skips its terms; the bits agree)."""
    return bool(np.any(setup.wind_x != 0.0) or np.any(setup.wind_y != 0.0))


def _min_expr(terms: list[str]) -> str:
    """``min`` of the terms as nested selects (``inf`` for none)."""
    if not terms:
        return "math.inf"
    expr = terms[0]
    for t in terms[1:]:
        expr = f"({t} if {t} < {expr} else {expr})"
    return expr


_KERNELS: dict[tuple[Any, ...], Kernel] = {}
_LOCK = threading.Lock()


def cache_dir() -> Path:
    """Where generated kernels (and numba's cache of them) live."""
    root = os.environ.get("AACAS_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "aacas"
    )
    return Path(root) / "kernels"


def _signature(setup: GameSetup) -> tuple[Any, ...]:
    sig = (
        type(setup.evader.component),
        tuple((type(p.component), p.component.compiled_params(p.params)) for p in setup.pursuers),
        setup.paths.count if setup.paths is not None else 0,
        _has_wind(setup),
        *((extras.signature(setup),) if extras.active(setup) else ()),
    ) + ((True,) if setup.well_clear is not None else ())
    if setup.filter is None:
        return sig
    rule = setup.filter.component.compiled
    return (*sig, ("filter", type(setup.filter.component), rule.params, rule.per_obstacle))


def kernel(setup: GameSetup) -> Kernel:
    """The kernel for ``setup``'s game signature (generated and compiled once, then cached)."""
    sig = _signature(setup)
    with _LOCK:
        if sig in _KERNELS:
            return _KERNELS[sig]
        src, cols, n_final, n_agents, targs = _build(setup)
        digest = hashlib.sha256((src + _sources(setup)).encode()).hexdigest()[:20]
        folder = cache_dir()
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"k_{digest}.py"
        if not path.exists() or path.read_text() != src:
            write_text(path, src)
        name = f"aacas_kernel_{digest}"
        spec = importlib.util.spec_from_file_location(name, path)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
        k = Kernel(module, cols, n_final, n_agents, targs, setup.filter is not None)
        _KERNELS[sig] = k
        return k


def _table(setup: GameSetup, k: Kernel) -> np.ndarray:
    """Per-episode table ``(n, columns)``: initial state, then parameters."""
    table = np.zeros((setup.n, len(k.columns)))
    for c, (what, how) in enumerate(k.columns):
        if isinstance(how, str) and how == "filter":  # a parameter of the safety filter
            assert setup.filter is not None
            name = what.split(".", 1)[1]
            if name.endswith("]"):  # a parameter per obstacle, name[k]
                base, _, j = name[:-1].partition("[")
                table[:, c] = setup.filter.params[base][:, int(j)]
            else:
                table[:, c] = setup.filter.params[name]
            continue
        if isinstance(how, str) and how == "sensor":  # a parameter of the evader's sensor
            assert setup.sensor is not None
            table[:, c] = setup.sensor.params[what.split(".", 1)[1]]
            continue
        if isinstance(how, tuple) and how[0] == "disturbance":  # a disturbance's parameter
            assert setup.turbulence is not None
            value = setup.turbulence.params[how[1]]
            table[:, c] = value if how[2] is None else value[:, how[2]]
            continue
        if how is None and "." not in what:
            table[:, c] = getattr(setup, what)
            continue
        if isinstance(how, tuple) and how[0] == "well_clear":  # a DAA threshold column
            assert setup.well_clear is not None
            table[:, c] = setup.well_clear[:, how[1]]
            continue
        if isinstance(how, tuple):  # a path coefficient (m, degree, x or y)
            assert setup.paths is not None
            m, d, q = how
            if d < setup.paths.coeffs.shape[2]:
                table[:, c] = setup.paths.coeffs[:, m, d, q]
            continue
        agent = setup.evader if how is None else setup.pursuers[how]
        field = what.split(".", 1)[1]
        if field.startswith("params."):
            table[:, c] = agent.params[field[len("params.") :]]
        elif field in ("gain", "u_max"):
            table[:, c] = getattr(agent, field)
        else:
            table[:, c] = getattr(agent.state, field)
    return table


def warm_up(setup: GameSetup | None = None) -> None:
    """Load (or compile) a kernel now (the paper's game by default), e.g. before forking."""
    if setup is None:
        from aacas.scenario.build import build_setup
        from aacas.scenario.presets import preset

        setup = build_setup(preset("paper-v1"))
    built = kernel(setup)
    k = built.module
    tabs = built.table_args(setup)  # the dtypes and dimensions the kernel compiles for
    table = np.zeros((0, len(built.columns)))
    z = np.zeros(0, dtype=np.int64)
    s = np.zeros(k.N_FIELDS * ROWS)
    ints = np.zeros(N_INTS * ROWS, dtype=np.int64)
    ctl = np.zeros(6, dtype=np.int64)
    clock = np.zeros(1)
    k.top_up(table, z, z, clock, z, s, ints, ctl)
    for swept in (False, True):
        k.advance(
            table, z, z, clock, z, 0.01, swept, s, ints, ctl, 0,
            np.zeros(0, dtype=np.int8), np.zeros(0, dtype=np.int32), np.zeros(0),
            np.zeros((0, k.N_FINAL)), np.zeros((0, k.N_AGENTS)), np.zeros(0, dtype=np.int8),
            *((np.zeros(0, dtype=np.int32),) if built.filtered else ()), *tabs,
        )  # fmt: skip


@dataclass(frozen=True)
class _Job:
    """What every thread of one rollout shares: the kernel, tables and result arrays."""

    k: Any
    table: np.ndarray
    keys: np.ndarray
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
    ams: np.ndarray
    hit: np.ndarray
    tables: tuple[tuple[np.ndarray, ...], ...] = ()
    outputs: tuple[np.ndarray, ...] = ()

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
        s = np.zeros(self.k.N_FIELDS * ROWS)
        ints = np.zeros(N_INTS * ROWS, dtype=np.int64)
        # ctl: next in queue, working rows, finished by the call, queued, more to come, most rows
        ctl = np.array([0, 0, 0, 0, 1, b], dtype=np.int64)
        while not stop.is_set():
            queued = int(ctl[3] - ctl[0])
            if ctl[4] and queued < b:
                queue[:queued] = queue[ctl[0] : ctl[3]]
                start, stop_ = claim(len(queue) - queued)
                queue[queued : queued + stop_ - start] = np.arange(start, stop_)
                ctl[0], ctl[3] = 0, queued + stop_ - start
                ctl[4] = stop_ > start
            self.k.top_up(self.table, self.keys, self.limit, self.clock, queue, s, ints, ctl)
            if ctl[1] == 0:
                break
            max_steps = max(1, STEPS_PER_CALL // int(ctl[1]))
            self.k.advance(
                self.table, self.keys, self.limit, self.clock, queue, self.dt, self.swept, s,
                ints, ctl, max_steps, self.outcome, self.steps, self.msep, self.final, self.ams,
                self.hit, *self.outputs, *self.tables,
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
        setup: the batch; :func:`supports` must return ``None`` for it.
        rows: working rows per thread (episodes simulated together), at most
            :data:`ROWS`.
        progress: called (in this thread) with the number of episodes that just finished.
        threads: threads to split the episodes over; the kernel releases the GIL, so
            they run in parallel. Results do not depend on it.
    """
    reason = supports(setup)
    if reason is not None:
        raise ValueError(f"the numba engine cannot run this game: {reason}")
    n = setup.n
    k = kernel(setup)
    clock = clock_table(setup.dt, float(np.max(setup.t_max, initial=setup.dt)))
    threads = max(1, min(threads, n))
    outputs = (np.zeros(n, dtype=np.int32),) if k.filtered else ()
    job = _Job(
        k.module, _table(setup, k), setup.key.view(np.int64), step_limits(clock, setup.t_max),
        clock, setup.dt, setup.swept, rows, _block(n, threads),
        np.full(n, -1, dtype=np.int8), np.zeros(n, dtype=np.int32), np.full(n, np.nan),
        np.full((n, k.n_final), np.nan), np.full((n, k.n_agents), np.nan),
        np.full(n, -1, dtype=np.int8), k.table_args(setup), outputs,
    )  # fmt: skip
    if threads == 1 and n:
        job.drive(_Claims(n), progress or _ignore, threading.Event())
    elif n:
        _run_threads(job, threads, progress)
    results = Results(setup)
    results.store(
        np.arange(n),
        {
            "outcome": job.outcome,
            "steps": job.steps,
            "min_separation": job.msep,
            "agent_min_separation": job.ams,
            "collided_with": job.hit,
            **({"filter_infeasible_steps": outputs[0]} if outputs else {}),
        },
        clock,
    )
    # Final poses: the evader's (x, y, heading), then each pursuer's, per episode.
    for j, target in enumerate((results.evader, *results.pursuers)):
        target.x[:], target.y[:], target.heading[:] = job.final[:, 3 * j : 3 * j + 3].T
    if setup.well_clear is not None:  # then the DAA metrics
        m = 3 * (1 + len(setup.pursuers))
        a = results.arrays
        a["t_closest"][:] = job.final[:, m]
        a["lowc_time"][:] = job.final[:, m + 1]
        a["lowc_duration"][:] = job.final[:, m + 2].astype(np.int64) * setup.dt
        a["near_collisions"][:] = job.final[:, m + 3]
    return results.outcomes()


def run(
    setup: GameSetup,
    chunk_size: int | None,
    workers: int,
    progress: Callable[[int], None] | None,
) -> Outcomes:
    """Run ``setup`` on ``workers`` threads (fewer for small batches)."""
    threads = max(1, min(workers, setup.n // MIN_EPISODES_PER_THREAD))
    return rollout(setup, DEFAULT_ROWS if chunk_size is None else chunk_size, progress, threads)


def _block(n: int, threads: int) -> int:
    """Episodes a thread claims at a time: all of them alone, else about 1/64 of its share."""
    return n if threads <= 1 else max(1, n // (64 * threads))


def _ignore(k: int) -> None:
    pass


__all__ = [
    "DEFAULT_ROWS",
    "MIN_EPISODES_PER_THREAD",
    "ROWS",
    "cache_dir",
    "kernel",
    "rollout",
    "run",
    "agent_velocity",
    "obstacle_velocity",
    "supports",
    "uniform_row",
    "warm_up",
]

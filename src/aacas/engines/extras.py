"""Kernel text for the sense stage and the disturbances (:mod:`aacas.components.sensors`).

:func:`emit` adds fields to a kernel being built by :mod:`aacas.engines.compiled` and
returns the lines it adds to the step; a game without a sensor and without turbulence
gets nothing from here, so its kernel text is what it was without them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from aacas.components.disturbances.base import DISTURBANCE_STREAMS, STREAMS_PER_AIRCRAFT
from aacas.components.sensors.base import SENSOR_STREAMS, STREAMS_PER_OBSTACLE
from aacas.scenario.setup import GameSetup


@dataclass
class Extras:
    """What the sensor and the turbulence add to a kernel.

    Attributes:
        xv: the evader's ``X`` tuple (its view of the obstacles).
        pre: step lines before the evader's rule.
        post: step lines after every move.
        load: lines of ``_load`` (an episode's start).
        gusts: per agent (evader, then pursuers), its gust fields ``(GX, GY)`` (``None``
            for an agent a scripted disturbance leaves alone), or none.
        imports: import lines for the kernel.
    """

    xv: tuple[tuple[int, ...], ...]
    pre: list[str] = field(default_factory=list)
    post: list[str] = field(default_factory=list)
    load: list[str] = field(default_factory=list)
    gusts: list[tuple[int, int] | None] | None = None
    imports: list[str] = field(default_factory=list)


def active(setup: GameSetup) -> bool:
    """The game has a sensor or turbulence."""
    return setup.sensor is not None or setup.turbulence is not None


def signature(setup: GameSetup) -> tuple[Any, ...]:
    """What of the sensor and the disturbance changes the kernel text."""
    sensor, turb = setup.sensor, setup.turbulence
    return (
        None if sensor is None else (sensor.key(), _rule_key(sensor.component.compiled)),
        None if turb is None else (turb.key(), _rule_key(turb.component.compiled)),
    )


def _rule_key(rule: Any) -> Any:
    if rule is None:
        return None
    return tuple(getattr(rule, f) for f in ("row", "gust", "init", "advance") if hasattr(rule, f))


def _ref(fn: Callable[..., Any], alias: str, imports: list[str]) -> str:
    py = getattr(fn, "py_func", fn)
    imports.append(f"from {py.__module__} import {py.__name__} as {alias}")
    return alias


def _disturb(
    out: Extras,
    turb: Any,
    new: Callable[[], int],
    state: Callable[[float], int],
    tab: Callable[[str, Any], int],
    W: tuple[int, ...],
    agents: list[tuple[int, ...]],
    rows: int,
) -> None:
    """The disturb stage: each moved aircraft's gust fields, from the component's rules.

    Leaves the step's first loop over rows open, for the lines that read the gusts.
    """
    rule = turb.component.compiled
    static = dict(turb.static)
    names = tuple(rule.params(static))
    # Constants as literal arguments, one each: the compiler folds branches on them.
    consts = "".join(f", {int(c)}" for c in rule.constants(static))
    inits = tuple(float(v) for v in rule.memory(static))
    gust = _ref(rule.gust, "D_GUST", out.imports)
    shared: dict[str, int] = {}

    def column(q: str, a: int) -> int:
        if np.ndim(turb.params[q]) == 2:  # one column per aircraft
            return tab(f"turbulence.{q}[{a}]", ("disturbance", q, a))
        if q not in shared:
            shared[q] = tab(f"turbulence.{q}", ("disturbance", q, None))
        return shared[q]

    out.gusts = [None] * len(agents)
    pre = [
        "for i in range(rows):",
        "    dk = ints[STEP + i]",
        "    dkey = ints[KEY + i]",
        f"    dt0 = s[{W[0]} + i]",
    ]
    post: list[str] = []
    for a in turb.agents:
        P = tuple(column(q, a) for q in names)
        M = tuple(state(v) for v in inits)
        GX, GY = new(), new()
        base = DISTURBANCE_STREAMS + STREAMS_PER_AIRCRAFT * a
        A = agents[a]
        pre += [
            f"    gx, gy = {gust}(s, i, dkey, dk, dt0, dt, {base}, {P}, {M}, "
            f"s[{A[3]} + i], s[{A[4]} + i]{consts})",
            f"    s[{GX} + i] = gx",
            f"    s[{GY} + i] = gy",
        ]
        if rule.init is not None:
            init = _ref(rule.init, "D_INIT", out.imports)
            out.load.append(f"{init}(s, i, keys[e], {base}, {P}, {M}{consts})")
        if rule.advance is not None:
            adv = _ref(rule.advance, "D_ADV", out.imports)
            post.append(f"    {adv}(s, i, ints[KEY + i], ints[STEP + i], {base}, {P}, {M}{consts})")
        out.gusts[a] = (GX, GY)
    out.pre += pre
    if post:
        out.post += ["for i in range(rows):", *post]


def emit(
    setup: GameSetup,
    new: Callable[[], int],
    state: Callable[[float], int],
    tab: Callable[[str, Any], int],
    W: tuple[int, ...],
    AE: tuple[int, ...],
    agents: list[tuple[int, ...]],
    obs: list[tuple[int, ...]],
    rows: int,
) -> Extras:
    """Fields and lines for ``setup``'s sensor and turbulence.

    Args:
        setup: the batch.
        new: allocates a scratch field.
        state: ``state(init)`` allocates a field reset to ``init`` at an episode's start.
        tab: ``tab(what, how)`` allocates a field loaded from the episode table
            (``how(setup)`` gives the column).
        W: the kernel's ``W``.
        AE: the evader's ``A``.
        agents: every aircraft's ``A`` (the evader, then the pursuers).
        obs: the evader's true ``X`` tuples (pursuers, then scripted obstacles).
        rows: the kernel's ``ROWS``.
    """
    out = Extras(xv=tuple(obs))
    out.imports.append("from aacas.components.rows import move_gust")
    wind = W[8] != 0
    truth_v: list[tuple[str, str]] = []
    turb = setup.turbulence
    if turb is not None:
        _disturb(out, turb, new, state, tab, W, agents, rows)
    # The true ground velocity of each obstacle, as the evader's numpy view has it.
    xv = list(obs)
    for j, o in enumerate(obs):
        if o[6] != 1:
            truth_v.append((f"s[{o[2]} + i]", f"s[{o[3]} + i]"))
            continue
        vx = f"s[{o[4]} + i] * s[{o[2]} + i]"
        vy = f"s[{o[4]} + i] * s[{o[3]} + i]"
        if wind:
            vx, vy = f"({vx} + s[{W[4]} + i])", f"({vy} + s[{W[5]} + i])"
        if out.gusts is not None and out.gusts[j + 1] is not None:
            GX, GY = out.gusts[j + 1]  # type: ignore[misc]
            vx, vy = f"{vx} + s[{GX} + i]", f"{vy} + s[{GY} + i]"
            VX, VY = new(), new()
            out.pre += [f"    s[{VX} + i] = {vx}", f"    s[{VY} + i] = {vy}"]
            xv[j] = (o[0], o[1], VX, VY, o[4], o[5], 0)
            vx, vy = f"s[{VX} + i]", f"s[{VY} + i]"
        truth_v.append((vx, vy))
    out.xv = tuple(xv)
    sensor = setup.sensor
    if sensor is None:
        return out
    # The sense stage: the sensor's compiled rule per obstacle, on the truth above.
    rule = sensor.component.compiled
    if rule is None:
        raise ValueError(
            f"the sensor {sensor.kind!r} has no compiled rule; use engine='numpy' for it"
        )
    static = dict(sensor.static)
    P = tuple(tab(f"sensor.{q}", "sensor") for q in rule.params)
    consts = "".join(f", {int(c)}" for c in rule.constants(static))  # literal arguments
    inits = tuple(float(v) for v in rule.memory(static))
    row = _ref(rule.row, "S_ROW", out.imports)
    lines = ["for i in range(rows):", "    k = ints[STEP + i]", "    key = ints[KEY + i]"]
    est = []
    for j, o in enumerate(obs):
        M = tuple(state(v) for v in inits)  # consecutive fields, ROWS apart
        vx, vy = truth_v[j]
        base = SENSOR_STREAMS + STREAMS_PER_OBSTACLE * j
        truth = f"s[{o[0]} + i], s[{o[1]} + i], {vx}, {vy}, s[{o[4]} + i], s[{o[5]} + i]"
        call = f"{row}(s, i, key, k, dt, {rows}, {base}, {P}, {M}, {truth}{consts})"
        D = new()
        if rule.estimate is not None:  # the row leaves the estimate in its memory
            X, Y, VX, VY, SP = (M[q] for q in rule.estimate)
            lines += [f"    {call}"]
            estimate = f"s[{X} + i]", f"s[{Y} + i]"
        else:
            X, Y, VX, VY, SP = (new() for _ in range(5))
            lines += [
                f"    ex, ey, evx, evy, esp = {call}",
                f"    s[{X} + i] = ex",
                f"    s[{Y} + i] = ey",
                f"    s[{VX} + i] = evx",
                f"    s[{VY} + i] = evy",
                f"    s[{SP} + i] = esp",
            ]
            estimate = "ex", "ey"
        lines += [
            f"    ex = s[{AE[0]} + i] - {estimate[0]}",
            f"    ey = s[{AE[1]} + i] - {estimate[1]}",
            f"    s[{D} + i] = math.sqrt(ex * ex + ey * ey)",
        ]
        est.append((X, Y, VX, VY, SP, D, 0))
    out.pre += lines
    out.xv = tuple(est)
    return out


__all__ = ["Extras", "active", "emit", "signature"]

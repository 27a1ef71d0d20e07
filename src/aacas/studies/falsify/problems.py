"""The search problems: a decision vector as a scenario, its box, its robustness.

``rho = min over the episode of (separation - collision radius)`` (m), evaluated for
a batch of candidates of many cells in one engine batch.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from aacas.components.disturbances.sequence import SequenceConfig, agent_index
from aacas.core.errors import ConfigError
from aacas.engines import simulate
from aacas.scenario.build import build_setup
from aacas.scenario.fields import field_spec
from aacas.scenario.models import Scenario
from aacas.scenario.paths import canonical
from aacas.studies.falsify.config import FalsifyConfig


@dataclass(frozen=True)
class Problem:
    """The searched game for ``C`` cells: scenario, decision variables and their boxes.

    Attributes:
        scenario: the game searched (the first pursuer retargeted for ``turns`` and
            ``bang_bang``).
        names: the decision variables' field paths, ``D`` of them.
        cells: per-cell overrides of the grid, ``(C,)`` arrays by field path.
        fixed: per-cell fields the search sets (start heading, segment, ``u_max``).
        lo: lower ends of the box, ``(C, D)``.
        hi: upper ends of the box, ``(C, D)``.
        sort_from: decision entries from this index on are sorted (switch times).
    """

    scenario: Scenario
    names: tuple[str, ...]
    cells: dict[str, np.ndarray]
    fixed: dict[str, np.ndarray]
    lo: np.ndarray
    hi: np.ndarray
    sort_from: int | None = None

    def decode(self, x: np.ndarray) -> np.ndarray:
        """Decision vectors as simulated (switch times sorted), ``(..., D)``."""
        if self.sort_from is None:
            return x
        out = x.copy()
        out[..., self.sort_from :] = np.sort(out[..., self.sort_from :], axis=-1)
        return out

    def evaluate(
        self, live: np.ndarray, x: np.ndarray, engine: str = "auto", workers: int = 1
    ) -> np.ndarray:
        """Robustness ``rho`` (m) of candidates ``x`` ``(L, N, D)`` of cells ``live``: ``(L, N)``.

        One engine batch of ``L * N`` episodes; every episode is episode 0 of its
        seed, so its random numbers are those of the counterexample replayed alone.
        """
        n_live, n = x.shape[:2]
        over: dict[str, np.ndarray] = {
            k: np.repeat(v[live], n) for k, v in {**self.cells, **self.fixed}.items()
        }
        for d, name in enumerate(self.names):
            over[name] = np.ascontiguousarray(x[:, :, d]).ravel()
        total = n_live * n
        setup = build_setup(self.scenario, over, total, episodes=np.zeros(total, dtype=np.int64))
        out = simulate(setup, engine=engine, workers=workers)
        return (out.min_separation - setup.collision_radius).reshape(n_live, n)

    def counterexample(self, cell: int, x: np.ndarray) -> Scenario:
        """The scenario of cell ``cell`` with the decision vector ``x`` (decoded)."""
        values: dict[str, Any] = {}
        for path, column in {**self.cells, **self.fixed}.items():
            values[path] = _plain(path, column[cell])
        for name, v in zip(self.names, x, strict=True):
            values[name] = float(v)
        return self.scenario.with_values(values)


@dataclass(frozen=True)
class DisturbanceProblem(Problem):
    """A problem whose decision entries from ``start`` on are disturbance pairs in a disc.

    Attributes:
        start: the first disturbance entry; entries ``start + 2 k``, ``start + 2 k + 1``
            are ``dx[k]``, ``dy[k]`` (m/s).
        bound: the disc's radius (m/s).
    """

    start: int = 0
    bound: float = 0.0

    def decode(self, x: np.ndarray) -> np.ndarray:
        """Switch times sorted, and each pair outside the disc scaled radially onto it.

        The scale is ``bound / r`` less one part in 1e15, so that the pair's magnitude,
        however it is rounded, is within the bound.
        """
        out = x.copy()
        if self.sort_from is not None:
            part = out[..., self.sort_from : self.start]
            out[..., self.sort_from : self.start] = np.sort(part, axis=-1)
        pairs = out[..., self.start :].reshape((*out.shape[:-1], -1, 2))
        r = np.hypot(pairs[..., 0], pairs[..., 1])
        outside = r > self.bound
        scale = np.where(outside, self.bound / np.where(outside, r, 1.0) * (1.0 - 1e-15), 1.0)
        out[..., self.start :] = (pairs * scale[..., None]).reshape((*out.shape[:-1], -1))
        return out


def _plain(path: str, value: Any) -> Any:
    """A column's value as a config value (``inf`` u_max -> None, NaN heading -> 'aim')."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        if path.endswith(".u_max") and math.isinf(value):
            return None
        if path.endswith(".heading") and math.isnan(value):
            return "aim"
    return value


#: Fields every pursuer has, which a retargeted pursuer keeps.
_POSE = ("x", "y", "speed", "gain", "u_max", "enabled", "heading")


def _retarget(scenario: Scenario, kind: str, values: Mapping[str, Any]) -> Scenario:
    """``scenario`` with its first pursuer of ``kind``: same pose and speed, ``values`` set."""
    data = scenario.model_dump()
    first = data["pursuers"][0]
    data["pursuers"][0] = {**{k: first[k] for k in _POSE}, "kind": kind, **values}
    return Scenario.from_dict(data)


def decision_names(config: FalsifyConfig, scenario: Scenario | None = None) -> tuple[str, ...]:
    """The decision variables' field paths, in the order of a decision vector."""
    return _law_names(config) + _disturbance_names(config)


def _law_names(config: FalsifyConfig) -> tuple[str, ...]:
    if config.turns is not None:
        return tuple(f"pursuers[0].rates[{j}]" for j in range(config.turns.segments))
    if config.bang_bang is not None:
        switches = [f"pursuers[0].switches[{j}]" for j in range(config.bang_bang.switches)]
        return ("pursuers[0].sign", *switches)
    if config.initial is not None:
        return tuple(canonical(p) for p in config.initial)
    return ()


def _disturbance_names(config: FalsifyConfig) -> tuple[str, ...]:
    if config.disturbance is None:
        return ()
    k = config.disturbance.segments
    return tuple(f"turbulence.{c}[{j}]" for j in range(k) for c in ("dx", "dy"))


def problem(
    scenario: Scenario,
    config: FalsifyConfig,
    cells: Mapping[str, np.ndarray] | None = None,
    n: int = 1,
) -> Problem:
    """The search problem for ``n`` cells of ``scenario`` (grid overrides ``cells``).

    Raises:
        ConfigError: no first pursuer to retarget, an unbounded turn rate without
            ``u_max``, an ``initial`` field that is not a per-episode number, out of
            range, or swept by the grid; for ``disturbance``, a scenario that already
            has a turbulence table, a grid that sets a ``turbulence.`` field, or no
            such enabled pursuer to disturb.
    """
    over = {canonical(k): np.asarray(v) for k, v in (cells or {}).items()}
    if config.disturbance is not None:
        return _disturbance_problem(scenario, config, over, n)
    return _law_problem(scenario, config, over, n)


def _law_problem(
    scenario: Scenario, config: FalsifyConfig, over: dict[str, np.ndarray], n: int
) -> Problem:
    names = _law_names(config)
    if config.initial is not None:
        return _initial_problem(scenario, config, over, n, names)
    which = config.variables
    if not scenario.pursuers or not scenario.pursuers[0].enabled:
        raise ConfigError(f"falsify.{which}: the scenario has no enabled first pursuer to steer")
    own = [p for p in over if p.startswith("pursuers[0].") and p.split(".", 1)[1] not in _POSE]
    if own:
        raise ConfigError(
            f"falsify.{which}: the grid sets {own[0]}, a field of the pursuer's own law, "
            "which the search replaces"
        )
    base = build_setup(scenario, over, n)
    pursuer = base.pursuers[0]
    bound = getattr(config, which).u_max
    u_max = np.full(n, float(bound)) if bound is not None else pursuer.u_max.copy()
    if not np.all(np.isfinite(u_max)):
        raise ConfigError(
            f"falsify.{which}.u_max: the pursuer's turn rate is unbounded (no u_max); "
            "give the bound to search within"
        )
    t_max = base.t_max
    fixed = {"pursuers[0].heading": pursuer.state.heading.copy(), "pursuers[0].u_max": u_max}
    if config.turns is not None:
        k = config.turns.segments
        span = config.turns.duration
        if span is not None and span > scenario.t_max:
            raise ConfigError(
                f"falsify.turns.duration = {span!r}: longer than the episode (t_max = "
                f"{scenario.t_max!r} s)"
            )
        covered = t_max if span is None else np.minimum(t_max, span)
        searched = _retarget(
            scenario,
            "turn_sequence",
            {
                "rates": [0.0] * k,
                "segment": (scenario.t_max if span is None else span) / k,
                "u_max": float(u_max[0]),
            },
        )
        fixed["pursuers[0].segment"] = covered / k
        lo, hi = -np.repeat(u_max[:, None], k, 1), np.repeat(u_max[:, None], k, 1)
        return Problem(searched, names, over, fixed, lo, hi)
    assert config.bang_bang is not None
    k = config.bang_bang.switches
    default = [scenario.t_max * (j + 1) / (k + 1) for j in range(k)]
    searched = _retarget(
        scenario, "bang_bang", {"sign": 1.0, "switches": default, "u_max": float(u_max[0])}
    )
    lo = np.zeros((n, k + 1))
    lo[:, 0] = -1.0
    hi = np.repeat(t_max[:, None], k + 1, 1)
    hi[:, 0] = 1.0
    return Problem(searched, names, over, fixed, lo, hi, sort_from=1)


def _initial_problem(
    scenario: Scenario,
    config: FalsifyConfig,
    over: dict[str, np.ndarray],
    n: int,
    names: tuple[str, ...],
) -> Problem:
    assert config.initial is not None
    lo, hi = [], []
    for path, (low, high) in config.initial.items():
        key = canonical(path)
        where = f"falsify.initial.{path}"
        try:
            spec = field_spec(path, scenario)
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None
        if spec.categorical or not spec.per_episode:
            raise ConfigError(f"{where}: not a per-episode number, cannot be searched")
        if key in over:
            raise ConfigError(f"{where}: an axis of the grid sweeps this field")
        try:
            spec.check(np.array([low, high], dtype=float))
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None
        lo.append(float(low))
        hi.append(float(high))
    build_setup(scenario, over, n)  # the grid's own values are valid
    return Problem(
        scenario, names, over, {}, np.tile(np.array(lo), (n, 1)), np.tile(np.array(hi), (n, 1))
    )


def _disturbance_problem(
    scenario: Scenario, config: FalsifyConfig, over: dict[str, np.ndarray], n: int
) -> Problem:
    """The disturbance's pairs, after the decision variables of any other search."""
    dist = config.disturbance
    assert dist is not None
    where = "falsify.disturbance"
    if scenario.turbulence is not None:
        raise ConfigError(
            f"{where}: the scenario has a turbulence table (kind {scenario.turbulence.kind!r}); "
            "the search's disturbance takes its place, so remove it"
        )
    swept = [p for p in over if p.startswith("turbulence.")]
    if swept:
        raise ConfigError(f"{where}: the grid sets {swept[0]}, which the search sets")
    a = agent_index(dist.agent)
    if a > len(scenario.pursuers) or (a > 0 and not scenario.pursuers[a - 1].enabled):
        raise ConfigError(
            f"{where}.agent = {dist.agent!r}: the scenario has no such enabled pursuer"
        )
    k, span = dist.segments, dist.duration
    if span is not None and span > scenario.t_max:
        raise ConfigError(
            f"{where}.duration = {span!r}: longer than the episode (t_max = {scenario.t_max!r} s)"
        )
    table = SequenceConfig(
        agent=dist.agent,
        segment=(scenario.t_max if span is None else span) / k,
        dx=[0.0] * k,
        dy=[0.0] * k,
        bound=dist.bound,
    )
    disturbed = Scenario.from_dict({"turbulence": table.model_dump()}, base=scenario)
    t_max = build_setup(disturbed, over, n).t_max  # the grid's own values are valid
    covered = t_max if span is None else np.minimum(t_max, span)
    fixed = {"turbulence.segment": covered / k}
    lo = np.full((n, 2 * k), -dist.bound)
    hi = np.full((n, 2 * k), dist.bound)
    names = _disturbance_names(config)
    if config.variables == "disturbance":  # the disturbance alone
        return DisturbanceProblem(disturbed, names, over, fixed, lo, hi, None, 0, dist.bound)
    base = _law_problem(disturbed, config, over, n)
    return DisturbanceProblem(
        base.scenario,
        base.names + names,
        over,
        {**base.fixed, **fixed},
        np.concatenate([base.lo, lo], axis=1),
        np.concatenate([base.hi, hi], axis=1),
        base.sort_from,
        len(base.names),
        dist.bound,
    )

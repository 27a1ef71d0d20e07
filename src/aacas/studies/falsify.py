"""Falsification: search for the pursuer behaviour or start that brings the evader closest.

The objective is the robustness of "the evader always stays clear",

    rho = min over the episode of (separation - collision radius)   (m),

the engines' ``min_separation`` (smallest distance to any other agent over the start
and every step end, within steps too for a swept check) less the scenario's
``collision_radius``. A collision happens exactly where ``rho < 0`` (the end check is
``separation < collision_radius``), so a candidate with ``rho < 0`` falsifies the
claim and is a counterexample.

Decision variables (one of them per search):

- ``turns = {segments = K}``: the first pursuer becomes a ``turn_sequence`` pursuer
  from its own start pose, with ``K`` turn rates in ``[-u_max, u_max]``, each held for
  ``t_max / K`` s;
- ``bang_bang = {switches = K}``: the first pursuer becomes a ``bang_bang`` pursuer,
  the first turn direction (``sign`` in [-1, 1], >= 0 left) and ``K`` switch times in
  ``[0, t_max]`` (sorted);
- ``initial = {"pursuer.x" = [lo, hi], ...}``: any per-episode numeric fields within
  ranges, the laws unchanged;
- ``disturbance = {segments = K, bound = d}``: a scripted disturbance velocity
  (:mod:`aacas.components.disturbances`) on one aircraft, ``K`` values ``(dx, dy)`` in the disc
  ``|(dx, dy)| <= d``, each held for ``t_max / K`` s; alone or together with one of the
  others. The search samples each pair in the box ``[-d, d]^2`` and scales a point
  outside the disc radially onto its circle (a radial clip).

Methods: cross-entropy (``ce``: a diagonal Gaussian clipped to the box, refitted to
the elite fraction with smoothing, its spread floored; the first iteration is
uniform), CMA-ES (``cmaes``, the ``cma`` package, in unit coordinates) and uniform
random sampling (``random``). Each iteration is one population per search; a grid
of searches (:func:`falsify_grid`, :class:`FalsifyStore`) simulates every live
cell's population in one engine batch. Every cell's random numbers come from its
own generator keyed by ``(seed, cell)``, so a search gives the same result whatever
the batch or tile it runs in.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Literal

import numpy as np
import xarray as xr
from pydantic import BaseModel, Field, ValidationError, model_validator

from aacas.components.disturbances import DisturbanceConfig, agent_index
from aacas.core.errors import AacasError, ConfigError
from aacas.core.units import MAX_ENTRIES, STRICT, Positive, Rate
from aacas.engines import simulate
from aacas.scenario.models import (
    Scenario,
    build_setup,
    canonical,
    field_spec,
    format_validation_error,
    parse_path,
    preset,
)
from aacas.sweeps.store import StoredArray, SweepStore
from aacas.sweeps.sweep import SweepConfig, cell_groups, empty_dataset, load_toml

Method = Literal["ce", "cmaes", "random"]
#: The most simulations of one search, and the largest population.
MAX_BUDGET = 10**8
MAX_POPULATION = 10**6
#: The dimension of the decision vector in results.
DECISION_DIM = "decision"
#: Cells per tile of a worst-case map's store by default.
DEFAULT_TILE_CELLS = 256


class TurnSearch(BaseModel):
    """Search the first pursuer's turn rates: ``segments`` constant rates over ``t_max``."""

    model_config = STRICT

    segments: int = Field(ge=1, le=MAX_ENTRIES, description="turn-rate segments (-)")
    u_max: Rate | None = Field(
        None, description="turn-rate bound searched (rad/s); default: the pursuer's u_max"
    )
    duration: Positive | None = Field(
        None,
        description="time the segments cover (s); default t_max; the last rate is held after",
    )


class BangBangSearch(BaseModel):
    """Search a full-rate turn of the first pursuer: its first direction and switch times."""

    model_config = STRICT

    switches: int = Field(ge=0, le=MAX_ENTRIES, description="switch times in [0, t_max] (-)")
    u_max: Rate | None = Field(
        None, description="turn rate (rad/s) of the turns; default: the pursuer's u_max"
    )


class DisturbanceSearch(BaseModel):
    """Search a disturbance velocity on one aircraft: ``segments`` values in a disc."""

    model_config = STRICT

    segments: int = Field(ge=1, le=MAX_ENTRIES, description="disturbance segments (-)")
    bound: Rate = Field(description="largest |(dx, dy)| searched (m/s)")
    duration: Positive | None = Field(
        None,
        description="time the segments cover (s); default t_max; the last value is held after",
    )
    agent: str = Field("evader", description="the aircraft disturbed: evader or pursuers[j]")

    @model_validator(mode="after")
    def _agent_name(self) -> DisturbanceSearch:
        try:
            agent_index(self.agent)
        except ConfigError:
            raise ValueError(
                f"falsify.disturbance.agent = {self.agent!r}: expected 'evader' or 'pursuers[j]'"
            ) from None
        return self


class FalsifyConfig(BaseModel):
    """A falsification search: method, budget, the method's options and the decision variables.

    Give exactly one of ``turns``, ``bang_bang`` or ``initial``, or ``disturbance``
    alone or with one of them.
    """

    model_config = STRICT

    method: Method = Field("ce", description="ce (cross-entropy), cmaes or random")
    budget: int = Field(1500, ge=1, le=MAX_BUDGET, description="simulations per search (-)")
    population: int = Field(
        100, ge=2, le=MAX_POPULATION, description="candidates per iteration, one batch (-)"
    )
    elite: float = Field(0.1, gt=0, le=1, description="CE: fraction refitted to (-)")
    alpha: float = Field(0.7, gt=0, le=1, description="CE: smoothing of mean and spread (-)")
    sigma_floor: float = Field(
        0.02, ge=0, le=1, description="CE: least spread, a fraction of each range (-)"
    )
    sigma0: float = Field(
        0.3, gt=0, le=1, description="CMA-ES: initial step, a fraction of each range (-)"
    )
    seed: int = Field(0, ge=0, le=2**63 - 1, description="seed of the search (-)")
    stop_at_first: bool = Field(True, description="stop a search at its first rho < 0")
    turns: TurnSearch | None = None
    bang_bang: BangBangSearch | None = None
    initial: dict[str, list[float]] | None = None
    disturbance: DisturbanceSearch | None = None

    def __init__(self, **data: Any) -> None:
        try:
            super().__init__(**data)
        except ValidationError as exc:
            raise ConfigError(format_validation_error(exc, "falsify", type(self))) from None

    @model_validator(mode="after")
    def _one_kind(self) -> FalsifyConfig:
        given = [k for k in ("turns", "bang_bang", "initial") if getattr(self, k) is not None]
        if len(given) > 1 or (not given and self.disturbance is None):
            raise ValueError(
                "falsify: give exactly one of turns, bang_bang or initial (and disturbance "
                "alone or with one of them)" + (f" (got {', '.join(given)})" if given else "")
            )
        if self.initial is not None:
            if not self.initial:
                raise ValueError("falsify.initial: name at least one field and its [lo, hi]")
            for path, bounds in self.initial.items():
                try:
                    parse_path(canonical(path))
                except ConfigError as exc:
                    raise ValueError(f"falsify.initial.{path}: {exc}") from None
                if len(bounds) != 2 or not bounds[0] < bounds[1]:
                    raise ValueError(f"falsify.initial.{path} = {bounds}: give [lo, hi], lo < hi")
        return self

    @property
    def variables(self) -> str:
        """Which decision variables: ``turns``, ``bang_bang``, ``initial`` or ``disturbance``.

        With a disturbance and one of the others, the other.
        """
        return next(
            k
            for k in ("turns", "bang_bang", "initial", "disturbance")
            if getattr(self, k) is not None
        )

    @classmethod
    def from_table(cls, table: Any) -> FalsifyConfig:
        """Validate a ``[falsify]`` table (errors name ``falsify.<field>``)."""
        if not isinstance(table, Mapping):
            raise ConfigError(f"falsify = {table!r}: expected a table")
        return cls(**dict(table))


class FalsifySweep(SweepConfig):
    """A worst-case map: a sweep's grid with a falsification search per cell."""

    falsify: FalsifyConfig

    @model_validator(mode="after")
    def _grid_only(self) -> FalsifySweep:
        if self.sampling is not None:
            raise ValueError("falsify: a worst-case map takes grid axes only (no range axes)")
        if self.repeats != 1:
            raise ValueError("falsify: a worst-case map has one search per cell (no repeats)")
        return self


# ---- the problem ---------------------------------------------------------------------------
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
    table = DisturbanceConfig(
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


# ---- the searches --------------------------------------------------------------------------
@dataclass
class SearchResult:
    """Per-cell results of a batch of searches, ``(C,)`` (``decision``: ``(C, D)``).

    Attributes:
        best_rho: the smallest robustness found (m).
        decision: the decision vector that reached it (decoded).
        simulations: simulations run.
        first_falsified: the number of the simulation (1-based, in order) that first
            reached ``rho < 0``, -1 if none did.
        history: per iteration (for a single search): the best so far, the
            population's mean rho and the simulations so far.
    """

    best_rho: np.ndarray
    decision: np.ndarray
    simulations: np.ndarray
    first_falsified: np.ndarray
    history: dict[str, list[float]] = field(default_factory=dict)

    @property
    def falsified(self) -> np.ndarray:
        """True where the search found a collision (``rho < 0``)."""
        return self.best_rho < 0.0


def _cma() -> Any:
    try:
        import cma
    except ImportError:
        raise ConfigError(
            "falsify.method = 'cmaes' needs the cma package: pip install 'aacas[cma]'"
        ) from None
    return cma


class _Cmaes:
    """One CMA-ES per cell, in unit coordinates, with its own random numbers."""

    def __init__(self, config: FalsifyConfig, cells: np.ndarray, dims: int) -> None:
        cma = _cma()
        saved = np.random.get_state()  # cma seeds numpy's global generator
        self.rngs = [np.random.default_rng([config.seed, int(c), 1]) for c in cells]
        try:
            self.es = [
                cma.CMAEvolutionStrategy(
                    [0.5] * dims,
                    config.sigma0,
                    {
                        "bounds": [0.0, 1.0],
                        "popsize": config.population,
                        "seed": int((config.seed * 1_000_003 + int(c)) % (2**31 - 1)) + 1,
                        "verbose": -9,
                        "randn": _normal(rng),
                        "tolfun": 0.0,
                        "tolx": 0.0,
                        "tolflatfitness": 10**9,
                        "tolstagnation": 10**9,
                        "maxiter": 10**9,
                        "maxfevals": 10**12,
                    },
                )
                for c, rng in zip(cells, self.rngs, strict=True)
            ]
        finally:
            np.random.set_state(saved)
        self.asked: dict[int, list[Any]] = {}

    def ask(self, live: np.ndarray) -> np.ndarray:
        out = []
        for c in live:
            self.asked[int(c)] = self.es[int(c)].ask()
            out.append(np.asarray(self.asked[int(c)], dtype=float))
        return np.clip(np.stack(out), 0.0, 1.0)

    def tell(self, live: np.ndarray, rho: np.ndarray) -> None:
        for c, r in zip(live, rho, strict=True):
            self.es[int(c)].tell(self.asked.pop(int(c)), [float(v) for v in r])


def _normal(rng: np.random.Generator) -> Callable[..., np.ndarray]:
    def randn(*shape: int) -> np.ndarray:
        return rng.standard_normal(shape)

    return randn


def search(
    prob: Problem,
    config: FalsifyConfig,
    cells: np.ndarray | None = None,
    *,
    engine: str = "auto",
    workers: int = 1,
    history: bool = False,
) -> SearchResult:
    """Run one search per cell of ``prob``, every live cell's population in one batch.

    Args:
        prob: the problem (``C`` cells).
        config: method, budget and options.
        cells: each cell's index in its grid (keys its random numbers; default
            ``0..C-1``).
        engine: the simulation engine.
        workers: CPUs per batch.
        history: keep the per-iteration history (of cell 0).
    """
    lo, hi = prob.lo, prob.hi
    n_cells, dims = lo.shape
    ids = np.arange(n_cells) if cells is None else np.asarray(cells, dtype=np.int64)
    span = hi - lo
    rngs = [np.random.default_rng([config.seed, int(c)]) for c in ids]
    best = np.full(n_cells, np.inf)
    best_x = np.full((n_cells, dims), np.nan)
    used = np.zeros(n_cells, dtype=np.int64)
    first = np.full(n_cells, -1, dtype=np.int64)
    mu = lo + span / 2.0
    sigma = span / math.sqrt(12.0)
    es = _Cmaes(config, ids, dims) if config.method == "cmaes" else None
    hist: dict[str, list[float]] = {"best_rho": [], "mean_rho": [], "simulations": []}
    live = np.arange(n_cells)
    iteration = 0
    while live.size:
        n = int(min(config.population, config.budget - used[live[0]]))
        L, H, S = lo[live, None, :], hi[live, None, :], span[live, None, :]
        if es is not None:
            x = L + S * es.ask(live)[:, :n]
        elif config.method == "random" or iteration == 0:
            x = L + S * np.stack([rngs[c].random((n, dims)) for c in live])
        else:
            z = np.stack([rngs[c].standard_normal((n, dims)) for c in live])
            x = np.clip(mu[live, None, :] + sigma[live, None, :] * z, L, H)
        xd = prob.decode(x)
        rho = prob.evaluate(live, xd, engine, workers)
        j = np.argmin(rho, axis=1)
        r = rho[np.arange(live.size), j]
        better = r < best[live]
        best[live[better]] = r[better]
        best_x[live[better]] = xd[better, j[better]]
        hit = rho < 0.0
        new = (first[live] < 0) & hit.any(axis=1)
        first[live[new]] = used[live[new]] + np.argmax(hit[new], axis=1) + 1
        used[live] += n
        if history:
            hist["best_rho"].append(float(best[0]))
            hist["mean_rho"].append(float(rho[0].mean()) if live[0] == 0 else math.nan)
            hist["simulations"].append(float(used[0]))
        if config.method == "ce":
            k = max(1, math.ceil(config.elite * n))
            order = np.argsort(rho, axis=1, kind="stable")[:, :k]
            elite = np.take_along_axis(xd, order[..., None], axis=1)
            a = config.alpha
            mu[live] = a * elite.mean(axis=1) + (1.0 - a) * mu[live]
            sigma[live] = a * elite.std(axis=1) + (1.0 - a) * sigma[live]
            sigma[live] = np.maximum(sigma[live], config.sigma_floor * span[live])
        elif es is not None and n == config.population:
            es.tell(live, rho)
        done = used[live] >= config.budget
        if config.stop_at_first:
            done |= best[live] < 0.0
        live = live[~done]
        iteration += 1
    return SearchResult(best, best_x, used, first, hist if history else {})


# ---- one scenario --------------------------------------------------------------------------
@dataclass(frozen=True)
class FalsifyResult:
    """A single search's result.

    Attributes:
        best_rho: the smallest robustness found (m); < 0 means falsified.
        decision: the decision vector that reached it, by field path.
        counterexample: the scenario that reached it (``aacas simulate`` replays it).
        simulations: simulations run.
        first_falsified: the simulation (1-based) that first reached ``rho < 0``, -1 if none.
        history: per iteration: ``best_rho``, ``mean_rho`` (m) and ``simulations``.
        config: the search.
    """

    best_rho: float
    decision: dict[str, float]
    counterexample: Scenario
    simulations: int
    first_falsified: int
    history: xr.Dataset
    config: FalsifyConfig

    @property
    def falsified(self) -> bool:
        """True if some simulation collided (``rho < 0``)."""
        return self.best_rho < 0.0

    @property
    def x(self) -> np.ndarray:
        """The best decision vector, in the order of :func:`decision_names`."""
        return np.array(list(self.decision.values()))


def falsify(
    target: Scenario | SweepConfig,
    config: FalsifyConfig,
    *,
    engine: str = "auto",
    workers: int | None = None,
) -> FalsifyResult:
    """Search one scenario (a sweep config's base scenario) for a collision.

    Args:
        target: the scenario, or a sweep config whose base scenario is searched.
        config: the search.
        engine: ``auto``, ``numpy`` or ``numba``.
        workers: CPUs per batch (default: all).

    Returns:
        The best robustness, its decision vector and counterexample, the simulations
        used and the history (an xarray Dataset over ``iteration``).
    """
    scenario = target.scenario if isinstance(target, SweepConfig) else target
    prob = problem(scenario, config)
    res = search(prob, config, engine=engine, workers=_workers(workers), history=True)
    x = res.decision[0]
    hist = xr.Dataset(
        {
            "best_rho": ("iteration", np.array(res.history["best_rho"])),
            "mean_rho": ("iteration", np.array(res.history["mean_rho"])),
            "simulations": ("iteration", np.array(res.history["simulations"], dtype=np.int64)),
        },
        coords={"iteration": np.arange(len(res.history["best_rho"]))},
    )
    hist["best_rho"].attrs.update(long_name="best robustness so far", units="m")
    hist["mean_rho"].attrs.update(long_name="mean robustness of the iteration", units="m")
    hist["simulations"].attrs.update(long_name="simulations so far")
    hist.attrs.update(falsify=config.model_dump_json(), scenario=scenario.model_dump_json())
    return FalsifyResult(
        best_rho=float(res.best_rho[0]),
        decision={k: float(v) for k, v in zip(prob.names, x, strict=True)},
        counterexample=prob.counterexample(0, x),
        simulations=int(res.simulations[0]),
        first_falsified=int(res.first_falsified[0]),
        history=hist,
        config=config,
    )


def _workers(workers: int | None) -> int:
    from aacas.core.processes import default_workers

    return default_workers() if workers is None else workers


# ---- worst-case maps -----------------------------------------------------------------------
RESULT_ARRAYS: dict[str, tuple[Any, Any, dict[str, Any]]] = {
    "best_rho": (
        np.float64,
        np.nan,
        {
            "long_name": "smallest robustness found (min separation - collision radius)",
            "units": "m",
        },
    ),
    "falsified": (np.bool_, False, {"long_name": "the search found a collision (rho < 0)"}),
    "simulations": (np.int32, -1, {"long_name": "simulations run (-1: not computed yet)"}),
    "first_falsified": (
        np.int32,
        -1,
        {"long_name": "the simulation that first collided (1-based); -1 if none"},
    ),
}


def compute_cells(
    config: FalsifySweep, flat: np.ndarray, engine: str = "auto", workers: int = 1
) -> dict[str, np.ndarray]:
    """The searches of the grid cells ``flat`` (C-order indices): per-cell arrays in that order."""
    n = len(flat)
    dims = len(decision_names(config.falsify, config.scenario))
    out = {k: np.full(n, fill, dtype=dt) for k, (dt, fill, _) in RESULT_ARRAYS.items()}
    out[DECISION_DIM] = np.full((n, dims), np.nan)
    pos = {int(c): i for i, c in enumerate(flat)}
    for group in cell_groups(config, flat):
        prob = problem(group.scenario, config.falsify, group.overrides, len(group.cells))
        res = search(prob, config.falsify, group.cells, engine=engine, workers=workers)
        rows = np.array([pos[int(c)] for c in group.cells])
        out["best_rho"][rows] = res.best_rho
        out["falsified"][rows] = res.falsified
        out["simulations"][rows] = res.simulations
        out["first_falsified"][rows] = res.first_falsified
        out[DECISION_DIM][rows] = res.decision
    return out


def _dataset(config: FalsifySweep, values: dict[str, np.ndarray]) -> xr.Dataset:
    ds = empty_dataset(config)
    names = decision_names(config.falsify, config.scenario)
    ds = ds.assign_coords({DECISION_DIM: np.array(names, dtype=object)})
    for key, (_, _, attrs) in RESULT_ARRAYS.items():
        ds[key] = (config.dims, values[key].reshape(config.shape))
        ds[key].attrs.update(attrs)
    ds[DECISION_DIM + "_vector"] = (
        (*config.dims, DECISION_DIM),
        values[DECISION_DIM].reshape((*config.shape, len(names))),
    )
    ds[DECISION_DIM + "_vector"].attrs.update(long_name="the best candidate's decision vector")
    return ds


def falsify_grid(
    config: FalsifySweep, *, engine: str = "auto", workers: int | None = None
) -> xr.Dataset:
    """A worst-case map in memory: one search per grid cell, all cells batched together."""
    values = compute_cells(config, np.arange(config.size), engine, _workers(workers))
    return _dataset(config, values)


@dataclass
class FalsifyStore(SweepStore):
    """A worst-case map streamed to a Zarr store tile by tile, resumable like a sweep's.

    Arrays: ``best_rho``, ``falsified``, ``simulations``, ``first_falsified`` over the
    grid and ``decision_vector`` over the grid and ``decision`` (the decision
    variables' field paths label it).
    """

    config_class: ClassVar[type[SweepConfig]] = FalsifySweep
    workers: int = 1

    @property
    def search(self) -> FalsifySweep:
        """The config (a :class:`FalsifySweep`)."""
        assert isinstance(self.config, FalsifySweep)
        return self.config

    def arrays(self) -> dict[str, StoredArray]:
        """Per-cell results, then the decision vectors."""
        out = {k: StoredArray(dt, fill, attrs) for k, (dt, fill, attrs) in RESULT_ARRAYS.items()}
        dims = len(decision_names(self.search.falsify, self.search.scenario))
        out[DECISION_DIM + "_vector"] = StoredArray(
            np.float64,
            np.nan,
            {"long_name": "the best candidate's decision vector"},
            ((DECISION_DIM, dims),),
        )
        return out

    def template(self) -> xr.Dataset:
        """Grid coordinates and the decision variables' names."""
        names = decision_names(self.search.falsify, self.search.scenario)
        return empty_dataset(self.config).assign_coords(
            {DECISION_DIM: np.array(names, dtype=object)}
        )

    def tile_values(self, values: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The computed blocks as they are."""
        return values

    def compute_tile(self, tile: int, engine: str | None = None) -> dict[str, np.ndarray]:
        """Search every cell of tile ``tile`` (its live cells batched per iteration)."""
        region = self.tiling.region(tile)
        block = tuple(s.stop - s.start for s in region)
        flat = self.tiling.cells(tile)
        values = compute_cells(self.search, flat, engine or self.engine or "auto", self.workers)
        out = {k: values[k].reshape(block) for k in RESULT_ARRAYS}
        out[DECISION_DIM + "_vector"] = values[DECISION_DIM].reshape((*block, -1))
        return out

    def run(
        self,
        executor: Any = None,
        progress: Callable[[int], None] | None = None,
    ) -> int:
        """Compute and write every missing tile in this process; return how many."""
        count = 0
        for tile in self.missing():
            self.write(tile, self.compute_tile(tile))
            count += 1
            if progress is not None:
                progress(self.tile_cells(tile))
        return count


def open_grid(
    path: str | Path,
    config: FalsifySweep,
    *,
    tile_size: int = DEFAULT_TILE_CELLS,
    engine: str = "auto",
    workers: int | None = None,
) -> FalsifyStore:
    """Create the store of a worst-case map, or open it to resume (it holds the lock)."""
    store = FalsifyStore.create_or_resume(path, config, tile_size, engine)
    assert isinstance(store, FalsifyStore)
    store.workers = _workers(workers)
    return store


# ---- files ---------------------------------------------------------------------------------
def load(
    path: str | Path,
    overrides: Mapping[str, Any] | None = None,
    sets: Mapping[str, Any] | None = None,
) -> Scenario | FalsifySweep:
    """Read a falsification TOML: a scenario or sweep config with a ``[falsify]`` table.

    A file with ``[[axes]]`` is a sweep (:class:`FalsifySweep`); otherwise its top-level
    fields are a scenario over ``preset`` (as ``aacas simulate`` reads it), and the
    result is that :class:`Scenario` (the search config: :func:`load_config`).

    Args:
        path: the file.
        overrides: values for the ``[falsify]`` table (e.g. the command line's
            ``--method``).
        sets: scenario fields to set (``--set``).
    """
    data = load_toml(path)
    table = data.pop("falsify", None)
    if table is None:
        raise ConfigError(f"{path}: no [falsify] table (method, budget, the decision variables)")
    if not isinstance(table, Mapping):
        raise ConfigError(f"falsify = {table!r}: expected a table")
    table = {**table, **(overrides or {})}
    if "axes" in data:
        cfg = FalsifySweep.from_dict({**data, "falsify": table})
        assert isinstance(cfg, FalsifySweep)
        if sets:
            swept = cfg.with_values(sets)
            assert isinstance(swept, FalsifySweep)
            cfg = swept
        return cfg
    name = data.pop("preset", "paper-v1")
    if not isinstance(name, str):
        raise ConfigError(f"preset = {name!r}: expected a preset name")
    scenario = Scenario.from_dict(data, base=preset(name))
    if sets:
        scenario = scenario.with_values(sets)
    FalsifyConfig.from_table(table)
    return scenario


def load_config(path: str | Path, overrides: Mapping[str, Any] | None = None) -> FalsifyConfig:
    """The ``[falsify]`` table of a file, validated (``overrides`` set on top)."""
    table = load_toml(path).get("falsify")
    if table is None:
        raise ConfigError(f"{path}: no [falsify] table (method, budget, the decision variables)")
    if not isinstance(table, Mapping):
        raise ConfigError(f"falsify = {table!r}: expected a table")
    return FalsifyConfig.from_table({**table, **(overrides or {})})


def scenario_toml(scenario: Scenario, base: str = "paper-v1") -> str:
    """The scenario as a TOML config that ``aacas simulate`` reads back to the same scenario.

    Raises:
        AacasError: the text would not read back to ``scenario`` (never expected).
    """
    import tomllib

    data = scenario.model_dump()
    lines = [f"preset = {json.dumps(base)}"]
    tables: list[str] = []
    for key, value in data.items():
        if isinstance(value, dict):
            tables += ["", f"[{key}]", *_toml_pairs(value)]
        elif isinstance(value, list) and value and isinstance(value[0], dict):
            for item in value:
                tables += ["", f"[[{key}]]", *_toml_pairs(item)]
        elif isinstance(value, list):
            lines.append(f"{key} = []")
        elif value is not None:
            lines.append(f"{key} = {_toml_value(value)}")
    text = "\n".join(lines + tables) + "\n"
    parsed = tomllib.loads(text)
    name = parsed.pop("preset")
    if Scenario.from_dict(parsed, base=preset(name)) != scenario:
        raise AacasError("the counterexample does not read back as written (a TOML writer bug)")
    return text


def _toml_pairs(table: Mapping[str, Any]) -> list[str]:
    return [f"{k} = {_toml_value(v)}" for k, v in table.items() if v is not None]


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise AacasError(f"cannot write {value!r} as TOML")


def write_outputs(result: FalsifyResult, out: Path) -> list[Path]:
    """Write ``counterexample.toml`` and ``history.nc`` under ``out``; return the paths."""
    out.mkdir(parents=True, exist_ok=True)
    toml = out / "counterexample.toml"
    header = (
        f"# aacas falsify: best rho = {result.best_rho!r} m "
        f"({'falsified' if result.falsified else 'not falsified'}) after "
        f"{result.simulations} simulations; replay with: aacas simulate {toml.name}\n"
    )
    toml.write_text(header + scenario_toml(result.counterexample))
    nc = out / "history.nc"
    tmp = out / f".history.nc.writing-{id(result)}"
    try:
        result.history.to_netcdf(tmp, engine="h5netcdf")
        tmp.replace(nc)
    finally:
        tmp.unlink(missing_ok=True)
    return [toml, nc]


__all__ = [
    "BangBangSearch",
    "DisturbanceProblem",
    "DisturbanceSearch",
    "FalsifyConfig",
    "FalsifyResult",
    "FalsifyStore",
    "FalsifySweep",
    "Problem",
    "SearchResult",
    "TurnSearch",
    "compute_cells",
    "decision_names",
    "falsify",
    "falsify_grid",
    "load",
    "load_config",
    "open_grid",
    "problem",
    "scenario_toml",
    "search",
    "write_outputs",
]

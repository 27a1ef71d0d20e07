"""From a scenario and per-episode values to the batch every engine runs (:func:`build_setup`)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pydantic import (
    BaseModel,
)

from aacas.components.agents.lead_point import lead_point_heading
from aacas.components.base import (
    Agent,
    AgentConfig,
    component,
    episode_keys,
)
from aacas.components.disturbances.base import (
    DisturbanceContext,
    disturbance_setup,
)
from aacas.components.filters.base import FilterContext, filter_setup
from aacas.components.monitors import FIELDS as WELL_CLEAR_FIELDS
from aacas.components.sensors.base import SensorContext, sensor_setup
from aacas.core import args
from aacas.core.errors import ConfigError
from aacas.core.kinematics import Unicycle, wrap_angle
from aacas.core.obstacles import PolynomialPaths
from aacas.scenario.fields import FieldSpec, _is_numeric, field_spec, scenario_fields
from aacas.scenario.models import Scenario
from aacas.scenario.paths import canonical
from aacas.scenario.setup import GameSetup

# ---- batches -------------------------------------------------------------------------------
#: Float columns of a batch beyond its per-episode fields (states, keys, working arrays).
_WORKING_COLUMNS = 32


def _optional(value: Any, none: float) -> float:
    return none if value is None or value == "aim" else float(value)


def _columns(
    model: BaseModel,
    prefix: str,
    overrides: Mapping[str, np.ndarray],
    n: int,
) -> dict[str, NDArray[Any]]:
    """Per-episode columns of every field of an agent's model but ``kind``."""
    out: dict[str, NDArray[Any]] = {}
    for name, info in type(model).model_fields.items():
        if name in ("kind", "filter"):
            continue
        path = f"{prefix}.{name}"
        value = getattr(model, name)
        if isinstance(value, list):  # one float column per entry: name[0], name[1], ...
            for j, v in enumerate(value):
                key = f"{path}[{j}]"
                raw = overrides[key] if key in overrides else float(v)
                out[f"{name}[{j}]"] = np.array(np.broadcast_to(np.asarray(raw, float), (n,)))
            continue
        numeric = _is_numeric(info.annotation) and not isinstance(getattr(model, name), bool)
        none = math.inf if name == "u_max" else math.nan
        if path in overrides:
            raw = np.asarray(overrides[path], dtype=float if numeric else object)
            out[name] = np.array(np.broadcast_to(raw, (n,)))
        elif numeric:
            out[name] = np.full(n, _optional(getattr(model, name), none))
        else:
            out[name] = np.full(n, getattr(model, name), dtype=object)
    return out


def _agent(
    role: str, cfg: AgentConfig, prefix: str, overrides: Mapping[str, np.ndarray], n: int
) -> tuple[Agent, NDArray[np.float64], dict[str, NDArray[Any]]]:
    comp = component(role, cfg.kind)
    cols = _columns(cfg, prefix, overrides, n)
    heading = np.asarray(cols["heading"], dtype=float)
    # Any finite heading is the same angle wrapped (NaN, 'aim', stays NaN).
    heading = np.where(np.abs(heading) > math.pi, wrap_angle(heading), heading)
    state = Unicycle.at(
        np.asarray(cols["x"], dtype=float),
        np.asarray(cols["y"], dtype=float),
        np.nan_to_num(heading),
        np.asarray(cols["speed"], dtype=float),
    )
    agent = Agent(
        comp,
        state,
        np.asarray(cols["gain"], dtype=float),
        np.asarray(cols["u_max"], dtype=float),
        comp.prepare(cols),
        _static_values(comp, cfg),
    )
    return agent, heading, cols


def _static_values(comp: Any, cfg: AgentConfig) -> tuple[tuple[str, Any], ...]:
    """The batch's value of each of the component's static fields, sorted by name.

    Static fields cannot be overridden per episode (:func:`build_setup` refuses), so
    the config's value is the whole batch's: a float for a number, else the value
    (a list as a tuple, so that batches can be keyed by it).

    Raises:
        TypeError: a static field that its config does not have (a component bug).
    """
    out = []
    for name in sorted(comp.static_fields):
        if name not in type(cfg).model_fields:
            raise TypeError(
                f"{type(comp).__name__}.static_fields names {name!r}, not a field of its Config"
            )
        value = getattr(cfg, name)
        if isinstance(value, int | float) and not isinstance(value, bool):
            value = float(value)
        elif isinstance(value, list):
            value = tuple(value)
        out.append((name, value))
    return tuple(out)


def _override(scenario: Scenario, spec: FieldSpec, values: Any) -> np.ndarray:
    """One field's per-episode values, checked: a scalar or a 1-D array of valid values."""
    raw = np.asarray(values, dtype=object if spec.categorical else None)
    if raw.ndim > 1:
        raise ConfigError(f"{spec.path}: expected one value per episode, got shape {raw.shape}")
    if spec.categorical:
        seen: dict[str, Any] = {}
        for v in raw.reshape(-1):
            seen.setdefault(repr(v), v)
        for v in seen.values():
            value = v.item() if isinstance(v, np.generic) else v
            scenario.with_values({spec.path: value})  # raises, naming the field and value
        return raw
    if raw.dtype == object:
        bad = [v for v in raw.reshape(-1) if isinstance(v, bool | np.bool_) or not _number(v)]
        if bad:
            raise ConfigError(f"{spec.path} = {bad[0]!r}: expected a number")
        none = math.inf if spec.path.endswith(".u_max") else math.nan
        raw = np.array([none if v is None else v for v in raw.reshape(-1)], dtype=float)
    elif raw.dtype.kind not in "iuf":
        first = raw.reshape(-1)[0].item() if raw.size else ""
        raise ConfigError(f"{spec.path} = {first!r}: expected numbers, got {raw.dtype} values")
    column = np.asarray(raw, dtype=float)
    spec.check(column)
    return column


def _number(value: Any) -> bool:
    return isinstance(value, int | float | np.integer | np.floating) or value is None


def build_setup(
    scenario: Scenario | str,
    overrides: Mapping[str, np.ndarray] | None = None,
    n: int | None = None,
    episodes: NDArray[np.integer[Any]] | None = None,
) -> GameSetup:
    """Arrays for a batch of ``n`` episodes of ``scenario``, fields overridden per episode.

    Args:
        scenario: the base scenario (its static fields apply to the whole batch), or a
            preset name (``"paper-v1"``).
        overrides: per-episode values, ``(n,)`` arrays keyed by per-episode field paths;
            NaN in a pursuer's ``heading`` means 'aim', ``inf`` in a ``u_max`` means
            unbounded; names and flags as object arrays.
        n: batch size (default: the overrides' length, else 1).
        episodes: each episode's index in its sweep (keys its random stream; default
            ``0..n-1``), whole numbers >= 0.

    Raises:
        ConfigError: a bad field path or value, a batch whose arrays cannot fit in this
            machine's memory, or ``episodes`` that are not ``n`` whole numbers >= 0.
    """
    if isinstance(scenario, str):
        from aacas.scenario.presets import preset

        scenario = preset(scenario)
    if not isinstance(scenario, Scenario):
        raise ConfigError(
            f"scenario = {scenario!r:.60}: expected a Scenario (aacas.preset, "
            "Scenario.from_dict) or a preset name"
        )
    specs = {s.path: s for s in scenario_fields(scenario)}
    given = dict(args.field_values("overrides", overrides) if overrides is not None else {})
    over: dict[str, np.ndarray] = {}
    for path, values in given.items():
        key = canonical(path)
        spec = specs.get(key)
        if spec is None:
            field_spec(path, scenario)  # raises, naming the nearest fields
        elif not spec.per_episode:
            raise ConfigError(f"{path!r} cannot vary within a batch (one batch per value)")
        else:
            over[key] = _override(scenario, spec, values)
    lengths = {k: len(v) for k, v in over.items() if v.ndim == 1}
    if n is None:
        n = next(iter(lengths.values())) if lengths else 1
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 0:
        raise ConfigError(f"n = {n!r}: the batch size must be a whole number >= 0")
    n = int(n)
    # Every per-episode field is a float64 column, plus the states, keys and the
    # engines' working arrays: refuse a batch that cannot fit before allocating it.
    args.check_fits("n", n, 8 * (len(specs) + _WORKING_COLUMNS))
    ids = np.arange(n) if episodes is None else args.indices("episodes", episodes, n)
    for key, length in lengths.items():
        if length != n:
            raise ConfigError(f"{key}: {length} values for a batch of {n} episodes")
    if "t_max" in over and n and np.any(over["t_max"] < scenario.dt):
        t_max = np.atleast_1d(over["t_max"])  # a scalar override is one value for all
        short = float(t_max[np.argmax(t_max < scenario.dt)])
        raise ConfigError(f"t_max = {short!r}: shorter than dt ({scenario.dt})")

    def col(path: str) -> np.ndarray:
        if path in over:
            return np.array(np.broadcast_to(np.asarray(over[path], dtype=float), (n,)))
        return np.full(n, float(scenario.get(path)))

    evader, _, _ = _agent("evader", scenario.evader, "evader", over, n)
    cols = _columns(scenario.evader, "evader", over, n)
    pursuers = []
    for i, cfg in enumerate(scenario.pursuers):
        if not cfg.enabled:
            continue
        agent, heading, pcols = _agent("pursuer", cfg, f"pursuers[{i}]", over, n)
        aim = np.isnan(heading)
        if aim.any():
            first = agent.component.initial_heading(agent.state, evader.state, agent.params)
            lead = np.asarray(pcols["aim_lead"], dtype=float)
            if np.isfinite(lead).any():
                s = agent.state
                paper = lead_point_heading(evader.state, s.x, s.y, np.nan_to_num(lead))
                first = np.where(np.isfinite(lead), paper, first)
            heading = np.where(aim, first, heading)
            s = agent.state
            agent = Agent(
                agent.component,
                Unicycle.at(s.x, s.y, heading, s.speed),
                agent.gain,
                agent.u_max,
                agent.params,
                agent.static,
            )
        pursuers.append(agent)
    paths = None
    if scenario.obstacles:
        degree = max(len(o.coeffs_x) for o in scenario.obstacles)
        coeffs = np.zeros((n, len(scenario.obstacles), degree, 2))
        for k, o in enumerate(scenario.obstacles):
            for j in range(len(o.coeffs_x)):
                coeffs[:, k, j, 0] = col(f"obstacles[{k}].coeffs_x[{j}]")
                coeffs[:, k, j, 1] = col(f"obstacles[{k}].coeffs_y[{j}]")
        paths = PolynomialPaths(coeffs)
    flt = None
    if scenario.evader.filter is not None:
        fcfg = scenario.evader.filter
        fcols = {
            k: v for k, v in _columns(fcfg, "evader.filter", over, n).items() if v.dtype != object
        }
        context = FilterContext(
            n=n,
            dt=scenario.dt,
            collision_radius=col("collision_radius"),
            evader=evader,
            evader_config=scenario.evader,
            pursuers=tuple(pursuers),
            n_paths=len(scenario.obstacles),
        )
        flt = filter_setup(component("filter", fcfg.kind), fcfg, fcols, context)
    seeds = col("seed").astype(np.int64)
    return GameSetup(
        evader=evader,
        goal_x=np.asarray(cols["goal_x"], dtype=float),
        goal_y=np.asarray(cols["goal_y"], dtype=float),
        pursuers=tuple(pursuers),
        paths=paths,
        wind_x=col("wind_x"),
        wind_y=col("wind_y"),
        key=episode_keys(seeds, ids),
        collision_radius=col("collision_radius"),
        goal_radius=col("goal_radius"),
        t_max=col("t_max"),
        dt=scenario.dt,
        swept=scenario.collision_check == "swept",
        well_clear=None
        if scenario.well_clear is None
        else np.stack([col(f) for f in WELL_CLEAR_FIELDS], axis=1),
        filter=flt,
        sensor=_sensor(scenario, over, n),
        turbulence=_disturbance(scenario, over, n, [evader, *pursuers]),
    )


def _disturbance(
    scenario: Scenario, over: Mapping[str, np.ndarray], n: int, aircraft: list[Agent]
) -> Any:
    """The batch's disturbance (``None``: none, or one that moves no aircraft)."""
    cfg = scenario.turbulence
    if cfg is None:
        return None
    cols = {k: v for k, v in _columns(cfg, "turbulence", over, n).items() if v.dtype != object}
    context = DisturbanceContext(
        n=n,
        dt=scenario.dt,
        speeds=tuple(a.state.speed for a in aircraft),
        enabled=tuple(p.enabled for p in scenario.pursuers),
    )
    return disturbance_setup(component("disturbance", cfg.kind), cfg, cols, context)


def _sensor(scenario: Scenario, over: Mapping[str, np.ndarray], n: int) -> Any:
    """The evader's sensor for ``n`` episodes (``None``: perfect sensing)."""
    cfg = scenario.evader.sensor
    if cfg is None:
        return None
    cols = {k: v for k, v in _columns(cfg, "evader.sensor", over, n).items() if v.dtype != object}
    k = sum(p.enabled for p in scenario.pursuers) + len(scenario.obstacles)
    context = SensorContext(n=n, dt=scenario.dt, n_obstacles=k)
    return sensor_setup(component("sensor", cfg.kind), cfg, cols, context)

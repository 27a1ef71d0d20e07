"""The game behind the reinforcement-learning environments, in batched numpy (no gymnasium).

:class:`Game` holds ``n`` rows of one scenario on a :class:`aacas.engines.stepper.Stepper`:
each row its own seed and episode counter, its fixed field values and its random
start values, and it computes the observations, rewards and ends that the
environments of :mod:`aacas.rl` return. See ``docs/rl.md`` for the definitions.

Observation of agent ``a`` (the evader is agent 0, pursuer ``j`` agent ``j + 1``),
in ``a``'s frame (origin at ``a``, x along its heading, y to its left):

====================  =====  =========================================================
entries               units  meaning
====================  =====  =========================================================
``0, 1``              m      the goal's position relative to ``a``
``2 + 4i, 3 + 4i``    m      the ``i``-th other agent's position relative to ``a``
``4 + 4i, 5 + 4i``    m/s    its ground velocity relative to ``a``'s ground velocity
====================  =====  =========================================================

The other agents are, in order, the evader, the pursuers and the scripted obstacles,
leaving out ``a`` itself. Each entry's bound is closed-form (:meth:`Game.observation_high`).
"""

from __future__ import annotations

import itertools
import math
import os
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from aacas.components.base import episode_keys, uniform
from aacas.core.errors import AacasError, ConfigError
from aacas.core.kinematics import Array
from aacas.core.schema import Outcome
from aacas.engines.stepper import Stepper, StepResult
from aacas.scenario.build import build_setup
from aacas.scenario.fields import field_spec
from aacas.scenario.models import Scenario
from aacas.scenario.presets import PRESETS, preset
from aacas.scenario.setup import GameSetup

#: The random stream of the start values drawn for ``randomize`` (far from the streams
#: components draw from: agent ``j``'s are ``64 j`` to ``64 j + 63``).
RANDOMIZE_STREAM = 1 << 40
#: The most fields ``randomize`` may draw (the bounds look at every corner of the ranges).
MAX_RANDOMIZED = 8
#: The most rows the bounds' corner batch may have (rows x 2 ** randomized fields).
MAX_CORNER_ROWS = 1 << 20
#: Relative margin added to the closed-form observation bounds (covers rounding).
BOUND_MARGIN = 0.01

#: Seeds below this are the episodes' seed as they are; a larger one is hashed to 64 bits.
SEED_WORDS = 2**64

ScenarioLike = Scenario | str | os.PathLike[str]


class ActionError(AacasError, ValueError):
    """An action outside its agent's action space, or for an agent not in the game.

    The message names the environment, the agent and what was wrong.
    """


_COLLISION, _GOAL, _TIMEOUT = int(Outcome.COLLISION), int(Outcome.GOAL), int(Outcome.TIMEOUT)


def load_scenario(scenario: ScenarioLike) -> Scenario:
    """A :class:`Scenario` from itself, a preset name or a TOML file.

    A TOML file is read as ``aacas simulate`` reads one (``preset = ...`` and scenario
    tables), or as a sweep file (its ``[scenario]`` table on its ``preset``).

    Raises:
        ConfigError: neither a preset nor a readable, valid TOML file.
    """
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, str) and scenario in PRESETS:
        return preset(scenario)
    if not isinstance(scenario, str | os.PathLike):
        raise ConfigError(f"scenario = {scenario!r}: expected a Scenario, a preset or a TOML path")
    path = Path(scenario)
    if path.suffix != ".toml" and not path.exists():
        raise ConfigError(
            f"scenario = {str(scenario)!r}: not a preset ({', '.join(PRESETS)}) or a TOML file"
        )
    from aacas.sweeps.sweep import load_toml

    data = load_toml(path)
    base = preset(str(data.pop("preset", "paper-v1")))
    if isinstance(data.get("scenario"), Mapping):
        data = data["scenario"]
    return Scenario.from_dict(data, base=base)


def _show(value: Any) -> str:
    """A short text of a value given as an action or a seed."""
    if isinstance(value, np.ndarray):
        text = np.array2string(value, threshold=6, edgeitems=2, separator=", ")
    else:
        text = repr(value)
    text = " ".join(text.split())
    return text if len(text) <= 60 else text[:57] + "..."


def _seed_word(seed: int) -> int:
    """A seed's 64-bit word: the seed itself below 2 ** 64, else numpy's SeedSequence hash."""
    if seed < SEED_WORDS:
        return seed
    return int(np.random.SeedSequence(seed).generate_state(1, np.uint64)[0])


def check_seed(seed: Any, where: str, name: str = "seed") -> int:
    """``seed`` as a Python int: a whole number ``>= 0`` (any size, as Gymnasium takes).

    Raises:
        ConfigError: not a whole number, or negative (``where: name = value: ...``).
    """
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise ConfigError(f"{where}: {name} = {_show(seed)}: expected a whole number >= 0")
    if seed < 0:
        raise ConfigError(f"{where}: {name} = {_show(seed)}: must be >= 0")
    return int(seed)


def seed_words(seed: Any, n: int, where: str) -> NDArray[np.uint64]:
    """The 64-bit seeds of ``n`` rows: ``seed + i`` for a whole number, else ``seed[i]``.

    Every seed is a whole number ``>= 0`` of any size: below ``2 ** 64`` it is its own
    word, a larger one is hashed to 64 bits (:class:`numpy.random.SeedSequence`).

    Raises:
        ConfigError: a seed that is not a whole number ``>= 0``, or not ``n`` of them.
    """
    if isinstance(seed, list | tuple | np.ndarray):
        if isinstance(seed, np.ndarray) and seed.ndim != 1:
            raise ConfigError(f"{where}: seed: shape {seed.shape}, expected ({n},)")
        if len(seed) != n:
            raise ConfigError(f"{where}: seed: {len(seed)} seeds for {n} environments")
        if isinstance(seed, np.ndarray) and seed.dtype.kind in "iu":
            if seed.size and seed.min() < 0:
                i = int(np.argmin(seed))
                raise ConfigError(f"{where}: seed[{i}] = {seed[i]}: must be >= 0")
            return seed.astype(np.uint64)
        words = [_seed_word(check_seed(s, where, f"seed[{i}]")) for i, s in enumerate(seed)]
        return np.array(words, dtype=np.uint64)
    first = check_seed(seed, where)
    if first + n <= SEED_WORDS:
        return np.uint64(first) + np.arange(n, dtype=np.uint64)
    return np.array([_seed_word(first + i) for i in range(n)], dtype=np.uint64)


def _ranges(
    scenario: Scenario, randomize: Mapping[str, Any] | None
) -> dict[str, tuple[float, float]]:
    out: dict[str, tuple[float, float]] = {}
    for path, value in (randomize or {}).items():
        where = f"randomize[{path!r}]"
        spec = field_spec(path, scenario)
        if spec.categorical or not spec.per_episode:
            raise ConfigError(f"{where}: only a per-episode number can be drawn")
        try:
            lo, hi = (float(v) for v in value)
        except (TypeError, ValueError):
            raise ConfigError(f"{where} = {value!r}: expected (low, high)") from None
        if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
            raise ConfigError(f"{where} = {value!r}: expected finite low <= high")
        out[spec.path] = (lo, hi)
    if len(out) > MAX_RANDOMIZED:
        raise ConfigError(f"randomize: {len(out)} fields, at most {MAX_RANDOMIZED}")
    return out


class Game:
    """``n`` rows of a scenario for the environments: episodes, observations, rewards.

    Args:
        scenario: a :class:`Scenario`, a preset name or a TOML path.
        n: number of rows.
        overrides: fixed per-row field values, a scalar or ``(n,)`` values per field
            path (as :func:`aacas.build_setup` takes them).
        randomize: per-episode numeric field paths with ``(low, high)``: each episode
            draws its value uniformly in ``[low, high)`` from its own key.
        goal_reward: reward when the evader reaches its goal (-).
        collision_reward: reward when the evader collides (-).

    Raises:
        ConfigError: a bad scenario, override or range (naming the field).
    """

    def __init__(
        self,
        scenario: ScenarioLike,
        n: int,
        overrides: Mapping[str, ArrayLike] | None = None,
        randomize: Mapping[str, Any] | None = None,
        goal_reward: float = 1.0,
        collision_reward: float = -1.0,
    ) -> None:
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise ConfigError(f"num_envs = {n!r}: must be a whole number >= 1")
        for name, value in (("goal_reward", goal_reward), ("collision_reward", collision_reward)):
            if not (isinstance(value, int | float) and math.isfinite(value)):
                raise ConfigError(f"{name} = {value!r}: expected a finite number")
        self.scenario = load_scenario(scenario)
        self.n = int(n)
        self.goal_reward = float(goal_reward)
        self.collision_reward = float(collision_reward)
        self.fixed = {
            path: np.array(np.broadcast_to(np.asarray(v), (self.n,)))
            for path, v in (overrides or {}).items()
        }
        self.ranges = _ranges(self.scenario, randomize)
        corners = self._corners()
        self.n_pursuers = len(corners.pursuers)
        self.n_obstacles = corners.n_obstacles
        self.n_agents = 1 + self.n_pursuers
        self._high = [self._observation_high(corners, a) for a in range(self.n_agents)]
        self._u_high = [self._action_high(corners, a) for a in range(self.n_agents)]
        self._base = corners.take(np.arange(self.n))  # every range at its low end
        self.stepper = Stepper(self._base, t_max=float(np.max(corners.t_max)))
        self.seeds = np.zeros(self.n, dtype=np.uint64)
        self.episode = np.full(self.n, -1, dtype=np.int64)
        self.start_distance = np.ones(self.n)
        self._distance = np.ones(self.n)

    # ---- spaces ---------------------------------------------------------------------
    def _corners(self) -> GameSetup:
        """Rows of every corner of the ranges (corner-major), the fixed values repeated."""
        m = len(self.ranges)
        rows = self.n * 2**m
        if rows > MAX_CORNER_ROWS:
            raise ConfigError(
                f"randomize: {m} fields over {self.n} rows make {rows:,} corners, "
                f"more than {MAX_CORNER_ROWS:,}"
            )
        over: dict[str, NDArray[Any]] = {k: np.tile(v, 2**m) for k, v in self.fixed.items()}
        for i, (path, (lo, hi)) in enumerate(self.ranges.items()):
            bits = np.array([c[i] for c in itertools.product((0, 1), repeat=m)], dtype=bool)
            over[path] = np.repeat(np.where(bits, hi, lo), self.n)
        return build_setup(self.scenario, over, n=rows)

    def observation_high(self, agent: int = 0) -> Array:
        """Upper bounds of agent ``agent``'s observation entries (the lower: their negatives).

        With ``T = t_max + 2 dt`` (the longest ``t_max`` over the ranges), each body
        moves at most ``D`` from its start and at ground speed at most ``S``: an aircraft
        ``D = (v + |w|) T``, ``S = v + |w|`` (``w`` the wind), a scripted obstacle
        ``D = sum_j |c_j| T^j``, ``S = sum_j j |c_j| T^(j-1)`` (``j >= 1``), the goal
        ``D = S = 0``. A relative position is at most the start distance plus both
        ``D``, a relative velocity at most both ``S``; the maximum over the ranges'
        corners, plus 1 %.
        """
        return self._high[agent].copy()

    def action_high(self, agent: int = 0) -> float:
        """Turn-rate bound (rad/s) of the agent's action: its ``u_max``, else ``gain * pi``.

        ``gain * pi`` is the largest turn rate the heading controller commands (a
        heading error is at most pi), 2 pi rad/s at the default gain 2 (1/s). The
        largest over the ranges' corners.
        """
        return self._u_high[agent]

    def _bodies(self, s: GameSetup) -> tuple[Array, Array, Array, Array]:
        """Start x, y (m), reach ``D`` (m) and speed bound ``S`` (m/s) of every body, ``(R, M)``."""
        t_end = float(np.max(s.t_max)) + 2.0 * s.dt
        wind = np.hypot(s.wind_x, s.wind_y)
        aircraft = [s.evader.state, *(p.state for p in s.pursuers)]
        x = [a.x for a in aircraft]
        y = [a.y for a in aircraft]
        speed = [a.speed + wind for a in aircraft]
        reach = [v * t_end for v in speed]
        if s.paths is not None:
            c = s.paths.coeffs  # (R, K, D + 1, 2)
            norm = np.hypot(c[..., 0], c[..., 1])[:, :, 1:]
            j = np.arange(1, c.shape[2])
            for k in range(c.shape[1]):
                x.append(c[:, k, 0, 0])
                y.append(c[:, k, 0, 1])
                reach.append((norm[:, k] * t_end**j).sum(axis=1))
                speed.append((norm[:, k] * j * t_end ** (j - 1)).sum(axis=1))
        return tuple(np.stack(v, axis=1) for v in (x, y, reach, speed))  # type: ignore[return-value]

    def _observation_high(self, s: GameSetup, a: int) -> Array:
        x, y, reach, speed = self._bodies(s)
        goal = np.hypot(s.goal_x - x[:, a], s.goal_y - y[:, a]) + reach[:, a]
        entries = [np.max(goal), np.max(goal)]
        for b in range(x.shape[1]):
            if b == a:
                continue
            d = np.hypot(x[:, b] - x[:, a], y[:, b] - y[:, a]) + reach[:, a] + reach[:, b]
            v = speed[:, a] + speed[:, b]
            entries += [np.max(d), np.max(d), np.max(v), np.max(v)]
        high = np.asarray(entries, dtype=float)
        return high * (1.0 + BOUND_MARGIN) + 1e-6

    def _action_high(self, s: GameSetup, a: int) -> float:
        agent = s.evader if a == 0 else s.pursuers[a - 1]
        bound = np.where(np.isfinite(agent.u_max), agent.u_max, agent.gain * math.pi)
        return float(np.max(bound))

    # ---- episodes -------------------------------------------------------------------
    def episodes(self, rows: NDArray[np.intp]) -> GameSetup:
        """The next episodes of ``rows``, keyed by each row's seed and episode number."""
        keys = episode_keys(self.seeds[rows], self.episode[rows])
        if self.ranges:
            over = {k: v[rows] for k, v in self.fixed.items()}
            for i, (path, (lo, hi)) in enumerate(self.ranges.items()):
                u = uniform(keys, np.zeros(len(rows), dtype=np.int64), RANDOMIZE_STREAM + i)
                over[path] = lo + (hi - lo) * u
            setup = build_setup(self.scenario, over, n=len(rows))
        else:
            setup = self._base.take(rows)
        return replace(setup, key=keys)

    def start(self, rows: ArrayLike, seeds: ArrayLike | None = None) -> None:
        """Start the next episode in ``rows``: episode 0 of ``seeds``, else the row's next.

        ``seeds`` are 64-bit words (:func:`seed_words` makes them from any seeds).
        """
        idx = np.asarray(rows, dtype=np.intp).reshape(-1)
        if seeds is not None:
            self.seeds[idx] = np.asarray(seeds, dtype=np.uint64)
            self.episode[idx] = 0
        else:
            self.episode[idx] += 1
        self.stepper.reset(idx, self.episodes(idx))
        d = self.stepper.goal.distance[idx]
        self.start_distance[idx] = np.where(d > 0.0, d, 1.0)
        self._distance[idx] = d

    def step(
        self, commands: list[Array | None]
    ) -> tuple[Array, NDArray[np.bool_], NDArray[np.bool_], StepResult]:
        """One step of every row; ``commands[a]``: agent ``a``'s turn rates, ``None`` its rule.

        Returns:
            the evader's rewards, terminated (collision or goal), truncated (time-out),
            and the stepper's result.
        """
        r = self.stepper.step(commands[0], commands[1:])
        d = self.stepper.goal.distance
        reward = (self._distance - d) / self.start_distance
        self._distance = d.copy()
        end = r.ended
        goal = end & (r.outcome == _GOAL)
        collided = end & (r.outcome == _COLLISION)
        reward = reward + np.where(goal, self.goal_reward, 0.0)
        reward = reward + np.where(collided, self.collision_reward, 0.0)
        terminated = goal | collided
        truncated = end & (r.outcome == _TIMEOUT)
        return reward, terminated, truncated, r

    def clip(self, agent: int, action: Any, shape: tuple[int, ...], where: str) -> Array:
        """Turn rates (rad/s) of ``agent`` from an action, checked, clipped to its bound.

        Args:
            agent: the agent (0 the evader, ``j + 1`` pursuer ``j``).
            action: its action: numbers of shape ``shape`` (``n`` values in all).
            shape: the action space's shape.
            where: the start of an error's message (the environment and the agent).

        Raises:
            ActionError: not numbers, of another shape, or not finite (naming the
                sub-environments where ``n > 1``).
        """
        try:
            u = np.asarray(action)
        except (TypeError, ValueError) as exc:
            raise ActionError(
                f"{where} = {_show(action)}: not an array of numbers ({exc})"
            ) from None
        if u.dtype.kind not in "biuf":
            raise ActionError(
                f"{where} = {_show(action)}: not numbers (turn rates in rad/s, shape {shape})"
            )
        if u.shape != shape:
            raise ActionError(
                f"{where} = {_show(action)}: shape {u.shape}, expected {shape} "
                f"(one turn rate in rad/s{' per sub-environment' if self.n > 1 else ''})"
            )
        u = u.astype(np.float64).reshape(self.n)
        finite = np.isfinite(u)
        if not finite.all():
            if self.n == 1:
                raise ActionError(f"{where} = {_show(action)}: not a finite turn rate (rad/s)")
            bad = np.flatnonzero(~finite)
            rows = ", ".join(f"{i} ({u[i]})" for i in bad[:5]) + (", ..." if len(bad) > 5 else "")
            raise ActionError(
                f"{where}: not a finite turn rate (rad/s) in {len(bad)} of {self.n} "
                f"sub-environments: {rows}"
            )
        high = self._u_high[agent]
        return np.clip(u, -high, high)

    # ---- observations ---------------------------------------------------------------
    def observe(self, agents: range | list[int] | None = None) -> list[Array]:
        """Each agent's observation, ``(n, 2 + 4 K)`` (see the module's table)."""
        st = self.stepper
        aircraft = [st.evader, *st.pursuers]
        s = st.batch
        x = [a.x for a in aircraft]
        y = [a.y for a in aircraft]
        vx = [a.speed * a.cos + s.wind_x for a in aircraft]
        vy = [a.speed * a.sin + s.wind_y for a in aircraft]
        if s.paths is not None:
            ox, oy = s.paths.position(st.t)
            ovx, ovy = s.paths.velocity(st.t)
            x += list(ox.T)
            y += list(oy.T)
            vx += list(ovx.T)
            vy += list(ovy.T)
        X, Y, VX, VY = (np.stack(v, axis=1) for v in (x, y, vx, vy))
        out = []
        for a in agents if agents is not None else range(self.n_agents):
            c = aircraft[a].cos[:, None]
            sn = aircraft[a].sin[:, None]
            others = [b for b in range(X.shape[1]) if b != a]

            def frame(dx: Array, dy: Array, c: Array = c, sn: Array = sn) -> tuple[Array, Array]:
                return c * dx + sn * dy, c * dy - sn * dx

            gx, gy = frame((s.goal_x - X[:, a])[:, None], (s.goal_y - Y[:, a])[:, None])
            px, py = frame(X[:, others] - X[:, a, None], Y[:, others] - Y[:, a, None])
            qx, qy = frame(VX[:, others] - VX[:, a, None], VY[:, others] - VY[:, a, None])
            rel = np.stack([px, py, qx, qy], axis=2).reshape(self.n, 4 * len(others))
            out.append(np.concatenate([gx, gy, rel], axis=1))
        return out

    def info(self) -> dict[str, NDArray[Any]]:
        """Per-row info: outcome code (-1 going on), steps, time (s), nearest separation (m)."""
        st = self.stepper
        sep = st.separation
        nearest = sep.min(axis=1) if sep.shape[1] else np.full(self.n, np.inf)
        return {
            "outcome": st.outcome.copy(),
            "steps": st.steps.copy(),
            "t": st.t.copy(),
            "separation": nearest,
        }


__all__ = ["ActionError", "Game", "ScenarioLike", "check_seed", "load_scenario", "seed_words"]

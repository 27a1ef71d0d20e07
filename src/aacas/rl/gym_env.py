"""Gymnasium environments: the evader as the agent against a scenario's pursuers.

:class:`EvaderEnv` (``"aacas/Evader-v0"``) is one episode at a time;
:class:`EvaderVectorEnv` steps ``num_envs`` episodes at once in batched numpy
(``gymnasium.make_vec("aacas/Evader-v0", num_envs=...)``). Both run on
:class:`aacas.rl.game.Game`; ``docs/rl.md`` defines the observation, action, reward
and ends.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import ArrayLike, NDArray

from aacas.rl.game import Game, ScenarioLike, check_seed, seed_words
from aacas.rl.render import (
    RENDER_MODES,
    VECTOR_RENDER_MODES,
    Renderer,
    Window,
    check_render_mode,
)

#: Seeds drawn for a first ``reset()`` without one are below this.
SEED_RANGE = 2**63

Obs = NDArray[Any]


_ENDS = {0: "in a collision", 1: "at the goal", 2: "at the time limit"}


def _window(mode: str | None, name: str, metadata: dict[str, Any]) -> Window | None:
    """The window of ``render_mode="human"``, showing frames at ``render_fps``."""
    if mode != "human":
        return None
    return Window(f"aacas: {name}", float(metadata["render_fps"]))


def _metadata(cls_metadata: dict[str, Any], game: Game) -> dict[str, Any]:
    """The class's metadata with ``render_fps``: one frame a step, in real time (1 / dt)."""
    return {**cls_metadata, "render_fps": 1.0 / game.stepper.dt}


def _spaces(game: Game) -> tuple[spaces.Box, spaces.Box]:
    high = game.observation_high(0)
    u = game.action_high(0)
    obs = spaces.Box(-high, high, dtype=np.float64)
    act = spaces.Box(-u, u, shape=(1,), dtype=np.float64)
    return obs, act


class EvaderEnv(gym.Env[Obs, Obs]):
    """The evader of a scenario as a Gymnasium agent; the pursuers follow their own rules.

    Args:
        scenario: a :class:`aacas.Scenario`, a preset name (``"paper-v1"``) or a TOML
            path; its pursuers (any kinds) are stepped by their components' rules.
        randomize: per-episode numeric field paths with ``(low, high)`` ranges, drawn
            anew each episode from its seed, e.g. ``{"pursuer.x": (0, 20)}``.
        goal_reward: reward on reaching the goal (-).
        collision_reward: reward on a collision (-).
        render_mode: ``None``, ``"rgb_array"`` (:meth:`render` returns a frame) or
            ``"human"`` (a window shows every reset and step; where a display exists).
            With ``"rgb_array"``, :meth:`render` returns an
            ``(H, W, 3)`` uint8 frame of the current state.

    Observation: ``Box(2 + 4 K)`` float64, the goal and the ``K`` other agents
    relative to the evader in its frame (m, m/s). Action: ``Box(1)`` float64, the turn
    rate (rad/s) in ``[-u_max, u_max]`` (``gain * pi`` without a ``u_max``); larger
    finite actions are clipped, anything else (not finite, another shape, not numbers)
    is an :class:`aacas.rl.ActionError`. Reward: progress to the goal over the start
    distance, plus ``goal_reward`` or ``collision_reward`` at the end. Terminated on a collision or
    the goal, truncated at ``t_max``; a step after either is refused until :meth:`reset`.
    """

    metadata: dict[str, Any] = {"render_modes": RENDER_MODES}

    def __init__(
        self,
        scenario: ScenarioLike = "paper-v1",
        *,
        randomize: Mapping[str, Any] | None = None,
        goal_reward: float = 1.0,
        collision_reward: float = -1.0,
        render_mode: str | None = None,
    ) -> None:
        self.render_mode = check_render_mode(render_mode, type(self).__name__)
        self.game = Game(
            scenario,
            1,
            randomize=randomize,
            goal_reward=goal_reward,
            collision_reward=collision_reward,
        )
        self.metadata = _metadata(type(self).metadata, self.game)
        self.observation_space, self.action_space = _spaces(self.game)
        self._seeded = False
        self._ended = False
        self._renderer = Renderer(self.game)
        self._window = _window(self.render_mode, type(self).__name__, self.metadata)

    @property
    def scenario(self) -> Any:
        """The scenario the episodes are drawn from."""
        return self.game.scenario

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Obs, dict[str, Any]]:
        """Start an episode: episode 0 of ``seed``, else the next of the current seed.

        ``seed``: a whole number ``>= 0`` of any size (as Gymnasium takes); one of
        ``2 ** 64`` or more is hashed to 64 bits. ``options`` are not used.

        Raises:
            ConfigError: a seed that is not a whole number ``>= 0``.
        """
        where = f"{type(self).__name__}.reset"
        if seed is not None:
            seed = check_seed(seed, where)
        super().reset(seed=seed)
        if seed is not None:
            self.game.start([0], seeds=seed_words(seed, 1, where))
        elif not self._seeded:
            self.game.start([0], seeds=[int(self.np_random.integers(SEED_RANGE))])
        else:
            self.game.start([0])
        self._seeded = True
        self._ended = False
        self._show()
        return self.game.observe([0])[0][0], _one(self.game.info())

    def step(self, action: ArrayLike) -> tuple[Obs, SupportsFloat, bool, bool, dict[str, Any]]:
        """Advance one step with the evader's turn rate ``action`` (rad/s, shape ``(1,)``).

        Raises:
            ActionError: an action that is not finite numbers of shape ``(1,)``.
            gymnasium.error.ResetNeeded: before the first :meth:`reset`, or after the
                episode has ended (terminated or truncated).
        """
        name = type(self).__name__
        if not self._seeded:
            raise gym.error.ResetNeeded(f"{name}.step: call reset() before step()")
        if self._ended:
            info = self.game.info()
            raise gym.error.ResetNeeded(
                f"{name}.step: the episode ended {_ENDS[int(info['outcome'][0])]} "
                f"(step {int(info['steps'][0])}); call reset() to start the next one"
            )
        u = self.game.clip(0, action, (1,), f"{name}.step: the action of agent 'evader'")
        reward, terminated, truncated, _ = self.game.step([u] + [None] * self.game.n_pursuers)
        self._ended = bool(terminated[0] or truncated[0])
        self._show()
        obs = self.game.observe([0])[0][0]
        return (
            obs,
            float(reward[0]),
            bool(terminated[0]),
            bool(truncated[0]),
            _one(self.game.info()),
        )

    def render(self) -> NDArray[np.uint8] | None:
        """The current state as an ``(H, W, 3)`` uint8 RGB frame (``render_mode="rgb_array"``).

        With ``render_mode="human"`` the window shows it (as every reset and step do)
        and this returns ``None``. Without a render mode it warns and returns ``None``,
        as Gymnasium's own environments do.

        Raises:
            gymnasium.error.ResetNeeded: before the first :meth:`reset`.
        """
        if self.render_mode is None:
            gym.logger.warn(
                f"{type(self).__name__}.render: no render_mode was given; make the "
                'environment with render_mode="rgb_array"'
            )
            return None
        if not self._seeded:
            raise gym.error.ResetNeeded(f"{type(self).__name__}.render: call reset() first")
        if self._window is not None:
            self._window.show(self._renderer.frame(0))
            return None
        return self._renderer.frame(0)

    def _show(self) -> None:
        """``render_mode="human"``: the state now, in the window (every reset and step)."""
        if self._window is not None:
            self._window.show(self._renderer.frame(0))

    def close(self) -> None:
        """Drop the render figure and close the window, if any."""
        self._renderer.close()
        if self._window is not None:
            self._window.close()


def _one(info: dict[str, NDArray[Any]]) -> dict[str, Any]:
    return {k: v[0].item() for k, v in info.items()}


class EvaderVectorEnv(VectorEnv[Obs, Obs, NDArray[Any]]):
    """``num_envs`` evader episodes stepped at once (batched numpy, next-step autoreset).

    Sub-environment ``i`` equals an :class:`EvaderEnv` of the same scenario with the
    ``i``-th value of each override, reset with seed ``seed + i`` (or ``seed[i]``).

    Args:
        num_envs: number of sub-environments.
        scenario: as for :class:`EvaderEnv`.
        overrides: fixed values per sub-environment: a scalar or ``(num_envs,)``
            values per per-episode field path (e.g. one grid cell each).
        randomize: as for :class:`EvaderEnv`.
        goal_reward: as for :class:`EvaderEnv`.
        collision_reward: as for :class:`EvaderEnv`.
        render_mode: ``None`` or ``"rgb_array"``: :meth:`render` returns one frame per
            sub-environment.

    After an episode ends, the next :meth:`step` starts that sub-environment's next
    episode instead (its action is ignored, its reward 0): gymnasium's next-step
    autoreset. Every action is checked, an ignored one included.
    """

    metadata: dict[str, Any] = {
        "render_modes": VECTOR_RENDER_MODES,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int = 1,
        scenario: ScenarioLike = "paper-v1",
        *,
        overrides: Mapping[str, ArrayLike] | None = None,
        randomize: Mapping[str, Any] | None = None,
        goal_reward: float = 1.0,
        collision_reward: float = -1.0,
        render_mode: str | None = None,
    ) -> None:
        self.render_mode = check_render_mode(render_mode, type(self).__name__, VECTOR_RENDER_MODES)
        self.game = Game(scenario, num_envs, overrides, randomize, goal_reward, collision_reward)
        self.metadata = _metadata(type(self).metadata, self.game)
        self.num_envs = self.game.n
        self.single_observation_space, self.single_action_space = _spaces(self.game)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._seeded = False
        self._renderer = Renderer(self.game)

    def reset(
        self,
        *,
        seed: int | Sequence[int] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[Obs, dict[str, Any]]:
        """Start an episode in every sub-environment (seeds ``seed + i``, or ``seed[i]``).

        Seeds are whole numbers ``>= 0`` of any size, as for :meth:`EvaderEnv.reset`.
        ``options`` are not used.

        Raises:
            ConfigError: a seed that is not a whole number ``>= 0``, or a list of
                another length than ``num_envs``.
        """
        rows = np.arange(self.num_envs)
        where = f"{type(self).__name__}.reset"
        seeds: Any = None
        if seed is None:
            if not self._seeded:
                seeds = self.np_random.integers(SEED_RANGE, size=self.num_envs)
        else:
            seeds = seed_words(seed, self.num_envs, where)
            if isinstance(seed, int | np.integer):
                super().reset(seed=int(seed))
        self.game.start(rows, seeds)
        self._seeded = True
        self._autoreset[:] = False
        return self.game.observe([0])[0], _batch_info(self.game.info())

    def step(
        self, actions: ArrayLike
    ) -> tuple[Obs, NDArray[Any], NDArray[Any], NDArray[Any], dict[str, Any]]:
        """Advance every sub-environment one step; ``actions``: ``(num_envs, 1)`` turn rates.

        Raises:
            ActionError: actions that are not finite numbers of shape ``(num_envs, 1)``
                (naming the sub-environments).
            gymnasium.error.ResetNeeded: before the first :meth:`reset`.
        """
        name = type(self).__name__
        if not self._seeded:
            raise gym.error.ResetNeeded(f"{name}.step: call reset() before step()")
        where = f"{name}.step: the actions of agent 'evader'"
        u = self.game.clip(0, actions, (self.num_envs, 1), where)
        reward, terminated, truncated, _ = self.game.step([u] + [None] * self.game.n_pursuers)
        again = np.flatnonzero(self._autoreset)
        if again.size:
            self.game.start(again)
            reward[again] = 0.0
            terminated[again] = False
            truncated[again] = False
        self._autoreset = terminated | truncated
        obs = self.game.observe([0])[0]
        return obs, reward, terminated, truncated, _batch_info(self.game.info())

    def render(self) -> tuple[NDArray[np.uint8], ...] | None:
        """Each sub-environment's current state as an ``(H, W, 3)`` uint8 frame.

        Without a render mode it warns and returns ``None``.

        Raises:
            gymnasium.error.ResetNeeded: before the first :meth:`reset`.
        """
        if self.render_mode is None:
            gym.logger.warn(
                f"{type(self).__name__}.render: no render_mode was given; make the "
                'environment with render_mode="rgb_array"'
            )
            return None
        if not self._seeded:
            raise gym.error.ResetNeeded(f"{type(self).__name__}.render: call reset() first")
        return tuple(self._renderer.frame(i) for i in range(self.num_envs))

    def close_extras(self, **kwargs: Any) -> None:
        """Drop the render figure, if any."""
        self._renderer.close()


def _batch_info(info: dict[str, NDArray[Any]]) -> dict[str, Any]:
    out: dict[str, Any] = dict(info)
    for k, v in info.items():
        out[f"_{k}"] = np.ones(len(v), dtype=bool)
    return out


__all__ = ["EvaderEnv", "EvaderVectorEnv"]

"""A PettingZoo parallel environment: the evader and every pursuer as agents.

Agents ``"evader"``, ``"pursuer_0"``, ``"pursuer_1"``, ... each act by a turn rate
(rad/s, ``Box(1)`` in ``[-u_max, u_max]``, ``gain * pi`` without a ``u_max``) and
observe the goal and the other agents in their own frame (:mod:`aacas.rl.game`). An
agent left out of a step's actions is steered by its own component's rule. The
evader's reward is :class:`aacas.rl.EvaderEnv`'s, each pursuer's its negative; the
episode ends for every agent at once (terminated on a collision or the goal,
truncated at ``t_max``). Actions are checked as in :class:`aacas.rl.EvaderEnv`.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike, NDArray
from pettingzoo import ParallelEnv

from aacas.core.errors import ConfigError
from aacas.rl.game import ActionError, Game, ScenarioLike, check_seed, seed_words
from aacas.rl.render import RENDER_MODES, Renderer, Window, check_render_mode

#: Seeds drawn for a first ``reset()`` without one are below this.
SEED_RANGE = 2**63

Obs = NDArray[np.float64]


class PursuitParallelEnv(ParallelEnv[str, Obs, Obs]):
    """The scenario's evader and pursuers as PettingZoo agents, stepped together.

    Args:
        scenario: a :class:`aacas.Scenario`, a preset name or a TOML path.
        randomize: per-episode numeric field paths with ``(low, high)`` ranges.
        goal_reward: the evader's reward on reaching the goal (-).
        collision_reward: the evader's reward on a collision (-).
        render_mode: ``None``, ``"rgb_array"`` (:meth:`render` returns an
            ``(H, W, 3)`` uint8 frame of the current state) or ``"human"`` (a window
            shows every reset and step; where a display exists).
    """

    metadata: dict[str, Any] = {"name": "aacas_pursuit_v0", "render_modes": RENDER_MODES}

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
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / self.game.stepper.dt}
        self.possible_agents = ["evader"] + [f"pursuer_{j}" for j in range(self.game.n_pursuers)]
        self.agents: list[str] = []
        self._index = {name: i for i, name in enumerate(self.possible_agents)}
        self._obs = {
            name: spaces.Box(-h, h, dtype=np.float64)
            for name, h in zip(
                self.possible_agents,
                (self.game.observation_high(a) for a in range(self.game.n_agents)),
                strict=True,
            )
        }
        self._act = {
            name: spaces.Box(-u, u, shape=(1,), dtype=np.float64)
            for name, u in zip(
                self.possible_agents,
                (self.game.action_high(a) for a in range(self.game.n_agents)),
                strict=True,
            )
        }
        self._rng = np.random.default_rng()
        self._seeded = False
        self._renderer = Renderer(self.game)
        self._window = (
            Window(f"aacas: {type(self).__name__}", float(self.metadata["render_fps"]))
            if self.render_mode == "human"
            else None
        )

    def _agents_text(self) -> str:
        return ", ".join(repr(a) for a in self.possible_agents)

    def _space(self, table: Mapping[str, spaces.Box], agent: str, what: str) -> spaces.Box:
        if not isinstance(agent, str) or agent not in table:
            raise ConfigError(
                f"{type(self).__name__}.{what}: agent = {agent!r}: not an agent of this "
                f"game; the agents are {self._agents_text()}"
            )
        return table[agent]

    @functools.cache  # noqa: B019  (the spaces never change)
    def observation_space(self, agent: str) -> spaces.Box:
        """The agent's observation space (the same object every call).

        Raises:
            ConfigError: an agent that is not in :attr:`possible_agents` (listing them).
        """
        return self._space(self._obs, agent, "observation_space")

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Box:
        """The agent's action space: its turn rate (rad/s).

        Raises:
            ConfigError: an agent that is not in :attr:`possible_agents` (listing them).
        """
        return self._space(self._act, agent, "action_space")

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Obs], dict[str, dict[str, Any]]]:
        """Start an episode: episode 0 of ``seed``, else the next one. ``options`` unused.

        ``seed``: a whole number ``>= 0`` of any size, as for :meth:`aacas.rl.EvaderEnv.reset`.

        Raises:
            ConfigError: a seed that is not a whole number ``>= 0``.
        """
        if seed is not None:
            where = f"{type(self).__name__}.reset"
            self.game.start([0], seeds=seed_words(check_seed(seed, where), 1, where))
        elif not self._seeded:
            self.game.start([0], seeds=[int(self._rng.integers(SEED_RANGE))])
        else:
            self.game.start([0])
        self._seeded = True
        self.agents = list(self.possible_agents)
        self._show()
        return self._observations(), self._infos()

    def step(
        self, actions: Mapping[str, ArrayLike]
    ) -> tuple[
        dict[str, Obs],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        """Advance one step; each acting agent's turn rate (rad/s), the others by their rules.

        Raises:
            ActionError: an agent that is not in the game (listing the agents), or an
                action that is not finite numbers of shape ``(1,)``.
            RuntimeError: before the first :meth:`reset`, or after the episode ended.
        """
        env = type(self).__name__
        if not self.agents:
            if not self._seeded:
                raise RuntimeError(f"{env}.step: call reset() before step()")
            raise RuntimeError(
                f"{env}.step: the episode has ended for every agent; call reset() to start "
                "the next one"
            )
        if not isinstance(actions, Mapping):
            raise ActionError(
                f"{env}.step: actions = {type(actions).__name__}: expected a dict from agent "
                f"name to its action; the agents are {self._agents_text()}"
            )
        commands: list[Any] = [None] * self.game.n_agents
        for name, action in actions.items():
            if not isinstance(name, str) or name not in self._index:
                raise ActionError(
                    f"{env}.step: an action for agent {name!r}, not an agent of this game; "
                    f"the agents are {self._agents_text()}"
                )
            a = self._index[name]
            commands[a] = self.game.clip(
                a, action, (1,), f"{env}.step: the action of agent {name!r}"
            )
        reward, terminated, truncated, _ = self.game.step(commands)
        self._show()
        r = float(reward[0])
        obs, infos = self._observations(), self._infos()
        rewards = {name: (r if name == "evader" else -r) for name in self.agents}
        terms = {name: bool(terminated[0]) for name in self.agents}
        truncs = {name: bool(truncated[0]) for name in self.agents}
        if terminated[0] or truncated[0]:
            self.agents = []
        return obs, rewards, terms, truncs, infos

    def render(self) -> NDArray[np.uint8] | None:
        """The current state as an ``(H, W, 3)`` uint8 RGB frame (``render_mode="rgb_array"``).

        With ``render_mode="human"`` the window shows it (as every reset and step do)
        and this returns ``None``. Without a render mode it warns and returns ``None``.

        Raises:
            RuntimeError: before the first :meth:`reset`.
        """
        if self.render_mode is None:
            from gymnasium import logger

            logger.warn(
                f"{type(self).__name__}.render: no render_mode was given; make the "
                'environment with render_mode="rgb_array"'
            )
            return None
        if not self._seeded:
            raise RuntimeError(f"{type(self).__name__}.render: call reset() first")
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

    def _observations(self) -> dict[str, Obs]:
        obs = self.game.observe(range(self.game.n_agents))
        return {name: obs[self._index[name]][0] for name in self.possible_agents}

    def _infos(self) -> dict[str, dict[str, Any]]:
        info = {k: v[0].item() for k, v in self.game.info().items()}
        return {name: dict(info) for name in self.possible_agents}


def parallel_env(scenario: ScenarioLike = "paper-v1", **kwargs: Any) -> PursuitParallelEnv:
    """A :class:`PursuitParallelEnv` (PettingZoo's usual constructor name), same arguments."""
    return PursuitParallelEnv(scenario, **kwargs)


__all__ = ["PursuitParallelEnv", "parallel_env"]

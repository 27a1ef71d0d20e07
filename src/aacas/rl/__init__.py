"""Reinforcement-learning adapters (``pip install 'aacas[rl]'``): Gymnasium and PettingZoo.

- :class:`EvaderEnv`: the evader as a Gymnasium agent against a scenario's pursuers,
  registered as ``"aacas/Evader-v0"`` when this module is imported;
- :class:`EvaderVectorEnv`: a batch of them stepped at once (Gymnasium's
  ``VectorEnv``; ``gymnasium.make_vec("aacas/Evader-v0", num_envs=...)``);
- :class:`PursuitParallelEnv`: the evader and every pursuer as PettingZoo agents
  (imported on first use).

All run on :class:`aacas.engines.stepper.Stepper`, the numpy engine's step with turn rates
given from outside. ``import aacas`` imports none of this; see ``docs/rl.md``.
"""

from __future__ import annotations

from typing import Any

import gymnasium

from aacas.rl.game import ActionError, Game, load_scenario
from aacas.rl.gym_env import EvaderEnv, EvaderVectorEnv

#: The Gymnasium id of :class:`EvaderEnv`.
EVADER_ID = "aacas/Evader-v0"

if EVADER_ID not in gymnasium.registry:
    gymnasium.register(
        EVADER_ID,
        entry_point="aacas.rl.gym_env:EvaderEnv",
        vector_entry_point="aacas.rl.gym_env:EvaderVectorEnv",
    )


def __getattr__(name: str) -> Any:
    if name in ("PursuitParallelEnv", "parallel_env"):
        from aacas.rl import pettingzoo_env

        return getattr(pettingzoo_env, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "EVADER_ID",
    "ActionError",
    "EvaderEnv",
    "EvaderVectorEnv",
    "Game",
    "PursuitParallelEnv",
    "load_scenario",
    "parallel_env",
]

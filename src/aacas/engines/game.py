"""The game's public entry points, in one place: batches, engines, outcomes.

- :class:`GameSetup` (:mod:`aacas.scenario.setup`): a batch of episodes as arrays;
- :func:`simulate` and :func:`record` (:mod:`aacas.engines`): run a batch on an
  engine, or keep its trajectories;
- :class:`Outcome`, :class:`Outcomes` (:mod:`aacas.core.schema`): the results;
- :func:`clock_table`, :func:`step_count_limit` (:mod:`aacas.engines.batch`): the clock.

The rules of the game (step order, end checks) are described in
:mod:`aacas.engines.numpy` and :mod:`aacas.engines.batch`.
"""

from __future__ import annotations

from aacas.core.schema import Outcome, Outcomes
from aacas.engines import (
    ENGINES,
    Trajectories,
    choose,
    numba_available,
    record,
    resolve,
    simulate,
)
from aacas.engines.batch import clock_table, step_count_limit
from aacas.engines.numpy import DEFAULT_CHUNK
from aacas.scenario.setup import GameSetup

#: The former name of :func:`aacas.engines.resolve`.
resolve_engine = resolve

__all__ = [
    "DEFAULT_CHUNK",
    "ENGINES",
    "GameSetup",
    "Outcome",
    "Outcomes",
    "Trajectories",
    "choose",
    "clock_table",
    "numba_available",
    "record",
    "resolve",
    "resolve_engine",
    "simulate",
    "step_count_limit",
]

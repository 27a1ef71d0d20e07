"""The estimated game: latent points as engine batches, and each episode's failure margin.

The margin of an episode is a number that is ``<= 0`` exactly where it failed:

- ``failure = "collision"``: ``min_separation - collision_radius`` (m), where the episode
  ended in a collision (at most 0) and elsewhere at least the smallest positive float
  (an episode that touched the radius without a collision, under the scenario's
  ``separation < radius`` rule, is not a failure);
- ``failure = "loss_of_well_clear"`` (needs ``[well_clear]``): ``-lowc_duration`` (s,
  at most 0) where the episode lost well clear, else ``min_separation - DTHR`` (m, then
  positive: a sampled separation at or inside DTHR is a loss of well clear).

Each latent point's nuisance id keys the episode's random streams (sensor noise,
dropouts, turbulence): the episode runs as episode 0 of seed ``scenario.seed + id``, so
one point with one id replays to the same bits alone (``aacas simulate`` of its
scenario), in any batch, on any number of workers.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from aacas.core.errors import ConfigError
from aacas.core.schema import Outcomes
from aacas.scenario.models import Scenario
from aacas.studies.estimate.encounter import Encounter

Failure = Literal["collision", "loss_of_well_clear"]
_TINY = float(np.nextafter(0.0, 1.0))


@dataclass(frozen=True)
class EncounterProblem:
    """A scenario, an encounter distribution over it and the failure estimated.

    Attributes:
        scenario: the game (its static fields apply to every episode).
        encounter: the distribution of the drawn fields.
        failure: ``collision`` or ``loss_of_well_clear``.
        engine: the engine (``auto``, ``numba``, ``numpy``).
        workers: CPUs for each batch.
        batch: the most episodes simulated in one engine call.
        simulated: counts the episodes simulated (updated in place).
    """

    scenario: Scenario
    encounter: Encounter
    failure: Failure = "collision"
    engine: str = "auto"
    workers: int = 1
    batch: int = 65_536
    simulated: list[int] = field(default_factory=lambda: [0])

    def __post_init__(self) -> None:
        if self.failure not in ("collision", "loss_of_well_clear"):
            raise ConfigError(
                f"estimate.failure = {self.failure!r}: expected collision or loss_of_well_clear"
            )
        if self.failure == "loss_of_well_clear" and self.scenario.well_clear is None:
            raise ConfigError(
                "estimate.failure = 'loss_of_well_clear' needs the DAA metrics: add "
                "[well_clear] (empty for the defaults) to the scenario"
            )
        if self.batch < 1:
            raise ConfigError(f"estimate.batch = {self.batch}: expected a whole number >= 1")
        self.encounter.check(self.scenario)

    @property
    def dim(self) -> int:
        """The latent dimension."""
        return self.encounter.dim

    def margin(self, z: NDArray[np.float64], ids: NDArray[np.int64]) -> NDArray[np.float64]:
        """The failure margin of each latent point ``z`` ``(n, dim)`` with nuisance ids ``(n,)``."""
        z = np.asarray(z, dtype=float).reshape(-1, self.dim)
        ids = np.asarray(ids, dtype=np.int64)
        out = np.empty(len(z))
        for start in range(0, len(z), self.batch):
            part = slice(start, start + self.batch)
            out[part] = self._margins(z[part], ids[part])
        return out

    def _margins(self, z: NDArray[np.float64], ids: NDArray[np.int64]) -> NDArray[np.float64]:
        from aacas.engines import simulate
        from aacas.scenario.build import build_setup

        n = len(z)
        over = self.encounter.overrides(self.scenario, z)
        over["seed"] = self.scenario.seed + ids
        setup = build_setup(self.scenario, over, n, np.zeros(n, dtype=np.int64))
        out = simulate(setup, engine=self.engine, workers=self.workers)
        self.simulated[0] += n
        return margins(out, self.scenario, self.failure)

    def replay(self, z: NDArray[np.float64], id: int) -> Scenario:
        """The scenario of one latent point and nuisance id: it replays that episode alone."""
        over = self.encounter.overrides(self.scenario, np.asarray(z, dtype=float).reshape(1, -1))
        values: dict[str, object] = {k: float(v[0]) for k, v in over.items()}
        values["seed"] = self.scenario.seed + int(id)
        return self.scenario.with_values(values)


def margins(out: Outcomes, scenario: Scenario, failure: Failure) -> NDArray[np.float64]:
    """The failure margins of a batch's outcomes (see the module docstring)."""
    sep = np.asarray(out.min_separation, dtype=np.float64)
    if failure == "collision":
        m = sep - scenario.collision_radius
        hit = np.asarray(out.collided, dtype=np.bool_)
        return np.where(hit, np.minimum(m, 0.0), np.maximum(m, _TINY))
    assert scenario.well_clear is not None
    lost = ~np.isnan(np.asarray(out.lowc_time, dtype=np.float64))
    dur = np.asarray(out.lowc_duration, dtype=np.float64)
    clear = np.maximum(sep - scenario.well_clear.distance, _TINY)
    return np.where(lost, -dur, clear)


MarginFn = Callable[[NDArray[np.float64], NDArray[np.int64]], NDArray[np.float64]]

"""The ``[falsify]`` table: method, budget, the method's options, the search spaces."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Literal

from pydantic import BaseModel, Field, ValidationError, model_validator

from aacas.components.disturbances.sequence import agent_index
from aacas.core.errors import ConfigError
from aacas.core.units import MAX_ENTRIES, STRICT, Positive, Rate
from aacas.scenario.models import format_validation_error
from aacas.scenario.paths import canonical, parse_path

Method = Literal["ce", "cmaes", "random"]
#: The most simulations of one search, and the largest population.
MAX_BUDGET = 10**8
MAX_POPULATION = 10**6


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

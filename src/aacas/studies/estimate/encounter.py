"""Encounter distributions: the uncertain start geometry as a map from latent normals.

Every uncertain number of an encounter is a function of one latent standard normal
``z_k`` (the estimators work in that space, where the density is ``N(0, I)``):

==============  ==========================  ====================================
``dist``        parameters                  value of ``z``
==============  ==========================  ====================================
``normal``      ``mean``, ``std``           ``mean + std z``
``uniform``     ``low``, ``high``           ``low + (high - low) Phi(z)``
``lognormal``   ``median``, ``sigma``       ``median exp(sigma z)``
==============  ==========================  ====================================

A variable is either a scenario field path (``pursuer.x``, ``pursuers[0].rates[2]``,
``evader.speed``) or one of the four closest-point-of-approach (CPA) numbers of the
intruder (``pursuers[0]``) relative to the evader's nominal straight flight, which set
the intruder's start ``x``, ``y``, ``heading`` and ``speed``:

- ``t_cpa`` (s): when the two would pass closest, each flying straight at its speed;
- ``miss_distance`` (m): the signed distance between them then (positive: the intruder
  passes on the left of the relative velocity);
- ``relative_heading`` (rad): the intruder's heading minus the evader's;
- ``intruder_speed`` (m/s).

With ``e0`` and ``v_e`` the evader's start and velocity, ``v_i`` the intruder's and
``w = v_i - v_e``, the intruder is at ``e(t_cpa) + m n`` at ``t_cpa`` with ``n = (-w_y,
w_x) / |w|`` (the relative position is then normal to ``w``, so that is the CPA), and
starts at ``e0 + v_e t_cpa + m n - v_i t_cpa``. A constant wind moves both alike and
changes no relative geometry. Where ``w = 0`` the normal is that of the evader's heading.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Annotated, Any, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, Field, ValidationError, model_validator

from aacas.core.errors import ConfigError
from aacas.core.units import STRICT, Positive
from aacas.scenario.fields import field_spec
from aacas.scenario.models import Scenario, format_validation_error
from aacas.scenario.paths import canonical

#: The CPA numbers that place the intruder, ``pursuers[0]``.
GEOMETRY: tuple[str, ...] = ("t_cpa", "miss_distance", "relative_heading", "intruder_speed")
_LOG_2PI = math.log(2.0 * math.pi)


def _phi(z: NDArray[np.float64]) -> NDArray[np.float64]:
    """The standard normal CDF, elementwise (scipy's ``ndtr``, exact in the lower tail)."""
    from scipy.special import ndtr

    return np.asarray(ndtr(z), dtype=float)


class Normal(BaseModel):
    """A normal variable: ``mean + std z``."""

    model_config = STRICT

    dist: Literal["normal"] = "normal"
    mean: float = Field(description="mean (the field's units)")
    std: Positive = Field(description="standard deviation (the field's units)")

    def value(self, z: NDArray[np.float64]) -> NDArray[np.float64]:
        """The variable's values for latent normals ``z``."""
        return self.mean + self.std * z

    def log_jacobian(self, z: NDArray[np.float64], x: NDArray[np.float64]) -> NDArray[np.float64]:
        """``log |dx/dz|``: the physical log density is ``log phi(z) - log |dx/dz|``."""
        return np.full_like(z, math.log(self.std))


class Uniform(BaseModel):
    """A uniform variable on ``[low, high]``: ``low + (high - low) Phi(z)``."""

    model_config = STRICT

    dist: Literal["uniform"] = "uniform"
    low: float = Field(description="lower end (the field's units)")
    high: float = Field(description="upper end (the field's units)")

    @model_validator(mode="after")
    def _ordered(self) -> Uniform:
        if not self.high > self.low:
            raise ValueError(f"high ({self.high}) must be above low ({self.low})")
        return self

    def value(self, z: NDArray[np.float64]) -> NDArray[np.float64]:
        """The variable's values for latent normals ``z``."""
        return np.clip(self.low + (self.high - self.low) * _phi(z), self.low, self.high)

    def log_jacobian(self, z: NDArray[np.float64], x: NDArray[np.float64]) -> NDArray[np.float64]:
        """``log |dx/dz| = log (high - low) + log phi(z)``."""
        return math.log(self.high - self.low) - 0.5 * z * z - 0.5 * _LOG_2PI


class LogNormal(BaseModel):
    """A log-normal variable: ``median exp(sigma z)``."""

    model_config = STRICT

    dist: Literal["lognormal"] = "lognormal"
    median: Positive = Field(description="median (the field's units)")
    sigma: Positive = Field(description="standard deviation of the log (-)")

    def value(self, z: NDArray[np.float64]) -> NDArray[np.float64]:
        """The variable's values for latent normals ``z``."""
        return self.median * np.exp(self.sigma * z)

    def log_jacobian(self, z: NDArray[np.float64], x: NDArray[np.float64]) -> NDArray[np.float64]:
        """``log |dx/dz| = log (sigma x)``."""
        return np.log(self.sigma * x)


Distribution = Annotated[Normal | Uniform | LogNormal, Field(discriminator="dist")]

#: The shipped encounter distributions (``preset = NAME``); docs/probability.md gives
#: the reason for each number.
PRESETS: dict[str, dict[str, Any]] = {
    # Uncorrelated small-UAS encounters on the paper's 20 m leg (0, 0) -> (20, 0) at 4 m/s:
    # a non-cooperative intruder placed by its CPA, flying three random turn-rate segments.
    "uncorrelated-suas": {
        "t_cpa": {"dist": "uniform", "low": 1.0, "high": 4.0},
        "miss_distance": {"dist": "normal", "mean": 0.0, "std": 10.0},
        "relative_heading": {"dist": "uniform", "low": 0.0, "high": 2.0 * math.pi},
        "intruder_speed": {"dist": "lognormal", "median": 4.0, "sigma": 0.25},
        "pursuers[0].rates[0]": {"dist": "normal", "mean": 0.0, "std": 0.3},
        "pursuers[0].rates[1]": {"dist": "normal", "mean": 0.0, "std": 0.3},
        "pursuers[0].rates[2]": {"dist": "normal", "mean": 0.0, "std": 0.3},
    },
    # The paper's position grid (Fig. 8) as a distribution: the pursuer's start uniform
    # on [0, 20] x [-10, 10] m.
    "paper-grid": {
        "pursuers[0].x": {"dist": "uniform", "low": 0.0, "high": 20.0},
        "pursuers[0].y": {"dist": "uniform", "low": -10.0, "high": 10.0},
    },
}


class Encounter(BaseModel):
    """A distribution over encounters: each variable fixed or drawn (``[estimate.encounter]``).

    ``variables`` maps a field path or a CPA name (:data:`GEOMETRY`) to a number (fixed)
    or a distribution table (``{ dist = "normal", mean = 0, std = 5 }``). Give all four
    CPA names or none.
    """

    model_config = STRICT

    preset: Literal["uncorrelated-suas", "paper-grid"] | None = Field(
        None, description="a shipped distribution that ``variables`` extend or override"
    )
    variables: dict[str, float | Distribution] = Field(
        default_factory=dict, description="each variable: a fixed number or a distribution"
    )

    @model_validator(mode="before")
    @classmethod
    def _expand_preset(cls, data: Any) -> Any:
        if isinstance(data, Mapping) and isinstance(data.get("preset"), str):
            base = PRESETS.get(data["preset"])
            if base is not None:
                own = data.get("variables") or {}
                if isinstance(own, Mapping):
                    return {**data, "variables": {**base, **own}}
        return data

    @model_validator(mode="after")
    def _geometry_whole(self) -> Encounter:
        given = [g for g in GEOMETRY if g in self.variables]
        if given and len(given) != len(GEOMETRY):
            missing = [g for g in GEOMETRY if g not in self.variables]
            raise ValueError(
                f"variables: {', '.join(given)} given without {', '.join(missing)} "
                "(the CPA geometry needs all four)"
            )
        t = self.variables.get("t_cpa")
        if isinstance(t, float | int) and t < 0:
            raise ValueError(f"variables.t_cpa = {t}: expected a time >= 0 (s)")
        return self

    @classmethod
    def from_table(cls, table: Mapping[str, Any], where: str = "estimate.encounter") -> Encounter:
        """The table validated, errors as a :class:`ConfigError` naming the field."""
        try:
            return cls.model_validate(dict(table))
        except ValidationError as err:
            raise ConfigError(format_validation_error(err, where, cls)) from None

    @property
    def random(self) -> tuple[str, ...]:
        """The drawn variables, in order: latent dimension ``k`` is the ``k``-th."""
        return tuple(k for k, v in self.variables.items() if not isinstance(v, float | int))

    @property
    def dim(self) -> int:
        """The latent dimension."""
        return len(self.random)

    @property
    def cpa(self) -> bool:
        """Whether the intruder is placed by the CPA geometry."""
        return "t_cpa" in self.variables

    def check(self, scenario: Scenario) -> None:
        """Every field path is a per-episode number of ``scenario``; the CPA has its intruder.

        Raises:
            ConfigError: naming the variable.
        """
        placed = {"pursuers[0].x", "pursuers[0].y", "pursuers[0].heading", "pursuers[0].speed"}
        seen: dict[str, str] = {}
        for name in self.variables:
            if name in GEOMETRY:
                continue
            key = canonical(name)
            if key in seen:
                raise ConfigError(
                    f"estimate.encounter.variables: {seen[key]!r} and {name!r} are one field"
                )
            seen[key] = name
            spec = field_spec(name, scenario)
            if spec.categorical or not spec.per_episode:
                raise ConfigError(
                    f"estimate.encounter.variables.{name}: not a per-episode number "
                    "(a distribution needs one)"
                )
            if self.cpa and canonical(name) in placed:
                raise ConfigError(
                    f"estimate.encounter.variables.{name}: the CPA geometry sets it "
                    "(drop one of the two)"
                )
        if self.cpa and not scenario.active_pursuers:
            raise ConfigError("estimate.encounter: the CPA geometry needs a pursuer (the intruder)")

    def values(self, z: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        """Each variable's values for latent points ``z`` ``(n, dim)``, fixed ones as ``(n,)``."""
        n = z.shape[0]
        drawn = dict(zip(self.random, z.T, strict=True))
        out: dict[str, NDArray[np.float64]] = {}
        for name, dist in self.variables.items():
            if isinstance(dist, float | int):
                out[name] = np.full(n, float(dist))
            else:
                out[name] = dist.value(np.asarray(drawn[name], dtype=float))
        return out

    def overrides(self, scenario: Scenario, z: NDArray[np.float64]) -> dict[str, np.ndarray]:
        """Per-episode scenario fields for latent points ``z`` ``(n, dim)``."""
        vals = self.values(z)
        over = {canonical(k): v for k, v in vals.items() if k not in GEOMETRY}
        if self.cpa:
            over.update(self._place(scenario, vals, over))
        return over

    def _place(
        self, scenario: Scenario, vals: Mapping[str, np.ndarray], over: Mapping[str, np.ndarray]
    ) -> dict[str, np.ndarray]:
        n = len(vals["t_cpa"])
        ev = scenario.evader

        def field(path: str, default: float) -> np.ndarray:
            return np.asarray(over.get(path, np.full(n, default)), dtype=float)

        ex, ey = field("evader.x", ev.x), field("evader.y", ev.y)
        eh, es = field("evader.heading", ev.heading), field("evader.speed", ev.speed)
        t, m = vals["t_cpa"], vals["miss_distance"]
        ih, vi = eh + vals["relative_heading"], vals["intruder_speed"]
        vex, vey = es * np.cos(eh), es * np.sin(eh)
        vix, viy = vi * np.cos(ih), vi * np.sin(ih)
        wx, wy = vix - vex, viy - vey
        w = np.hypot(wx, wy)
        still = w == 0.0
        safe = np.where(still, 1.0, w)
        nx = np.where(still, -np.sin(eh), -wy / safe)
        ny = np.where(still, np.cos(eh), wx / safe)
        heading = np.angle(np.exp(1j * ih))
        return {
            "pursuers[0].x": ex + vex * t + m * nx - vix * t,
            "pursuers[0].y": ey + vey * t + m * ny - viy * t,
            "pursuers[0].heading": heading,
            "pursuers[0].speed": vi,
        }

    def log_density(self, z: NDArray[np.float64]) -> NDArray[np.float64]:
        """The latent log density ``log N(z; 0, I)`` of points ``z`` ``(n, dim)``."""
        z = np.atleast_2d(np.asarray(z, dtype=float))
        return -0.5 * np.sum(z * z, axis=1) - 0.5 * z.shape[1] * _LOG_2PI

    def physical_log_density(self, z: NDArray[np.float64]) -> NDArray[np.float64]:
        """The log density of the drawn variables' values (their own units) at ``z``."""
        z = np.atleast_2d(np.asarray(z, dtype=float))
        vals = self.values(z)
        total = -0.5 * np.sum(z * z, axis=1) - 0.5 * z.shape[1] * _LOG_2PI
        for k, name in enumerate(self.random):
            dist = self.variables[name]
            assert not isinstance(dist, float | int)
            total = total - dist.log_jacobian(z[:, k], vals[name])
        return total

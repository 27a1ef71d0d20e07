"""Validated scenario configuration (pydantic) and the paper presets.

A :class:`Scenario` describes one episode: the evader, its planner, the pursuer,
scripted obstacles and the game's clock and end conditions. Configs reject unknown
keys, NaN and infinities, and name the field in every error. Units are SI (m, s,
rad, m/s, rad/s).

Presets:

- ``paper-v1``: the original code that produced Table I and Figs. 5-8, 10-13
  (unbounded turn rate, lead factor 0.5, V1 adaptive rules).
- ``paper-v2``: the later code behind Fig. 9 (evader turn rate clipped to
  ``u_max = 2``, pursuer unclipped, lead factor 0.4, V2 adaptive rules).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from dataclasses import replace
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from aacas.errors import ConfigError
from aacas.evaders import AacasParams
from aacas.fields import CONVERGENCE_LAWS, RADIUS_LAWS, RADIUS_LAWS_NEEDING_U_MAX
from aacas.game import GameSetup, initial_pursuer_heading
from aacas.kinematics import Unicycle
from aacas.obstacles import PolynomialPaths

Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]
Variant = Literal["original", "convergence", "radius", "both"]
Rules = Literal["v1", "v2"]
RadiusLawName = Literal["constant", "v1", "v2", "eqn7", "eqn8"]
ConvergenceLawName = Literal["constant", "v1", "v2", "eqn9"]

VARIANTS: tuple[str, ...] = ("original", "convergence", "radius", "both")

_STRICT = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


def variant_laws(
    variant: str, rules: str, radius_law: str | None = None, convergence_law: str | None = None
) -> tuple[str, str]:
    """(radius law, convergence law) of a variant under a code version's rules.

    ``original`` uses constant laws, ``convergence`` the rules' convergence law,
    ``radius`` the rules' radius law, ``both`` both; explicit laws override.
    """
    radius = rules if variant in ("radius", "both") else "constant"
    convergence = rules if variant in ("convergence", "both") else "constant"
    return radius_law or radius, convergence_law or convergence


class EvaderConfig(BaseModel):
    """The AACAS evader: start state, goal, heading controller and planner parameters."""

    model_config = _STRICT

    x: float = Field(0.0, description="start x (m)")
    y: float = Field(0.0, description="start y (m)")
    heading: float = Field(0.0, description="start heading (rad)")
    speed: Positive = Field(4.0, description="constant speed, also the planner's vmax (m/s)")
    goal_x: float = Field(20.0, description="goal x (m)")
    goal_y: float = Field(0.0, description="goal y (m)")
    gain: Positive = Field(2.0, description="heading-controller gain (1/s)")
    u_max: Positive | None = Field(None, description="turn-rate bound (rad/s); none = unbounded")
    variant: Variant = Field("original", description="AACAS variant")
    rules: Rules = Field("v1", description="which code version's adaptive rules the variant uses")
    radius_law: RadiusLawName | None = Field(None, description="override the variant's radius law")
    convergence_law: ConvergenceLawName | None = Field(
        None, description="override the variant's convergence law"
    )
    r_min: Positive = Field(5.0, description="minimum / constant safety radius (m)")
    k_conv: NonNegative = Field(0.01, description="constant convergence gain")
    velocity_avoid_mod: float = Field(1.75, description="lateral-velocity weight of the prediction")
    ignore_behind: float = Field(-1.5, description="ignore obstacles with forward <= this (m)")
    orbit_change_wait: NonNegative = Field(0.1, description="wait before a new orbit decision (s)")
    refresh_last_close: bool = Field(
        True,
        description="refresh the last-close time on every close step (original) or only "
        "when a decision is made",
    )

    @property
    def laws(self) -> tuple[str, str]:
        """The (radius law, convergence law) in effect."""
        return variant_laws(self.variant, self.rules, self.radius_law, self.convergence_law)

    @model_validator(mode="after")
    def _u_max_for_law(self) -> EvaderConfig:
        radius = self.laws[0]
        if radius in RADIUS_LAWS_NEEDING_U_MAX and self.u_max is None:
            raise ValueError(
                f"radius law {radius!r} (variant {self.variant!r}, rules {self.rules!r}) needs "
                "evader.u_max to be set"
            )
        return self


class PursuerConfig(BaseModel):
    """The adversarial lead-point pursuer."""

    model_config = _STRICT

    enabled: bool = Field(True, description="false: a game without a pursuer")
    x: float = Field(10.0, description="start x (m)")
    y: float = Field(0.0, description="start y (m)")
    heading: float | Literal["aim"] = Field(
        "aim", description="start heading (rad), or 'aim' to point at the initial aim point"
    )
    speed: Positive = Field(4.0, description="constant speed (m/s)")
    lead: NonNegative = Field(0.5, description="lead factor: aim lead * distance ahead")
    gain: Positive = Field(2.0, description="heading-controller gain (1/s)")
    u_max: Positive | None = Field(None, description="turn-rate bound (rad/s); none = unbounded")


class ObstacleConfig(BaseModel):
    """A scripted obstacle on the path ``p(t) = c0 + c1 t + c2 t^2`` (m)."""

    model_config = _STRICT

    path: list[tuple[float, float]] = Field(
        min_length=1, max_length=3, description="coefficients [[c0x, c0y], [c1x, c1y], [c2x, c2y]]"
    )


class Scenario(BaseModel):
    """One episode of the game."""

    model_config = _STRICT

    dt: Positive = Field(0.01, description="Euler step (s)")
    t_max: Positive = Field(15.0, description="time limit (s); a time-out counts as success")
    collision_radius: Positive = Field(2.0, description="collision when separation < this (m)")
    goal_radius: Positive = Field(1.0, description="goal reached when distance < this (m)")
    collision_check: Literal["endpoint", "swept"] = Field(
        "endpoint", description="test separations at step ends only (original) or also within steps"
    )
    evader: EvaderConfig = EvaderConfig()
    pursuer: PursuerConfig = PursuerConfig()
    obstacles: list[ObstacleConfig] = Field(default_factory=list)

    @model_validator(mode="after")
    def _step_fits(self) -> Scenario:
        if self.dt > self.t_max:
            raise ValueError(f"dt ({self.dt}) is longer than t_max ({self.t_max})")
        return self

    # ---- construction helpers -------------------------------------------------------
    @classmethod
    def from_dict(cls, data: Mapping[str, Any], base: Scenario | None = None) -> Scenario:
        """Validate ``data`` (nested dict) on top of ``base``; errors raise :class:`ConfigError`."""
        merged = _deep_merge(base.model_dump() if base is not None else {}, data)
        try:
            return cls.model_validate(merged)
        except ValidationError as exc:
            raise ConfigError(format_validation_error(exc)) from None

    def with_values(self, values: Mapping[str, Any]) -> Scenario:
        """A copy with dotted-path fields set, e.g. ``{"pursuer.x": 3.0}``, validated."""
        nested: dict[str, Any] = {}
        for path, value in values.items():
            check_field(path)
            _set_path(nested, path.split("."), value)
        return Scenario.from_dict(nested, base=self)

    def get(self, path: str) -> Any:
        """The value at a dotted path, e.g. ``"evader.speed"``."""
        check_field(path)
        obj: Any = self
        for part in path.split("."):
            obj = getattr(obj, part)
        return obj


def _deep_merge(base: dict[str, Any], update: Mapping[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(base)
    for key, value in update.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), dict):
            out[key] = _deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def _set_path(target: dict[str, Any], parts: list[str], value: Any) -> None:
    for part in parts[:-1]:
        target = target.setdefault(part, {})
    target[parts[-1]] = value


def format_validation_error(exc: ValidationError) -> str:
    """One line per problem: ``field.path = value: message``."""
    lines = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"]) or "config"
        msg = err["msg"].removeprefix("Value error, ")
        if err["type"] == "extra_forbidden":
            lines.append(f"{loc}: unknown key")
        elif err["type"] == "missing":
            lines.append(f"{loc}: missing")
        elif "input" in err and not isinstance(err["input"], dict):
            lines.append(f"{loc} = {err['input']!r}: {msg}")
        else:
            lines.append(f"{loc}: {msg}")
    return "; ".join(lines)


# ---- fields: which can vary per episode ------------------------------------------------
#: Scalar fields that may differ between the episodes of one batch (swept as arrays).
PER_EPISODE_FIELDS: tuple[str, ...] = (
    "t_max",
    "collision_radius",
    "goal_radius",
    *(
        f"evader.{f}"
        for f in (
            "x",
            "y",
            "heading",
            "speed",
            "goal_x",
            "goal_y",
            "gain",
            "u_max",
            "variant",
            "rules",
            "radius_law",
            "convergence_law",
            "r_min",
            "k_conv",
            "velocity_avoid_mod",
            "ignore_behind",
            "orbit_change_wait",
            "refresh_last_close",
        )
    ),
    *(f"pursuer.{f}" for f in ("x", "y", "heading", "speed", "lead", "gain", "u_max")),
)
#: Fields shared by a whole batch; sweeping them runs one batch per value.
STATIC_FIELDS: tuple[str, ...] = ("dt", "collision_check", "pursuer.enabled")
SWEEPABLE_FIELDS: tuple[str, ...] = STATIC_FIELDS + PER_EPISODE_FIELDS
#: Per-episode fields whose values are names or flags rather than numbers.
CATEGORICAL_FIELDS = frozenset(
    {
        "evader.variant",
        "evader.rules",
        "evader.radius_law",
        "evader.convergence_law",
        "evader.refresh_last_close",
    }
)


def check_field(path: str) -> None:
    """Raise :class:`ConfigError` unless ``path`` names a scalar scenario field."""
    if path not in SWEEPABLE_FIELDS:
        raise ConfigError(
            f"unknown scenario field {path!r}; fields are: {', '.join(SWEEPABLE_FIELDS)}"
        )


def _optional(value: Any, none: float) -> float:
    return none if value is None or value == "aim" else float(value)


def _laws(
    variant: np.ndarray, rules: np.ndarray, radius: np.ndarray, convergence: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per-episode (radius law, convergence law) names from the variant and overrides."""
    factors = [
        np.unique(c.astype(str), return_inverse=True) for c in (variant, rules, radius, convergence)
    ]
    shape = tuple(len(u) for u, _ in factors)
    combined = np.ravel_multi_index(tuple(i for _, i in factors), shape)
    keys, inverse = np.unique(combined, return_inverse=True)
    out_r = np.empty(len(keys), dtype=object)
    out_c = np.empty(len(keys), dtype=object)
    for i, key in enumerate(keys):
        v, ru, r, c = (
            str(u[j]) for (u, _), j in zip(factors, np.unravel_index(key, shape), strict=True)
        )
        out_r[i], out_c[i] = variant_laws(
            v, ru, None if r == "None" else r, None if c == "None" else c
        )
    return out_r[inverse], out_c[inverse]


def _coefficients(
    names: np.ndarray, registry: Mapping[str, Any], *args: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    a = np.empty(len(names))
    b = np.empty(len(names))
    for name in np.unique(names.astype(str)):
        rows = names == name
        ca, cb = registry[str(name)](*(x[rows] for x in args))
        a[rows] = ca
        b[rows] = cb
    return a, b


def build_setup(
    scenario: Scenario, overrides: Mapping[str, np.ndarray] | None = None, n: int | None = None
) -> GameSetup:
    """Arrays for a batch of ``n`` episodes of ``scenario``, fields overridden per episode.

    Args:
        scenario: the base scenario (its static fields apply to the whole batch).
        overrides: per-episode values, ``(n,)`` arrays keyed by fields of
            :data:`PER_EPISODE_FIELDS`; NaN in ``pursuer.heading`` means 'aim',
            ``inf`` in a ``u_max`` means unbounded; names and flags as object arrays.
        n: batch size (default: the overrides' length, else 1).
    """
    overrides = dict(overrides or {})
    for path in overrides:
        if path not in PER_EPISODE_FIELDS:
            raise ConfigError(f"{path!r} cannot vary within a batch")
    if n is None:
        n = len(next(iter(overrides.values()))) if overrides else 1

    def col(path: str, none: float = math.nan) -> np.ndarray:
        if path in overrides:
            return np.array(np.broadcast_to(np.asarray(overrides[path], dtype=float), (n,)))
        return np.full(n, _optional(scenario.get(path), none))

    def names(path: str) -> np.ndarray:
        if path in overrides:
            return np.array(np.broadcast_to(np.asarray(overrides[path], dtype=object), (n,)))
        return np.full(n, scenario.get(path), dtype=object)

    evader = Unicycle.at(
        col("evader.x"), col("evader.y"), col("evader.heading"), col("evader.speed")
    )
    evader_u_max = col("evader.u_max", math.inf)
    radius_law, convergence_law = _laws(
        names("evader.variant"),
        names("evader.rules"),
        names("evader.radius_law"),
        names("evader.convergence_law"),
    )
    missing = np.isin(radius_law.astype(str), list(RADIUS_LAWS_NEEDING_U_MAX)) & ~np.isfinite(
        evader_u_max
    )
    if missing.any():
        law = radius_law[np.argmax(missing)]
        raise ConfigError(f"radius law {law!r} needs evader.u_max to be set")
    floor, mult = _coefficients(radius_law, RADIUS_LAWS, col("evader.r_min"), evader_u_max)
    k0, k1 = _coefficients(convergence_law, CONVERGENCE_LAWS, col("evader.k_conv"))
    planner = AacasParams(
        radius_floor=floor,
        radius_mult=mult,
        conv_k0=k0,
        conv_k1=k1,
        velocity_avoid_mod=col("evader.velocity_avoid_mod"),
        ignore_behind=col("evader.ignore_behind"),
        orbit_change_wait=col("evader.orbit_change_wait"),
        refresh_last_close=names("evader.refresh_last_close").astype(bool),
    )
    pursuer = None
    if scenario.pursuer.enabled:
        heading = col("pursuer.heading")
        pursuer = Unicycle.at(
            col("pursuer.x"), col("pursuer.y"), np.nan_to_num(heading), col("pursuer.speed")
        )
    paths = None
    if scenario.obstacles:
        degree = max(len(o.path) for o in scenario.obstacles)
        coeffs = np.zeros((len(scenario.obstacles), degree, 2))
        for i, o in enumerate(scenario.obstacles):
            coeffs[i, : len(o.path)] = o.path
        paths = PolynomialPaths(np.array(np.broadcast_to(coeffs, (n, *coeffs.shape))))
    setup = GameSetup(
        evader=evader,
        goal_x=col("evader.goal_x"),
        goal_y=col("evader.goal_y"),
        evader_gain=col("evader.gain"),
        evader_u_max=evader_u_max,
        planner=planner,
        pursuer=pursuer,
        pursuer_lead=col("pursuer.lead"),
        pursuer_gain=col("pursuer.gain"),
        pursuer_u_max=col("pursuer.u_max", math.inf),
        paths=paths,
        collision_radius=col("collision_radius"),
        goal_radius=col("goal_radius"),
        t_max=col("t_max"),
        dt=scenario.dt,
        swept=scenario.collision_check == "swept",
    )
    if pursuer is not None:
        aim = np.isnan(heading)
        if aim.any():
            heading[aim] = initial_pursuer_heading(setup)[aim]
            setup = replace(
                setup, pursuer=Unicycle.at(pursuer.x, pursuer.y, heading, pursuer.speed)
            )
    return setup


# ---- presets -----------------------------------------------------------------------------
def _paper_v1() -> Scenario:
    return Scenario()


def _paper_v2() -> Scenario:
    return Scenario.from_dict({"evader": {"rules": "v2", "u_max": 2.0}, "pursuer": {"lead": 0.4}})


PRESETS = {"paper-v1": _paper_v1, "paper-v2": _paper_v2}


def preset(name: str, **fields: Any) -> Scenario:
    """A named preset, optionally with dotted-path fields set (``preset("paper-v1", **{...})``).

    Args:
        name: ``paper-v1`` or ``paper-v2``.
        **fields: values keyed by dotted path with ``__`` for the dot, e.g.
            ``evader__variant="both"``.
    """
    if name not in PRESETS:
        raise ConfigError(f"unknown preset {name!r}; presets are: {', '.join(PRESETS)}")
    base = PRESETS[name]()
    if fields:
        base = base.with_values({k.replace("__", "."): v for k, v in fields.items()})
    return base

"""Units and bounds of every configured number, and the settings every config model shares."""

from __future__ import annotations

from typing import Annotated

from pydantic import ConfigDict, Field

#: The largest magnitude of a length: positions, radii, distances (m).
MAX_LENGTH = 1e6
#: The largest speed (m/s), gain (1/s) and turn rate (rad/s).
MAX_RATE = 1e3
Positive = Annotated[float, Field(gt=0, le=MAX_LENGTH)]
NonNegative = Annotated[float, Field(ge=0, le=MAX_LENGTH)]
#: A position or signed length (m): finite, at most 1e6 in magnitude.
Position = Annotated[float, Field(ge=-MAX_LENGTH, le=MAX_LENGTH)]
#: A speed (m/s), gain (1/s) or turn-rate bound (rad/s): in (0, 1e3].
Rate = Annotated[float, Field(gt=0, le=MAX_RATE)]
#: The slowest speed of an aircraft (m/s): 1 mm/s. Slower, a step of the shortest
#: ``dt`` (1e-5 s) would move less than a position's float resolution far from the
#: origin (1.2e-10 m at 1e6 m), and the aircraft would not move at all.
MIN_SPEED = 1e-3
#: An aircraft's speed (m/s): in [1e-3, 1e3].
Speed = Annotated[float, Field(ge=MIN_SPEED, le=MAX_RATE)]
#: An angle (rad): finite, at most 1e6 in magnitude (wrapped to (-pi, pi]).
Angle = Annotated[float, Field(ge=-MAX_LENGTH, le=MAX_LENGTH)]
#: The model settings of every config: unknown keys, NaN and infinities are errors, and
#: values must have their field's type (an int is a float; a bool or a quoted number is
#: neither).
STRICT: ConfigDict = ConfigDict(
    extra="forbid",
    frozen=True,
    allow_inf_nan=False,
    strict=True,
    ser_json_inf_nan="constants",  # an infinite default (a range) survives JSON as Infinity
)
#: The most entries of a per-episode list (a turn sequence, switch times, disturbance
#: segments).
MAX_ENTRIES = 256

__all__ = [
    "Angle",
    "MAX_ENTRIES",
    "MAX_LENGTH",
    "MAX_RATE",
    "MIN_SPEED",
    "NonNegative",
    "Position",
    "Positive",
    "Rate",
    "STRICT",
    "Speed",
]

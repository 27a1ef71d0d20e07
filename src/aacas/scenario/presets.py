"""The paper presets.

- ``paper-v1``: the original code that produced Table I and Figs. 5-8, 10-13
  (unbounded turn rate, lead factor 0.5, V1 adaptive rules).
- ``paper-v2``: the later code behind Fig. 9 (evader turn rate clipped to
  ``u_max = 2``, pursuer unclipped, lead factor 0.4, V2 adaptive rules).
"""

from __future__ import annotations

from typing import Any

from aacas.core.errors import ConfigError
from aacas.scenario.models import Scenario


# ---- presets -----------------------------------------------------------------------------
def _paper_v1() -> Scenario:
    return Scenario()


def _paper_v2() -> Scenario:
    return Scenario.from_dict({"evader": {"rules": "v2", "u_max": 2.0}, "pursuer": {"lead": 0.4}})


PRESETS = {"paper-v1": _paper_v1, "paper-v2": _paper_v2}


def preset(name: str, **fields: Any) -> Scenario:
    """A named preset, optionally with fields set (``preset("paper-v1", **{...})``).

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

"""A plug-in safety filter: cap the evader's turn rate at a smaller bound (``"rate_limit"``).

It keeps nothing clear; it shows the filter protocol in a dozen lines. Check it::

    python -m examples.rate_limit
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from pydantic import Field

import aacas


class RateLimitConfig(aacas.FilterConfig):
    """The rate limit: the base filter fields and the cap."""

    kind: str = Field("rate_limit", description="which filter")
    limit: float = Field(1.0, gt=0, le=100, description="the largest turn rate flown (rad/s)")


@aacas.register
class RateLimit(aacas.SafetyFilter):
    """Flies the nominal turn rate clipped to ``limit``."""

    kind = "rate_limit"
    Config = RateLimitConfig

    def setup(self, config: Any, columns: Mapping[str, np.ndarray], context: Any) -> Any:
        """``bound``: the evader's ``u_max`` (``2 pi`` where it has none); ``limit`` per episode."""
        u_max = np.asarray(context.evader.u_max, dtype=float)
        bound = np.where(np.isfinite(u_max), u_max, 2.0 * np.pi)
        return {"bound": bound, "limit": columns["limit"]}, {}

    def apply(self, view: aacas.FilterView, params: Mapping[str, np.ndarray], tables: Any) -> Any:
        """The turn rates and where the filter could not keep its constraint (never)."""
        limit = params["limit"]
        return np.clip(view.u_nom, -limit, limit), np.zeros(len(view.u_nom), dtype=bool)


if __name__ == "__main__":
    report = aacas.check_component(RateLimit)
    print(f"{report.role} {report.kind!r}: {len(report.passed)} checks passed on {report.engines}")

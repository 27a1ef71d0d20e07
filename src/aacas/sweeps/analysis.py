"""Rates with confidence intervals and comparisons of failure maps.

Importing this module registers the ``ds.aacas`` accessor on xarray Datasets
returned by :func:`aacas.run_sweep`.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Mapping
from typing import Any

import numpy as np
import xarray as xr

from aacas.core import args
from aacas.core.errors import ConfigError
from aacas.core.schema import Outcome
from aacas.sweeps.maps import map_differences as map_differences  # its former home


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion (default 95 %).

    ``(nan, nan)`` for ``n = 0`` (no episodes: no estimate).

    Raises:
        ConfigError: ``n`` or ``successes`` not whole numbers with ``0 <= successes <= n``,
            or ``z`` not a finite number > 0.
    """
    n = args.whole("n", n)
    successes = args.whole("successes", successes)
    if successes > n:
        raise ConfigError(f"successes = {successes}: more than n = {n}")
    z = args.number("z", z, positive=True)
    if n == 0:
        return (math.nan, math.nan)
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def _check_result(ds: Any, *needs: str) -> xr.Dataset:
    """``ds`` if a sweep result with the variables ``needs`` (default ``outcome``)."""
    if not isinstance(ds, xr.Dataset):
        raise ConfigError(
            f"ds = {ds!r:.60}: expected a sweep result (an xarray Dataset from aacas.run_sweep)"
        )
    for name in needs or ("outcome",):
        if name not in ds:
            raise ConfigError(f"ds: not a sweep result, it has no {name!r} variable")
    return ds


def _check_dims(ds: xr.Dataset, keep: tuple[Hashable, ...]) -> None:
    dims = list(ds["outcome"].dims)
    for name in keep:
        if name not in dims:
            have = ", ".join(map(str, dims)) or "none"
            raise ConfigError(f"dim {name!r}: not a dim of the result; its dims are: {have}")


def success_rate(ds: xr.Dataset, *keep: Hashable) -> xr.DataArray:
    """Fraction of episodes without a collision, over every dim not in ``keep``.

    Cells not computed yet (``outcome == -1`` in a partial store) are left out.

    Raises:
        ConfigError: a name in ``keep`` is not a dim of the result.
    """
    _check_dims(_check_result(ds, "outcome", "collided"), keep)
    over = [d for d in ds["collided"].dims if d not in keep]
    done = ds["outcome"] >= 0
    rate = (done & ~ds["collided"]).sum(dim=over) / done.sum(dim=over)
    # Its own attributes: the outcome's flag table does not describe a fraction.
    rate.attrs = {"long_name": "fraction of computed episodes without a collision", "units": "1"}
    return rate


def outcome_counts(ds: xr.Dataset, *keep: Hashable) -> xr.Dataset:
    """Counts of collisions, goals and time-outs, summed over every dim not in ``keep``."""
    _check_dims(_check_result(ds), keep)
    over = [d for d in ds["outcome"].dims if d not in keep]
    return xr.Dataset(
        {
            name: (ds["outcome"] == int(code)).sum(dim=over, keep_attrs=False)
            for name, code in (
                ("collisions", Outcome.COLLISION),
                ("goals", Outcome.GOAL),
                ("timeouts", Outcome.TIMEOUT),
            )
        }
    )


@xr.register_dataset_accessor("aacas")
class AacasAccessor:
    """``ds.aacas``: helpers on sweep results."""

    def __init__(self, ds: xr.Dataset) -> None:
        self._ds = ds

    def success_rate(self, *keep: Hashable) -> xr.DataArray:
        """Success fraction (no collision) by the dims ``keep``."""
        return success_rate(self._ds, *keep)

    def counts(self, *keep: Hashable) -> xr.Dataset:
        """Collision / goal / time-out counts by the dims ``keep``."""
        return outcome_counts(self._ds, *keep)

    def wilson(self, z: float = 1.96) -> tuple[float, float]:
        """Wilson interval of the overall success fraction (computed cells only)."""
        z = args.number("z", z, positive=True)
        outcome = np.asarray(self._ds["outcome"].values)
        done = outcome >= 0
        return wilson_interval(int((outcome[done] != Outcome.COLLISION).sum()), int(done.sum()), z)


def rate_table(
    ds: xr.Dataset, by: Hashable | None = None, bins: int = 10
) -> list[dict[str, object]]:
    """Success rates with 95 % Wilson intervals, overall or by one axis.

    ``by`` may be a dim (one row per coordinate value) or a sampled coordinate along
    ``sample`` (one row per equal-width bin of its range). Cells not yet computed
    (``outcome == -1``) are left out.

    Returns:
        Rows with ``label``, ``episodes``, ``successes``, ``rate``, ``low``, ``high``,
        ``collisions``, ``goals``, ``timeouts``.

    With the DAA metrics (``lowc_time``, ``near_collisions``), each row also has
    ``lowc`` and ``nmac`` (episodes with a loss of well clear, with a near collision)
    with their rates and 95 % Wilson intervals (``lowc_rate``, ``lowc_low``, ...).
    """
    _check_result(ds)
    args.whole("bins", bins, 1)
    outcome = ds["outcome"].values
    # Per episode: the outcome, then the event flags of the DAA metrics, stacked last.
    events = [outcome]
    if "lowc_time" in ds and "near_collisions" in ds:
        events += [np.isfinite(ds["lowc_time"].values), ds["near_collisions"].values > 0]
    stack = np.stack([np.asarray(e, dtype=np.int64) for e in events], axis=-1)
    dims = ds["outcome"].dims

    def row(label: str, sel: np.ndarray) -> dict[str, object]:
        flat = sel.reshape(-1, sel.shape[-1])
        flat = flat[flat[:, 0] >= 0]
        return _row(label, flat[:, 0].astype(np.int8), flat[:, 1:].astype(bool))

    if by is None:
        return [row("all", stack)]
    if by in dims:
        axis = dims.index(by)
        return [
            row(_fmt(value), np.take(stack, i, axis=axis)) for i, value in enumerate(ds[by].values)
        ]
    if by in ds.coords and ds[by].dims == ("sample",):
        values = ds[by].values
        axis = dims.index("sample")
        edges = np.linspace(values.min(), values.max(), bins + 1)
        which = np.clip(np.digitize(values, edges) - 1, 0, bins - 1)
        return [
            row(f"[{edges[b]:.4g}, {edges[b + 1]:.4g})", np.compress(which == b, stack, axis=axis))
            for b in range(bins)
        ]
    have = ", ".join(map(str, dims)) or "none"
    raise ConfigError(
        f"by = {by!r}: neither a dim nor a sampled coordinate of the result; its dims are: {have}"
    )


def _fmt(value: object) -> str:
    return f"{value:g}" if isinstance(value, float | np.floating) else str(value)


def _row(label: str, outcome: np.ndarray, events: np.ndarray | None = None) -> dict[str, object]:
    counted = None
    if events is not None and events.shape[-1] == 2:
        counted = {"lowc": int(events[:, 0].sum()), "nmac": int(events[:, 1].sum())}
    return _count_row(
        label,
        int(outcome.size),
        int((outcome == Outcome.COLLISION).sum()),
        int((outcome == Outcome.GOAL).sum()),
        int((outcome == Outcome.TIMEOUT).sum()),
        counted,
    )


def _count_row(
    label: str,
    n: int,
    collisions: int,
    goals: int,
    timeouts: int,
    events: Mapping[str, int] | None = None,
) -> dict[str, object]:
    """One row of :func:`rate_table` from the counts of computed episodes.

    ``events``: episodes with a loss of well clear (``lowc``) and with a near
    collision (``nmac``), where the result has the DAA metrics.
    """
    low, high = wilson_interval(n - collisions, n)
    extra: dict[str, object] = {}
    if events is not None:
        for name, k in events.items():
            lo, hi = wilson_interval(k, n)
            extra.update(
                {name: k, f"{name}_rate": k / n if n else math.nan, f"{name}_low": lo,
                 f"{name}_high": hi}
            )  # fmt: skip
    return {
        "label": label,
        "episodes": n,
        "successes": n - collisions,
        "rate": (n - collisions) / n if n else math.nan,
        "low": low,
        "high": high,
        "collisions": collisions,
        "goals": goals,
        "timeouts": timeouts,
        **extra,
    }


#: The event rates :func:`rates` reports: (label, how an episode counts).
RATE_EVENTS = ("collision", "goal", "time-out", "loss of well clear", "near collision")


def rates(ds: xr.Dataset, z: float = 1.96) -> list[dict[str, Any]]:
    """Every rate of the computed episodes with its Wilson interval (default 95 %).

    Collision, goal and time-out; with the DAA metrics also loss of well clear (some
    sampled state in it) and near collision (at least one NMAC entry). With repeats,
    every repeat is one episode.

    Returns:
        Rows with ``event``, ``episodes``, ``count``, ``rate``, ``low``, ``high``.
    """
    _check_result(ds)
    z = args.number("z", z, positive=True)
    outcome = ds["outcome"].values
    done = outcome >= 0
    n = int(done.sum())
    counts = {
        "collision": int((outcome[done] == Outcome.COLLISION).sum()),
        "goal": int((outcome[done] == Outcome.GOAL).sum()),
        "time-out": int((outcome[done] == Outcome.TIMEOUT).sum()),
    }
    if "lowc_time" in ds and "near_collisions" in ds:
        counts["loss of well clear"] = int(np.isfinite(ds["lowc_time"].values[done]).sum())
        counts["near collision"] = int((ds["near_collisions"].values[done] > 0).sum())
    out = []
    for event, k in counts.items():
        low, high = wilson_interval(k, n, z)
        rate = k / n if n else math.nan
        out.append({"event": event, "episodes": n, "count": k, "rate": rate, "low": low,
                    "high": high})  # fmt: skip
    return out


#: Result variables :func:`statistics` describes, where the result has them.
STATISTIC_VARIABLES = (
    "min_separation",
    "t_closest",
    "lowc_time",
    "lowc_duration",
    "near_collisions",
    "end_time",
)


def statistics(ds: xr.Dataset) -> list[dict[str, Any]]:
    """Mean and 5th/50th/95th percentiles of the result variables over computed episodes.

    NaN values (``lowc_time`` of an episode that never lost well clear) are left out;
    ``values`` counts the rest.

    Returns:
        Rows with ``variable``, ``units``, ``values``, ``mean``, ``p5``, ``p50``, ``p95``.
    """
    done = _check_result(ds)["outcome"].values >= 0
    out = []
    for name in STATISTIC_VARIABLES:
        if name not in ds:
            continue
        v = np.asarray(ds[name].values[done], dtype=float)
        v = v[np.isfinite(v)]
        stats = np.percentile(v, [5, 50, 95]) if v.size else [math.nan] * 3
        out.append(
            {
                "variable": name,
                "units": str(ds[name].attrs.get("units", "")),
                "values": int(v.size),
                "mean": float(v.mean()) if v.size else math.nan,
                "p5": float(stats[0]),
                "p50": float(stats[1]),
                "p95": float(stats[2]),
            }
        )
    return out

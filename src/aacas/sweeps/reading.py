"""Reading a sweep result block by block, so memory stays bounded by the block size.

A store of millions of episodes is never loaded whole: :func:`blocks` cuts an array
into pieces of at most ``budget`` bytes (the store's chunks, split further where a
chunk is larger than the budget) and :func:`rate_table` sums outcome counts over
them. Its rows equal :func:`aacas.sweeps.analysis.rate_table`'s on the loaded result.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Iterator
from typing import Any

import numpy as np
import xarray as xr

from aacas.core.schema import Outcome
from aacas.sweeps.analysis import STATISTIC_VARIABLES, _count_row, _fmt, wilson_interval

#: Bytes read at a time by default (one store chunk is read whole if smaller).
DEFAULT_BUDGET = 16 * 2**20

Region = tuple[slice, ...]


def _chunk_sizes(da: xr.DataArray) -> tuple[int, ...]:
    """The array's chunk shape on disk (or in Dask); the whole array if unchunked."""
    if da.chunks is not None:
        return tuple(int(c[0]) if c else 1 for c in da.chunks)
    enc = da.encoding.get("chunks") or da.encoding.get("chunksizes")
    if enc is not None and len(enc) == da.ndim:
        return tuple(int(c) for c in enc)
    return tuple(int(s) for s in da.shape)


def _split(region: Region, itemsize: int, budget: int) -> Iterator[Region]:
    """Cut ``region`` along its leading dims until each piece holds <= ``budget`` bytes."""
    sizes = [s.stop - s.start for s in region]
    if math.prod(sizes) * itemsize <= budget:
        yield region
        return
    axis = next((i for i, n in enumerate(sizes) if n > 1), None)
    if axis is None:
        yield region
        return
    row = math.prod(sizes[axis + 1 :]) * itemsize
    step = max(1, budget // max(row, 1))
    start, stop = region[axis].start, region[axis].stop
    for lo in range(start, stop, step):
        piece = (*region[:axis], slice(lo, min(lo + step, stop)), *region[axis + 1 :])
        yield from _split(piece, itemsize, budget)


def regions(da: xr.DataArray, budget: int | None = None) -> Iterator[Region]:
    """The regions :func:`blocks` reads: chunk-aligned, each at most ``budget`` bytes."""
    budget = DEFAULT_BUDGET if budget is None else budget
    if budget < 1:
        raise ValueError(f"budget = {budget}: must be at least 1 byte")
    chunks = _chunk_sizes(da)
    itemsize = da.dtype.itemsize
    grid = [range(0, n, c) for n, c in zip(da.shape, chunks, strict=True)]
    for corner in np.ndindex(*(len(g) for g in grid)):
        region = tuple(
            slice(grid[i][k], min(grid[i][k] + chunks[i], da.shape[i]))
            for i, k in enumerate(corner)
        )
        yield from _split(region, itemsize, budget)


def blocks(da: xr.DataArray, budget: int | None = None) -> Iterator[tuple[Region, np.ndarray]]:
    """``(region, values)`` of every block of ``da``, read one at a time."""
    dims = da.dims
    for region in regions(da, budget):
        yield region, np.asarray(da.isel(dict(zip(dims, region, strict=True))).values)


#: Variables whose per-episode flags the rate rows count, where a result has the DAA metrics.
EVENT_VARIABLES = ("lowc_time", "near_collisions")


def _has_events(ds: xr.Dataset) -> bool:
    return all(name in ds for name in EVENT_VARIABLES)


def _multi_blocks(
    ds: xr.Dataset, names: list[str], budget: int | None = None
) -> Iterator[tuple[Region, dict[str, np.ndarray]]]:
    """``(region, {name: values})`` over the regions of ``names[0]``, each name's block.

    The regions are cut for the widest of the variables, so every block read holds at
    most ``budget`` bytes.
    """
    first = ds[names[0]]
    widest = max(ds[n].dtype.itemsize for n in names)
    scaled = None if budget is None else max(1, budget * first.dtype.itemsize // widest)
    if scaled is None and widest > first.dtype.itemsize:
        scaled = max(1, DEFAULT_BUDGET * first.dtype.itemsize // widest)
    dims = first.dims
    for region in regions(first, scaled):
        index = dict(zip(dims, region, strict=True))
        yield region, {n: np.asarray(ds[n].isel(index).values) for n in names}


def _counts(block: dict[str, np.ndarray], axis: int | None) -> np.ndarray:
    """Counts of done, collision, goal, time-out (then loss of well clear and near collision).

    ``(4 or 6, ...)``: totals, or per index of ``axis``.
    """
    outcome = block["outcome"]
    over = None if axis is None else tuple(i for i in range(outcome.ndim) if i != axis)
    done = outcome >= 0
    parts = [
        done,
        outcome == Outcome.COLLISION,
        outcome == Outcome.GOAL,
        outcome == Outcome.TIMEOUT,
    ]
    if "lowc_time" in block:
        parts += [done & np.isfinite(block["lowc_time"]), done & (block["near_collisions"] > 0)]
    return np.stack([p.sum(axis=over) for p in parts]).astype(np.int64)


def _row(label: str, counts: np.ndarray) -> dict[str, object]:
    c = [int(x) for x in counts]
    events = {"lowc": c[4], "nmac": c[5]} if len(c) == 6 else None
    return _count_row(label, c[0], c[1], c[2], c[3], events)


def rate_table(
    ds: xr.Dataset, by: Hashable | None = None, bins: int = 10, budget: int | None = None
) -> list[dict[str, object]]:
    """:func:`aacas.sweeps.analysis.rate_table`, read block by block (``budget`` bytes each).

    Raises:
        ValueError: ``by`` is neither a dim nor a sampled coordinate.
    """
    outcome = ds["outcome"]
    dims = outcome.dims
    names = ["outcome", *EVENT_VARIABLES] if _has_events(ds) else ["outcome"]
    width = 6 if len(names) > 1 else 4
    if by is None:
        total = np.zeros(width, np.int64)
        for _, block in _multi_blocks(ds, names, budget):
            total += _counts(block, None)
        return [_row("all", total)]
    if by in dims:
        axis = dims.index(by)
        labels = [_fmt(v) for v in ds[by].values]
        which = np.arange(len(labels))
    elif by in ds.coords and ds[by].dims == ("sample",):
        axis = dims.index("sample")
        values = ds[by].values
        edges = np.linspace(values.min(), values.max(), bins + 1)
        which = np.clip(np.digitize(values, edges) - 1, 0, bins - 1)
        labels = [f"[{edges[b]:.4g}, {edges[b + 1]:.4g})" for b in range(bins)]
    else:
        raise ValueError(f"{by!r} is neither a dim nor a sampled coordinate of the result")
    table = np.zeros((width, len(labels)), np.int64)
    for region, block in _multi_blocks(ds, names, budget):
        counts = _counts(block, axis)
        np.add.at(table.T, which[region[axis]], counts.T)
    return [_row(label, table[:, i]) for i, label in enumerate(labels)]


def rates(ds: xr.Dataset, z: float = 1.96, budget: int | None = None) -> list[dict[str, Any]]:
    """:func:`aacas.sweeps.analysis.rates`, read block by block."""
    row = rate_table(ds, None, budget=budget)[0]
    n = int(row["episodes"])  # type: ignore[call-overload]
    counts = {"collision": row["collisions"], "goal": row["goals"], "time-out": row["timeouts"]}
    if "lowc" in row:
        counts["loss of well clear"] = row["lowc"]
        counts["near collision"] = row["nmac"]
    out = []
    for event, k in counts.items():
        k = int(k)  # type: ignore[call-overload]
        low, high = wilson_interval(k, n, z)
        rate = k / n if n else math.nan
        out.append({"event": event, "episodes": n, "count": k, "rate": rate, "low": low,
                    "high": high})  # fmt: skip
    return out


#: Values collected in memory at most when a percentile is pinned down (then sorted).
_COLLECT = 1 << 20


def _finite_values(
    ds: xr.Dataset, name: str, lo: float, hi: float, budget: int | None
) -> Iterator[np.ndarray]:
    """The finite values of computed episodes within ``[lo, hi]``, block by block."""
    for _, block in _multi_blocks(ds, ["outcome", name], budget):
        v = np.asarray(block[name], dtype=float)[block["outcome"] >= 0]
        v = v[np.isfinite(v)]
        yield v[(v >= lo) & (v <= hi)]


def _order_statistic(
    ds: xr.Dataset, name: str, k: int, lo: float, hi: float, budget: int | None
) -> float:
    """The ``k``-th smallest (0-based) finite value of ``name``, in bounded memory.

    Narrows ``[lo, hi]`` by histograms until the values left fit :data:`_COLLECT`
    (or are all equal), then sorts those: exact, with a pass over the data per step.
    """
    below = 0  # values < lo
    while True:
        if lo == hi:
            return lo
        edges = np.linspace(lo, hi, 4097)
        hist = np.zeros(4096, np.int64)
        for v in _finite_values(ds, name, lo, hi, budget):
            hist += np.histogram(v, edges)[0]
        inside = int(hist.sum())
        if inside <= _COLLECT:
            parts = [v for v in _finite_values(ds, name, lo, hi, budget)]
            values = np.sort(np.concatenate(parts)) if parts else np.array([lo])
            return float(values[k - below])
        cum = np.cumsum(hist)
        b = int(np.searchsorted(cum, k - below, side="right"))
        new_lo, new_hi = float(edges[b]), float(edges[b + 1])
        if b > 0:
            below += int(cum[b - 1])
        if (new_lo, new_hi) == (lo, hi) or not new_lo < new_hi:
            return new_lo
        # the last bin is closed; the others hold [edge, next edge): keep the right end
        # closed only where the bin is the last one
        lo, hi = new_lo, np.nextafter(new_hi, -np.inf) if b < 4095 else new_hi


def statistics(ds: xr.Dataset, budget: int | None = None) -> list[dict[str, Any]]:
    """:func:`aacas.sweeps.analysis.statistics` (mean, 5th/50th/95th percentiles), block by block.

    The percentiles are exact (numpy's default, linear between order statistics): each
    order statistic is pinned down by histogram passes over the blocks.
    """
    out = []
    for name in STATISTIC_VARIABLES:
        if name not in ds:
            continue
        n, total = 0, 0.0
        lo, hi = math.inf, -math.inf
        for v in _finite_values(ds, name, -math.inf, math.inf, budget):
            if v.size:
                n += int(v.size)
                total += float(v.sum())
                lo, hi = min(lo, float(v.min())), max(hi, float(v.max()))
        pct = [math.nan] * 3
        if n:
            for j, q in enumerate((5, 50, 95)):
                pos = (n - 1) * q / 100.0
                k = int(math.floor(pos))
                a = _order_statistic(ds, name, k, lo, hi, budget)
                b = (
                    a
                    if k + 1 >= n or pos == k
                    else _order_statistic(ds, name, k + 1, lo, hi, budget)
                )
                pct[j] = a + (b - a) * (pos - k)
        out.append(
            {
                "variable": name,
                "units": str(ds[name].attrs.get("units", "")),
                "values": n,
                "mean": total / n if n else math.nan,
                "p5": pct[0],
                "p50": pct[1],
                "p95": pct[2],
            }
        )
    return out


def computed(ds: xr.Dataset, budget: int | None = None) -> tuple[int, int]:
    """``(computed, total)`` episodes of a result, read block by block."""
    n = rate_table(ds, None, budget=budget)[0]["episodes"]
    assert isinstance(n, int)
    return n, int(ds["outcome"].size)


def lazy_variables(ds: xr.Dataset, names: list[str]) -> xr.Dataset:
    """``ds[names]`` as Dask arrays over the store's chunks (nothing read yet)."""
    part = ds[[n for n in names if n in ds]]
    chunks: dict[Hashable, Any] = {}
    for name in part.data_vars:
        for dim, size in zip(part[name].dims, _chunk_sizes(part[name]), strict=True):
            chunks[dim] = size
    return part.chunk(chunks)

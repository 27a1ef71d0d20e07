"""Figures: failure-set maps like the paper's, the Fig. 9 panel, and trajectories.

Every function returns a :class:`matplotlib.figure.Figure` (and draws into ``ax``
when one is given); nothing here runs a simulation.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import xarray as xr  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402

from aacas.engines import Trajectories  # noqa: E402

_LABELS = {
    "pursuer_x": "pursuer start x",
    "pursuer_y": "pursuer start y",
    "evader_speed": "evader speed",
    "pursuer_speed": "pursuer speed",
    "pursuer_heading": "pursuer start heading",
    "u_max": "evader turn-rate bound",
}


def _edges(centres: np.ndarray) -> np.ndarray:
    mid = (centres[1:] + centres[:-1]) / 2
    return np.concatenate([[2 * centres[0] - mid[0]], mid, [2 * centres[-1] - mid[-1]]])


def _label(ds: xr.Dataset, dim: str) -> str:
    units = ds[dim].attrs.get("units", "")
    name = _LABELS.get(dim, dim.replace("_", " "))
    return f"{name} ({units})" if units else name


def select(data: Any, where: Mapping[str, Any] | None) -> Any:
    """``data.sel(where)``: nearest value on numeric coords, exact on names."""
    for key, value in (where or {}).items():
        numeric = np.issubdtype(data[key].dtype, np.number)
        data = data.sel({key: value}, method="nearest") if numeric else data.sel({key: value})
    return data


def failure_map(
    ds: xr.Dataset,
    x: str,
    y: str,
    *,
    where: Mapping[str, Any] | None = None,
    ax: Axes | None = None,
    title: str | None = None,
    marks: Mapping[str, Any] | None = None,
) -> Figure:
    """Draw the collision set over two swept dims (black = collision).

    Dims other than ``x`` and ``y`` are first selected by ``where`` and the rest
    averaged, so the shade is the collision fraction (black = always). Like the
    paper, ``y`` grows downward.

    Args:
        ds: a sweep result with a ``collided`` variable.
        x: dim along the horizontal axis.
        y: dim along the vertical axis.
        where: ``{dim: value}`` selections (nearest value) of other dims.
        ax: axes to draw into (a new figure otherwise).
        title: axes title.
        marks: ``{"evader": (x, y), "goal": (x, y), "collision_radius": r}`` to mark
            the evader start (orange), goal (blue) and collision circle (red dotted),
            for maps over the pursuer's start position.
    """
    for dim in (x, y):
        if dim not in ds["collided"].dims:
            raise ValueError(f"{dim!r} is not a dim of the result; dims: {list(ds.dims)}")
    da = ds["collided"].where(ds["outcome"] >= 0)  # NaN where not computed yet
    da = select(da, where)
    rest = [d for d in da.dims if d not in (x, y)]
    frac = da.mean(dim=rest).transpose(y, x)
    if ax is None:
        # Fixed margins: a layout engine would cost more than drawing the map.
        new_fig, ax = plt.subplots(figsize=(5.6, 5.0))
        new_fig.subplots_adjust(left=0.14, right=0.97, bottom=0.11, top=0.92)
    fig = ax.get_figure()
    assert isinstance(fig, Figure)
    xs = np.asarray(ds[x].values, dtype=float)
    ys = np.asarray(ds[y].values, dtype=float)
    mesh = ax.pcolormesh(
        _edges(xs),
        _edges(ys),
        frac.values,
        cmap="gray_r",
        vmin=0,
        vmax=1,
        shading="flat",
        rasterized=True,
    )
    if rest:
        fig.colorbar(mesh, ax=ax, label=f"collision fraction over {', '.join(map(str, rest))}")
    if marks:
        if "collision_radius" in marks and "evader" in marks:
            ax.add_patch(
                Circle(
                    marks["evader"],
                    marks["collision_radius"],
                    fill=False,
                    color="red",
                    linestyle=":",
                    linewidth=2,
                )
            )
        if "evader" in marks:
            ax.plot(*marks["evader"], "o", color="tab:orange", label="evader start")
        if "goal" in marks:
            ax.plot(*marks["goal"], "o", color="tab:blue", label="goal")
        ax.set_aspect("equal")
        ax.autoscale()
    _finish(ax, ds, x, y, title)
    return fig


def _finish(ax: Axes, ds: xr.Dataset, x: str, y: str, title: str | None) -> None:
    """Paper orientation (y grows downward), axis labels with units, title."""
    if not ax.yaxis_inverted():
        ax.invert_yaxis()
    ax.set_xlabel(_label(ds, x))
    ax.set_ylabel(_label(ds, y))
    if title:
        ax.set_title(title)


def sample_map(
    ds: xr.Dataset,
    x: str,
    y: str,
    *,
    bins: int = 40,
    where: Mapping[str, Any] | None = None,
    title: str | None = None,
) -> Figure:
    """Collision fraction of a sampled sweep, binned over two sampled coordinates.

    Grid dims are selected by ``where`` (nearest value) or pooled.
    """
    for name in (x, y):
        if name not in ds.coords or ds[name].dims != ("sample",):
            raise ValueError(f"{name!r} is not a sampled coordinate of the result")
    sel = select(ds, where)
    outcome = sel["outcome"].transpose(..., "sample").values.reshape(-1, sel.sizes["sample"])
    xs = np.broadcast_to(sel[x].values, outcome.shape)
    ys = np.broadcast_to(sel[y].values, outcome.shape)
    done = outcome >= 0
    edges_x = np.linspace(ds[x].values.min(), ds[x].values.max(), bins + 1)
    edges_y = np.linspace(ds[y].values.min(), ds[y].values.max(), bins + 1)
    hit, _, _ = np.histogram2d(
        xs[done], ys[done], [edges_x, edges_y], weights=(outcome[done] == 0).astype(float)
    )
    count, _, _ = np.histogram2d(xs[done], ys[done], [edges_x, edges_y])
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = hit / count
    fig, ax = plt.subplots(figsize=(5.8, 5.0))
    fig.subplots_adjust(left=0.14, right=0.95, bottom=0.11, top=0.92)
    mesh = ax.pcolormesh(edges_x, edges_y, frac.T, cmap="gray_r", vmin=0, vmax=1)
    fig.colorbar(mesh, ax=ax, label="collision fraction (samples per bin pooled)")
    _finish(ax, ds, x, y, title)
    return fig


def panel(
    ds: xr.Dataset,
    by: str,
    x: str,
    y: str,
    *,
    titles: Sequence[str] | None = None,
    marks: Mapping[str, Any] | None = None,
    ncols: int = 2,
    suptitle: str | None = None,
) -> Figure:
    """One failure map per value of dim ``by`` (the paper's Fig. 9 layout)."""
    values = list(ds[by].values)
    nrows = -(-len(values) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(5.0 * ncols, 4.6 * nrows), squeeze=False)
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.07, top=0.92, wspace=0.25, hspace=0.3)
    for i, value in enumerate(values):
        title = titles[i] if titles else f"{by} = {value}"
        failure_map(ds.sel({by: value}), x, y, ax=axes.flat[i], title=title, marks=marks)
    for ax in axes.flat[len(values) :]:
        ax.set_visible(False)
    if suptitle:
        fig.suptitle(suptitle)
    return fig


def trajectories(
    traj: Trajectories,
    episode: int = 0,
    *,
    title: str | None = None,
    goal: tuple[float, float] | None = None,
    collision_radius: float | None = None,
) -> Figure:
    """Paths of the evader, the pursuer and scripted obstacles in one episode."""
    fig, ax = plt.subplots(figsize=(6.4, 5.0), layout="constrained")
    ex = traj.evader.x[:, episode]
    ey = traj.evader.y[:, episode]
    ax.plot(ex, ey, color="tab:blue", label="evader")
    ax.plot(ex[0], ey[0], "o", color="tab:green", label="evader start")
    last = np.flatnonzero(~np.isnan(ex))[-1]
    for j, p in enumerate(traj.pursuers):
        px = p.x[:, episode]
        py = p.y[:, episode]
        color = "tab:red" if j == 0 else f"C{(j + 2) % 10}"
        ax.plot(px, py, color=color, label="pursuer" if j == 0 else f"pursuer {j}")
        ax.plot(px[0], py[0], "s", color=color)
    if traj.pursuers:
        if collision_radius is not None:
            ax.add_patch(
                Circle(
                    (ex[last], ey[last]), collision_radius, fill=False, color="red", linestyle=":"
                )
            )
    for k in range(traj.obstacles_x.shape[2]):
        ax.plot(
            traj.obstacles_x[:, episode, k],
            traj.obstacles_y[:, episode, k],
            color="tab:gray",
            label="obstacle" if k == 0 else None,
        )
    if goal is not None:
        ax.plot(*goal, "*", color="gold", markersize=14, markeredgecolor="k", label="goal")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="best", fontsize="small")
    if title:
        ax.set_title(title)
    return fig

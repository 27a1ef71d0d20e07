"""Figures: failure-set maps like the paper's, the Fig. 9 panel, trajectories, vector fields.

Every function returns a :class:`matplotlib.figure.Figure` (and draws into ``ax``
when one is given); nothing here runs a simulation.
"""

from __future__ import annotations

import os
import textwrap
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import xarray as xr  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.colors import Colormap, ListedColormap  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Circle, Patch  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from aacas import style  # noqa: E402

if TYPE_CHECKING:
    from aacas.engines import Trajectories

_LABELS = {
    "pursuer_x": "pursuer start x",
    "pursuer_y": "pursuer start y",
    "evader_speed": "evader speed",
    "pursuer_speed": "pursuer speed",
    "pursuer_heading": "pursuer start heading",
    "u_max": "evader turn-rate bound",
}
#: Written after a label whose quantity has no unit (a fraction, a name).
NO_UNIT = "(no unit)"


def _edges(centres: np.ndarray) -> np.ndarray:
    if len(centres) == 1:
        return np.array([centres[0] - 0.5, centres[0] + 0.5])
    mid = (centres[1:] + centres[:-1]) / 2
    return np.concatenate([[2 * centres[0] - mid[0]], mid, [2 * centres[-1] - mid[-1]]])


def _label(ds: xr.Dataset, dim: str) -> str:
    units = ds[dim].attrs.get("units", "")
    name = _LABELS.get(dim, dim.replace("_", " "))
    return f"{name} ({units})" if units else f"{name} {NO_UNIT}"


def _wrap(text: str, width_in: float, fontsize: float) -> str:
    """``text`` with each line broken to fit ``width_in`` inches at ``fontsize`` points."""
    chars = max(20, int(width_in * 72 / (0.55 * fontsize)))
    return "\n".join(
        textwrap.fill(line, chars, break_long_words=False) for line in text.split("\n")
    )


def _set_title(ax: Axes, title: str, room: float | None = None) -> None:
    """The axes' title, its lines broken where they would run past the figure's edge.

    ``room``: the fraction of the figure's width a line may take (default: from the
    axes' position, centred on them).
    """
    fig = ax.get_figure()
    assert isinstance(fig, Figure)
    box = ax.get_position()
    if room is None:
        room = 2 * min(box.x0 + box.width / 2, 1 - box.x0 - box.width / 2) - 0.02
    ax.set_title(_wrap(title, room * fig.get_figwidth(), 11.0))  # about "large", 12 pt


def _colorbar(fig: Figure, mesh: Any, ax: Axes, label: str) -> None:
    """A colour bar beside ``ax``, its label broken to fit the axes' height."""
    height = ax.get_position().height * fig.get_figheight()
    fig.colorbar(mesh, ax=ax, label=_wrap(label, height, 10.0))


def _tick_labels(ticks: np.ndarray) -> list[str]:
    """Tick labels: round values as they are, the grid's ends to the ticks' precision.

    An end that is not a round number (``0.004689``, ``-9.998``: the extremes of drawn
    samples) is rounded to one decimal place finer than the step between ticks.
    """
    if len(ticks) < 2:
        return [f"{t:.4g}" for t in ticks]
    step = float(np.min(np.abs(np.diff(ticks))))
    decimals = max(0, 1 - int(np.floor(np.log10(step)))) if step > 0 else 3
    return [f"{round(float(t), decimals) + 0.0:.4g}" for t in ticks]


def select(data: Any, where: Mapping[str, Any] | None) -> Any:
    """``data.sel(where)``: nearest value on numeric coords, exact on names.

    Raises:
        ConfigError: a value halfway between two of a numeric coord's values
            (:func:`aacas.core.args.nearest_index`).
    """
    from aacas.core.args import nearest_index

    for key, value in (where or {}).items():
        if np.issubdtype(data[key].dtype, np.number):
            data = data.isel({key: nearest_index(key, data[key].values, value)})
        else:
            data = data.sel({key: value})
    return data


def describe_selection(ds: xr.Dataset, where: Mapping[str, Any] | None) -> list[str]:
    """What :func:`select` picks for each ``where`` entry, e.g. ``"u_max = 1 (nearest to 1.2)"``."""
    parts = []
    for key, value in (where or {}).items():
        picked = select(ds[key], {key: value}).item()
        text = f"{key} = {_fmt(picked)}"
        if isinstance(picked, float | int) and not np.isclose(float(picked), float(value)):
            text += f" (nearest to {_fmt(value)})"
        parts.append(text)
    return parts


def _fmt(value: Any) -> str:
    return f"{value:.4g}" if isinstance(value, float | np.floating) else str(value)


#: Colours of the three outcome classes (0 collision, 1 goal, 2 time-out).
OUTCOME_COLOURS = ("black", "white", "#c6dbef")
OUTCOME_LABELS = ("collision", "goal reached", "time-out (counts as success)")
_NOT_COMPUTED = "#f4b6b6"


def _ticks(values: np.ndarray) -> np.ndarray:
    """About five round ticks across ``values``, always with both ends of the grid."""
    lo, hi = float(values[0]), float(values[-1])
    if lo == hi:
        return np.array([lo])
    for count in (5, 6, 7, 4, 3):
        step = abs(hi - lo) / (count - 1)
        mantissa = step / 10 ** np.floor(np.log10(step))
        offset = (2 * lo / step) % 1  # both ends on multiples of half a step
        round_ends = np.isclose(offset, 0, atol=1e-6) or np.isclose(offset, 1, atol=1e-6)
        if round_ends and any(np.isclose(mantissa, m) for m in (1.0, 2.0, 2.5, 5.0)):
            return np.linspace(lo, hi, count)
    ticks = MaxNLocator(nbins=5).tick_values(min(lo, hi), max(lo, hi))
    step = float(ticks[1] - ticks[0])
    inside = [t for t in ticks if min(lo, hi) - 1e-9 <= t <= max(lo, hi) + 1e-9]
    kept = [t for t in inside if abs(t - lo) > 0.4 * step and abs(t - hi) > 0.4 * step]
    return np.array(sorted({lo, hi, *kept}))


def _axis_values(ds: xr.Dataset, dim: str) -> tuple[np.ndarray, list[str] | None]:
    """Positions of a dim's cells and, for a categorical dim, the tick labels."""
    values = ds[dim].values
    if np.issubdtype(values.dtype, np.number):
        return np.asarray(values, dtype=float), None
    return np.arange(len(values), dtype=float), [str(v) for v in values]


def _mark_handles(marks: Mapping[str, Any]) -> list[Any]:
    handles: list[Any] = []
    if "evader" in marks:
        handles.append(
            Line2D(
                [], [], ls="", color=style.EVADER_COLOUR, label="evader start", **style.START_STYLE
            )
        )
    if "goal" in marks:
        handles.append(Line2D([], [], ls="", label="goal", **style.GOAL_STYLE))
    if "collision_radius" in marks and "evader" in marks:
        r = float(marks["collision_radius"])
        handles.append(
            Line2D(
                [],
                [],
                color=style.COLLISION_COLOUR,
                ls=style.COLLISION_STYLE["linestyle"],
                lw=style.COLLISION_STYLE["linewidth"],
                label=f"collision radius {r:g} m",
            )
        )
    return handles


def _draw_points(ax: Axes, marks: Mapping[str, Any]) -> None:
    """The evader start and the goal, unclipped: a mark on the grid's edge is drawn whole."""
    if "evader" in marks:
        ax.plot(
            *marks["evader"],
            ls="",
            color=style.EVADER_COLOUR,
            clip_on=False,
            zorder=5,
            **style.START_STYLE,
        )
    if "goal" in marks:
        ax.plot(*marks["goal"], ls="", clip_on=False, zorder=5, **style.GOAL_STYLE)


def _draw_marks(ax: Axes, marks: Mapping[str, Any]) -> list[Any]:
    """Draw the evader start, goal and collision circle; their legend handles."""
    if "collision_radius" in marks and "evader" in marks:
        ax.add_patch(Circle(marks["evader"], marks["collision_radius"], **style.COLLISION_STYLE))
    _draw_points(ax, marks)
    return _mark_handles(marks)


def outcome_handles(counts: Sequence[int] | None = None, missing: int = 0) -> list[Any]:
    """Legend patches of the three outcome classes (with counts when given)."""
    handles: list[Any] = []
    for k, (colour, label) in enumerate(zip(OUTCOME_COLOURS, OUTCOME_LABELS, strict=True)):
        text = label if counts is None else f"{label}: {counts[k]:,}"
        handles.append(Patch(facecolor=colour, edgecolor="0.4", linewidth=0.6, label=text))
    if missing:
        handles.append(
            Patch(facecolor=_NOT_COMPUTED, edgecolor="0.4", label=f"not computed: {missing:,}")
        )
    return handles


def position_marks(scenario: Any) -> dict[str, Any]:
    """Map marks (evader start, goal, collision radius) of a scenario."""
    return {
        "evader": (float(scenario.evader.x), float(scenario.evader.y)),
        "goal": (float(scenario.evader.goal_x), float(scenario.evader.goal_y)),
        "collision_radius": float(scenario.collision_radius),
    }


def failure_map(
    ds: xr.Dataset,
    x: str,
    y: str,
    *,
    where: Mapping[str, Any] | None = None,
    ax: Axes | None = None,
    title: str | None = None,
    marks: Mapping[str, Any] | None = None,
    var: str = "auto",
    y_down: bool = False,
    legend: bool = True,
) -> Figure:
    """Draw the collision set over two swept dims, with a key.

    Dims other than ``x`` and ``y`` are first selected by ``where`` (nearest value);
    the rest are averaged, and the map then shows the collision fraction (black =
    always; a colour bar says over which dims). With one episode per cell the map
    shows the three outcome classes (collision black, goal white, time-out light
    blue) and the key counts them.

    Args:
        ds: a sweep result with ``collided`` (and usually ``outcome``) variables.
        x: dim along the horizontal axis.
        y: dim along the vertical axis.
        where: ``{dim: value}`` selections (nearest value) of other dims.
        ax: axes to draw into (a new figure otherwise).
        title: axes title.
        marks: ``{"evader": (x, y), "goal": (x, y), "collision_radius": r}`` to mark
            the evader start (hollow blue circle), goal (gold star) and collision circle
            (red dotted; :mod:`aacas.style`),
            for maps over the pursuer's start position.
        var: ``"collided"`` (collision or not; the fraction when averaged),
            ``"outcome"`` (the three classes; needs one episode per cell), any other
            numeric result variable (``min_separation``, ``collision_time``, ...: its
            mean), or ``"auto"``: ``outcome`` where it applies, else ``collided``.
        y_down: the paper's orientation, ``y`` growing downward (default: upward).
        legend: draw the key below the axes.
    """
    for dim in (x, y):
        if dim not in ds["collided"].dims:
            raise ValueError(f"{dim!r} is not a dim of the result; dims: {list(ds.dims)}")
    sel = select(ds, where)
    rest = [str(d) for d in sel["collided"].dims if d not in (x, y)]
    has_outcome = "outcome" in sel
    if var == "auto":
        var = "outcome" if has_outcome and not rest else "collided"
    if var not in sel:
        raise ValueError(f"no variable {var!r} in the result")
    if var == "outcome" and rest:
        raise ValueError(
            f"outcome needs one episode per cell: select {', '.join(rest)} with where/--where"
        )
    done = sel["outcome"] >= 0 if has_outcome else xr.ones_like(sel["collided"], dtype=bool)
    da = sel[var].where(done)  # NaN where not computed yet
    values = da.mean(dim=rest).transpose(y, x).values if rest else da.transpose(y, x).values
    new = ax is None
    if ax is None:
        # Fixed margins: a layout engine would cost more than drawing the map.
        bar = var not in ("outcome", "collided") or bool(rest)  # a colour bar at the right
        new_fig, ax = plt.subplots(figsize=(5.6, 5.6 if legend else 5.0))
        bottom = 0.22 if legend else 0.11
        right = 0.93 if bar else 0.97
        new_fig.subplots_adjust(left=0.14, right=right, bottom=bottom, top=0.88)
    fig = ax.get_figure()
    assert isinstance(fig, Figure)
    xs, xnames = _axis_values(sel, x)
    ys, ynames = _axis_values(sel, y)
    handles: list[Any] = []
    missing = int((~done).sum()) if not rest else 0
    if var == "outcome":
        cmap: Colormap = ListedColormap(list(OUTCOME_COLOURS)).with_extremes(bad=_NOT_COMPUTED)
        mesh = ax.pcolormesh(
            _edges(xs), _edges(ys), values, cmap=cmap, vmin=-0.5, vmax=2.5, rasterized=True
        )
        counts = [int(np.sum(values == k)) for k in range(3)]
        handles = outcome_handles(counts, missing)
    elif var == "collided":
        cmap = plt.get_cmap("gray_r").with_extremes(bad=_NOT_COMPUTED)
        mesh = ax.pcolormesh(
            _edges(xs), _edges(ys), values, cmap=cmap, vmin=0, vmax=1, rasterized=True
        )
        if rest == ["repeat"]:
            n = sel.sizes["repeat"]
            _colorbar(fig, mesh, ax, f"collision probability over {n} repeats {NO_UNIT}")
        elif rest:
            _colorbar(fig, mesh, ax, f"collision fraction over {', '.join(rest)} {NO_UNIT}")
        else:
            hit = int(np.nansum(values))
            free = int(np.sum(values == 0))
            handles = [
                Patch(facecolor="black", edgecolor="0.4", label=f"collision: {hit:,}"),
                Patch(facecolor="white", edgecolor="0.4", label=f"no collision: {free:,}"),
            ]
            if missing:
                handles += outcome_handles(None, missing)[3:]
    else:
        cmap = plt.get_cmap("viridis").with_extremes(bad="white")
        mesh = ax.pcolormesh(_edges(xs), _edges(ys), values, cmap=cmap, rasterized=True)
        attrs = ds[var].attrs
        label = str(attrs.get("long_name", var))
        if rest:
            label = f"mean {label} over {', '.join(rest)}"
        label += f" ({attrs['units']})" if attrs.get("units") else f" {NO_UNIT}"
        _colorbar(fig, mesh, ax, label)
        if np.isnan(values).any():
            handles = [Patch(facecolor="white", edgecolor="0.4", label="no value (NaN)")]
    if marks:
        handles += _draw_marks(ax, marks)
        ax.set_aspect("equal")
    ex, ey = _edges(xs), _edges(ys)
    ax.set_xlim(ex[0], ex[-1])
    ax.set_ylim(ey[0], ey[-1])
    for set_ticks, centres, names in ((ax.set_xticks, xs, xnames), (ax.set_yticks, ys, ynames)):
        if names is None:
            ticks = _ticks(centres)
            set_ticks(ticks, _tick_labels(ticks))
        else:
            set_ticks(centres, names)
    if legend and handles:
        _map_key(ax, handles)
    _finish(ax, ds, x, y, title, y_down)
    if new:
        _room_for_title(fig, ax)
    return fig


def _room_for_title(fig: Figure, ax: Axes) -> None:
    """Lower the axes' top so that their title's lines fit (fixed margins, no layout engine)."""
    title = ax.get_title()
    lines = title.count("\n") + 1 if title else 0
    fig.subplots_adjust(top=1 - (0.25 + 0.22 * lines) / fig.get_figheight())


def _map_key(ax: Axes, handles: list[Any]) -> None:
    """A failure map's key, below its axes (it replaces any key there)."""
    ax.legend(
        handles=handles,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.12),
        ncol=min(2, len(handles)),
        fontsize="small",
        frameon=False,
    )


def _outcome_grid(ds: xr.Dataset, x: str, y: str) -> tuple[np.ndarray, int] | None:
    """A map's outcomes over ``y`` x ``x`` (NaN where not computed) and how many are not.

    None where the map is not of one episode per cell over exactly ``x`` and ``y``.
    """
    if "outcome" not in ds or set(ds["collided"].dims) != {x, y}:
        return None
    done = ds["outcome"] >= 0
    values = ds["outcome"].where(done).transpose(y, x).values
    return values, int((~done).sum())


def failure_maps(
    maps: Iterable[tuple[xr.Dataset, str | None]],
    x: str,
    y: str,
    *,
    marks: Mapping[str, Any] | None = None,
    y_down: bool = False,
) -> Iterator[Figure]:
    """:func:`failure_map` of each ``(ds, title)`` in turn, drawn into one figure.

    Yields the figure once each map is drawn: save it before asking for the next.
    A map of outcomes (one episode per cell) over the same grid as the map before
    keeps that map's axes, ticks and marks, and gets its own colours, key and
    title: the figure is the one :func:`failure_map` draws for it, made without
    building the axes again. Other maps are drawn afresh. The figure is closed
    at the end.
    """
    fig: Figure | None = None
    grid: tuple[np.ndarray, np.ndarray] | None = None
    try:
        for ds, title in maps:
            outcome = _outcome_grid(ds, x, y)
            here = (ds[x].values, ds[y].values)
            same = (
                fig is not None
                and outcome is not None
                and grid is not None
                and all(np.array_equal(a, b) for a, b in zip(here, grid, strict=True))
            )
            if fig is not None and outcome is not None and same:
                ax = fig.axes[0]
                values, missing = outcome
                counts = [int(np.sum(values == k)) for k in range(3)]
                ax.collections[0].set_array(np.ma.masked_invalid(values))
                _map_key(ax, outcome_handles(counts, missing) + _mark_handles(marks or {}))
                _set_title(ax, title or "")
                _room_for_title(fig, ax)
            else:
                if fig is not None:
                    plt.close(fig)
                fig = failure_map(ds, x, y, title=title, marks=marks, y_down=y_down)
                grid = here if outcome is not None else None
            yield fig
    finally:
        if fig is not None:
            plt.close(fig)


def search_map(
    ds: xr.Dataset,
    x: str,
    y: str,
    *,
    var: str = "best_rho",
    where: Mapping[str, Any] | None = None,
    ax: Axes | None = None,
    title: str | None = None,
    marks: Mapping[str, Any] | None = None,
    y_down: bool = False,
    legend: bool = True,
) -> Figure:
    """Draw a worst-case map (``aacas falsify --grid``): one per-cell result over two dims.

    Cells not computed yet are blank. Other dims are selected by ``where`` or
    averaged, as in :func:`failure_map`.

    Args:
        ds: the map, with ``best_rho``, ``falsified`` and ``simulations`` per cell.
        x: dim along the horizontal axis.
        y: dim along the vertical axis.
        var: ``best_rho`` (the least robustness found, m; < 0: a collision),
            ``falsified`` (the fraction where averaged), ``simulations`` or
            ``first_falsified``.
        where: ``{dim: value}`` selections (nearest value) of other dims.
        ax: axes to draw into (a new figure otherwise).
        title: axes title.
        marks: the evader start, goal and collision circle (:func:`failure_map`).
        y_down: the paper's orientation, ``y`` growing downward.
        legend: draw the key below the axes.
    """
    done = ds["simulations"] >= 0
    view = xr.Dataset(
        {
            var: ds[var].where(done),  # NaN where not computed yet
            "collided": ds["falsified"].where(done),
        }
    )
    view[var].attrs.update(ds[var].attrs)
    return failure_map(
        view,
        x,
        y,
        where=where,
        ax=ax,
        title=title,
        marks=marks,
        var=var,
        y_down=y_down,
        legend=legend,
    )


def _finish(ax: Axes, ds: xr.Dataset, x: str, y: str, title: str | None, y_down: bool) -> None:
    """Orientation (``y_down``: the paper's), axis labels with units, title."""
    if y_down != ax.yaxis_inverted():
        ax.invert_yaxis()
    ax.set_xlabel(_label(ds, x))
    ax.set_ylabel(_label(ds, y))
    if title:
        _set_title(ax, title)


#: The classes of a failure map held against the unavoidable set ``U(T)``, in code order.
REACH_CLASSES = (
    ("caught, unavoidable", "black"),
    ("caught, escapable (weak evader)", "tab:red"),
    ("escaped, unavoidable (weak adversary)", "gold"),
    ("escaped, escapable", "white"),
)


def reach_classes(caught: xr.DataArray, unavoidable: xr.DataArray) -> xr.DataArray:
    """Per cell, the class of :data:`REACH_CLASSES` (0-3): caught or not, in ``U(T)`` or not."""
    caught, unavoidable = xr.align(caught.astype(bool), unavoidable.astype(bool), join="exact")
    code = xr.where(caught, 0, 2) + xr.where(unavoidable, 0, 1)
    return code.rename("reach_class")


def reach_map(
    caught: xr.DataArray,
    unavoidable: xr.DataArray,
    x: str,
    y: str,
    *,
    ax: Axes | None = None,
    title: str | None = None,
    marks: Mapping[str, Any] | None = None,
    y_down: bool = False,
    legend: bool = True,
) -> Figure:
    """A failure map held against ``U(T)``: four classes, counted in the key.

    ``caught`` and ``unavoidable`` are boolean maps over the same ``x`` and ``y``
    dims (and coordinates). Black: caught from a start where capture is unavoidable;
    red: caught although an evader could have escaped (the evader's weakness); gold:
    escaped although capture was unavoidable (the adversary did not play its best);
    white: escaped, escapable.
    """
    code = reach_classes(caught, unavoidable).transpose(y, x)
    new = ax is None
    if ax is None:
        new_fig, ax = plt.subplots(figsize=(6.4, 6.4 if legend else 5.0))
        new_fig.subplots_adjust(left=0.14, right=0.97, bottom=0.27 if legend else 0.11, top=0.88)
    fig = ax.get_figure()
    assert isinstance(fig, Figure)
    ds = code.to_dataset()
    for dim in (x, y):  # the axes' units, from either map
        units = caught[dim].attrs.get("units") or unavoidable[dim].attrs.get("units")
        if units:
            ds[dim].attrs["units"] = units
    xs, _ = _axis_values(ds, x)
    ys, _ = _axis_values(ds, y)
    cmap = ListedColormap([c for _, c in REACH_CLASSES])
    ax.pcolormesh(
        _edges(xs), _edges(ys), code.values, cmap=cmap, vmin=-0.5, vmax=3.5, rasterized=True
    )
    values = code.values
    handles: list[Any] = [
        Patch(facecolor=c, edgecolor="0.4", label=f"{label}: {int(np.sum(values == k)):,}")
        for k, (label, c) in enumerate(REACH_CLASSES)
    ]
    if marks and "evader" in marks:
        _draw_points(ax, marks)
        handles += _mark_handles({k: v for k, v in marks.items() if k != "collision_radius"})
        ax.set_aspect("equal")
    ex, ey = _edges(xs), _edges(ys)
    ax.set_xlim(ex[0], ex[-1])
    ax.set_ylim(ey[0], ey[-1])
    if legend:
        ax.legend(
            handles=handles,
            loc="upper center",
            bbox_to_anchor=(0.5, -0.12),
            ncol=2,
            fontsize="small",
            frameon=False,
        )
    _finish(ax, ds, x, y, title, y_down)
    if new and title:
        _room_for_title(fig, ax)
    return fig


#: A sampled map's default bin count gives about this many samples per bin.
SAMPLES_PER_BIN = 10


def default_bins(samples: int) -> int:
    """Bins per axis for ``samples`` samples: about :data:`SAMPLES_PER_BIN` per bin.

    ``round(sqrt(samples / SAMPLES_PER_BIN))``, from 2 to 200: 4,096 samples get 20 x 20
    bins (10.2 per bin on average), 65,536 get 81 x 81 (10.0).
    """
    return int(np.clip(round(np.sqrt(samples / SAMPLES_PER_BIN)), 2, 200))


def sample_map(
    ds: xr.Dataset,
    x: str,
    y: str,
    *,
    bins: int | None = None,
    where: Mapping[str, Any] | None = None,
    title: str | None = None,
    y_down: bool = False,
    marks: Mapping[str, Any] | None = None,
    min_samples: int = 5,
) -> Figure:
    """Collision fraction of a sampled sweep, binned over two sampled coordinates, with a key.

    Grid dims are selected by ``where`` (nearest value) or pooled. A bin's shade is
    the fraction of its samples that collided; bins without samples are drawn in the
    "no samples" colour, and bins with fewer than ``min_samples`` samples are
    hatched (their fraction rests on a handful of episodes). The key gives the
    number of samples and their count per bin. ``bins`` (per axis) defaults to
    :func:`default_bins` of the sample count: about :data:`SAMPLES_PER_BIN` samples per
    bin on average. Ticks include both ends of the sampled range; ``marks`` (as in
    :func:`failure_map`) draws the evader start, goal and collision circle; ``y_down``
    gives the paper's orientation.
    """
    for name in (x, y):
        if name not in ds.coords or ds[name].dims != ("sample",):
            raise ValueError(f"{name!r} is not a sampled coordinate of the result")
    if bins is None:
        bins = default_bins(ds.sizes["sample"])
    if not isinstance(bins, int) or bins < 1:
        raise ValueError(f"bins must be a positive whole number, got {bins!r}")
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
    fig, ax = plt.subplots(figsize=(5.8, 6.8))
    fig.subplots_adjust(left=0.14, right=0.93, bottom=0.3, top=0.9)
    cmap = plt.get_cmap("gray_r").with_extremes(bad=_NOT_COMPUTED)
    mesh = ax.pcolormesh(edges_x, edges_y, frac.T, cmap=cmap, vmin=0, vmax=1, rasterized=True)
    _colorbar(fig, mesh, ax, f"collision fraction of the bin's samples {NO_UNIT}")
    sparse = (count > 0) & (count < min_samples)
    if sparse.any():
        # Hatched, see-through: the bin's shade shows under red lines.
        ax.pcolor(
            edges_x,
            edges_y,
            np.ma.masked_where(~sparse.T, np.ones_like(count.T)),
            hatch="///",
            facecolor="none",
            edgecolor="tab:red",
            linewidth=0.0,
        )
    filled = count[count > 0]
    n_samples = int(done.sum())
    per_bin = (
        f"{int(filled.min())}-{int(filled.max())} per bin (median {float(np.median(filled)):g})"
        if filled.size
        else "none in any bin"
    )
    handles: list[Any] = [
        Patch(
            facecolor="white",
            edgecolor="0.4",
            label=f"{n_samples:,} samples in {bins} x {bins} bins, {per_bin}",
        ),
        Patch(
            facecolor=_NOT_COMPUTED,
            edgecolor="0.4",
            label=f"no samples: {int(np.sum(count == 0)):,} bins",
        ),
    ]
    if sparse.any():
        handles.append(
            Patch(
                facecolor="white",
                edgecolor="tab:red",
                hatch="///",
                label=f"fewer than {min_samples} samples: {int(sparse.sum()):,} bins",
            )
        )
    if marks:
        handles += _draw_marks(ax, marks)
    ax.set_xlim(edges_x[0], edges_x[-1])
    ax.set_ylim(edges_y[0], edges_y[-1])
    for set_ticks, edges in ((ax.set_xticks, edges_x), (ax.set_yticks, edges_y)):
        ticks = _ticks(edges)
        set_ticks(ticks, _tick_labels(ticks))
    ax.legend(
        handles=handles,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.12),
        ncol=1,
        fontsize="small",
        frameon=False,
    )
    _finish(ax, ds, x, y, title, y_down)
    if title:
        _room_for_title(fig, ax)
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
    y_down: bool = False,
) -> Figure:
    """One failure map per value of dim ``by`` (the paper's Fig. 9 layout), one key."""
    values = list(ds[by].values)
    nrows = -(-len(values) // ncols)
    height = 4.6 * nrows + 0.6
    fig, axes = plt.subplots(nrows, ncols, figsize=(5.0 * ncols, height), squeeze=False)
    bottom = (0.65 + 0.6) / height  # x labels, then a two-row key
    lines = suptitle.count("\n") + 1 if suptitle else 0
    top = 1 - (0.45 + 0.22 * lines) / height
    fig.subplots_adjust(left=0.08, right=0.98, bottom=bottom, top=top, wspace=0.25, hspace=0.3)
    for i, value in enumerate(values):
        title = titles[i] if titles else f"{by} = {value}"
        failure_map(
            ds.sel({by: value}),
            x,
            y,
            ax=axes.flat[i],
            title=title,
            marks=marks,
            y_down=y_down,
            legend=False,
        )
    for ax in axes.flat[len(values) :]:
        ax.set_visible(False)
    handles = outcome_handles() if "outcome" in ds else []
    handles += _mark_handles(marks or {})
    if handles:
        fig.legend(handles=handles, loc="lower center", ncol=3, frameon=False)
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
    """Paths of the evader, each pursuer and scripted obstacles in one episode.

    The marks are :mod:`aacas.style`'s: each agent's path in its colour, its start a
    hollow circle, its end a filled dot; the goal a gold star; the red dotted circle
    (``collision_radius``) around the evader's last position.
    """
    fig, ax = plt.subplots(figsize=(6.4, 5.0), layout="constrained")
    ex = traj.evader.x[:, episode]
    ey = traj.evader.y[:, episode]
    last = np.flatnonzero(~np.isnan(ex))[-1]
    agents = [("evader", traj.evader)] + [
        (style.pursuer_name(j, len(traj.pursuers)), p) for j, p in enumerate(traj.pursuers)
    ]
    for a, (name, agent) in enumerate(agents):
        colour = style.agent_colour(a)
        x, y = agent.x[:, episode], agent.y[:, episode]
        ax.plot(x, y, color=colour, label=name)
        ax.plot(x[0], y[0], ls="", color=colour, zorder=5, **style.START_STYLE)
        ax.plot(x[last], y[last], ls="", color=colour, zorder=5, **style.POSITION_STYLE)
    _position_handles(ax)
    if traj.pursuers:
        if collision_radius is not None:
            ax.add_patch(
                Circle(
                    (ex[last], ey[last]),
                    collision_radius,
                    label=f"collision radius {collision_radius:g} m (at the end)",
                    **style.COLLISION_STYLE,
                )
            )
    for k in range(traj.obstacles_x.shape[2]):
        ax.plot(
            traj.obstacles_x[:, episode, k],
            traj.obstacles_y[:, episode, k],
            color=style.OBSTACLE_COLOUR,
            label="obstacle" if k == 0 else None,
        )
        ax.plot(
            traj.obstacles_x[last, episode, k],
            traj.obstacles_y[last, episode, k],
            ls="",
            **style.OBSTACLE_STYLE,
        )
    if goal is not None:
        ax.plot(*goal, ls="", label="goal", **style.GOAL_STYLE)
    ax.set_aspect("equal", adjustable="datalim")
    ax.margins(0.06)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    fig.legend(loc="outside lower center", ncol=4, fontsize="small", frameon=False)
    if title:
        _set_title(ax, title, room=0.8)  # the layout engine may move the axes
    return fig


def _position_handles(ax: Axes, now: bool = False) -> None:
    """Key entries (no artists drawn) for the start and the end (or current) marks."""
    for label, kw in (
        ("start", style.START_STYLE),
        ("position now" if now else "end", style.POSITION_STYLE),
    ):
        ax.plot([], [], ls="", color="0.3", label=label, **kw)


def frame_indices(last: int, max_frames: int = 150) -> np.ndarray:
    """At most ``max_frames`` evenly spaced steps from 0 to ``last``, both included."""
    count = max(1, min(last + 1, max_frames))
    return np.unique(np.round(np.linspace(0, last, count)).astype(int))


@dataclass
class EpisodeAnimation:
    """The frames of an episode's animation: a figure and how to draw each frame.

    Attributes:
        figure: the figure the frames are drawn on.
        frames: the steps shown, one per frame.
        update: ``update(step)`` redraws the figure at ``step``.
    """

    figure: Figure
    frames: np.ndarray
    update: Callable[[int], None]


def animation(
    traj: Trajectories,
    episode: int = 0,
    *,
    title: str | None = None,
    goal: tuple[float, float] | None = None,
    collision_radius: float | None = None,
    max_frames: int = 150,
) -> EpisodeAnimation:
    """An animation of one episode: every agent, their trails, the collision circle, the clock.

    At most ``max_frames`` frames, at evenly spaced steps, the last step included.
    The marks are :mod:`aacas.style`'s (as :func:`trajectories`): each agent's start a
    hollow circle, its position now a filled dot. Write it with :func:`save_animation`.
    """
    ex = traj.evader.x[:, episode]
    ey = traj.evader.y[:, episode]
    last = int(np.flatnonzero(~np.isnan(ex))[-1])
    paths = [(traj.evader.x[:, episode], traj.evader.y[:, episode])] + [
        (p.x[:, episode], p.y[:, episode]) for p in traj.pursuers
    ]
    frames = frame_indices(last, max_frames)

    xs = [x[: last + 1] for x, _ in paths]
    ys = [y[: last + 1] for _, y in paths]
    if goal is not None:
        xs.append(np.array([goal[0]]))
        ys.append(np.array([goal[1]]))
    pad = (collision_radius or 0.0) + 1.0
    x0, x1 = min(np.nanmin(a) for a in xs) - pad, max(np.nanmax(a) for a in xs) + pad
    y0, y1 = min(np.nanmin(a) for a in ys) - pad, max(np.nanmax(a) for a in ys) + pad
    # The figure's shape follows the scene's (equal axes), the key sits below.
    aspect = float(np.clip((y1 - y0) / (x1 - x0), 0.3, 1.2))
    width = 6.0
    height = 0.8 * width * aspect + 1.6
    fig, ax = plt.subplots(figsize=(width, height))
    fig.subplots_adjust(left=0.14, right=0.97, bottom=1.2 / height, top=1 - 0.6 / height)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if title:
        _set_title(ax, title)
        _room_for_title(fig, ax)
    if goal is not None:
        ax.plot(*goal, ls="", label="goal", **style.GOAL_STYLE)
    circle = None
    if collision_radius is not None:
        circle = Circle(
            (ex[0], ey[0]),
            collision_radius,
            label=f"collision radius {collision_radius:g} m",
            **style.COLLISION_STYLE,
        )
        ax.add_patch(circle)
    moving = []
    for a, (x, y) in enumerate(paths):
        colour = style.agent_colour(a)
        name = "evader" if a == 0 else style.pursuer_name(a - 1, len(paths) - 1)
        ax.plot(x[0], y[0], ls="", color=colour, zorder=5, **style.START_STYLE)
        (trail,) = ax.plot([], [], color=colour, label=name)
        (dot,) = ax.plot([], [], ls="", color=colour, zorder=6, **style.POSITION_STYLE)
        moving.append((trail, dot, x, y))
    _position_handles(ax, now=True)
    clock = ax.text(0.02, 0.96, "", transform=ax.transAxes, va="top", family="monospace")
    fig.legend(loc="lower center", ncol=4, fontsize="small", frameon=False)

    def update(k: int) -> None:
        for trail, dot, x, y in moving:
            trail.set_data(x[: k + 1], y[: k + 1])
            dot.set_data([x[k]], [y[k]])
        if circle is not None:
            circle.center = (float(ex[k]), float(ey[k]))
        clock.set_text(f"t = {float(traj.t[k]):5.2f} s")

    return EpisodeAnimation(fig, frames, update)


def save_animation(
    anim: EpisodeAnimation,
    path: str | os.PathLike[str],
    fps: int = 15,
    dpi: int = 80,
    progress: Callable[[int], None] | None = None,
) -> None:
    """Write an animation: ``.gif`` with Pillow, ``.mp4`` with ffmpeg; each frame drawn once.

    ``progress`` is called with 1 after each frame.

    Raises:
        RuntimeError: for an ``.mp4`` where no ``ffmpeg`` is installed, or another suffix.
    """
    from matplotlib.animation import FFMpegWriter, PillowWriter

    suffix = Path(path).suffix.lower()
    if suffix == ".gif":
        writer: Any = PillowWriter(fps=fps)
    elif suffix == ".mp4":
        if not FFMpegWriter.isAvailable():
            raise RuntimeError("writing an MP4 needs ffmpeg on PATH; install it or use --gif")
        writer = FFMpegWriter(fps=fps, codec="h264", extra_args=["-pix_fmt", "yuv420p"])
    else:
        kind = suffix or "a file without a suffix"
        raise RuntimeError(f"cannot write an animation as {kind}: use .gif or .mp4")
    with writer.saving(anim.figure, str(path), dpi):
        for k in anim.frames:
            anim.update(int(k))
            writer.grab_frame()
            if progress is not None:
                progress(1)


#: Orbit directions by name: ``w = +1`` circles clockwise, ``w = -1`` counter-clockwise.
ORBIT_DIRECTIONS = {"cw": 1.0, "ccw": -1.0}


def _unit(u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(u, v)`` scaled to unit length; zero where the field vanishes."""
    norm = np.hypot(u, v)
    safe = np.where(norm > 0, norm, 1.0)
    return np.where(norm > 0, u / safe, 0.0), np.where(norm > 0, v / safe, 0.0)


def vector_field(
    r_safe: float = 5.0,
    k_conv: float = 0.01,
    direction: str = "cw",
    *,
    goal: tuple[float, float] | None = None,
    extent: float | None = None,
    n: int = 16,
    ring: int = 24,
) -> Figure:
    """The planner's two vector fields about one obstacle at the origin, side by side.

    Left, the go-to-goal field: unit vectors from every point towards ``goal``.
    Right, the orbit field :func:`aacas.components.fields.orbit_field` as unit vectors (arrows on
    an ``n`` by ``n`` grid and stream lines), with the safety circle ``|e| = r_safe``,
    its limit cycle, and ``ring`` arrows on it: tangent there, pointing outward
    inside the circle and inward outside.

    Args:
        r_safe: safety radius (m).
        k_conv: convergence gain (1/m^2).
        direction: ``"cw"`` (clockwise, ``w = +1``) or ``"ccw"`` (``w = -1``).
        goal: goal position (m); default ``(0, 2 r_safe)``, ahead of the obstacle.
        extent: half-width of the square shown (m); default ``2.5 r_safe``.
        n: arrows per side of the grid (an even number leaves out the centre).
        ring: arrows drawn on the safety circle.
    """
    from aacas.components.fields import orbit_field

    if direction not in ORBIT_DIRECTIONS:
        raise ValueError(f"direction {direction!r}: choose from {', '.join(ORBIT_DIRECTIONS)}")
    if not r_safe > 0:
        raise ValueError(f"r_safe must be positive, got {r_safe}")
    w = ORBIT_DIRECTIONS[direction]
    half = 2.5 * r_safe if extent is None else extent
    gx, gy = (0.0, 2.0 * r_safe) if goal is None else goal
    axis = np.linspace(-half, half, n)
    x, y = np.meshgrid(axis, axis)

    # Arrows in metres: 0.6 of the grid's spacing; on the circle, 0.6 of the arc between.
    grid = {"angles": "xy", "scale_units": "xy", "scale": 1 / (0.6 * (axis[1] - axis[0]))}
    arc = {"angles": "xy", "scale_units": "xy", "scale": ring / (0.6 * 2 * np.pi * r_safe)}

    fig, (left, right) = plt.subplots(1, 2, figsize=(9.0, 4.7), layout="constrained")
    # Go-to-goal: the heading the planner takes when no obstacle is close.
    u, v = _unit(gx - x, gy - y)
    left.quiver(x, y, u, v, color="tab:blue", pivot="mid", width=0.004, **grid)
    left.plot(gx, gy, ls="", label="goal", **style.GOAL_STYLE)
    left.set_title("go-to-goal field")

    # Orbit field about the obstacle, e = p - c with c at the origin.
    params = (np.asarray(r_safe, float), np.asarray(k_conv, float), np.asarray(w, float))
    fine = np.linspace(-half, half, 120)
    fx, fy = np.meshgrid(fine, fine)
    su, sv = _unit(*orbit_field(fx, fy, *params))
    right.streamplot(fx, fy, su, sv, color="0.7", density=0.7, linewidth=0.8, arrowsize=0.8)
    u, v = _unit(*orbit_field(x, y, *params))
    right.quiver(x, y, u, v, color="tab:blue", pivot="mid", width=0.004, **grid)
    theta = np.linspace(0.0, 2 * np.pi, ring, endpoint=False)
    cx, cy = r_safe * np.cos(theta), r_safe * np.sin(theta)
    cu, cv = _unit(*orbit_field(cx, cy, *params))
    right.quiver(cx, cy, cu, cv, color="tab:red", pivot="mid", width=0.005, **arc)
    sense = "clockwise" if w > 0 else "counter-clockwise"
    right.set_title(f"orbit field ({sense}, k_conv = {k_conv:g})")

    for ax in (left, right):
        ax.add_patch(
            Circle(
                (0.0, 0.0),
                r_safe,
                fill=False,
                color="tab:red",
                linewidth=1.6,
                label=f"safety circle r_safe = {r_safe:g} m",
            )
        )
        ax.plot(0.0, 0.0, ls="", label="obstacle", **style.OBSTACLE_STYLE)
        ax.set_xlim(-half * 1.05, half * 1.05)
        ax.set_ylim(-half * 1.05, half * 1.05)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    left.legend(loc="lower left", fontsize="small", framealpha=0.9)
    return fig


def many_trajectories(
    batches: Sequence[Trajectories],
    *,
    title: str | None = None,
    goal: tuple[float, float] | None = None,
    alpha: float | None = None,
    ax: Axes | None = None,
) -> Figure:
    """The paths of many episodes on one axes: evaders blue, pursuers red, thin and faint.

    Each episode of each batch (``(F, B)`` arrays, NaN after its end) is one evader
    line and one line per pursuer (``Line2D`` artists with ``gid`` ``"evader"`` and
    ``"pursuer"``); starts are circles, ends crosses. ``alpha`` defaults to a value
    that falls as the episodes grow in number. The key sits inside the axes; y
    points up.
    """
    if ax is None:
        fig, ax = plt.subplots(figsize=(7.0, 6.0), layout="constrained")
    else:
        fig = ax.get_figure()  # type: ignore[assignment]
    count = sum(int(t.evader.x.shape[1]) for t in batches)
    if alpha is None:
        alpha = float(np.clip(8.0 / max(count, 1) ** 0.5, 0.08, 0.8))
    width = 0.7
    agents = ("evader", "pursuer")
    colours = {"evader": "tab:blue", "pursuer": "tab:red"}
    for traj in batches:
        paths = [("evader", traj.evader)] + [("pursuer", p) for p in traj.pursuers]
        for gid, states in paths:
            x, y = states.x, states.y
            for b in range(x.shape[1]):
                ax.plot(x[:, b], y[:, b], color=colours[gid], lw=width, alpha=alpha, gid=gid)
            alive = ~np.isnan(x)
            last = np.maximum(alive.sum(axis=0) - 1, 0)
            cols = np.arange(x.shape[1])
            ax.scatter(x[0], y[0], s=10, marker="o", color=colours[gid], alpha=min(1.0, 2 * alpha))
            ax.scatter(
                x[last, cols],
                y[last, cols],
                s=14,
                marker="x",
                color=colours[gid],
                alpha=min(1.0, 2 * alpha),
                linewidths=0.8,
            )
    handles: list[Any] = [
        Line2D([], [], color=colours[a], lw=1.5, label=f"{a} paths") for a in agents
    ]
    handles += [
        Line2D([], [], color="0.3", marker="o", ls="", markersize=4, label="start"),
        Line2D([], [], color="0.3", marker="x", ls="", markersize=5, label="end"),
    ]
    if goal is not None:
        ax.plot(*goal, "*", color="gold", markersize=14, markeredgecolor="k", gid="goal")
        handles.append(
            Line2D(
                [],
                [],
                marker="*",
                color="gold",
                markeredgecolor="k",
                ls="",
                markersize=10,
                label="goal",
            )
        )
    ax.set_aspect("equal", adjustable="datalim")
    ax.margins(0.05)
    if ax.yaxis_inverted():
        ax.invert_yaxis()
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(handles=handles, loc="best", fontsize="small", framealpha=0.85)
    if title:
        ax.set_title(title)
    return fig

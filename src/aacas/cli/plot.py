"""``aacas plot`` and ``aacas fields-plot``: maps of a result; the planner's vector fields."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any

import typer

from aacas.cli.common import _guarded, _marks, _save_figure, check_image, console
from aacas.core.atomic import check_output_file
from aacas.core.errors import ConfigError, first_line

PLOT_VARIABLES = (
    "collided",
    "outcome",
    "min_separation",
    "collision_time",
    "t_closest",
    "lowc_time",
    "lowc_duration",
    "near_collisions",
)


@_guarded
def plot(
    store: Annotated[
        Path,
        typer.Argument(help="Zarr store (or .nc) written by 'aacas sweep' or 'falsify --grid'."),
    ],
    x: Annotated[str, typer.Option("--x", help="Axis along the horizontal.")],
    y: Annotated[str, typer.Option("--y", help="Axis along the vertical.")],
    where: Annotated[
        list[str] | None, typer.Option("--where", help="AXIS=VALUE selection (repeatable).")
    ] = None,
    out: Annotated[Path, typer.Option(help="PNG to write.")] = Path("map.png"),
    bins: Annotated[
        int | None,
        typer.Option(
            min=2, help="Bins per sampled axis (default: about 10 samples per bin, 2 to 200)."
        ),
    ] = None,
    var: Annotated[
        str | None,
        typer.Option(
            help="What to map: collided (collision or not; the default), outcome (collision "
            "/ goal / time-out), min_separation, collision_time, or a DAA metric (t_closest, "
            "lowc_time, lowc_duration, near_collisions). Of a falsify --grid map: best_rho "
            "(the least robustness found, m; the default), falsified, simulations or "
            "first_falsified."
        ),
    ] = None,
    y_down: Annotated[
        bool, typer.Option("--y-down", help="The paper's orientation: y grows downward.")
    ] = False,
    reach: Annotated[
        Path | None,
        typer.Option(
            help="A map of U(T) written by 'aacas reach --out' for the same grid: hold the "
            "collisions against it (four classes, counted)."
        ),
    ] = None,
) -> None:
    """Draw a failure-set map slice over two axes (collisions, outcomes or a variable).

    Other grid axes are selected with --where (nearest value) or averaged over; the
    title names the slice and its success rate. With --reach, each cell is classed
    by whether it collided and whether capture was unavoidable there. Of a worst-case
    map (falsify --grid): a per-cell result, the title the cells falsified.
    """
    check_image(out)
    check_output_file(out)
    from aacas.sweeps.results import MAP_VARIABLES, reading

    if var is not None and var not in (*PLOT_VARIABLES, *MAP_VARIABLES):
        raise ConfigError(f"--var {var}: choose from {', '.join(PLOT_VARIABLES)}")
    with reading(store):  # chunk by chunk: memory does not grow with the store
        fig, title = _plot(store, x, y, where, bins, var, y_down, reach)
    _save_figure(fig, out)
    console.print(f"{title.replace(chr(10), '; ')}. Wrote {out}", highlight=False)


def _plot(
    store: Path,
    x: str,
    y: str,
    where: list[str] | None,
    bins: int | None,
    var: str | None,
    y_down: bool,
    reach: Path | None,
) -> tuple[Any, str]:
    """``aacas plot``'s figure and title, from the store read chunk by chunk (Dask)."""
    from aacas.plots import describe_selection, failure_map, reach_map, sample_map, select
    from aacas.sweeps.reading import lazy_variables
    from aacas.sweeps.results import FALSIFY_GRID, open_result

    result = open_result(store)
    sel = _parse_where(where)
    if result.kind == FALSIFY_GRID:
        return _plot_map(result, x, y, sel, var, y_down, reach)
    var = var or "collided"
    if var not in PLOT_VARIABLES:
        raise ConfigError(f"--var {var}: choose from {', '.join(PLOT_VARIABLES)}")
    config = result.config
    ds = lazy_variables(result.dataset(), ["outcome", "collided", var])
    for key in sel:
        if key not in ds.dims or key == "sample":
            raise ConfigError(f"--where {key}: not a grid axis; axes: {list(ds['outcome'].dims)}")
    _check_axes(ds, x, y)
    title = _plot_title(ds, x, y, sel, describe_selection(ds, sel), select)
    if reach is not None:
        figure = _reach_figure(ds, config, reach, x, y, sel, title, y_down, select, reach_map)
        return figure, title
    try:
        if x in ds["outcome"].dims and y in ds["outcome"].dims:
            fig = failure_map(
                ds, x, y, where=sel, title=title, var=var, y_down=y_down, marks=_marks(config, x, y)
            )
        else:
            if var != "collided":
                raise ConfigError("--var: a map of samples shows the collision fraction only")
            fig = sample_map(
                ds,
                x,
                y,
                bins=bins,
                where=sel,
                title=title,
                y_down=y_down,
                marks=_marks(config, x, y),
            )
    except (ValueError, KeyError) as exc:
        raise ConfigError(f"cannot draw that map: {exc}") from None
    return fig, title


def _plot_map(
    result: Any,
    x: str,
    y: str,
    sel: dict[str, Any],
    var: str | None,
    y_down: bool,
    reach: Path | None,
) -> tuple[Any, str]:
    """``aacas plot`` of a worst-case map: a per-cell result over two grid axes."""
    from aacas.plots import describe_selection, search_map, select
    from aacas.sweeps.results import MAP_VARIABLES, map_table

    if reach is not None:
        raise ConfigError(
            f"--reach: holds a sweep's collisions against U(T); {result.path} is a falsify "
            "--grid map (one search per cell, no episodes); see 'aacas study ground-truth'"
        )
    var = var or "best_rho"
    if var not in MAP_VARIABLES:
        raise ConfigError(f"--var {var}: a falsify --grid map has {', '.join(MAP_VARIABLES)}")
    ds = result.dataset()
    dims = [str(d) for d in ds["best_rho"].dims]
    for key in [*sel, x, y]:
        if key not in dims:
            option = "--where" if key in sel else "--x" if key == x else "--y"
            raise ConfigError(
                f"{option} {key}: not a grid axis of the map; axes: {dims}{_nearest(key, dims)}"
            )
    part = select(ds[list(MAP_VARIABLES)], sel)
    row = map_table(part)[0]
    rest = [d for d in dims if d not in (x, y) and d not in sel]
    slice_ = describe_selection(ds, sel) + ([f"averaged over {', '.join(rest)}"] if rest else [])
    least = f"least rho {row['least_rho']:.4g} m" if row["cells"] else "none computed yet"
    title = result.name + (f": {'; '.join(slice_)}" if slice_ else "")
    title += f"\n{row['falsified']:,} of {row['cells']:,} cells falsified; {least}"
    fig = search_map(
        ds, x, y, var=var, where=sel, title=title, y_down=y_down, marks=_marks(result.config, x, y)
    )
    return fig, title


def _nearest(name: str, names: list[str]) -> str:
    """``" (did you mean pursuer_y?)"`` for the closest of ``names``, else ``""``."""
    import difflib

    close = difflib.get_close_matches(name, names, n=1)
    return f" (did you mean {close[0]}?)" if close else ""


def _check_axes(ds: Any, x: str, y: str) -> None:
    """``--x`` and ``--y``: two grid axes, or two sampled coordinates, of the result.

    Raises:
        ConfigError: naming the option and the axis that is neither, with the result's
            axes and the nearest name; or a grid axis paired with a sampled one.
    """
    grid = [str(d) for d in ds["outcome"].dims if d != "sample"]
    sampled = [str(c) for c in ds.coords if ds[c].dims == ("sample",) and c != "sample"]
    have = grid + sampled
    for option, name in (("--x", x), ("--y", y)):
        if name not in have:
            axes = f"grid axes: {', '.join(grid) or 'none'}"
            if sampled:
                axes += f"; sampled: {', '.join(sampled)}"
            raise ConfigError(
                f"{option} {name}: not an axis of the result ({axes}){_nearest(name, have)}"
            )
    if (x in grid) != (y in grid):
        g, s = (("--x", x), ("--y", y)) if x in grid else (("--y", y), ("--x", x))
        raise ConfigError(
            f"{s[0]} {s[1]} is a sampled coordinate and {g[0]} {g[1]} a grid axis: a map "
            f"is drawn over two grid axes ({', '.join(grid)}) or two sampled coordinates "
            f"({', '.join(sampled)})"
        )


def _plot_title(
    ds: Any, x: str, y: str, where: dict[str, Any], picked: list[str], select: Any
) -> str:
    """Sweep name; the slice (values --where picked, dims averaged); its success rate."""
    part = select(ds[["outcome"]], where)["outcome"]
    done = part >= 0
    n = int(done.sum())  # reductions: a Dask-backed result is read chunk by chunk
    rate = float((done & (part != 0)).sum()) / n * 100 if n else float("nan")
    dims = [str(d) for d in ds["outcome"].dims if d not in (x, y) and d not in where]
    slice_ = list(picked) + ([f"averaged over {', '.join(dims)}"] if dims else [])
    name = str(ds.attrs.get("title", "sweep"))
    lines = [name + (f": {'; '.join(slice_)}" if slice_ else "")]
    lines.append(f"{rate:.2f} % success of {n:,} episodes")
    return "\n".join(lines)


def _reach_figure(
    ds: Any,
    config: Any,
    path: Path,
    x: str,
    y: str,
    sel: dict[str, Any],
    title: str,
    y_down: bool,
    select: Any,
    reach_map: Any,
) -> Any:
    """The collisions of one slice held against the ``unavoidable`` map in ``path``."""
    import numpy as np
    import xarray as xr

    if not path.is_file():
        raise ConfigError(f"--reach {path}: no such file")
    try:
        with xr.open_dataset(path) as f:
            u = f["unavoidable"].load()
    except (OSError, ValueError, KeyError) as exc:
        raise ConfigError(f"--reach {path}: not a map of U(T) ({first_line(exc)})") from None
    caught = select(ds[["collided", "outcome"]], sel)
    rest = [d for d in caught["collided"].dims if d not in (x, y)]
    if rest:
        raise ConfigError(f"--reach: select {', '.join(map(str, rest))} with --where")
    if not bool((caught["outcome"] >= 0).all()):
        raise ConfigError("--reach: the slice has cells not computed yet")
    u = select(u.to_dataset(), {k: v for k, v in sel.items() if k in u.dims})["unavoidable"]
    for d in (x, y):
        if d not in u.dims or not np.allclose(u[d].values, caught[d].values):
            raise ConfigError(f"--reach {path}: its {d} axis is not the sweep's")
    u = u.assign_coords({x: caught[x].values, y: caught[y].values})
    extra = [d for d in u.dims if d not in (x, y)]
    if extra:
        raise ConfigError(f"--reach {path}: select {', '.join(map(str, extra))} with --where")
    return reach_map(
        caught["collided"], u, x, y, title=title, y_down=y_down, marks=_marks(config, x, y)
    )


def _parse_where(items: list[str] | None) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items or []:
        if "=" not in item:
            raise ConfigError(f"--where expects AXIS=VALUE, got {item!r}")
        key, raw = item.split("=", 1)
        try:
            out[key] = float(raw)
        except ValueError:
            out[key] = raw
    return out


@_guarded
def fields_plot(
    out: Annotated[Path, typer.Option(help="Image to write (.png, .pdf or .svg).")] = Path(
        "fields.png"
    ),
    r_safe: Annotated[float, typer.Option(help="Safety radius (m), > 0.")] = 5.0,
    k_conv: Annotated[float, typer.Option(help="Convergence gain (1/m^2), >= 0.")] = 0.01,
    direction: Annotated[
        str, typer.Option(help="Orbit direction: cw (clockwise) or ccw (counter-clockwise).")
    ] = "cw",
) -> None:
    """Draw the planner's vector fields: go-to-goal, and the orbit field about one obstacle.

    The orbit field's unit vectors around an obstacle at the origin, with its safety
    circle (the limit cycle: tangent on it, outward inside, inward outside).
    """
    from aacas.plots import ORBIT_DIRECTIONS, vector_field

    check_image(out)
    if direction not in ORBIT_DIRECTIONS:
        raise ConfigError(f"--direction {direction}: choose from {', '.join(ORBIT_DIRECTIONS)}")
    if not (0 < r_safe < math.inf):
        raise ConfigError(f"--r-safe {r_safe:g}: must be a positive number of metres")
    if not (0 <= k_conv < math.inf):
        raise ConfigError(f"--k-conv {k_conv:g}: must be zero or positive")
    check_output_file(out)
    fig = vector_field(r_safe, k_conv, direction)
    _save_figure(fig, out, palette=True)
    console.print(f"wrote {out}", highlight=False)

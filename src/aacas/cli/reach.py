"""``aacas reach``: the HJ map of U(T), or of a closed-loop set, on a sweep's start states."""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import typer

from aacas.cli.common import (
    SetOption,
    _guarded,
    _load_sweep,
    _parse_sets,
    _progress,
    _writes,
    console,
    err_console,
)
from aacas.core.atomic import check_output_file, write_netcdf
from aacas.core.errors import ConfigError


@_guarded
@_writes
def reach(
    config: Annotated[
        Path | None,
        typer.Argument(help="Sweep TOML (default: the paper-v1 position test's start grid)."),
    ] = None,
    out: Annotated[Path, typer.Option(help="netCDF file of the map.")] = Path("reach.nc"),
    sets: SetOption = None,
    nodes: Annotated[int, typer.Option(help="Grid nodes per axis (x, y, psi).")] = 51,
    horizon: Annotated[float, typer.Option(help="Horizon T (s).")] = 4.75,
    accuracy: Annotated[
        str, typer.Option(help="Solver accuracy: low, medium, high, very_high.")
    ] = "medium",
    solver: Annotated[
        str,
        typer.Option(
            help="U(T)'s solver: hj_reachability (JAX, the reach extra), or capture (the "
            "compiled capture-time solver, no JAX)."
        ),
    ] = "hj_reachability",
    domain: Annotated[
        str | None,
        typer.Option(
            help="X_MIN,X_MAX,Y_MIN,Y_MAX of the relative positions (m), or 'auto': one "
            "square domain for all the sweep's games and starts."
        ),
    ] = None,
    evader_u_max: Annotated[
        float | None,
        typer.Option(help="The evader's turn bound (rad/s; default: its u_max, or gain * pi)."),
    ] = None,
    pursuer_u_max: Annotated[
        float | None,
        typer.Option(help="The pursuer's turn bound (rad/s; default: its u_max, or gain * pi)."),
    ] = None,
    max_tables: Annotated[
        int | None,
        typer.Option(
            min=1,
            help="Refuse sweeps that need more value tables (default: 8 for "
            "hj_reachability, no limit for capture).",
        ),
    ] = None,
    evader_policy: Annotated[
        str | None,
        typer.Option(
            help="Instead of U(T), the closed-loop set of this relative-state evader against "
            "the optimal pursuer: 'hj_optimal' (the optimal evader of U(T)'s table) or "
            "'module:function' (u_e = f(x, y, psi), rad/s, traceable by JAX)."
        ),
    ] = None,
) -> None:
    """Hamilton-Jacobi ground truth: where capture within T is unavoidable, U(T).

    Computes (or loads from the cache) the air3d backward reachable tube for the
    sweep's speeds and turn bounds, reads it at every start state and writes the map
    (value, unavoidable) as netCDF. With --solver capture, also the capture time
    at each start and whether the table's domain judges it; any number of games, each
    table cached as soon as it is solved (an interrupted run, run again, solves only
    the rest). With --evader-policy, the tube of that fixed evader instead (where the
    optimal pursuer catches it within T). Needs the reach extra (JAX, hj-reachability),
    except with --solver capture.
    """
    from aacas.studies import reach as hj_reach

    cfg = _load_sweep(config, sets) if config is not None else hj_reach.position_geometry()
    if config is None and sets:
        values = _parse_sets(sets)
        cfg = cfg.with_values(values)
    if not (math.isfinite(horizon) and horizon > 0):
        raise ConfigError(f"--horizon {horizon}: must be a positive number of seconds")
    check_output_file(out)
    _check_extra(solver)
    t0 = time.perf_counter()
    ds = hj_reach.readout(
        cfg,
        horizon=horizon,
        nodes=nodes,
        domain="auto" if domain == "auto" else (_parse_domain(domain) or hj_reach.DEFAULT_DOMAIN),
        accuracy=accuracy,
        solver=solver,
        evader_u_max=evader_u_max,
        pursuer_u_max=pursuer_u_max,
        max_tables=max_tables,
        progress=lambda n: _tables_progress(n, f"{cfg.name}: U({horizon:g} s)"),
    )
    label = f"U({horizon:g} s)"
    if evader_policy is not None:
        err_console.print(
            f"{cfg.name}: the closed-loop set of {evader_policy!r}: solving (or reading the cache)",
            highlight=False,
            soft_wrap=True,
        )
        with _progress(1, f"{cfg.name}: closed loop", "tables", fractional=True) as advance:
            done = [0.0]

            def solved(fraction: float) -> None:
                advance(fraction - done[0])
                done[0] = fraction

            ds = hj_reach.closed_loop_readout(
                cfg, ds, evader_policy, horizon=horizon, nodes=nodes, progress=solved
            )
            solved(1.0)
        label = f"the closed-loop set of {evader_policy!r} ({horizon:g} s)"
    seconds = time.perf_counter() - t0
    write_netcdf(out, ds, "--out")
    count = int(ds["unavoidable"].sum())
    outside = int((~ds["inside"]).sum())
    tables = int(ds.attrs.get("reach_table_count", len(json.loads(ds.attrs["reach_tables"]))))
    domain_note = ""
    if domain == "auto":
        domain_note = " on the domain " + ",".join(f"{v:g}" for v in ds.attrs["reach_domain"])
    unjudged = int((ds["inside"] & ~ds["judged"]).sum()) if "judged" in ds else 0
    console.print(
        f"{cfg.name}: {count:,} of {cfg.size:,} start states in {label}"
        + (f" ({outside:,} outside the table's domain)" if outside else "")
        + (f" ({unjudged:,} not judged: the domain is too small for them)" if unjudged else "")
        + f"; {tables:,} table(s), {nodes}^3 nodes{domain_note}, {seconds:.2f} s",
        highlight=False,
    )
    console.print(f"wrote {out}", highlight=False)


def _check_extra(solver: str) -> None:
    """Without JAX or hj-reachability, the one line naming the extra, before any progress."""
    import importlib.util

    if solver == "hj_reachability" and any(
        importlib.util.find_spec(name) is None for name in ("hj_reachability", "jax")
    ):
        from aacas.core.hj import _import_hj

        _import_hj()  # raises the ConfigError that names the extra


@contextmanager
def _tables_progress(n: int, label: str) -> Iterator[Callable[[float], None]]:
    """A line first (how many tables), then :func:`_progress` over them."""
    err_console.print(
        f"{label}: {n} value table(s) to solve or read from the cache", highlight=False
    )
    with _progress(n, label, "tables", fractional=True) as advance:
        yield advance


def _parse_domain(text: str | None) -> tuple[float, float, float, float] | None:
    if text is None:
        return None
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 4:
        raise ConfigError(f"--domain {text}: expected X_MIN,X_MAX,Y_MIN,Y_MAX (m)")
    return values

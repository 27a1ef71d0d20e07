"""The HJ filter against the HJ-optimal pursuer: collisions from outside U(T), by margin.

Run: ``.venv/bin/python benchmarks/hj_filter.py [--nodes 91] [--margins 0.25,0.5]``

The position test (preset ``paper-v1``: evader at the origin heading for (20, 0) at
4 m/s, pursuer at 4 m/s started on a 50 x 50 grid of ``pursuer.x`` in [0, 20] m by
``pursuer.y`` in [-10, 10] m, both turning at most 2 pi rad/s), AACAS ``both`` behind
the ``hj`` filter, against the ``hj_optimal`` pursuer; the filter and the pursuer read
the same value table of ``U(T)`` (T = 4.75 s, ``--horizon`` to change, ``--nodes`` per
axis, computed once and cached; by ``hj_reachability`` from the ``[reach]`` extra, or
with ``--solver capture`` by the compiled capture-time solver). Episodes last 4.75 s
(``--t-max`` to change). ``--headings K`` adds K pursuer headings per start. For each
filter margin it prints the collisions, those in ``U(T)``, and those from starts
outside ``U(T)`` whose value exceeds each band: a sound filter has none beyond a band
that covers the table's grid error.
"""

from __future__ import annotations

import argparse
import math
import time

from aacas.studies import reach
from aacas.studies.robustness import COLUMNS, HORIZON, ROWS, Case, case_sweep
from aacas.sweeps.sweep import Axis, run_sweep


def main() -> None:
    """Print one line per margin and band."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, default=91)
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--margins", default="0.25,0.5")
    ap.add_argument("--bands", default="0,0.25,0.5")
    ap.add_argument("--t-max", type=float, default=HORIZON)
    ap.add_argument("--horizon", type=float, default=HORIZON, help="the tables' T (s)")
    ap.add_argument(
        "--solver",
        default="hj_reachability",
        help="the tables' solver: hj_reachability (the [reach] extra) or capture",
    )
    ap.add_argument(
        "--headings",
        type=int,
        default=1,
        help="pursuer headings per start, evenly over [-pi, pi) (default 1: the paper's)",
    )
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument(
        "--u-max",
        type=float,
        default=None,
        help="both aircraft's turn-rate bound (rad/s); default: the paper's 2 pi",
    )
    args = ap.parse_args()
    row = next(r for r in ROWS if r.name == "hj")
    column = next(c for c in COLUMNS if c.name == "hj_optimal")
    bounds: dict[str, float] = {}
    if args.u_max is not None:
        bounds = {"evader.u_max": args.u_max, "pursuer.u_max": args.u_max}
    column = Case(
        column.name,
        column.label,
        {
            **column.values,
            "pursuer.nodes": args.nodes,
            "pursuer.horizon": args.horizon,
            "pursuer.solver": args.solver,
            "t_max": args.t_max,
            **bounds,
        },
    )
    for margin in (float(m) for m in args.margins.split(",")):
        flt = {
            **row.values["evader.filter"],
            "nodes": args.nodes,
            "horizon": args.horizon,
            "solver": args.solver,
            "margin": margin,
            "small_margin": True,  # below the validated margin too: this is the check
        }
        if args.u_max is not None:
            flt["pursuer_u_max"] = args.u_max
        case = Case(row.name, row.label, {**row.values, "evader.filter": flt})
        config = case_sweep(case, column, args.n)
        if args.headings > 1:
            step = 2.0 * math.pi / args.headings
            axis = Axis(field="pursuer.heading", linspace=(-math.pi, math.pi - step, args.headings))
            config = config.model_copy(update={"axes": [*config.axes, axis]})
        start = time.perf_counter()
        ds = run_sweep(config, workers=args.workers)
        seconds = time.perf_counter() - start
        got = reach.readout(  # the scenario's bounds
            config, horizon=args.horizon, nodes=args.nodes, solver=args.solver
        )
        value = got["value"].values
        in_u = got["unavoidable"].values.astype(bool)
        hit = ds["collided"].values.astype(bool)
        for band in (float(b) for b in args.bands.split(",")):
            beyond = hit & ~in_u & (value > band)
            worst = ""
            if beyond.any():
                when = ds["collision_time"].values[beyond]
                worst = (
                    f", largest V {value[beyond].max():.2f} m, caught at "
                    f"{when.min():.2f}-{when.max():.2f} s"
                )
            print(
                f"margin {margin:g} m, band {band:g} m: {int(hit.sum())} collisions of "
                f"{hit.size} starts, {int((hit & in_u).sum())} in U(T) ({int(in_u.sum())} "
                f"cells), {int(beyond.sum())} outside U(T) beyond the band{worst} "
                f"(sweep {seconds:.1f} s)"
            )


if __name__ == "__main__":
    main()

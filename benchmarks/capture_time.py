"""Capture-time tables against hj_reachability: solve times and agreement of U(T).

Run: ``.venv/bin/python benchmarks/capture_time.py [--sizes 51,91] [--horizons 4.75,15]
[--skip-hj 91]``, or ``--velocity N [--sizes 51]``: the velocity test's ``N x N`` speed
pairs (``U(15 s)``, one capture table per pair on the automatic domain), solved into an
empty cache and then read back from it, with the read-out's counts.

The paper-v1 position test's game (``v_e = v_p = 4`` m/s, both turn bounds ``2 pi``,
``R = 2`` m, the default domain). For each grid size and horizon it solves one table with
:func:`aacas.core.capture.capture_table` and, unless skipped, the same table with
:func:`aacas.core.hj.unavoidable_set` (``medium`` accuracy), neither from the cache, and
prints both wall times, the nodes of ``U(T)`` in each and where they differ (with the
largest ``|V|`` of hj_reachability's value there, against one cell), and the position
test's 50 x 50 start states (the lead-point pursuer's 'aim' heading) in each set.
hj_reachability's 91^3 tables take about 9 min (``T = 4.75`` s) and 30 min (15 s) on
two cores: ``--skip-hj 91`` leaves them out. The numba kernels are compiled (or loaded
from numba's cache) once before the timings; that time is printed apart.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

from aacas.core import capture, hj
from aacas.studies import reach

TWO_PI = 2.0 * math.pi


def position_states(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The position test's n x n starts as air3d states ``(x, y, psi)``."""
    return reach.relative_starts(reach.start_states(reach.position_geometry(n)))


def main() -> None:
    """Print one block per table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="51,91", help="nodes per axis, comma-separated")
    ap.add_argument("--horizons", default="4.75,15", help="T (s), comma-separated")
    ap.add_argument("--skip-hj", default="", help="sizes to solve without hj_reachability")
    ap.add_argument("--n", type=int, default=50, help="the position grid's points per axis")
    ap.add_argument(
        "--accuracy", default="medium", choices=hj.ACCURACIES, help="hj_reachability's accuracy"
    )
    ap.add_argument(
        "--cache-hj",
        action="store_true",
        help="read and write hj_reachability's tables in the disk cache (its time is then "
        "a solve's only on a first run)",
    )
    ap.add_argument("--velocity", type=int, default=0, help="the velocity test's N x N pairs")
    args = ap.parse_args()
    if args.velocity:
        velocity(args.velocity, [int(s) for s in args.sizes.split(",")])
        return
    sizes = [int(s) for s in args.sizes.split(",")]
    horizons = [float(t) for t in args.horizons.split(",")]
    skip = {int(s) for s in args.skip_hj.split(",") if s}
    px, py, ppsi = position_states(args.n)

    t0 = time.perf_counter()
    capture.capture_table(4.0, 4.0, nodes=11, horizon=0.5, cache=False)
    print(f"kernels compiled or loaded in {time.perf_counter() - t0:.1f} s")
    for n in sizes:
        for horizon in horizons:
            key = hj.game_key(
                4.0, 4.0, TWO_PI, TWO_PI, nodes=n, horizon=horizon, accuracy=args.accuracy
            )
            ckey = capture.CaptureKey.from_reach_key(key)
            t0 = time.perf_counter()
            table = capture.capture_table(key=ckey, cache=False)
            ours_s = time.perf_counter() - t0
            ours = table.unavoidable()
            v, inside = table.lookup(px, py, ppsi)
            ours_pos = inside & (v <= 0.0)
            print(
                f"{n}^3, T = {horizon:g} s: capture {ours_s:.1f} s ({ckey.steps} steps, "
                f"{ckey.levels} evader turns, "
                f"{ours_s / ckey.steps / math.prod(ckey.shape) * 1e9:.0f} ns per node-step); "
                f"U: {ours.sum():,} nodes, {ours_pos.sum()} of {ours_pos.size} starts",
                flush=True,
            )
            if n in skip:
                print("    hj_reachability: skipped", flush=True)
                continue
            t0 = time.perf_counter()
            ref = hj.unavoidable_set(key=key, cache=args.cache_hj)
            hj_s = time.perf_counter() - t0
            if ref.cached:
                print(f"    hj_reachability ({args.accuracy}): read from the cache", flush=True)
            theirs = ref.unavoidable
            differ = ours != theirs
            cell = max(ref.grid.spacing[:2])
            far = np.abs(ref.value[differ]).max() if differ.any() else 0.0
            v, inside = ref.lookup("value", px, py, ppsi)
            theirs_pos = inside & (v <= 0.0)
            print(
                f"    hj_reachability ({args.accuracy}) {hj_s:.1f} s "
                f"({key.steps_estimate()} steps, "
                f"{hj_s / ours_s:.0f} x the capture solver's time); "
                f"U: {theirs.sum():,} nodes; differ at {differ.sum():,} of {differ.size:,} "
                f"({100 * differ.mean():.3f} %: {(ours & ~theirs).sum()} only here, "
                f"{(theirs & ~ours).sum()} only there), max |V| there {far:.3f} m "
                f"(a cell: {cell:.2f} m); starts {theirs_pos.sum()}, "
                f"differ at {(ours_pos != theirs_pos).sum()} "
                f"({(np.abs(v[ours_pos != theirs_pos]) <= cell).sum()} of them with "
                f"|V_hj| within a cell)",
                flush=True,
            )


def velocity(n: int, sizes: list[int]) -> None:
    """The velocity test's read-out: solve every speed pair's table, then read it back."""
    import os
    import tempfile

    from aacas.studies import worst_case

    capture.capture_table(4.0, 4.0, nodes=11, horizon=0.5, cache=False)
    cfg = worst_case.test_sweep("velocity", n, ("both",))
    horizon = float(cfg.scenario.t_max)
    for nodes in sizes:
        with tempfile.TemporaryDirectory() as tmp:
            os.environ["AACAS_CACHE_DIR"] = tmp
            capture._MEMORY.clear()
            t0 = time.perf_counter()
            ds = reach.readout(cfg, solver="capture", domain="auto", horizon=horizon, nodes=nodes)
            solve_s = time.perf_counter() - t0
            files = list(Path(tmp).glob("reach/capture-*.npz"))
            disk = sum(f.stat().st_size for f in files)
            capture._MEMORY.clear()
            t0 = time.perf_counter()
            again = reach.readout(
                cfg, solver="capture", domain="auto", horizon=horizon, nodes=nodes
            )
            read_s = time.perf_counter() - t0
            same = bool((again["unavoidable"] == ds["unavoidable"]).all())
            keys = [
                capture.CaptureKey.from_reach_key(
                    hj.game_key(
                        ve,
                        vp,
                        TWO_PI,
                        TWO_PI,
                        horizon=horizon,
                        nodes=nodes,
                        domain=tuple(ds.attrs["reach_domain"]),
                    )
                )
                for ve in (1.0, 11.0)
                for vp in (1.0, 11.0)
            ]
            one = min(capture._load(k).seconds for k in keys if capture._load(k) is not None)
        tables = int(ds.attrs["reach_table_count"])
        u = int(ds["unavoidable"].sum())
        print(
            f"velocity {n} x {n}, {nodes}^3, T = {horizon:g} s, domain {ds.attrs['reach_domain']}: "
            f"{tables} tables solved in {solve_s:.1f} s ({solve_s / tables:.2f} s each); "
            f"U: {u} of {ds['unavoidable'].size} cells, not judged "
            f"{int((~ds['judged']).sum())}; cache {disk / 2**20:.0f} MB in {len(files)} files; "
            f"read back in {read_s:.1f} s (one table: {one * 1e3:.0f} ms), same U: {same}",
            flush=True,
        )


if __name__ == "__main__":
    main()

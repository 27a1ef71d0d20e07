"""The capture-solver ground truth of ``aacas study ground-truth``, in parts run side by side.

Run: ``.venv/bin/python benchmarks/ground_truth_parts.py PART --horizon T --out DIR`` with
``PART`` one of ``laws`` (``U(T)``, every pursuit law against the HJ-optimal evader, and
the HJ-optimal pursuer against AACAS ``both`` and ``original``), ``ce`` or ``random``
(the cross-entropy and uniform random searches at 1,500 simulations per cell); three
processes at once use both CPUs where one ``aacas study ground-truth --solver capture``
runs its searches one after the other. Then ``... judge --horizon T --out DIR`` prints
the table of ``docs/worst-case.md``: per adversary and band, the cells of ``U(T)``
found and the cells caught outside it beyond the band. The calls are those of
:func:`aacas.studies.worst_case.ground_truth` (50 x 50 cells, 91^3 nodes).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import xarray as xr

from aacas.studies import reach
from aacas.studies import worst_case as w
from aacas.studies.falsify import FalsifyConfig, FalsifySweep, falsify_grid
from aacas.sweeps.sweep import run_sweep

N, NODES, BUDGET = 50, 91, 1500


def run(part: str, horizon: float, out: Path) -> None:
    """Compute one part and write its maps to ``out``."""
    table = {"nodes": NODES, "horizon": horizon, "solver": "capture"}
    base = w._ground_truth_grid(N, horizon, table)
    t0 = time.perf_counter()
    maps: dict[str, xr.DataArray] = {}
    if part == "laws":
        u = reach.readout(base, horizon=horizon, nodes=NODES, solver="capture")
        u["value"].to_netcdf(out / f"T{horizon:g}-value.nc")
        for adv in w.LAWS:
            s = time.perf_counter()
            maps[adv.name] = run_sweep(w.adversary_sweep(base, adv, table))["collided"]
            print(adv.name, int(maps[adv.name].sum()), f"{time.perf_counter() - s:.1f} s")
        aacas = w.test_sweep("position", N, ("both", "original"))
        aacas = aacas.model_copy(
            update={"scenario": aacas.scenario.with_values({"t_max": horizon})}
        )
        hj = w.adversary_sweep(aacas, w.LAWS[-1], table)
        hit = run_sweep(hj)["collided"]
        ua = reach.readout(hj, horizon=horizon, nodes=NODES, solver="capture")["unavoidable"]
        for v in ("both", "original"):
            h, uu = hit.sel(variant=v).values, ua.sel(variant=v).values
            print(f"U(T) caught against {v}: {int(h[uu].sum())} of {int(uu.sum())}")
    else:
        search = FalsifyConfig(method=part, budget=BUDGET, turns=w.search_turns(horizon))
        config = FalsifySweep.model_validate({**base.model_dump(), "falsify": search.model_dump()})
        maps[f"{part}{BUDGET}"] = falsify_grid(config)["falsified"]
    names = xr.DataArray(list(maps), dims="adversary")
    xr.concat([m.astype(bool) for m in maps.values()], dim=names).to_netcdf(
        out / f"T{horizon:g}-{part}.nc"
    )
    print(part, "done", f"{time.perf_counter() - t0:.1f} s")


def judge(horizon: float, out: Path) -> None:
    """Tabulate the parts found in ``out``."""
    v = xr.open_dataarray(out / f"T{horizon:g}-value.nc").values
    maps: dict[str, np.ndarray] = {}
    for part in ("laws", "ce", "random"):
        path = out / f"T{horizon:g}-{part}.nc"
        if path.is_file():
            da = xr.open_dataarray(path)
            for a in da["adversary"].values:
                maps[str(a)] = da.sel(adversary=a).values.astype(bool)
    maps["any"] = np.logical_or.reduce(list(maps.values()))
    print(f"U({horizon:g} s): {int((v <= 0).sum())} cells")
    print("| adversary | band 0 m | band 0.25 m | band 0.5 m |")
    for name, f in maps.items():
        cells = [
            f"{int((f & (v < -b)).sum())} / {int((v < -b).sum())}, {int((f & (v > b)).sum())}"
            for b in (0.0, 0.25, 0.5)
        ]
        print(f"| {name} | " + " | ".join(cells) + " |")
        caught_out = v[f & (v > 0)]
        if caught_out.size:
            print(f"    caught outside U at V <= {caught_out.max():.2f} m")


def main() -> None:
    """Run a part, or judge the parts."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("part", choices=["laws", "ce", "random", "judge"])
    ap.add_argument("--horizon", type=float, default=w.HORIZON, help="T (s)")
    ap.add_argument("--out", type=Path, default=Path("ground-truth-parts"), help="folder")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    if args.part == "judge":
        judge(args.horizon, args.out)
    else:
        run(args.part, args.horizon, args.out)


if __name__ == "__main__":
    main()

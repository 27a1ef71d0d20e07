"""Sweeps at scale: a 1,000,000-episode sweep to a Zarr store, and Dask's overhead.

Run: ``.venv/bin/python benchmarks/sweep_scale.py [--side 100] [--dask-episodes 100000]``

1. A ``side`` x ``side`` x ``side`` sweep over pursuer start x, y and heading in the
   position test (variant both), streamed to a Zarr store over local processes;
   prints wall time, episode-steps per second and the peak resident memory of the
   parent and of the largest worker.
2. About ``--dask-episodes`` episodes through local processes and through a Dask
   LocalCluster with as many single-threaded workers; prints both times and the
   overhead, with and without the cluster's start-up.

Each measurement runs in a fresh process. Not part of the test suite.
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import aacas
from aacas.core.processes import default_workers
from aacas.sweeps.executors import DaskExecutor, LocalProcesses, prepare
from aacas.sweeps.store import SweepStore


def _config(nx: int, ny: int, nh: int) -> aacas.SweepConfig:
    return aacas.SweepConfig(
        name=f"position x heading {nx}x{ny}x{nh}",
        scenario=aacas.preset("paper-v1", evader__variant="both"),
        axes=[
            aacas.Axis(field="pursuer.x", linspace=(0.0, 20.0, nx)),
            aacas.Axis(field="pursuer.y", linspace=(-10.0, 10.0, ny)),
            aacas.Axis(field="pursuer.heading", linspace=(-math.pi, math.pi, nh)),
        ],
    )


def run_point(nx: int, ny: int, nh: int, executor: str, workers: int) -> dict[str, float]:
    """One sweep into a fresh store; runs in its own process (called by ``main``)."""
    cfg = _config(nx, ny, nh)
    root = Path(tempfile.mkdtemp())
    try:
        t0 = time.perf_counter()
        if executor == "dask":
            ex = DaskExecutor(local_workers=workers)
            startup = time.perf_counter() - t0
        else:
            ex = LocalProcesses(workers)
            prepare(ex.engine)  # the kernels' load, as Dask workers do at start-up
            startup = time.perf_counter() - t0
        t1 = time.perf_counter()
        store = SweepStore.create_or_resume(root / "s.zarr", cfg)
        store.run(ex)
        compute = time.perf_counter() - t1
        if executor == "dask":
            ex.close()
        ds = store.dataset()
        steps = int(ds["steps"].sum().values)
        rate = float((ds["outcome"] != 0).mean().values)
        size = sum(p.stat().st_size for p in (root / "s.zarr").rglob("*") if p.is_file())
    finally:
        shutil.rmtree(root)
    return {
        "episodes": cfg.size,
        "steps": steps,
        "startup": startup,
        "compute": compute,
        "success": rate,
        "store_mb": size / 2**20,
        "parent_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "worker_mb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024,
    }


def _fresh(*args: object) -> dict[str, float]:
    code = (
        "import json, sys; sys.path.insert(0, 'benchmarks'); import sweep_scale as s; "
        f"print(json.dumps(s.run_point{args!r}))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--side", type=int, default=100)
    p.add_argument("--dask-episodes", type=int, default=100_000)
    p.add_argument("--skip-big", action="store_true")
    args = p.parse_args()
    workers = default_workers()
    print(f"aacas {aacas.__version__}, {workers} CPUs")
    if not args.skip_big:
        r = _fresh(args.side, args.side, args.side, "processes", workers)
        print(
            f"\n## {r['episodes']:,}-episode sweep ({args.side}^3: pursuer x, y, heading), "
            f"{workers} local processes\n"
        )
        print(
            f"- wall time {r['compute']:.1f} s; {r['steps']:,} episode-steps, "
            f"{r['steps'] / r['compute'] / 1e6:.2f} M/s; success {r['success']:.2%}"
        )
        print(
            f"- peak resident memory: parent {r['parent_mb']:.0f} MB, largest worker "
            f"{r['worker_mb']:.0f} MB; store {r['store_mb']:.1f} MB on disk"
        )
    side = round(math.sqrt(args.dask_episodes / 10))
    local = _fresh(side, side, 10, "processes", workers)
    dask = _fresh(side, side, 10, "dask", workers)
    print(f"\n## Dask overhead, {local['episodes']:,} episodes, {workers} workers\n")
    print("| executor | start-up s | compute s | total s |")
    print("|---|---|---|---|")
    for name, r in (("local processes", local), ("Dask LocalCluster", dask)):
        print(
            f"| {name} | {r['startup']:.2f} | {r['compute']:.2f} | "
            f"{r['startup'] + r['compute']:.2f} |"
        )
    over = dask["compute"] / local["compute"] - 1
    total = (dask["compute"] + dask["startup"]) / local["compute"] - 1
    print(f"\nDask overhead: {over:+.1%} on compute, {total:+.1%} with the cluster's start-up")


if __name__ == "__main__":
    main()

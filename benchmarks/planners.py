"""Throughput of every planner on the compiled engine, and its position-test rate.

Run: ``.venv/bin/python benchmarks/planners.py [--workers 2] [--repeat 3] [--kinds a,b]``

For each planner (AACAS ``both`` and the comparison planners of ``docs/planners.md``,
each with its defaults) against the paper's lead-point pursuer: episode-steps per
second of the compiled engine on a 100 x 100 grid of pursuer starts (best of
``--repeat``, after a warm-up that compiles the kernel), and the success rate on the
paper's 50 x 50 position grid. Each planner runs in a fresh process. Not part of the
test suite.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

_CHILD = """
import json, sys, time
import numpy as np
import aacas
from aacas.engines import simulate
from aacas.scenario.build import build_setup
evader = json.loads(sys.argv[1])
sc = aacas.Scenario.from_dict({"evader": evader}, base=aacas.preset("paper-v1"))
x, y = np.meshgrid(np.linspace(0.0, 20.0, 100), np.linspace(-10.0, 10.0, 100))
s = build_setup(sc, {"pursuer.x": x.ravel(), "pursuer.y": y.ravel()})
simulate(s.take(np.arange(64)), engine="numba")
best = 1e9
for _ in range(int(sys.argv[3])):
    t = time.perf_counter()
    out = simulate(s, engine="numba", workers=int(sys.argv[2]))
    best = min(best, time.perf_counter() - t)
x, y = np.meshgrid(np.linspace(0.0, 20.0, 50), np.linspace(-10.0, 10.0, 50), indexing="ij")
paper = simulate(build_setup(sc, {"pursuer.x": x.ravel(), "pursuer.y": y.ravel()}), engine="numba")
rate, success = float(out.steps.sum() / best), float((paper.outcome != 0).mean())
print(json.dumps({"rate": rate, "success": success}))
"""

PLANNERS = {
    "aacas": {"variant": "both"},
    "mvp": {"kind": "mvp"},
    "velocity_obstacle": {"kind": "velocity_obstacle"},
    "daidalus_bands": {"kind": "daidalus_bands"},
    "potential_field": {"kind": "potential_field"},
    "mppi": {"kind": "mppi"},
}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--kinds", default=",".join(PLANNERS), help="comma-separated planners")
    args = p.parse_args()
    print("| planner | M episode-steps/s | position test success (%) |")
    print("|---|---|---|")
    for name in args.kinds.split(","):
        evader = PLANNERS.get(name, {"kind": name})
        out = subprocess.run(
            [sys.executable, "-c", _CHILD, json.dumps(evader), str(args.workers), str(args.repeat)],
            capture_output=True,
            text=True,
            check=True,
        )
        got = json.loads(out.stdout.strip().splitlines()[-1])
        print(f"| {name} | {got['rate'] / 1e6:.1f} | {100 * got['success']:.2f} |", flush=True)
    print(f"\n(compiled engine, {args.workers} CPU(s), best of {args.repeat}; 100 x 100 starts)")


if __name__ == "__main__":
    main()

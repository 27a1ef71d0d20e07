"""The cost of the DAA metrics: the paper's game with and without a ``[well_clear]`` table.

Run: ``.venv/bin/python benchmarks/metrics.py [--engine numba] [--workers N] [--rounds R]``

The paper's three tests merged into one batch (as ``benchmarks/throughput.py``'s
"paper (merged)" row), simulated with the metrics off (the scenario as the paper has
it) and on (``well_clear = {}``, the default thresholds), alternately, ``--rounds``
times each after the kernels are loaded. Prints the best episode-steps per second of
each and the relative cost of the metrics. Not part of the test suite.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from aacas.engines.game import GameSetup, simulate
from aacas.outputs.reproduce import sweeps
from aacas.scenario.build import build_setup
from aacas.scenario.models import Scenario
from aacas.sweeps.sweep import cell_groups


def paper_setup(metrics: bool) -> GameSetup:
    """Every episode of the paper's sweeps as one batch, with or without DAA metrics."""
    setups = []
    for cfg in sweeps():
        for g in cell_groups(cfg):
            sc = g.scenario
            if metrics:
                sc = Scenario.from_dict({"well_clear": {}}, base=sc)
            setups.append(build_setup(sc, g.overrides, len(g.cells), episodes=g.cells))
    return GameSetup.concat(setups)


def main() -> None:
    """Print the throughput with the metrics off and on."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--engine", default="numba", choices=["numba", "numpy"])
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    setups = {False: paper_setup(False), True: paper_setup(True)}
    for s in setups.values():
        simulate(s.take(np.arange(10)), engine=args.engine)  # load the kernels
    best = {False: float("inf"), True: float("inf")}
    steps = {}
    for _ in range(args.rounds):
        for on, s in setups.items():
            t0 = time.perf_counter()
            out = simulate(s, workers=args.workers, engine=args.engine)
            best[on] = min(best[on], time.perf_counter() - t0)
            steps[on] = int(out.steps.sum())
    assert steps[False] == steps[True]
    rate = {on: steps[on] / best[on] for on in best}
    print(f"engine {args.engine}, {args.workers} worker(s), {steps[False]:,} episode-steps")
    print(f"  metrics off: {rate[False] / 1e6:8.2f} M episode-steps/s ({best[False]:.3f} s)")
    print(f"  metrics on:  {rate[True] / 1e6:8.2f} M episode-steps/s ({best[True]:.3f} s)")
    print(f"  cost of the metrics: {100 * (best[True] / best[False] - 1):+.1f} %")


if __name__ == "__main__":
    main()

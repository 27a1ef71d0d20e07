"""The position test against each built-in pursuer kind: success rates and compiled throughput.

Run: ``.venv/bin/python benchmarks/adversaries.py [--workers N] [--engine numba]``

The paper's position test (preset ``paper-v1``, AACAS variant ``both``, the pursuer
started on a 50 x 50 grid of ``pursuer.x`` in [0, 20] m by ``pursuer.y`` in [-10, 10]
m) with the pursuer's kind replaced: ``lead_point`` (the paper's), ``pure_pursuit``,
``pn`` (pure PN, N = 3 and 4; true PN, N = 3), ``collision_course`` and
``hj_optimal`` (its default 51^3 table of U(4.75 s), computed once and cached; needs
the ``[reach]`` extra). For each it prints the success rate (a time-out counts as a
success), the outcome counts, the episode-steps and the episode-steps per second of
the best of ``--rounds`` runs after the kernel is loaded, each run simulating the
grid ``--repeat`` times over.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

import aacas

CASES: list[tuple[str, dict[str, Any]]] = [
    ("lead_point", {"kind": "lead_point"}),
    ("pure_pursuit", {"kind": "pure_pursuit"}),
    ("pn N=3", {"kind": "pn", "N": 3.0}),
    ("pn N=4", {"kind": "pn", "N": 4.0}),
    ("pn true N=3", {"kind": "pn", "N": 3.0, "variant": "true"}),
    ("collision_course", {"kind": "collision_course"}),
    ("hj_optimal", {"kind": "hj_optimal"}),
]


def position_setup(pursuer: dict[str, Any], n: int = 50) -> aacas.GameSetup:
    """The position test's ``n x n`` starts against ``pursuer``."""
    base = aacas.preset("paper-v1", evader__variant="both")
    sc = aacas.Scenario.from_dict({"pursuers": [pursuer]}, base=base)
    xs, ys = np.meshgrid(np.linspace(0, 20, n), np.linspace(-10, 10, n), indexing="ij")
    return aacas.build_setup(sc, {"pursuer.x": xs.ravel(), "pursuer.y": ys.ravel()})


def main() -> None:
    """Print one row per pursuer kind."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--engine", default="numba", choices=["numba", "numpy"])
    ap.add_argument("--repeat", type=int, default=1, help="simulate the grid this many times")
    ap.add_argument("--rounds", type=int, default=1, help="runs per kind (the best is shown)")
    args = ap.parse_args()
    print(f"engine {args.engine}, workers {args.workers}, 2,500 starts, AACAS both (paper-v1)")
    print(f"{'pursuer':18} {'success':>8} {'coll':>5} {'goal':>5} {'t-out':>5} "
          f"{'steps':>9} {'s':>6} {'M steps/s':>9}")  # fmt: skip
    for name, pursuer in CASES:
        grid = position_setup(pursuer)
        aacas.simulate(grid.take(np.arange(4)), engine=args.engine)  # load the kernel
        setup = aacas.GameSetup.concat([grid] * args.repeat)
        wall = np.inf
        for _ in range(args.rounds):
            t0 = time.perf_counter()
            out = aacas.simulate(setup, engine=args.engine, workers=args.workers)
            wall = min(wall, time.perf_counter() - t0)
        counts = np.bincount(out.outcome[: grid.n], minlength=3)
        setup = grid
        steps = int(out.steps.sum())
        print(f"{name:18} {1 - counts[0] / setup.n:8.4f} {counts[0]:5d} {counts[1]:5d} "
              f"{counts[2]:5d} {steps:9d} {wall:6.3f} {steps / wall / 1e6:9.2f}")  # fmt: skip


if __name__ == "__main__":
    main()

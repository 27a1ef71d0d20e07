"""Throughput of the merged paper batch for two source trees, run alternately.

Run: ``.venv/bin/python benchmarks/compare.py OLD_SRC NEW_SRC [--rounds 4] [--workers 1]``

``--filter KIND`` times a filtered game instead: AACAS ``both`` behind the safety
filter ``KIND`` against the lead-point pursuer on a 100 x 100 position grid;
``--scenario JSON`` times that grid with the scenario ``JSON`` (for example
``'{"evader": {"variant": "both", "sensor": {"preset": "flight"}}}'``).

``OLD_SRC`` and ``NEW_SRC`` are ``src`` folders (a checkout of another commit, say
``git worktree add /tmp/old <commit>`` and ``/tmp/old/src``). Each round runs one
fresh process per tree, in turn, so that the machine's drift falls on both alike;
each process times the whole paper as one batch (best of 3) on the given engine.
Prints every round, then the best and the median of each tree. Not part of the test suite.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys

_CHILD = """
import sys, time
sys.path.insert(0, {src!r})
import numpy as np
try:  # the layered package
    from aacas.engines import simulate
    from aacas.outputs.reproduce import sweeps
    try:
        from aacas.scenario.build import build_setup
    except ImportError:  # a tree from before the scenario modules were split
        from aacas.scenario.models import build_setup
    from aacas.scenario.setup import GameSetup
    from aacas.sweeps.sweep import cell_groups
except ImportError:  # a tree from before the layers
    from aacas.game import GameSetup, simulate
    from aacas.reproduce import sweeps
    from aacas.scenarios import build_setup
    from aacas.sweep import cell_groups
if {filter!r} or {scenario!r}:
    import json
    from aacas import Scenario
    data = json.loads({scenario!r} or "{{}}")
    if {filter!r}:
        data = {{"evader": {{"variant": "both", "filter": {{"kind": {filter!r}}}}}}}
    sc = Scenario.from_dict(data)
    x, y = np.meshgrid(np.linspace(0.0, 20.0, 100), np.linspace(-10.0, 10.0, 100))
    s = build_setup(sc, {{"pursuer.x": x.ravel(), "pursuer.y": y.ravel()}})
else:
    groups = [g for c in sweeps() for g in cell_groups(c)]
    setups = [build_setup(g.scenario, g.overrides, len(g.cells)) for g in groups]
    s = GameSetup.concat(setups)
simulate(s.take(np.arange(300)), engine={engine!r})
best = 1e9
for _ in range(3):
    t = time.perf_counter()
    out = simulate(s, engine={engine!r}, workers={workers})
    best = min(best, time.perf_counter() - t)
print(out.steps.sum() / best)
"""


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("old")
    p.add_argument("new")
    p.add_argument("--rounds", type=int, default=4)
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--engine", default="numba")
    p.add_argument("--filter", default="", help="time a game behind this safety filter")
    p.add_argument(
        "--scenario",
        default="",
        help="time this scenario (JSON, e.g. with a sensor or turbulence) on the grid",
    )
    args = p.parse_args()
    rates: dict[str, list[float]] = {args.old: [], args.new: []}
    for r in range(args.rounds):
        for src in (args.old, args.new):
            code = _CHILD.format(
                src=src,
                engine=args.engine,
                workers=args.workers,
                filter=args.filter,
                scenario=args.scenario,
            )
            out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
            rate = float(out.stdout.strip().splitlines()[-1])
            rates[src].append(rate)
            print(f"round {r + 1}: {src}: {rate / 1e6:.1f} M episode-steps/s", flush=True)
    game = f", filter {args.filter}" if args.filter else ", the paper batch"
    what = f"engine {args.engine}, {args.workers} CPU(s)" + (
        f", scenario {args.scenario}" if args.scenario and not args.filter else game
    )
    for name, pick in (("best", max), ("median", statistics.median)):
        old, new = pick(rates[args.old]), pick(rates[args.new])
        print(
            f"{name}: {args.old} {old / 1e6:.1f} M/s, {args.new} {new / 1e6:.1f} M/s "
            f"({new / old - 1:+.1%}); {what}"
        )


if __name__ == "__main__":
    main()

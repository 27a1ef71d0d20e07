"""Engine throughput on the paper's sweeps, against the scalar reference and the machine.

Run: ``.venv/bin/python benchmarks/throughput.py [--quick] [--max-episodes N]``

Prints, side by side:

1. episode-steps per second of both engines (numpy and the compiled numba one) on
   each paper sweep and on the whole paper as one merged batch, on one CPU and on
   every CPU (threads for the numba engine, processes for numpy);
2. the scalar reference (``tests/reference.py``) on a sample of the same episodes;
3. the *limit kernels*: only the transcendental and square-root work one
   episode-step needs (2 sin, 2 cos, 2 atan2, 1 exp, 3 sqrt per episode-step), on a
   batch of the engine's size, (a) as numpy calls (glibc's scalar sin/cos, numpy's
   SIMD atan2/exp/sqrt) and (b) compiled, with the functions the numba engine uses
   (``aacas.core.trig``'s vectorised sin/cos, atan2 and exp, hardware sqrt); each engine
   as a fraction of its own kernel;
4. scaling: throughput and peak memory from 2,500 to 1,000,000 episodes in one sweep
   (position x heading grids), each size in a fresh process;
5. the open game: a user's numpy evader (``examples/turn_away.py``) and games with
   1, 2 and 4 pursuers on the position test's grid (variant both), on both engines,
   with the cost of each extra pursuer;
6. safety filters (``--filters`` runs only this part): AACAS both vs the lead-point
   pursuer without a filter and with each barrier filter (``evader.filter``), on both
   engines.

Timings are the best of ``--repeat`` runs. Not part of the test suite.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import resource
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

import numba as nb
import numpy as np

import aacas

# The scalar reference is a test oracle: it lives in tests/.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from aacas.core import trig
from aacas.core.processes import default_workers
from aacas.engines.compiled import DEFAULT_ROWS
from aacas.engines.game import DEFAULT_CHUNK, GameSetup, simulate
from aacas.outputs.reproduce import sweeps
from aacas.scenario.build import build_setup
from aacas.sweeps.sweep import cell_groups
from reference import RefScenario, run_episode  # noqa: E402

ORIGINAL_US_PER_STEP = (669 + 829) / (11.8e6 + 12.7e6) * 1e6  # REFERENCE.md: 61 us


def _setup(config: aacas.SweepConfig) -> GameSetup:
    groups = cell_groups(config)
    return GameSetup.concat([build_setup(g.scenario, g.overrides, len(g.cells)) for g in groups])


def _best(fn, repeat: int) -> tuple[float, object]:
    best, out = math.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


ENGINES = ("numpy", "numba")


def engine(repeat: int, workers: int) -> dict[tuple[str, str], dict[str, float]]:
    setups = {cfg.name: _setup(cfg) for cfg in sweeps()}
    setups["paper (merged)"] = GameSetup.concat(list(setups.values()))
    simulate(setups["position"].take(np.arange(10)), engine="numba")  # load the kernels
    rows = {}
    for eng in ENGINES:
        for name, setup in setups.items():
            row = {}
            for w in (1, workers):
                t, out = _best(lambda w=w, s=setup, e=eng: simulate(s, workers=w, engine=e), repeat)
                steps = int(out.steps.sum())  # type: ignore[union-attr]
                row[f"w{w}"] = steps / t
                row["steps"] = steps
                row[f"t{w}"] = t
            rows[(eng, name)] = row
    return rows


def reference(sample: int) -> float:
    """Scalar reference episode-steps per second on a sample of the paper's cells."""
    rng = np.random.default_rng(0)
    scenarios = []
    for cfg in sweeps():
        for flat in rng.choice(cfg.size, size=sample // 3, replace=False):
            idx = np.unravel_index(flat, cfg.shape)
            values = {
                f: a.points()[int(i)] for a, i in zip(cfg.axes, idx, strict=True) for f in a.fields
            }
            scenarios.append(RefScenario.from_config(cfg.scenario.with_values(values)))
    t0 = time.perf_counter()
    steps = sum(run_episode(s).steps for s in scenarios)
    return steps / (time.perf_counter() - t0)


def _limit_kernel(n: int, steps: int) -> float:
    rng = np.random.default_rng(1)
    a = rng.uniform(-3, 3, n)
    b = rng.uniform(-3, 3, n)
    c = rng.uniform(0.5, 9, n)
    out = np.empty(n)
    t0 = time.perf_counter()
    for _ in range(steps):
        for _k in range(2):
            np.sin(a, out=out)
            np.cos(a, out=out)
            np.arctan2(a, b, out=out)
        np.exp(b, out=out)
        for _k in range(3):
            np.sqrt(c, out=out)
    return n * steps / (time.perf_counter() - t0)


@nb.njit(error_model="numpy")
def _compiled_work(a, b, c, s, co, out, steps):  # noqa: D103
    acc = 0.0
    for _ in range(steps):
        for _k in range(2):
            trig.sincos_array(a, s, co)
            trig.atan2_array(a, b, out)
        trig.exp_neg_array(c, out)
        for _k in range(3):
            for i in range(c.shape[0]):
                out[i] = math.sqrt(c[i])
        acc += out[0] + s[0] + co[0]
    return acc


def _compiled_kernel(n: int, steps: int) -> float:
    rng = np.random.default_rng(1)
    a = rng.uniform(-3, 3, n)
    b = rng.uniform(-3, 3, n)
    c = rng.uniform(0.5, 9, n)
    s, co, out = np.empty(n), np.empty(n), np.empty(n)
    _compiled_work(a, b, c, s, co, out, 1)
    t0 = time.perf_counter()
    _compiled_work(a, b, c, s, co, out, steps)
    return n * steps / (time.perf_counter() - t0)


def limit(
    workers: int, repeat: int, kernel=_limit_kernel, n: int = DEFAULT_CHUNK, steps: int = 300
) -> dict[str, float]:
    """Episode-steps per second of a limit kernel, 1 process and ``workers``."""
    one = max(kernel(n, steps) for _ in range(repeat))
    with ProcessPoolExecutor(workers, mp_context=get_context("fork")) as pool:
        best = 0.0
        for _ in range(repeat):
            t0 = time.perf_counter()
            list(pool.map(kernel, [n] * workers, [steps] * workers))
            best = max(best, n * steps * workers / (time.perf_counter() - t0))
    return {"w1": one, f"w{workers}": best}


def _position_setup(scenario: aacas.Scenario, n: int = 50) -> GameSetup:
    xs, ys = np.meshgrid(np.linspace(0, 20, n), np.linspace(-10, 10, n), indexing="ij")
    return build_setup(scenario, {"pursuer.x": xs.ravel(), "pursuer.y": ys.ravel()})


#: Pursuers beyond the first, for the open-game rows: start far off, each a chaser.
EXTRA_PURSUERS = [{"x": 20.0, "y": 10.0}, {"x": 20.0, "y": -10.0}, {"x": 30.0, "y": 0.0}]


def open_game(repeat: int, workers: int) -> list[dict[str, object]]:
    """Throughput of a user's numpy evader and of games with 1, 2 and 4 pursuers."""
    sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parents[1]))
    from examples import turn_away  # noqa: F401  (registers the "turn_away" kind)

    base = aacas.preset("paper-v1", evader__variant="both")
    cases: list[tuple[str, aacas.Scenario, tuple[str, ...]]] = [
        (
            "user evader turn_away (numpy rule) vs lead_point",
            base.with_values({"evader.kind": "turn_away"}),
            ("numpy",),
        ),
    ]
    for k in (1, 2, 4):
        extra = EXTRA_PURSUERS[: k - 1]
        sc = aacas.Scenario.from_dict(
            {"pursuers": [base.model_dump()["pursuers"][0], *extra]}, base=base
        )
        cases.append((f"AACAS both vs {k} lead_point pursuer(s)", sc, ENGINES))
    # docs/sensing.md: the flight sensor (noise, misses, 10 Hz frames, Kalman tracking) and
    # Dryden turbulence (light, 10 m), compiled.
    sensed = aacas.Scenario.from_dict({"evader": {"sensor": {"preset": "flight"}}}, base=base)
    cases.append(("AACAS both with the flight sensor (noise + tracking)", sensed, ("numba",)))
    gusty = aacas.Scenario.from_dict({"turbulence": {"kind": "dryden"}}, base=base)
    cases.append(("AACAS both with Dryden turbulence", gusty, ("numba",)))
    rows = []
    for name, sc, engines in cases:
        setup = _position_setup(sc)
        for eng in engines:
            simulate(setup.take(np.arange(10)), engine=eng)  # load the kernel
            t, out = _best(lambda e=eng, s=setup: simulate(s, workers=workers, engine=e), repeat)
            steps = int(out.steps.sum())  # type: ignore[union-attr]
            pursuers = len(setup.pursuers)
            rows.append(
                {"case": name, "engine": eng, "steps": steps, "rate": steps / t,
                 "pursuers": pursuers, "ns": t / steps * 1e9 * workers}
            )  # fmt: skip
    return rows


#: The filter rows: (label, the evader's filter table or None).
FILTERS: list[tuple[str, dict[str, object] | None]] = [
    ("no filter", None),
    ("hocbf_distance", {"kind": "hocbf_distance"}),
    ("collision_cone", {"kind": "collision_cone"}),
]


def filter_rows(repeat: int, workers: int, n: int = 100) -> list[dict[str, object]]:
    """Throughput of AACAS both with and without a safety filter (position grid n x n)."""
    base = aacas.preset("paper-v1", evader__variant="both")
    rows = []
    for label, flt in FILTERS:
        sc = base.with_values({"evader.filter": flt})
        setup = _position_setup(sc, n)
        for eng in ENGINES:
            simulate(setup.take(np.arange(10)), engine=eng)  # load the kernel
            t, out = _best(lambda e=eng, s=setup: simulate(s, workers=workers, engine=e), repeat)
            steps = int(out.steps.sum())  # type: ignore[union-attr]
            infeasible = int(out.filter_infeasible_steps.sum())  # type: ignore[union-attr]
            rows.append(
                {"case": label, "engine": eng, "steps": steps, "rate": steps / t,
                 "infeasible": infeasible, "collisions": int(out.collided.sum())}  # type: ignore[union-attr]
            )  # fmt: skip
    return rows


def print_filters(repeat: int, workers: int) -> None:
    """The safety-filter table."""
    print(f"\n## Safety filters (AACAS both vs lead_point, 10,000 episodes, {workers} CPUs)\n")
    print("| filter | engine | episode-steps | M episode-steps/s | collisions | infeasible steps |")
    print("|---|---|---|---|---|---|")
    for r in filter_rows(repeat, workers):
        print(
            f"| {r['case']} | {r['engine']} | {r['steps']:,} | {r['rate'] / 1e6:.2f} | "  # type: ignore[operator]
            f"{r['collisions']:,} | {r['infeasible']:,} |"
        )


def _scaling_point(n_side: int, headings: int, workers: int) -> dict[str, float]:
    """Run in a fresh process: one sweep of n_side^2 * headings episodes."""
    axes = [
        aacas.Axis(field="pursuer.x", linspace=(0.0, 20.0, n_side)),
        aacas.Axis(field="pursuer.y", linspace=(-10.0, 10.0, n_side)),
    ]
    if headings > 1:
        axes.append(aacas.Axis(field="pursuer.heading", linspace=(-math.pi, math.pi, headings)))
    cfg = aacas.SweepConfig(scenario=aacas.preset("paper-v1", evader__variant="both"), axes=axes)
    t0 = time.perf_counter()
    # Once per process: numba's import and kernel load, xarray's lazy imports.
    tiny = [aacas.Axis(field="pursuer.x", values=[1.0, 2.0])]
    aacas.run_sweep(aacas.SweepConfig(scenario=cfg.scenario, axes=tiny))
    load = time.perf_counter() - t0
    t0 = time.perf_counter()
    ds = aacas.run_sweep(cfg, workers=workers)
    t = time.perf_counter() - t0
    steps = int(ds["steps"].sum())
    children = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return {
        "episodes": cfg.size,
        "steps": steps,
        "seconds": t,
        "load": load,
        "rate": steps / t,
        "peak_mb": max(own, children) / 1024,
        "parent_mb": own / 1024,
    }


def scaling(max_episodes: int, workers: int) -> list[dict[str, float]]:
    points = [(50, 1), (100, 1), (100, 10), (100, 100)]
    rows = []
    for side, headings in points:
        if side * side * headings > max_episodes:
            continue
        code = (
            "import json, sys; sys.path.insert(0, 'benchmarks'); import throughput as t; "
            f"print(json.dumps(t._scaling_point({side}, {headings}, {workers})))"
        )
        out = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, check=True
        )
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--quick", action="store_true", help="skip the 1 M-episode point")
    p.add_argument("--max-episodes", type=int, default=1_000_000)
    p.add_argument("--reference-sample", type=int, default=60)
    p.add_argument("--filters", action="store_true", help="only the safety-filter table")
    p.add_argument("--open-only", action="store_true", help="only the open-game section")
    args = p.parse_args()
    workers = default_workers()
    print(
        f"aacas {aacas.__version__}, numpy {np.__version__}, Python {platform.python_version()},"
        f" {platform.machine()}, {workers} CPUs, numba {nb.__version__}, rows: numpy "
        f"{DEFAULT_CHUNK}, numba {DEFAULT_ROWS}"
    )
    if args.filters:
        print_filters(args.repeat, workers)
        return
    if args.open_only:
        _print_open(args.repeat, workers)
        return
    eng = engine(args.repeat, workers)
    ref = reference(args.reference_sample)
    lims = {
        "numpy": limit(workers, args.repeat),
        "numba": limit(workers, args.repeat, _compiled_kernel, DEFAULT_ROWS, 20_000),
    }
    print(f"\n## Engine throughput (episode-steps per second, best of {args.repeat})\n")
    print(
        f"| engine | sweep | episode-steps | 1 CPU | {workers} CPUs | x original | "
        f"x scalar reference | fraction of its limit kernel ({workers} CPUs) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    original = 1e6 / ORIGINAL_US_PER_STEP
    for (eng_name, name), row in eng.items():
        r = row[f"w{workers}"]
        lim = lims[eng_name]
        print(
            f"| {eng_name} | {name} | {row['steps']:,} | {row['w1'] / 1e6:.2f} M | "
            f"{r / 1e6:.2f} M | {r / original:,.0f} | {r / ref:.0f} | "
            f"{r / lim[f'w{workers}']:.0%} |"
        )
    print(
        f"\nscalar reference (pure Python, 1 process): {ref / 1e6:.3f} M episode-steps/s "
        f"({1e6 / ref:.2f} us per episode-step; sample of {args.reference_sample} episodes)"
    )
    print(
        f"original implementation (REFERENCE.md): {original / 1e6:.4f} M/s "
        f"({ORIGINAL_US_PER_STEP:.0f} us per episode-step)"
    )
    for eng_name, lim in lims.items():
        print(
            f"limit kernel ({eng_name}): {lim['w1'] / 1e6:.1f} M/s in 1 process, "
            f"{lim[f'w{workers}'] / 1e6:.1f} M/s in {workers}"
        )

    max_eps = 10_000 * 10 if args.quick else args.max_episodes
    print(
        f"\n## Scaling (position x heading grids, variant both, {workers} CPUs, one sweep each)\n"
    )
    print(
        "| episodes | episode-steps | seconds | M episode-steps/s | peak MB (any process) |"
        " MB per 1,000 more episodes | start-up, once per process (s) |"
    )
    print("|---|---|---|---|---|---|---|")
    rows = scaling(max_eps, workers)
    for row in rows:
        # Marginal memory: above the smallest sweep's peak (the interpreter, numba, LLVM).
        extra = row["episodes"] - rows[0]["episodes"]
        marginal = (row["peak_mb"] - rows[0]["peak_mb"]) / extra * 1000 if extra else math.nan
        print(
            f"| {row['episodes']:,} | {row['steps']:,} | {row['seconds']:.2f} | "
            f"{row['rate'] / 1e6:.2f} | {row['peak_mb']:.0f} | {marginal:.2f} | "
            f"{row['load']:.2f} |"
        )
    rates = [row["rate"] for row in rows]
    if rates:
        print(f"\nslowest size at {min(rates) / max(rates):.0%} of the fastest")

    # After the scaling section: its fresh processes would inherit this one's peak.
    _print_open(args.repeat, workers)


def _print_open(repeat: int, workers: int) -> None:
    print(f"\n## Open game (position test grid, 2,500 episodes, {workers} CPUs)\n")
    print("| case | engine | episode-steps | M episode-steps/s | ns per episode-step per CPU |")
    print("|---|---|---|---|---|")
    game = open_game(repeat, workers)
    for row in game:
        print(
            f"| {row['case']} | {row['engine']} | {row['steps']:,} | "
            f"{float(row['rate']) / 1e6:.2f} | {float(row['ns']):.1f} |"  # type: ignore[arg-type]
        )
    for eng in ENGINES:
        one = next(r for r in game if r["engine"] == eng and r["pursuers"] == 1)
        four = next(r for r in game if r["engine"] == eng and r["pursuers"] == 4)
        per = (float(four["ns"]) - float(one["ns"])) / 3  # type: ignore[arg-type]
        print(
            f"\n{eng}: each extra pursuer costs {per:.1f} ns per episode-step per CPU "
            f"({per / float(one['ns']):.0%} of the one-pursuer game)"  # type: ignore[arg-type]
        )
    print_filters(repeat, workers)


if __name__ == "__main__":
    main()

"""Coverage and cost of the rare-event estimators on the closed-form miss-distance toy.

Run: ``PYTHONPATH=src .venv/bin/python benchmarks/estimators.py [--repeats 200]``

The toy (``aacas.studies.estimate.toy.miss_toy``): miss distance ``|mu + sigma z0|`` of
two straight flights, failure iff ``<= r`` (sigma = 50 m, r = 15 m, ``mu`` set for
P = 1e-3, 1e-5, 1e-7), ``d = 4`` latent dimensions (3 inert).

(a) Over ``--repeats`` independent seeds per estimator and probability (Monte Carlo only
at 1e-3): how often the 95 % interval holds the exact P, the mean estimate over P, the
measured relative spread, the median reported relative standard error, the mean
simulations. Splitting's interval is also scored with each of its two variance
estimates alone (``ideal``, ``eve``), and cross-entropy's normal on ``p``, from the same
runs.

(b) At 1e-5: the simulations each method needs for a 10 % relative standard error,
from the measured spread (CE: the adaptive stage plus ``n_final`` scaled by
``(spread / 0.1)^2``, exact for an unbiased IS whose variance is ``1 / n_final`` given
the proposal; splitting: all simulations scaled so, the AMS variance being ``1 / N``
asymptotically), against naive Monte Carlo's ``(1 - p) / (p 0.01)``; then a check run
of ``--repeats`` seeds at the scaled size, and its measured spread.
``--engine``: the same toy as a game on the compiled engine (``aacas.studies.estimate``'s
encounter problem): a straight evader and a straight intruder crossing at right angles,
``miss_distance ~ N(mu, sigma^2)``, collision radius ``r``, the swept check (so the
episode's least separation is the exact miss), and three inert latent fields (the
straight evader's gain and turn bound, the goal radius). Every margin then comes from a
simulated episode.
Not part of the test suite.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable
from statistics import NormalDist

import numpy as np

from aacas.studies.estimate import Estimate, cross_entropy, monte_carlo, splitting
from aacas.studies.estimate.toy import Miss, miss_toy

Z95 = NormalDist().inv_cdf(0.975)


def _runs(run: Callable[[int], Estimate], repeats: int, seed0: int) -> list[Estimate]:
    return [run(seed0 + k) for k in range(repeats)]


def _row(name: str, toy: Miss, es: list[Estimate], wall: float) -> str:
    ps = np.array([e.p for e in es])
    cover = np.mean([e.low <= toy.p <= e.high for e in es])
    spread = ps.std(ddof=1) / toy.p
    rep = float(np.median([e.rel_error for e in es]))
    sims = float(np.mean([e.n_sims for e in es]))
    return (
        f"| {toy.p:.0e} | {name} | {len(es)} | {cover:.3f} | {ps.mean() / toy.p:.3f} "
        f"| {spread:.3f} | {rep:.3f} | {sims:,.0f} | {wall:.1f} |"
    )


def _lognormal_cover(es: list[Estimate], p: float, key: str) -> float:
    hits = []
    for e in es:
        var = e.detail[key]
        if e.p <= 0 or not math.isfinite(var):
            hits.append(e.low <= p <= e.high)
            continue
        f = math.exp(Z95 * math.sqrt(var))
        hits.append(e.p / f <= p <= min(1.0, e.p * f))
    return float(np.mean(hits))


def _engine_margin(toy: Miss) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """The toy as a game: its margins from compiled-engine episodes."""
    from aacas.scenario.models import Scenario
    from aacas.studies.estimate.encounter import Encounter
    from aacas.studies.estimate.problem import EncounterProblem

    scenario = Scenario.from_dict(
        {
            "collision_check": "swept",
            "t_max": 3.0,
            "collision_radius": toy.r,
            "evader": {"kind": "straight"},
            "pursuers": [{"kind": "turn_sequence", "rates": [0.0]}],
        }
    )
    enc = Encounter.from_table(
        {
            "variables": {
                "t_cpa": 2.0,
                "relative_heading": math.pi / 2,
                "intruder_speed": 4.0,
                "miss_distance": {"dist": "normal", "mean": toy.mu, "std": toy.sigma},
                "evader.gain": {"dist": "lognormal", "median": 2.0, "sigma": 0.1},
                "evader.u_max": {"dist": "lognormal", "median": 6.0, "sigma": 0.1},
                "goal_radius": {"dist": "uniform", "low": 0.5, "high": 1.0},
            }
        }
    )
    return EncounterProblem(scenario, enc, engine="numba", workers=1).margin


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=200, help="independent seeds per cell")
    ap.add_argument("--seed0", type=int, default=0, help="first seed")
    ap.add_argument("--mc-n", type=int, default=100_000, help="Monte Carlo samples at 1e-3")
    ap.add_argument("--engine", action="store_true", help="the toy as a game on the engine")
    a = ap.parse_args()
    t_start = time.perf_counter()
    toys = {p: miss_toy(p) for p in (1e-3, 1e-5, 1e-7)}
    margins = {p: (_engine_margin(t) if a.engine else t.margin) for p, t in toys.items()}
    if a.engine:
        print("the toy as a game on the compiled engine\n")
    print("(a) coverage of the 95 % intervals, exact P known\n")
    print(
        "| P | method | repeats | coverage | mean p / P | measured rel. spread "
        "| median reported rel. s.e. | mean sims | wall s |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    split_runs: dict[float, list[Estimate]] = {}
    ce_runs: dict[float, list[Estimate]] = {}
    for p, toy in toys.items():
        cells: list[tuple[str, Callable[..., Estimate], dict[str, int]]] = []
        if p == 1e-3:
            cells.append((f"monte_carlo n={a.mc_n:,}", monte_carlo, {"n": a.mc_n}))
        cells.append(("cross_entropy (defaults)", cross_entropy, {}))
        cells.append(("splitting (defaults)", splitting, {}))
        for name, fn, kw in cells:
            t0 = time.perf_counter()
            es = [fn(margins[p], 4, seed=a.seed0 + k, **kw) for k in range(a.repeats)]
            print(_row(name, toy, es, time.perf_counter() - t0), flush=True)
            if name.startswith("splitting"):
                split_runs[p] = es
            if name.startswith("cross"):
                ce_runs[p] = es
    print("\nsplitting's interval with each variance estimate alone (same runs):\n")
    print("| P | coverage, max (default) | coverage, ideal only | coverage, Eve only |")
    print("|---|---|---|---|")
    for p, es in split_runs.items():
        c_max = np.mean([e.low <= toys[p].p <= e.high for e in es])
        c_ideal = _lognormal_cover(es, toys[p].p, "rel_var_ideal")
        c_eve = _lognormal_cover(es, toys[p].p, "rel_var_eve")
        print(f"| {p:.0e} | {c_max:.3f} | {c_ideal:.3f} | {c_eve:.3f} |")

    print("\ncross-entropy's interval on log p (default) or on p, from the same runs:\n")
    print("| P | coverage, lognormal (default) | coverage, normal on p |")
    print("|---|---|---|")
    for p, es in ce_runs.items():
        c_log = np.mean([e.low <= toys[p].p <= e.high for e in es])
        c_norm = np.mean(
            [e.p - Z95 * e.std_error <= toys[p].p <= e.p + Z95 * e.std_error for e in es]
        )
        print(f"| {p:.0e} | {c_log:.3f} | {c_norm:.3f} |")

    print("\n(b) simulations for a 10 % relative standard error at P = 1e-5\n")
    toy = toys[1e-5]
    naive = (1 - toy.p) / (toy.p * 0.01)
    print(
        "| method | measured rel. spread at defaults | sims needed for 10 % | naive MC / this "
        "| check run: settings | check: rel. spread | check: mean sims |"
    )
    print("|---|---|---|---|---|---|---|")
    print(f"| naive Monte Carlo | - | {naive:,.0f} | 1 | - | - | - |")
    es = ce_runs[1e-5]
    spread = np.std([e.p for e in es], ddof=1) / toy.p
    n_final = es[0].detail["n_final"]
    adapt = float(np.mean([e.n_sims for e in es])) - n_final
    n_need = max(2, math.ceil(n_final * (spread / 0.1) ** 2))
    need = adapt + n_need
    check = _runs(
        lambda s: cross_entropy(margins[1e-5], 4, seed=s, n_final=n_need), a.repeats, 10_000
    )
    c_spread = np.std([e.p for e in check], ddof=1) / toy.p
    c_sims = np.mean([e.n_sims for e in check])
    print(
        f"| cross_entropy | {spread:.3f} | {need:,.0f} | {naive / need:,.0f} "
        f"| n_final={n_need} | {c_spread:.3f} | {c_sims:,.0f} |"
    )
    es = split_runs[1e-5]
    spread = np.std([e.p for e in es], ddof=1) / toy.p
    sims = float(np.mean([e.n_sims for e in es]))
    need = sims * (spread / 0.1) ** 2
    n_part = max(2, math.ceil(1000 * (spread / 0.1) ** 2))
    check = _runs(
        lambda s: splitting(margins[1e-5], 4, seed=s, n_particles=n_part), a.repeats, 10_000
    )
    c_spread = np.std([e.p for e in check], ddof=1) / toy.p
    c_sims = np.mean([e.n_sims for e in check])
    print(
        f"| splitting | {spread:.3f} | {need:,.0f} | {naive / need:,.0f} "
        f"| n_particles={n_part} | {c_spread:.3f} | {c_sims:,.0f} |"
    )
    print(f"\nwall time: {time.perf_counter() - t_start:.0f} s")


if __name__ == "__main__":
    main()

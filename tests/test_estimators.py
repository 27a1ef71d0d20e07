"""The rare-event estimators (``aacas.studies.estimate``) against closed forms.

Oracles: the toy's probability ``Phi((r - mu)/sigma) - Phi((-r - mu)/sigma)`` (checked
against scipy), ``Phi(-beta)`` and the design point ``beta a/|a|`` of a half-space, and
the Wilson interval of ``aacas.sweeps.analysis``. Pure numpy: no engine, no numba.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from scipy import stats

from aacas.core.errors import ConfigError
from aacas.studies.estimate import (
    Estimate,
    cross_entropy,
    monte_carlo,
    most_likely_failure,
    splitting,
    wilson,
)
from aacas.studies.estimate.toy import Linear, Miss, miss_toy

TOYS = {p: miss_toy(p) for p in (1e-3, 1e-5, 1e-7)}


def _wilson_high(k: int, n: int, conf: float) -> float:
    return wilson(k, n, conf)[1]


# ---------------------------------------------------------------- the toys


@pytest.mark.parametrize("p", sorted(TOYS))
def test_the_toy_probability_is_the_closed_form(p: float) -> None:
    t = TOYS[p]
    lo, hi = (-t.r - t.mu) / t.sigma, (t.r - t.mu) / t.sigma
    assert t.p == pytest.approx(stats.norm.cdf(hi) - stats.norm.cdf(lo), rel=1e-9)
    assert t.p == pytest.approx(p, rel=1e-9)
    z = np.zeros((3, t.dim))
    z[:, 0] = [lo + 1e-9, hi - 1e-9, hi + 1e-6]
    assert (t.margin(z, np.arange(3)) <= 0).tolist() == [True, True, False]


def test_the_toy_agrees_with_sampling_where_p_is_large() -> None:
    t = Miss(mu=40.0, sigma=50.0, r=15.0)
    z = np.random.default_rng(0).standard_normal((400_000, 4))
    rate = float(np.mean(t.margin(z, np.arange(len(z))) <= 0))
    assert abs(rate - t.p) < 4 * math.sqrt(t.p * (1 - t.p) / len(z))


def test_wilson_is_the_sweeps_formula() -> None:
    from aacas.sweeps.analysis import wilson_interval

    for k, n in [(0, 10), (3, 10), (10, 10), (17, 1000), (1, 1)]:
        ours = wilson(k, n, 0.95)
        theirs = wilson_interval(k, n, z=stats.norm.ppf(0.975))
        assert ours == pytest.approx(theirs, abs=1e-12)


# ---------------------------------------------------------------- unbiasedness, coverage


def _repeat(run: Callable[[int], Estimate], p: float, repeats: int) -> tuple[int, np.ndarray]:
    es = [run(seed) for seed in range(repeats)]
    covered = sum(e.low <= p <= e.high for e in es)
    ps = np.array([e.p for e in es])
    # The reported standard error is honest: its median is within [0.7, 2] of the spread
    # measured over the repeats (2: splitting's bound is conservative, by design).
    ratio = float(np.median([e.std_error for e in es]) / ps.std(ddof=1))
    assert 0.7 <= ratio <= 2.0, f"reported / measured standard error = {ratio:.2f}"
    return covered, ps


def _check(covered: int, ps: np.ndarray, p: float) -> None:
    repeats = len(ps)
    # Coverage: fail when even the 99 % Wilson upper end of the measured rate is < 93 %.
    assert _wilson_high(covered, repeats, 0.99) >= 0.93, f"covered {covered}/{repeats}"
    # Unbiasedness: the mean within 4 standard errors of the truth.
    assert abs(ps.mean() - p) <= 4 * ps.std(ddof=1) / math.sqrt(repeats), ps.mean() / p


def test_monte_carlo_is_unbiased_and_covers() -> None:
    t = TOYS[1e-3]
    covered, ps = _repeat(lambda s: monte_carlo(t.margin, 4, n=20_000, seed=s), t.p, 200)
    _check(covered, ps, t.p)


@pytest.mark.parametrize("p", sorted(TOYS))
def test_cross_entropy_is_unbiased_and_covers(p: float) -> None:
    t = TOYS[p]
    covered, ps = _repeat(lambda s: cross_entropy(t.margin, 4, seed=s, n_level=500), t.p, 200)
    _check(covered, ps, t.p)


@pytest.mark.parametrize("p", sorted(TOYS))
def test_splitting_is_unbiased_and_covers(p: float) -> None:
    t = TOYS[p]
    covered, ps = _repeat(lambda s: splitting(t.margin, 4, seed=s, n_particles=300), t.p, 80)
    _check(covered, ps, t.p)


def test_cross_entropy_fits_the_optimal_density() -> None:
    # With likelihood-ratio weights the CE fit targets phi(z) 1{fail} / P: on the half-space
    # a . z >= beta |a| its mean along a is the inverse Mills ratio phi(beta) / Phi(-beta),
    # 0 across (the std is floored at sigma_min = 0.75, above the exact 0.25).
    lin = Linear(beta=3.5, a=(1.0, -2.0))
    u = np.asarray(lin.a) / np.linalg.norm(lin.a)
    mills = stats.norm.pdf(3.5) / stats.norm.cdf(-3.5)
    along, across = [], []
    for seed in range(10):
        e = cross_entropy(lin.margin, 2, seed=seed)
        mu = np.asarray(e.detail["proposal_mean"])
        along.append(mu @ u)
        across.append(mu @ np.array([u[1], -u[0]]))
        assert e.detail["reached"] and e.detail["rare"]
    assert abs(np.mean(along) - mills) < 0.05 and abs(np.mean(across)) < 0.1


# ---------------------------------------------------------------- determinism and ids


class Recorder:
    """A margin that records every call (and may evaluate in chunks of 37)."""

    def __init__(self, margin: Callable[..., Any], chunk: int | None = None) -> None:
        self.margin = margin
        self.chunk = chunk
        self.calls: list[tuple[np.ndarray, np.ndarray]] = []

    def __call__(self, z: np.ndarray, ids: np.ndarray) -> np.ndarray:
        self.calls.append((z.copy(), ids.copy()))
        if self.chunk is None:
            return np.asarray(self.margin(z, ids))
        parts = [
            self.margin(z[i : i + self.chunk], ids[i : i + self.chunk])
            for i in range(0, len(z), self.chunk)
        ]
        return np.concatenate(parts)


RUNS: dict[str, Callable[[Any], Any]] = {
    "monte_carlo": lambda m: monte_carlo(m, 4, n=5000, seed=3),
    "monte_carlo_batched": lambda m: monte_carlo(m, 4, n=5000, seed=3, batch=999),
    "cross_entropy": lambda m: cross_entropy(m, 4, seed=3, n_level=400),
    "splitting": lambda m: splitting(m, 4, seed=3, n_particles=200),
    "most_likely_failure": lambda m: most_likely_failure(m, 4, seed=3, n=400, refine=10),
}


@pytest.mark.parametrize("name", sorted(RUNS))
def test_the_same_seed_gives_the_same_bits_whatever_the_chunking(name: str) -> None:
    t = TOYS[1e-5]
    whole, chunked = Recorder(t.margin), Recorder(t.margin, chunk=37)
    a, b = RUNS[name](whole), RUNS[name](chunked)
    if name == "most_likely_failure":
        assert a.z.tobytes() == b.z.tobytes() and (a.id, a.n_sims) == (b.id, b.n_sims)
    else:
        assert a == b
    assert len(whole.calls) == len(chunked.calls)
    for (za, ia), (zb, ib) in zip(whole.calls, chunked.calls, strict=True):
        assert za.tobytes() == zb.tobytes() and ia.tobytes() == ib.tobytes()


def test_monte_carlo_batches_change_nothing() -> None:
    t = TOYS[1e-3]
    a = monte_carlo(t.margin, 4, n=5000, seed=3)
    b = monte_carlo(t.margin, 4, n=5000, seed=3, batch=999)
    assert a == b


@pytest.mark.parametrize("name", ["monte_carlo", "cross_entropy"])
def test_monte_carlo_and_cross_entropy_give_fresh_ids_in_draw_order(name: str) -> None:
    rec = Recorder(TOYS[1e-5].margin)
    e = RUNS[name](rec)
    ids = np.concatenate([i for _, i in rec.calls])
    assert ids.tolist() == list(range(e.n_sims))


def test_splitting_keeps_ids_on_moves_and_copies_them_to_clones() -> None:
    rec = Recorder(TOYS[1e-3].margin)
    e = splitting(rec, 4, seed=5, n_particles=200, moves=3)
    first, rest = rec.calls[0], rec.calls[1:]
    assert first[1].tolist() == list(range(200))
    assert len(rest) == 3 * e.detail["levels"]
    for level in range(e.detail["levels"]):
        batch = rest[3 * level : 3 * level + 3]
        # The moves of one level move the same clones, with their ids unchanged.
        assert all(np.array_equal(batch[0][1], ids) for _, ids in batch)
        assert batch[0][1].min() >= 0 and batch[0][1].max() < 200
    assert sum(len(i) for _, i in rec.calls) == e.n_sims


def test_splitting_with_a_margin_that_depends_on_ids() -> None:
    # Odd ids never fail; even ids fail as the toy: P = P_toy / 2 over (z, id).
    t = TOYS[1e-3]

    def margin(z: np.ndarray, ids: np.ndarray) -> np.ndarray:
        return np.where(ids % 2 == 0, t.margin(z, ids), 1e9 + np.abs(z[:, 0]))

    covered, ps = _repeat(lambda s: splitting(margin, 4, seed=s, n_particles=300), t.p / 2, 40)
    _check(covered, ps, t.p / 2)
    f = most_likely_failure(margin, 4, seed=0, n=500, refine=20)
    assert f.id % 2 == 0 and margin(f.z[None], np.array([f.id]))[0] <= 0


def test_the_most_likely_failure_keeps_its_id() -> None:
    # Each id has its own failure window: the point returned must fail with the id returned.
    t = TOYS[1e-3]

    def margin(z: np.ndarray, ids: np.ndarray) -> np.ndarray:
        return t.margin(z, ids) - 20.0 * ((ids * 0.6180339887) % 1.0)

    f = most_likely_failure(margin, 4, seed=0, n=500)
    assert f.found and margin(f.z[None], np.array([f.id]))[0] == f.margin <= 0


def test_progress_counts_every_evaluation() -> None:
    t = TOYS[1e-5]
    for name, run in RUNS.items():
        seen: list[int] = []
        if name == "most_likely_failure":
            out = most_likely_failure(t.margin, 4, seed=3, n=400, refine=5, progress=seen.append)
        elif name == "splitting":
            out = splitting(t.margin, 4, seed=3, n_particles=200, progress=seen.append)
        elif name == "cross_entropy":
            out = cross_entropy(t.margin, 4, seed=3, n_level=400, progress=seen.append)
        else:
            out = monte_carlo(t.margin, 4, n=5000, seed=3, batch=1000, progress=seen.append)
        assert seen == sorted(seen) and seen[-1] == out.n_sims, name
        assert run is not None


# ---------------------------------------------------------------- most likely failure


def test_the_design_point_of_a_half_space() -> None:
    lin = Linear(beta=3.5, a=(1.0, -2.0))
    f = most_likely_failure(lin.margin, 2, seed=1)
    assert f.found and f.margin <= 0 and lin.margin(f.z[None], np.array([f.id]))[0] <= 0
    assert np.linalg.norm(f.z - lin.design_point) < 1e-3
    assert f.log_likelihood == pytest.approx(-(3.5**2) / 2 - math.log(2 * math.pi), abs=1e-3)


@pytest.mark.parametrize("p", [1e-5, 1e-7])
def test_the_design_point_of_the_toy(p: float) -> None:
    t = TOYS[p]
    f = most_likely_failure(t.margin, 4, seed=2)
    assert f.found and f.margin <= 0
    assert np.linalg.norm(f.z - t.design_point) < 1e-2
    exact = -float(t.design_point @ t.design_point) / 2 - 2 * math.log(2 * math.pi)
    assert f.log_likelihood == pytest.approx(exact, abs=1e-2)


def test_no_failure_found() -> None:
    f = most_likely_failure(lambda z, ids: np.ones(len(z)), 3, seed=0, n=100, max_levels=3)
    assert not f.found and np.isnan(f.z).all() and f.z.shape == (3,) and f.id == -1
    assert f.n_sims == 400


def test_everything_failing_gives_the_origin() -> None:
    f = most_likely_failure(lambda z, ids: -np.ones(len(z)), 3, seed=0, n=100)
    assert f.found and np.linalg.norm(f.z) < 1e-6
    assert f.log_likelihood == pytest.approx(-1.5 * math.log(2 * math.pi), abs=1e-9)


# ---------------------------------------------------------------- edge cases


def _never(z: np.ndarray, ids: np.ndarray) -> np.ndarray:
    return np.ones(len(z))


def _bounded(z: np.ndarray, ids: np.ndarray) -> np.ndarray:
    return 1.0 + np.einsum("ij,ij->i", z, z)


def _always(z: np.ndarray, ids: np.ndarray) -> np.ndarray:
    return -np.ones(len(z))


@pytest.mark.parametrize("margin", [_never, _bounded], ids=["constant", "bounded-below"])
def test_no_failure_reachable_gives_zero_with_an_upper_bound(margin: Any) -> None:
    for e in (
        monte_carlo(margin, 3, n=1000, seed=0),
        cross_entropy(margin, 3, seed=0, n_level=200, max_levels=5),
        splitting(margin, 3, seed=0, n_particles=100, max_levels=50),
    ):
        assert e.p == 0 and e.low == 0 and 0 < e.high <= 0.05 and e.failures == 0, e.method
        assert e.rel_error == math.inf and e.std_error == 0
    assert monte_carlo(margin, 3, n=1000, seed=0).high == wilson(0, 1000)[1]


def test_everything_failing_gives_one() -> None:
    for e in (
        monte_carlo(_always, 3, n=1000, seed=0),
        cross_entropy(_always, 3, seed=0, n_level=200),
        splitting(_always, 3, seed=0, n_particles=100),
    ):
        assert e.p == 1.0 and e.high == 1.0 and 0.95 < e.low < 1.0, e.method
        assert e.failures == e.n_sims or e.method == "cross_entropy"


BAD = [
    (monte_carlo, {"n": 0, "seed": 0}, "n"),
    (monte_carlo, {"n": 10, "seed": -1}, "seed"),
    (monte_carlo, {"n": 10, "seed": 0, "confidence": 1.0}, "confidence"),
    (monte_carlo, {"n": 10, "seed": 0, "batch": 0}, "batch"),
    (monte_carlo, {"n": 10, "seed": 0, "progress": 3}, "progress"),
    (cross_entropy, {"seed": 0, "n_level": 1}, "n_level"),
    (cross_entropy, {"seed": 0, "quantile": 1.0}, "quantile"),
    (cross_entropy, {"seed": 0, "n_final": 1.5}, "n_final"),
    (cross_entropy, {"seed": 0, "max_levels": 0}, "max_levels"),
    (cross_entropy, {"seed": 0, "interval": "t"}, "interval"),
    (splitting, {"seed": 0, "kill": 0.0}, "kill"),
    (splitting, {"seed": 0, "n_particles": 10, "kill": 0.01}, "kill"),
    (splitting, {"seed": 0, "moves": 0}, "moves"),
    (splitting, {"seed": 0, "step": 1.5}, "step"),
    (splitting, {"seed": 0, "variance": "x"}, "variance"),
    (most_likely_failure, {"seed": 0, "n": 1}, "n"),
    (most_likely_failure, {"seed": 0, "proposals": 0}, "proposals"),
]


@pytest.mark.parametrize(("fn", "kw", "name"), BAD, ids=[f"{f.__name__}-{n}" for f, _, n in BAD])
def test_bad_arguments_raise_config_errors_naming_them(fn: Any, kw: Any, name: str) -> None:
    with pytest.raises(ConfigError, match=rf"^{name} = "):
        fn(TOYS[1e-3].margin, 4, **kw)


def test_bad_dim_and_bad_margins() -> None:
    t = TOYS[1e-3]
    with pytest.raises(ConfigError, match="^dim = "):
        monte_carlo(t.margin, 0, n=10, seed=0)
    with pytest.raises(ConfigError, match="^margin = "):
        splitting("not a function", 4, seed=0)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"^margin: returned shape \(3, 1\)"):
        monte_carlo(lambda z, ids: np.zeros((len(z), 1)), 4, n=3, seed=0)
    with pytest.raises(ConfigError, match="^margin: returned NaN"):
        cross_entropy(lambda z, ids: np.full(len(z), np.nan), 4, seed=0)


def test_an_estimate_is_json_able() -> None:
    import json

    t = TOYS[1e-5]
    for e in (cross_entropy(t.margin, 4, seed=0), splitting(t.margin, 4, seed=0)):
        json.dumps(e.detail)
        assert e.rel_error == pytest.approx(e.std_error / e.p)
        assert 0 < e.ess <= e.failures and e.n_sims > 0

"""Estimators of ``P(margin(z) <= 0)`` for ``z ~ N(0, I_d)``: Monte Carlo, CE, splitting.

The caller maps the latent standard normal ``z`` (shape ``(n, d)``) to its physical
inputs and returns one margin per row (failure iff ``margin <= 0``); ``ids`` (shape
``(n,)``, int64) is each sample's nuisance-randomness key. Monte Carlo and cross-entropy
give every new sample a fresh id (0, 1, 2, ... in draw order); splitting keeps a
particle's id when an MCMC move changes its ``z`` and copies it to its clones.

All randomness comes from ``numpy.random.default_rng(seed)``, and every stage draws its
normals before it calls ``margin``, so the estimate is the same, bit for bit, however
the caller evaluates a batch (in chunks, in processes, ...).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from statistics import NormalDist
from typing import Any

import numpy as np
from numpy.typing import NDArray

from aacas.core import args
from aacas.core.errors import ConfigError

#: ``margin(z, ids) -> (n,) float64``: ``z`` is ``(n, d)`` float64, ``ids`` ``(n,)`` int64.
Margin = Callable[[NDArray[np.float64], NDArray[np.int64]], Any]
Progress = Callable[[int], Any] | None

_LOG_2PI = math.log(2.0 * math.pi)


@dataclass(frozen=True)
class Estimate:
    """An estimate of ``P(margin <= 0)`` with its interval and cost.

    Attributes:
        method: ``"monte_carlo"``, ``"cross_entropy"`` or ``"splitting"``.
        p: the estimate.
        low: the interval's lower end (two-sided, at ``confidence``).
        high: its upper end.
        confidence: the interval's nominal coverage.
        std_error: the estimated standard error of ``p``.
        n_sims: margin evaluations used in all (adaptive stages included).
        ess: effective sample size of the final estimate (see each method).
        failures: failing samples in the final stage.
        detail: per-level information (JSON-able: numbers, strings, lists).
    """

    method: str
    p: float
    low: float
    high: float
    confidence: float
    std_error: float
    n_sims: int
    ess: float
    failures: int
    detail: dict[str, Any] = field(default_factory=dict)

    @property
    def rel_error(self) -> float:
        """``std_error / p`` (``inf`` when ``p == 0``)."""
        return self.std_error / self.p if self.p > 0 else math.inf


@dataclass(frozen=True)
class Failure:
    """The most likely failure found: the failing latent point nearest the origin.

    Attributes:
        z: ``(d,)`` latent point (``margin <= 0``), NaNs if no failure was found.
        id: its nuisance id (-1 if none found).
        log_likelihood: ``log N(z; 0, I) = -|z|^2 / 2 - d / 2 log(2 pi)`` (NaN if none).
        margin: its margin (NaN if none).
        n_sims: margin evaluations used.
        found: whether a failure was found.
    """

    z: NDArray[np.float64]
    id: int
    log_likelihood: float
    margin: float
    n_sims: int
    found: bool


# ---------------------------------------------------------------- helpers


def _z_quantile(confidence: float) -> float:
    return NormalDist().inv_cdf(0.5 + confidence / 2.0)


def wilson(failures: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (the formula of ``sweeps.analysis``).

    Raises:
        ConfigError: ``n < 1``, ``failures`` not in ``[0, n]``, ``confidence`` not in (0, 1).
    """
    n = args.whole("n", n, low=1)
    failures = args.whole("failures", failures, low=0, high=n)
    z = _z_quantile(_confidence(confidence))
    p = failures / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    low = 0.0 if failures == 0 else max(0.0, centre - half)
    high = 1.0 if failures == n else min(1.0, centre + half)
    return (low, high)


def _confidence(value: Any) -> float:
    c = args.number("confidence", value)
    if not 0.0 < c < 1.0:
        raise ConfigError(f"confidence = {value!r}: must be a number in (0, 1)")
    return c


def _fraction(name: str, value: Any, high: float = 1.0) -> float:
    x = args.number(name, value)
    if not 0.0 < x < high:
        raise ConfigError(f"{name} = {value!r}: must be a number in (0, {high:g})")
    return x


def _interval_kind(value: Any) -> str:
    if value not in ("normal", "lognormal"):
        raise ConfigError(f"interval = {value!r}: must be 'normal' or 'lognormal'")
    return str(value)


def _interval(p: float, se: float, z: float, kind: str) -> tuple[float, float]:
    """Normal (on ``p``) or log-normal (normal on ``log p``, delta method) interval."""
    if p <= 0.0:
        return (0.0, 0.0)
    if kind == "normal":
        return (max(0.0, p - z * se), min(1.0, p + z * se))
    f = math.exp(z * se / p)
    return (p / f, min(1.0, p * f))


class _Evaluator:
    """Calls the margin on one batch, checks what it gives and counts the evaluations."""

    def __init__(self, margin: Any, dim: int, progress: Progress) -> None:
        if not callable(margin):
            raise ConfigError(f"margin = {margin!r:.60}: must be a function margin(z, ids)")
        self.margin = margin
        self.dim = dim
        self.progress = args.callback("progress", progress)
        self.n = 0

    def __call__(self, z: NDArray[np.float64], ids: NDArray[np.int64]) -> NDArray[np.float64]:
        zv = z.view()
        zv.flags.writeable = False
        iv = ids.view()
        iv.flags.writeable = False
        try:
            out = np.asarray(self.margin(zv, iv), dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"margin: gave no float array for {len(z)} samples ({exc})") from exc
        if out.shape != (len(z),):
            raise ConfigError(
                f"margin: returned shape {out.shape} for {len(z)} samples; expected ({len(z)},)"
            )
        if np.isnan(out).any():
            raise ConfigError(f"margin: returned NaN for {int(np.isnan(out).sum())} samples")
        self.n += len(z)
        if self.progress is not None:
            self.progress(self.n)
        return out.copy()


def _common(margin: Any, dim: Any, seed: Any, confidence: Any, progress: Progress) -> Any:
    d = args.whole("dim", dim, low=1)
    s = args.whole("seed", seed, low=0)
    c = _confidence(confidence)
    ev = _Evaluator(margin, d, progress)
    return d, np.random.default_rng(s), c, ev


def _log_ratio(
    z: NDArray[np.float64], mu: NDArray[np.float64], sigma: NDArray[np.float64]
) -> NDArray[np.float64]:
    """``log phi(z) - log q(z)``, ``q = N(mu, diag(sigma^2))``, per row."""
    u = (z - mu) / sigma
    out: NDArray[np.float64] = np.sum(0.5 * (u * u - z * z) + np.log(sigma), axis=1)
    return out


def _order_stat(m: NDArray[np.float64], k: int) -> float:
    """The ``k``-th smallest value of ``m`` (1-based)."""
    return float(np.partition(m, k - 1)[k - 1])


# ---------------------------------------------------------------- Monte Carlo


def monte_carlo(
    margin: Margin,
    dim: int,
    *,
    n: int,
    seed: int,
    confidence: float = 0.95,
    batch: int | None = None,
    progress: Progress = None,
) -> Estimate:
    """Crude Monte Carlo: ``n`` draws of ``z ~ N(0, I)``, ids ``0 .. n-1``.

    ``p = failures / n``, Wilson score interval, ``std_error = sqrt(p (1 - p) / n)``,
    ``ess = n``. ``batch``: rows per margin call (default: all ``n`` at once); the
    normals are drawn in the same blocks from one stream, so ``batch`` changes nothing
    in the result.

    Raises:
        ConfigError: a bad argument (named), or a margin that gives NaN or a wrong shape.
    """
    d, rng, c, ev = _common(margin, dim, seed, confidence, progress)
    n = args.whole("n", n, low=1)
    step = n if batch is None else args.whole("batch", batch, low=1)
    fails = 0
    for start in range(0, n, step):
        k = min(step, n - start)
        z = rng.standard_normal((k, d))
        m = ev(z, np.arange(start, start + k, dtype=np.int64))
        fails += int(np.count_nonzero(m <= 0.0))
    p = fails / n
    low, high = wilson(fails, n, c)
    return Estimate(
        method="monte_carlo",
        p=p,
        low=low,
        high=high,
        confidence=c,
        std_error=math.sqrt(p * (1.0 - p) / n),
        n_sims=ev.n,
        ess=float(n),
        failures=fails,
        detail={"interval": "wilson"},
    )


# ---------------------------------------------------------------- cross-entropy


def _ce_levels(
    ev: _Evaluator,
    rng: np.random.Generator,
    d: int,
    n_level: int,
    quantile: float,
    max_levels: int,
    sigma_min: float,
    keep: list[tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], int, list[dict[str, Any]], bool, bool]:
    """The CE adaptive stage: (mu, sigma, next id, levels, reached 0, rare)."""
    mu = np.zeros(d)
    sigma = np.ones(d)
    next_id = 0
    levels: list[dict[str, Any]] = []
    k_elite = max(1, math.ceil(quantile * n_level))
    for t in range(max_levels):
        z = mu + sigma * rng.standard_normal((n_level, d))
        ids = np.arange(next_id, next_id + n_level, dtype=np.int64)
        next_id += n_level
        m = ev(z, ids)
        if keep is not None:
            bad = m <= 0.0
            keep.append((z[bad], ids[bad], m[bad]))
        gamma = max(_order_stat(m, k_elite), 0.0)
        if t == 0 and gamma <= 0.0:
            # Not rare (P >= quantile): the nominal density is the proposal.
            levels.append({"level": 0.0, "elite": int(np.count_nonzero(m <= 0.0))})
            return np.zeros(d), np.ones(d), next_id, levels, True, False
        elite = m <= gamma
        lw = _log_ratio(z[elite], mu, sigma)
        w = np.exp(lw - lw.max())
        ze = z[elite]
        mu = (w @ ze) / w.sum()
        sigma = np.maximum(np.sqrt((w @ ((ze - mu) ** 2)) / w.sum()), sigma_min)
        levels.append(
            {
                "level": gamma,
                "elite": int(elite.sum()),
                "mean": mu.tolist(),
                "std": sigma.tolist(),
            }
        )
        if gamma <= 0.0:
            return mu, sigma, next_id, levels, True, True
    return mu, sigma, next_id, levels, False, True


def cross_entropy(
    margin: Margin,
    dim: int,
    *,
    seed: int,
    n_level: int = 1000,
    quantile: float = 0.1,
    n_final: int | None = None,
    max_levels: int = 30,
    confidence: float = 0.95,
    sigma_min: float = 0.75,
    interval: str = "lognormal",
    progress: Progress = None,
) -> Estimate:
    """Adaptive importance sampling by the cross-entropy method (Rubinstein & Kroese).

    Level ``t`` draws ``n_level`` samples from ``q_t = N(mu, diag(sigma^2))`` (``q_0`` the
    nominal ``N(0, I)``), sets ``gamma_t = max(the quantile-th quantile of the margins,
    0)``, and refits ``mu, sigma`` to the elite (margin <= ``gamma_t``) weighted by the
    likelihood ratio ``w = phi(z) / q_t(z)``: the CE update toward the optimal density
    ``phi(z) 1{margin <= 0} / P``. It stops when ``gamma_t`` reaches 0 (after that
    level's update) or after ``max_levels`` levels. If the first level already reaches
    0 the event is not rare and the final proposal is the nominal (crude Monte Carlo,
    Wilson interval). Each fitted ``sigma`` is floored at ``sigma_min`` (0.75): the
    weights ``phi / q`` have a finite variance on any failure set only where every
    ``sigma^2 > 1/2``, and the floor stops the collapse of ``sigma`` that weighted
    elite fits show from level to level (on the toy of the tests, without it the
    levels stall short of 0 at ``P = 1e-5``).

    The final stage draws ``n_final`` (default ``n_level``) fresh samples from the last
    proposal: ``p = mean(w 1{margin <= 0})`` (unbiased), ``std_error`` the sample
    standard deviation of ``w 1{margin <= 0}`` over ``sqrt(n_final)``, the interval
    normal on ``log p`` (delta method: ``p exp(+-z std_error / p)``; ``interval="normal"``:
    normal on ``p``, clipped to [0, 1]); ``ess = (sum w I)^2 / sum (w I)^2`` over the
    final sample. With no final failure, ``p = 0`` and ``high`` is a bound, not a
    calibrated interval: the weighted estimate of ``P(margin <= last level)`` (its
    upper end) times the Wilson upper end of ``0 / n_final`` (the Wilson interval of
    crude MC when the proposal is the nominal).

    Raises:
        ConfigError: a bad argument (named), or a margin that gives NaN or a wrong shape.
    """
    d, rng, c, ev = _common(margin, dim, seed, confidence, progress)
    n_level = args.whole("n_level", n_level, low=2)
    quantile = _fraction("quantile", quantile)
    n_final = n_level if n_final is None else args.whole("n_final", n_final, low=2)
    max_levels = args.whole("max_levels", max_levels, low=1)
    sigma_min = args.number("sigma_min", sigma_min, positive=True)
    kind = _interval_kind(interval)
    zq = _z_quantile(c)

    mu, sigma, next_id, levels, reached, rare = _ce_levels(
        ev, rng, d, n_level, quantile, max_levels, sigma_min
    )
    z = mu + sigma * rng.standard_normal((n_final, d))
    m = ev(z, np.arange(next_id, next_id + n_final, dtype=np.int64))
    fail = m <= 0.0
    w = np.exp(_log_ratio(z, mu, sigma)) if rare else np.ones(n_final)
    y = np.where(fail, w, 0.0)
    nf = int(fail.sum())
    p = float(y.mean())
    se = float(y.std(ddof=1) / math.sqrt(n_final))
    ess = float(y.sum() ** 2 / (y * y).sum()) if nf else 0.0
    if not rare:
        low, high = wilson(nf, n_final, c)
    elif nf:
        low, high = _interval(p, se, zq, kind)
    else:
        last = levels[-1]["level"] if levels else 0.0
        y_last = np.where(m <= last, w, 0.0)
        p_last = float(y_last.mean())
        if p_last > 0:
            p_last += zq * float(y_last.std(ddof=1)) / math.sqrt(n_final)
        bound = wilson(0, n_final, c)[1]
        low, high = 0.0, min(1.0, p_last * bound if p_last > 0 else bound)
    return Estimate(
        method="cross_entropy",
        p=p,
        low=low,
        high=high,
        confidence=c,
        std_error=se,
        n_sims=ev.n,
        ess=ess,
        failures=nf,
        detail={
            "levels": levels,
            "reached": reached,
            "rare": rare,
            "proposal_mean": mu.tolist(),
            "proposal_std": sigma.tolist(),
            "n_level": n_level,
            "n_final": n_final,
            "quantile": quantile,
            "interval": kind if rare else "wilson",
        },
    )


# ---------------------------------------------------------------- splitting


def splitting(
    margin: Margin,
    dim: int,
    *,
    seed: int,
    n_particles: int = 1000,
    kill: float = 0.1,
    moves: int = 5,
    step: float = 0.5,
    accept_target: float = 0.3,
    confidence: float = 0.95,
    max_levels: int = 500,
    interval: str = "lognormal",
    variance: str = "max",
    progress: Progress = None,
) -> Estimate:
    """Adaptive multilevel splitting (subset simulation) down the margin, pCN moves.

    ``n_particles`` draws of ``z ~ N(0, I)`` (ids ``0 .. N-1``). Each level: ``L`` = the
    ``K``-th largest margin, ``K = round(kill N)``; if ``L <= 0`` stop; else kill every
    particle with margin ``>= L`` (``K`` or more, with ties; all of them: extinction,
    ``p = 0``), multiply the estimate by the survivors' fraction ``S / N``, replace each
    killed particle by a clone of a survivor drawn uniformly (it copies the survivor's
    ``z``, margin and id), and move each clone ``moves`` times by preconditioned
    Crank-Nicolson, ``z' = sqrt(1 - b^2) z + b xi`` (which leaves ``N(0, I)``
    invariant), accepted iff ``margin(z') < L``: the clones stay in the level's set.
    All moves of a level are one batch per move over all clones. The step ``b`` starts
    at ``step`` and adapts between levels, ``log b += acceptance - accept_target``
    (within [0.01, 1]). The final stage: ``p = prod(S_k / N) * (failures / N)``.

    The standard error: ``p * delta``, ``delta^2`` the larger of two estimates: the
    idealised (independent-sample) AMS / subset-simulation relative variance
    ``sum_k (1 - p_k) / (p_k N) + (1 - r) / (r N)`` (``p_k = S_k / N``, ``r`` the final
    failing fraction), and the genealogy (Eve) estimate ``(N sum_i s_i^2 - 1) / (N - 1)``,
    ``s_i`` the share of the final failures descending from initial particle ``i``,
    which sees the correlation MCMC leaves between clones (``variance="ideal"`` or
    ``"eve"``: that one alone; on the toy of the tests the ideal one is close to the
    measured variance when the moves mix well and the Eve one is larger, as
    ``benchmarks/estimators.py`` measures). The interval is log-normal
    (normal on ``log p``; ``interval="normal"``: on ``p``); Wilson's when no level was
    needed (crude Monte Carlo). ``ess``: ``1 / sum_i s_i^2``,
    the number of independent initial lineages the final failures amount to. With no
    final failure (``p = 0``): ``high = P(last level) * `` the Wilson upper end of ``0 / N``.
    ``max_levels``: levels at most (then the failures at the last level count as if it
    were the last; ``detail["reached"]`` is False).

    Raises:
        ConfigError: a bad argument (named), or a margin that gives NaN or a wrong shape.
    """
    d, rng, c, ev = _common(margin, dim, seed, confidence, progress)
    n = args.whole("n_particles", n_particles, low=2)
    kill = _fraction("kill", kill)
    k_kill = round(kill * n)
    if not 1 <= k_kill <= n - 1:
        raise ConfigError(
            f"kill = {kill!r}: kills {k_kill} of n_particles = {n}; must be 1 to {n - 1}"
        )
    moves = args.whole("moves", moves, low=1)
    b = args.number("step", step, positive=True)
    if b > 1.0:
        raise ConfigError(f"step = {step!r}: must be a number in (0, 1]")
    target = _fraction("accept_target", accept_target)
    max_levels = args.whole("max_levels", max_levels, low=0)
    kind = _interval_kind(interval)
    if variance not in ("max", "ideal", "eve"):
        raise ConfigError(f"variance = {variance!r}: must be 'max', 'ideal' or 'eve'")
    zq = _z_quantile(c)

    z = rng.standard_normal((n, d))
    ids = np.arange(n, dtype=np.int64)
    m = ev(z, ids)
    eve = np.arange(n)
    fractions: list[float] = []
    thresholds: list[float] = []
    accepts: list[float] = []
    steps: list[float] = []
    status = "reached"
    while True:
        level = _order_stat(m, n - k_kill + 1)  # the K-th largest
        if level <= 0.0:
            break
        killed = m >= level
        n_dead = int(killed.sum())
        if n_dead == n:
            status = "extinct"
            break
        if len(fractions) == max_levels:
            status = "max_levels"
            break
        survivors = np.flatnonzero(~killed)
        dead = np.flatnonzero(killed)
        fractions.append(len(survivors) / n)
        thresholds.append(level)
        parents = survivors[rng.integers(0, len(survivors), size=n_dead)]
        xi = rng.standard_normal((moves, n_dead, d))
        zc = z[parents]
        mc = m[parents]
        idc = ids[parents]
        a = math.sqrt(1.0 - b * b)
        accepted = 0
        for j in range(moves):
            zp = a * zc + b * xi[j]
            mp = ev(zp, idc)
            ok = mp < level
            zc[ok] = zp[ok]
            mc[ok] = mp[ok]
            accepted += int(ok.sum())
        z[dead] = zc
        m[dead] = mc
        ids[dead] = idc
        eve[dead] = eve[parents]
        rate = accepted / (moves * n_dead)
        accepts.append(rate)
        steps.append(b)
        b = min(1.0, max(0.01, b * math.exp(rate - target)))

    fail = m <= 0.0 if status != "extinct" else np.zeros(n, dtype=bool)
    nf = int(fail.sum())
    log_c = float(np.sum(np.log(fractions))) if fractions else 0.0
    r = nf / n
    p = math.exp(log_c) * r
    var_levels = sum((1.0 - f) / (f * n) for f in fractions)
    if nf:
        share = np.bincount(eve[fail], minlength=n) / nf
        sum_s2 = float(share @ share)
        var_eve = (n * sum_s2 - 1.0) / (n - 1)
        var_ideal = var_levels + (1.0 - r) / (r * n)
        pick = {"max": max(var_ideal, var_eve), "ideal": var_ideal, "eve": var_eve}
        delta = math.sqrt(pick[variance])
        se = p * delta
        # No level: crude Monte Carlo of the N initial particles.
        low, high = _interval(p, se, zq, kind) if fractions else wilson(nf, n, c)
        ess = 1.0 / sum_s2
        lineages = int(np.count_nonzero(share))
    else:
        var_eve = var_ideal = math.nan
        se = 0.0
        p_level = math.exp(log_c + zq * math.sqrt(var_levels))
        low, high = 0.0, min(1.0, p_level * wilson(0, n, c)[1])
        ess = 0.0
        lineages = 0
    return Estimate(
        method="splitting",
        p=p,
        low=low,
        high=high,
        confidence=c,
        std_error=se,
        n_sims=ev.n,
        ess=ess,
        failures=nf,
        detail={
            "levels": len(fractions),
            "thresholds": thresholds,
            "survived": fractions,
            "acceptance": accepts,
            "step": steps,
            "status": status,
            "reached": status == "reached",
            "rel_var_ideal": var_ideal,
            "rel_var_eve": var_eve,
            "lineages": lineages,
            "n_particles": n,
            "kill": kill,
            "moves": moves,
            "interval": kind,
            "variance": variance,
        },
    )


# ---------------------------------------------------------------- most likely failure


def _bisect_rays(
    ev: _Evaluator, z: NDArray[np.float64], ids: NDArray[np.int64], m: NDArray[np.float64], k: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Each failing row ``z`` pulled toward 0 along its ray: ``k`` bisection steps.

    ``hi`` (in (0, 1], starting at 1) always fails; ``lo`` (starting at 0) is the last
    scale found safe. Returns ``hi * z`` and its margins.
    """
    lo = np.zeros(len(z))
    hi = np.ones(len(z))
    m_hi = m.copy()
    for _ in range(k):
        t = 0.5 * (lo + hi)
        mt = ev(t[:, None] * z, ids)
        bad = mt <= 0.0
        hi = np.where(bad, t, hi)
        m_hi = np.where(bad, mt, m_hi)
        lo = np.where(bad, lo, t)
    return hi[:, None] * z, m_hi


def most_likely_failure(
    margin: Margin,
    dim: int,
    *,
    seed: int,
    n: int = 1000,
    quantile: float = 0.1,
    max_levels: int = 30,
    candidates: int = 8,
    bisections: int = 30,
    refine: int = 60,
    proposals: int = 64,
    sigma_min: float = 0.75,
    progress: Progress = None,
) -> Failure:
    """The failing latent point of greatest density found (the design point, ``min |z|``).

    The search: (1) the cross-entropy levels of :func:`cross_entropy` (``n`` samples a
    level, fresh ids) toward the failure region, then ``n`` more samples from the last
    proposal; every failure seen is kept. (2) The ``candidates`` failures nearest the
    origin are each pulled toward it along their ray from 0 by ``bisections`` bisection
    steps (the point kept always fails). (3) ``refine`` rounds of local search around
    the best point ``z*``: ``proposals`` points ``z* + s xi`` (``xi`` standard normal,
    ``s`` starting at ``0.25 max(1, |z*|)``), the 4 failing ones nearest the origin
    pulled in along their rays (``bisections`` steps), the nearest of them taken if
    nearer than ``z*``, else ``s`` halved; the proposals keep ``z*``'s id (its nuisance
    randomness), so the point returned fails with the id returned. Stops early when
    ``s < 1e-6 max(1, |z*|)``.

    Raises:
        ConfigError: a bad argument (named), or a margin that gives NaN or a wrong shape.
    """
    d, rng, _, ev = _common(margin, dim, seed, 0.95, progress)
    n = args.whole("n", n, low=2)
    quantile = _fraction("quantile", quantile)
    max_levels = args.whole("max_levels", max_levels, low=1)
    candidates = args.whole("candidates", candidates, low=1)
    bisections = args.whole("bisections", bisections, low=0)
    refine = args.whole("refine", refine, low=0)
    proposals = args.whole("proposals", proposals, low=1)
    sigma_min = args.number("sigma_min", sigma_min, positive=True)

    keep: list[tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]] = []
    mu, sigma, next_id, _, _, _ = _ce_levels(
        ev, rng, d, n, quantile, max_levels, sigma_min, keep=keep
    )
    z = mu + sigma * rng.standard_normal((n, d))
    ids = np.arange(next_id, next_id + n, dtype=np.int64)
    m = ev(z, ids)
    keep.append((z[m <= 0.0], ids[m <= 0.0], m[m <= 0.0]))
    zf = np.concatenate([k[0] for k in keep])
    idf = np.concatenate([k[1] for k in keep])
    mf = np.concatenate([k[2] for k in keep])
    if len(zf) == 0:
        return Failure(np.full(d, np.nan), -1, math.nan, math.nan, ev.n, False)
    order = np.argsort(np.einsum("ij,ij->i", zf, zf), kind="stable")[:candidates]
    zc, mc = _bisect_rays(ev, zf[order], idf[order], mf[order], bisections)
    r2 = np.einsum("ij,ij->i", zc, zc)
    best = int(np.argmin(r2))
    zb, mb, idb, rb = zc[best].copy(), float(mc[best]), int(idf[order][best]), float(r2[best])
    s = 0.25 * max(1.0, math.sqrt(rb))
    for _ in range(refine):
        if s < 1e-6 * max(1.0, math.sqrt(rb)):
            break
        xi = rng.standard_normal((proposals, d))
        zp = zb + s * xi
        idp = np.full(proposals, idb, dtype=np.int64)
        mp = ev(zp, idp)
        bad = np.flatnonzero(mp <= 0.0)
        improved = False
        if len(bad):
            rp = np.einsum("ij,ij->i", zp[bad], zp[bad])
            pick = bad[np.argsort(rp, kind="stable")[:4]]
            zq, mq = _bisect_rays(ev, zp[pick], idp[pick], mp[pick], bisections)
            rq = np.einsum("ij,ij->i", zq, zq)
            j = int(np.argmin(rq))
            if rq[j] < rb:
                zb, mb, rb = zq[j].copy(), float(mq[j]), float(rq[j])
                improved = True
        if not improved:
            s *= 0.5
    return Failure(
        z=zb,
        id=idb,
        log_likelihood=-0.5 * rb - 0.5 * d * _LOG_2PI,
        margin=mb,
        n_sims=ev.n,
        found=True,
    )

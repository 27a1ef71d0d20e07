"""Rare-event estimators of a failure probability on a latent standard normal space.

Every uncertain input is a latent vector ``z ~ N(0, I_d)`` that the caller maps to the
physical quantities; a *margin function* ``margin(z, ids) -> (n,)`` gives the margin of
each sample (failure iff ``margin <= 0``), ``ids`` the nuisance-randomness key of each
sample (the caller's episode index for sensor noise and the like).

- :func:`monte_carlo`: crude Monte Carlo, Wilson interval;
- :func:`cross_entropy`: adaptive importance sampling, a Gaussian proposal fitted by the
  cross-entropy method (likelihood-ratio weighted elite updates), then a final estimate;
- :func:`splitting`: adaptive multilevel splitting (subset simulation) with
  preconditioned Crank-Nicolson moves;
- :func:`most_likely_failure`: the failure of greatest density found (the design point).

Pure numpy (``math`` and ``statistics`` for the normal quantiles); ``toy.py`` holds
problems with a closed-form probability for the tests and the benchmark.
"""

from aacas.studies.estimate.estimators import (
    Estimate,
    Failure,
    Margin,
    cross_entropy,
    monte_carlo,
    most_likely_failure,
    splitting,
    wilson,
)

__all__ = [
    "Estimate",
    "Failure",
    "Margin",
    "cross_entropy",
    "monte_carlo",
    "most_likely_failure",
    "splitting",
    "wilson",
]

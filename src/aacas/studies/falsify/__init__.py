"""Falsification: search for the pursuer behaviour or start that brings the evader closest.

The objective is the robustness of "the evader always stays clear",

    rho = min over the episode of (separation - collision radius)   (m),

the engines' ``min_separation`` (smallest distance to any other agent over the start
and every step end, within steps too for a swept check) less the scenario's
``collision_radius``. A collision happens exactly where ``rho < 0`` (the end check is
``separation < collision_radius``), so a candidate with ``rho < 0`` falsifies the
claim and is a counterexample.

Decision variables (one of them per search):

- ``turns = {segments = K}``: the first pursuer becomes a ``turn_sequence`` pursuer
  from its own start pose, with ``K`` turn rates in ``[-u_max, u_max]``, each held for
  ``t_max / K`` s;
- ``bang_bang = {switches = K}``: the first pursuer becomes a ``bang_bang`` pursuer,
  the first turn direction (``sign`` in [-1, 1], >= 0 left) and ``K`` switch times in
  ``[0, t_max]`` (sorted);
- ``initial = {"pursuer.x" = [lo, hi], ...}``: any per-episode numeric fields within
  ranges, the laws unchanged;
- ``disturbance = {segments = K, bound = d}``: a scripted disturbance velocity
  (:mod:`aacas.components.disturbances.sequence`) on one aircraft, ``K`` values
  ``(dx, dy)`` in the disc ``|(dx, dy)| <= d``, each held for ``t_max / K`` s; alone or
  together with one of the others. The search samples each pair in the box
  ``[-d, d]^2`` and scales a point outside the disc radially onto its circle (a radial
  clip).

Methods: cross-entropy (``ce``: a diagonal Gaussian clipped to the box, refitted to
the elite fraction with smoothing, its spread floored; the first iteration is
uniform), CMA-ES (``cmaes``, the ``cma`` package, in unit coordinates) and uniform
random sampling (``random``), each an :class:`Optimiser` (asked for a population, told
its robustness); :func:`falsify` and :func:`search` take another as ``optimiser``.
Each iteration is one population per search; a grid of searches
(:func:`falsify_grid`, :class:`FalsifyStore`) simulates every live cell's population
in one engine batch. Every cell's random numbers come from its own generator keyed
by ``(seed, cell)``, so a search gives the same result whatever the batch or tile it
runs in.

The package's modules: :mod:`~aacas.studies.falsify.config` (the ``[falsify]``
table), :mod:`~aacas.studies.falsify.problems` (decision vectors as scenarios, their
robustness), :mod:`~aacas.studies.falsify.optimisers` (the methods, one ask-tell protocol),
:mod:`~aacas.studies.falsify.searches` (:func:`search`, :func:`falsify`),
:mod:`~aacas.studies.falsify.grid` (worst-case maps) and
:mod:`~aacas.studies.falsify.io` (the files).
"""

from aacas.studies.falsify.config import (
    MAX_BUDGET,
    MAX_POPULATION,
    BangBangSearch,
    DisturbanceSearch,
    FalsifyConfig,
    Method,
    TurnSearch,
)
from aacas.studies.falsify.grid import (
    DECISION_DIM,
    DEFAULT_TILE_CELLS,
    RESULT_ARRAYS,
    FalsifyStore,
    FalsifySweep,
    compute_cells,
    falsify_grid,
    open_grid,
)
from aacas.studies.falsify.io import load, load_config, scenario_toml, write_outputs
from aacas.studies.falsify.optimisers import (
    OPTIMISERS,
    Cmaes,
    CrossEntropy,
    Optimiser,
    OptimiserFactory,
    UniformRandom,
)
from aacas.studies.falsify.problems import DisturbanceProblem, Problem, decision_names, problem
from aacas.studies.falsify.searches import FalsifyResult, SearchResult, falsify, search

__all__ = [
    "OPTIMISERS",
    "BangBangSearch",
    "Cmaes",
    "CrossEntropy",
    "DECISION_DIM",
    "DEFAULT_TILE_CELLS",
    "DisturbanceProblem",
    "DisturbanceSearch",
    "FalsifyConfig",
    "FalsifyResult",
    "FalsifyStore",
    "FalsifySweep",
    "MAX_BUDGET",
    "MAX_POPULATION",
    "Method",
    "Optimiser",
    "OptimiserFactory",
    "Problem",
    "RESULT_ARRAYS",
    "SearchResult",
    "TurnSearch",
    "UniformRandom",
    "compute_cells",
    "decision_names",
    "falsify",
    "falsify_grid",
    "load",
    "load_config",
    "open_grid",
    "problem",
    "scenario_toml",
    "search",
    "write_outputs",
]

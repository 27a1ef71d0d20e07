"""aacas: safety analysis for the AACAS drone detect-and-avoid planner.

The package simulates the AACAS hybrid vector-field planner on planar Dubins-car
(unicycle) kinematics against an adversarial pursuer, in batches of episodes, and
measures the set of initial states that lead to a collision.

Typical use::

    import aacas
    ds = aacas.run_sweep(aacas.experiments.position_test())   # an xarray Dataset
    ds.aacas.success_rate("variant")
"""

__version__ = "0.1.0"

from aacas import analysis as _analysis  # noqa: E402,F401  (registers the ds.aacas accessor)
from aacas import experiments  # noqa: E402
from aacas.components import (  # noqa: E402
    Evader,
    EvaderConfig,
    EvaderView,
    Pursuer,
    PursuerConfig,
    PursuerView,
    register,
)
from aacas.errors import AacasError, ConfigError  # noqa: E402
from aacas.game import GameSetup, Outcome, Outcomes, record, simulate  # noqa: E402
from aacas.scenarios import Scenario, build_setup, preset  # noqa: E402
from aacas.sweep import Axis, SweepConfig, run_sweep, run_sweeps  # noqa: E402

__all__ = [
    "AacasError",
    "Axis",
    "ConfigError",
    "Evader",
    "EvaderConfig",
    "EvaderView",
    "GameSetup",
    "Outcome",
    "Outcomes",
    "Pursuer",
    "PursuerConfig",
    "PursuerView",
    "Scenario",
    "SweepConfig",
    "__version__",
    "build_setup",
    "experiments",
    "preset",
    "record",
    "register",
    "run_sweep",
    "run_sweeps",
    "simulate",
]

"""aacas: safety analysis for the AACAS drone detect-and-avoid planner.

The package simulates the AACAS hybrid vector-field planner on planar Dubins-car
(unicycle) kinematics against an adversarial pursuer, in batches of episodes, and
measures the set of initial states that lead to a collision.

Typical use::

    import aacas
    sweep = aacas.experiments.position_test()      # the paper's Figs. 5-8
    ds = aacas.run_sweep(sweep)                     # an xarray Dataset
    ds.aacas.success_rate("variant")
"""



from aacas.errors import AacasError, ConfigError
from aacas.game import Outcome, Outcomes, simulate
from aacas.scenarios import Scenario, preset


__version__ = "0.1.0"

__all__ = [
    "AacasError",
    "Axis",
    "ConfigError",
    "Outcome",
    "Outcomes",
    "Scenario",
    "SweepConfig",
    "experiments",
    "preset",
    "run_sweep",
    "simulate",
    "__version__",
]

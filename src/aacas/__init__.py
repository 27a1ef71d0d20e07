"""aacas: safety analysis for the AACAS drone detect-and-avoid planner.

The package simulates the AACAS hybrid vector-field planner on planar Dubins-car
(unicycle) kinematics against an adversarial pursuer, in batches of episodes, and
measures the set of initial states that lead to a collision.

Typical use::

    import aacas
    ds = aacas.run_sweep(aacas.experiments.position_test())   # an xarray Dataset
    ds.aacas.success_rate("variant")
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
from typing import TYPE_CHECKING, Any

from aacas.core.version import __version__

# The public names, each imported from its module on first use: ``import aacas`` itself
# loads neither numpy nor xarray, numba or matplotlib, so that the command line starts fast.
_NAMES: dict[str, str] = {
    "AacasError": "aacas.core.errors",
    "ConfigError": "aacas.core.errors",
    "Evader": "aacas.components.base",
    "EvaderConfig": "aacas.components.base",
    "EvaderView": "aacas.components.base",
    "Pursuer": "aacas.components.base",
    "PursuerConfig": "aacas.components.base",
    "PursuerView": "aacas.components.base",
    "register": "aacas.components.base",
    "FilterConfig": "aacas.components.filters.base",
    "FilterRule": "aacas.components.filters.base",
    "FilterView": "aacas.components.filters.base",
    "SafetyFilter": "aacas.components.filters.base",
    "Sensor": "aacas.components.sensors.base",
    "SensorConfig": "aacas.components.sensors.base",
    "SensorRule": "aacas.components.sensors.base",
    "Truth": "aacas.components.sensors.base",
    "Disturbance": "aacas.components.disturbances.base",
    "DisturbanceConfig": "aacas.components.disturbances.base",
    "DisturbanceRule": "aacas.components.disturbances.base",
    "GustView": "aacas.components.disturbances.base",
    "check_component": "aacas.testing",
    "GameSetup": "aacas.scenario.setup",
    "Outcome": "aacas.core.schema",
    "Outcomes": "aacas.core.schema",
    "record": "aacas.engines",
    "simulate": "aacas.engines",
    "Scenario": "aacas.scenario.models",
    "build_setup": "aacas.scenario.build",
    "preset": "aacas.scenario.presets",
    "Axis": "aacas.sweeps.sweep",
    "SweepConfig": "aacas.sweeps.sweep",
    "run_sweep": "aacas.sweeps.sweep",
    "run_sweeps": "aacas.sweeps.sweep",
}
#: Modules reachable as attributes (``aacas.experiments``, ``aacas.studies``, ...).
_MODULES: dict[str, str] = {
    "experiments": "aacas.studies.experiments",
    "analysis": "aacas.sweeps.analysis",
    **{
        m: f"aacas.{m}"
        for m in (
            "cli",
            "components",
            "core",
            "engines",
            "outputs",
            "plots",
            "rl",
            "scenario",
            "studies",
            "sweeps",
            "testing",
        )
    },
}

if TYPE_CHECKING:
    from aacas.components.base import (
        Evader,
        EvaderConfig,
        EvaderView,
        Pursuer,
        PursuerConfig,
        PursuerView,
        register,
    )
    from aacas.core.errors import AacasError, ConfigError
    from aacas.core.schema import Outcome, Outcomes
    from aacas.engines import record, simulate
    from aacas.scenario.build import build_setup
    from aacas.scenario.models import Scenario
    from aacas.scenario.presets import preset
    from aacas.scenario.setup import GameSetup
    from aacas.studies import experiments
    from aacas.sweeps.sweep import Axis, SweepConfig, run_sweep, run_sweeps


def __getattr__(name: str) -> Any:
    """Import a public name, or a subpackage, on first use (PEP 562)."""
    if name in _NAMES:
        value = getattr(importlib.import_module(_NAMES[name]), name)
    elif name in _MODULES:
        value = importlib.import_module(_MODULES[name])
    else:
        raise AttributeError(f"module 'aacas' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_NAMES, *_MODULES])


class _AccessorOnXarray(importlib.abc.MetaPathFinder):
    """Registers the ``ds.aacas`` accessor as soon as xarray is imported, not before.

    ``import aacas`` does not load xarray (the command line starts without it); a user
    who imports xarray, before or after ``aacas``, still finds ``ds.aacas`` on every
    Dataset.
    """

    def find_spec(self, name: str, path: Any = None, target: Any = None) -> Any:
        if name != "xarray":
            return None
        sys.meta_path.remove(self)
        spec = importlib.util.find_spec(name)
        if spec is None or spec.loader is None:
            return spec
        run = spec.loader.exec_module

        def exec_module(module: Any) -> None:
            run(module)
            importlib.import_module("aacas.sweeps.analysis")

        spec.loader.exec_module = exec_module  # type: ignore[method-assign]
        return spec


if "xarray" in sys.modules:
    importlib.import_module("aacas.sweeps.analysis")
elif not any(isinstance(f, _AccessorOnXarray) for f in sys.meta_path):
    sys.meta_path.insert(0, _AccessorOnXarray())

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

"""The parts of a game step: protocol and registry, agents, filters, sensors, disturbances.

The component protocol and registry are :mod:`.base`; the built-in agents :mod:`.agents`;
the safety filters, sensors, disturbances and the DAA monitor have a module each.

The protocol's public names are re-exported here, so that ``from aacas.components import
Evader`` works. Components never import the engines.
"""

from aacas.components.base import *  # noqa: F403
from aacas.components.base import __all__  # noqa: F401
from aacas.core.lazy import submodule as _submodule


def __getattr__(name: str) -> object:
    """Import the module ``name`` of this package on first use."""
    return _submodule(__name__, name)

"""The sensing stage: its protocol (:mod:`.base`) and the kinds.

Each other module of this package holds one sensor kind and registers it; they are
imported when the registry is first used (:func:`load_kinds`), so a new sensor is one
new module. The protocol is re-exported here.
"""

from aacas.components.sensors.base import *  # noqa: F403
from aacas.components.sensors.base import __all__ as _base
from aacas.components.stage import load_kinds as _load_kinds
from aacas.core.lazy import submodule as _submodule

#: Modules of this package that hold no sensor kind.
SUPPORT = frozenset({"base"})

__all__ = [*_base, "SUPPORT", "load_kinds"]


def load_kinds() -> None:
    """Import every sensor kind of this package (each registers itself)."""
    _load_kinds(__name__, __path__, SUPPORT)  # noqa: F405


def __getattr__(name: str) -> object:
    """Import the module ``name`` of this package on first use."""
    return _submodule(__name__, name)

"""The disturbance stage: its protocol (:mod:`.base`) and the kinds.

Each other module of this package holds one disturbance kind and registers it; they are
imported when the registry is first used (:func:`load_kinds`), so a new disturbance is one
new module. The protocol is re-exported here.
"""

import importlib
import pkgutil

from aacas.components.disturbances.base import *  # noqa: F403
from aacas.components.disturbances.base import __all__ as _base
from aacas.core.lazy import submodule as _submodule

#: Modules of this package that hold no disturbance kind.
SUPPORT = frozenset({"base"})

__all__ = [*_base, "SUPPORT", "load_kinds"]


def load_kinds() -> None:
    """Import every disturbance kind of this package (each registers itself)."""
    found = pkgutil.iter_modules(__path__)  # noqa: F405
    for info in sorted(found, key=lambda m: m.name):
        if info.name not in SUPPORT and not info.name.startswith("_"):
            importlib.import_module(f"{__name__}.{info.name}")


def __getattr__(name: str) -> object:
    """Import the module ``name`` of this package on first use."""
    return _submodule(__name__, name)

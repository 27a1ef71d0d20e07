"""The safety-filter stage: its protocol (:mod:`.base`), the barrier math, and the kinds.

Each other module of this package holds one filter kind and registers it; they are
imported when the registry is first used (:func:`load_kinds`), so a new filter is one
new module. The protocol and the barrier math are re-exported here.
"""

from aacas.components.filters.barriers import *  # noqa: F403
from aacas.components.filters.barriers import __all__ as _barriers
from aacas.components.filters.base import *  # noqa: F403
from aacas.components.filters.base import __all__ as _base
from aacas.components.stage import load_kinds as _load_kinds
from aacas.core.lazy import submodule as _submodule

#: Modules of this package that hold no filter kind.
SUPPORT = frozenset({"base", "barriers"})

__all__ = [*_base, *_barriers, "SUPPORT", "load_kinds"]


def load_kinds() -> None:
    """Import every filter kind of this package (each registers itself)."""
    _load_kinds(__name__, __path__, SUPPORT)  # noqa: F405


def __getattr__(name: str) -> object:
    """Import the module ``name`` of this package on first use."""
    return _submodule(__name__, name)

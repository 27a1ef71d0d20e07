"""Scenarios: config models, field paths and presets, and the batches of episodes they build.

The models are :mod:`.models`; a batch is :class:`aacas.scenario.setup.GameSetup`.
"""

from aacas.core.lazy import submodule as _submodule


def __getattr__(name: str) -> object:
    """Import the module ``name`` of this package on first use."""
    return _submodule(__name__, name)

"""Scenarios: config models, field paths and presets, and the batches of episodes they build.

:mod:`.models` holds the config models (:class:`~aacas.scenario.models.Scenario`),
:mod:`.paths` the field paths, :mod:`.fields` the scalar fields and their specs,
:mod:`.presets` the paper presets, :mod:`.build` the batch a scenario builds
(:func:`~aacas.scenario.build.build_setup`), a :class:`aacas.scenario.setup.GameSetup`.
"""

from aacas.core.lazy import submodule as _submodule


def __getattr__(name: str) -> object:
    """Import the module ``name`` of this package on first use."""
    return _submodule(__name__, name)

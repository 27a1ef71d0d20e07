"""The bottom layer: what every other layer builds on.

Units and bounds, keyed randomness, kinematics, trig, tables, the result schema, errors,
scripted paths, the air3d value tables and process helpers.

Nothing here imports from the layers above (``components``, ``scenario``, ``engines``,
``sweeps``, ``studies``, ``outputs``, ``cli``).
"""

from aacas.core.lazy import submodule as _submodule


def __getattr__(name: str) -> object:
    """Import the module ``name`` of this package on first use."""
    return _submodule(__name__, name)

"""Studies on sweeps: the paper's tests, falsification, HJ read-outs, worst case, robustness."""

from aacas.core.lazy import submodule as _submodule


def __getattr__(name: str) -> object:
    """Import the module ``name`` of this package on first use."""
    return _submodule(__name__, name)

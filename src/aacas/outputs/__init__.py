"""What a person reads: the HTML report, replays, recorded episodes, the paper reproduced."""

from aacas.core.lazy import submodule as _submodule


def __getattr__(name: str) -> object:
    """Import the module ``name`` of this package on first use."""
    return _submodule(__name__, name)

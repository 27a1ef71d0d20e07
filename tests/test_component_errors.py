"""A user component that misbehaves as it runs gets one error naming it, on both engines.

A rule that raises, returns the wrong shape, ``None``, strings or a non-finite command
is a :class:`aacas.core.errors.ComponentError` (exit status 2 and one line on the
command line), never a traceback and never a silent run.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numba as nb
import numpy as np
import pytest
from pydantic import Field
from typer.testing import CliRunner

import aacas
from aacas.cli import app
from aacas.components.base import _instances, _registry
from aacas.core.errors import ComponentError

runner = CliRunner()


class _Config(aacas.EvaderConfig):
    kind: str = Field("bad", description="which component steers this agent")


def _evader(returns: Any, kind: str = "bad") -> type[aacas.Evader]:
    """An evader class whose rule returns ``returns(view)`` (or raises it)."""
    name = kind

    class Config(_Config):
        kind: str = Field(name, description="which component steers this agent")

    class Bad(aacas.Evader):
        """Misbehaves."""

        def command(self, view: aacas.EvaderView, params: Any, memory: Any) -> Any:
            if view.t[0] >= 0.05:
                return returns(view)
            return np.zeros(len(view.t)), memory

    Bad.kind = kind
    Bad.Config = Config
    return Bad


def _raise(view: aacas.EvaderView) -> Any:
    raise ZeroDivisionError("division by zero")


CASES = [
    (_raise, "its rule raised ZeroDivisionError: division by zero"),
    (lambda v: (np.full(len(v.t), math.nan), {}), "its rule gave nan in episode"),
    (lambda v: (np.full(len(v.t), math.inf), {}), "its rule gave inf in episode"),
    (lambda v: (np.zeros((len(v.t), 2)), {}), "its rule returned shape"),
    (lambda v: None, "its rule returned NoneType, not (values, memory)"),
    (lambda v: (np.zeros(len(v.t)), {}, 3), "its rule returned tuple, not (values, memory)"),
    (lambda v: (["left"] * len(v.t), {}), "its rule returned list values, not numbers"),
]


@pytest.fixture
def registered() -> Any:
    added: list[str] = []

    def add(cls: type[aacas.Evader]) -> type[aacas.Evader]:
        _registry("evader")[cls.kind] = cls
        _instances.pop(("evader", cls.kind), None)
        added.append(cls.kind)
        return cls

    yield add
    for kind in added:
        _registry("evader").pop(kind, None)
        _instances.pop(("evader", kind), None)


@pytest.mark.parametrize(("returns", "message"), CASES)
def test_a_rule_that_misbehaves_is_named_with_what_it_gave(
    registered: Any, returns: Any, message: str
) -> None:
    cls = registered(_evader(returns))
    sc = aacas.preset("paper-v1").with_values({"evader.kind": cls.kind, "t_max": 1.0})
    with pytest.raises(ComponentError) as err:
        aacas.simulate(aacas.build_setup(sc, n=4), engine="numpy")
    text = str(err.value)
    assert text.startswith("evader (kind 'bad', ") and message in text, text
    assert "\n" not in text


def test_on_the_command_line_it_is_one_line_and_exit_status_2(
    tmp_path: Path, registered: Any
) -> None:
    registered(_evader(lambda v: (np.full(len(v.t), math.nan), {})))
    out = tmp_path / "o"
    args = ["simulate", "--set", "evader.kind=bad", "--set", "t_max=1.0", "--out", str(out)]
    r = runner.invoke(app, args)
    assert r.exit_code == 2, r.output
    lines = [line for line in r.output.strip().splitlines() if line]
    assert len(lines) == 1 and "evader (kind 'bad'" in lines[0] and "nan" in lines[0], r.output
    assert "Traceback" not in r.output
    assert not out.exists()


@nb.njit(inline="always")
def _nan_row(s, ints, i, W, A, P, M, X):  # type: ignore[no-untyped-def]
    return math.nan, 0.0, 0.0


def test_a_compiled_rule_that_gives_nan_is_named_after_the_run(registered: Any) -> None:
    cls = _evader(lambda v: (np.zeros(len(v.t)), {}), kind="bad_compiled")
    cls.steers = "turn_rate"
    cls.compiled = aacas.components.base.CompiledRule(row=_nan_row)
    registered(cls)
    sc = aacas.preset("paper-v1").with_values(
        {"evader.kind": "bad_compiled", "evader.u_max": 2.0, "t_max": 1.0}
    )
    with pytest.raises(ComponentError, match=r"NaN or infinite on the numba engine.*bad_compiled"):
        aacas.simulate(aacas.build_setup(sc, n=4), engine="numba")


def test_the_built_in_game_passes_the_checks() -> None:
    out = aacas.simulate(aacas.build_setup(aacas.preset("paper-v1"), n=8), engine="numpy")
    assert np.isfinite(out.evader.x).all()

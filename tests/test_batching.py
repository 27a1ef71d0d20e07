"""The generic rows of a batch (``aacas.core.batching``): take and concat over dataclasses."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

import aacas
from aacas.core.batching import concat, take


@dataclass(frozen=True)
class _Inner:
    a: np.ndarray


@dataclass(frozen=True)
class _Outer:
    x: np.ndarray
    params: dict[str, np.ndarray]
    pair: tuple[_Inner, _Inner]
    inner: _Inner
    static: str


def _outer(values: np.ndarray, static: str = "s") -> _Outer:
    return _Outer(
        values,
        {"k": 2 * values},
        (_Inner(3 * values), _Inner(4 * values)),
        _Inner(values[:, None] * np.ones((1, 2))),
        static,
    )


def test_take_and_concat_round_trip_every_array() -> None:
    whole = _outer(np.arange(6.0))
    index = np.array([4, 0, 5])
    part = take(whole, index)
    assert np.array_equal(part.x, [4.0, 0.0, 5.0])
    assert np.array_equal(part.params["k"], 2 * part.x)
    assert np.array_equal(part.pair[1].a, 4 * part.x)
    assert part.inner.a.shape == (3, 2) and part.static == "s"
    back = concat([take(whole, np.arange(2)), take(whole, np.arange(2, 6))])
    for got, want in ((back.x, whole.x), (back.params["k"], whole.params["k"])):
        assert np.array_equal(got, want)
    assert np.array_equal(back.pair[0].a, whole.pair[0].a)
    assert np.array_equal(back.inner.a, whole.inner.a)


def test_concat_refuses_different_static_values_naming_the_field() -> None:
    with pytest.raises(ValueError, match="static"):
        concat([_outer(np.zeros(2), "a"), _outer(np.zeros(2), "b")])


def test_a_game_setup_cut_and_joined_gives_the_same_episodes() -> None:
    setup = aacas.build_setup(aacas.preset("paper-v1"), {"pursuer.x": np.linspace(0, 20, 9)}, 9)
    halves = [setup.take(np.arange(4)), setup.take(np.arange(4, 9))]
    joined = type(setup).concat(halves)
    a = aacas.simulate(setup, engine="numpy")
    b = aacas.simulate(joined, engine="numpy")
    assert a.outcome.tobytes() == b.outcome.tobytes() and a.steps.tobytes() == b.steps.tobytes()
    assert np.array_equal(joined.pursuers[0].state.x, setup.pursuers[0].state.x)

"""``core.args.nearest_index``: the grid value nearest a target, a tie refused."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from aacas.core.args import nearest_index
from aacas.core.errors import ConfigError

#: Increasing grids with gaps of at least 1e-3 (distances to distinct values differ).
grids = st.tuples(
    st.floats(-1e3, 1e3), st.lists(st.floats(1e-3, 100.0), min_size=1, max_size=11)
).map(lambda t: [t[0] + float(x) for x in np.cumsum([0.0, *t[1]])])


@given(grids, st.floats(-2e3, 2e3, allow_nan=False))
def test_the_nearest_value_or_a_tie_named(grid: list[float], target: float) -> None:
    v = np.asarray(grid)
    d = np.abs(v - target)
    best = np.sort(d)
    try:
        k = nearest_index("axis", v, target)
    except ConfigError as exc:
        # Refused only when two neighbours are as near as each other (to 1e-9 of their gap).
        assert "halfway between" in str(exc)
        i = int(np.searchsorted(v, target))
        lo, hi = v[i - 1], v[i]
        assert abs((target - lo) - (hi - target)) <= 1e-9 * (hi - lo)
        return
    assert d[k] == best[0]


@pytest.mark.parametrize("target", [0.5, -2.5, 2.5])
def test_a_value_halfway_between_two_is_refused_naming_both(target: float) -> None:
    with pytest.raises(ConfigError, match="halfway between") as info:
        nearest_index("pursuer_heading", np.arange(-3.0, 4.0), target)
    lo, hi = np.floor(target), np.ceil(target)
    assert f"between {lo:g} and {hi:g}" in str(info.value)


def test_exact_values_and_ends_are_not_ties() -> None:
    grid = np.arange(-3.0, 4.0)
    assert [nearest_index("h", grid, t) for t in (-3.0, 0.0, 3.0, -9.0, 9.0)] == [0, 3, 6, 0, 6]
    with pytest.raises(ConfigError, match="expects a number"):
        nearest_index("h", grid, "left")


@given(
    grids,
    st.integers(0, 10),
    st.floats(1e-6, 0.1),
    st.sampled_from([-1.0, 1.0]),
)
def test_a_value_just_off_halfway_is_the_nearer_neighbour(
    grid: list[float], i: int, off: float, sign: float
) -> None:
    """Near a midpoint (by 1e-6 to 0.1 of the gap) but not on it: no tie, the nearer value."""
    i = i % (len(grid) - 1)
    lo, hi = grid[i], grid[i + 1]
    target = lo + (0.5 + sign * off) * (hi - lo)
    k = nearest_index("axis", np.asarray(grid), target)
    assert k == (i + 1 if sign > 0 else i)

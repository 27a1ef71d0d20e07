"""The compiled engine's sin/cos/atan2 against glibc (``math``), in ulp."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from aacas.core import trig


def _ulps(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance in units in the last place (ordered so that -0.0 and 0.0 are adjacent)."""

    def ordered(v: np.ndarray) -> np.ndarray:
        i = v.view(np.int64)
        return np.where(i < 0, np.int64(-(2**63)) - i, i)

    return np.abs(ordered(a) - ordered(b))


def _math(f, *args: np.ndarray) -> np.ndarray:
    return np.array([f(*v) for v in zip(*args, strict=True)])


def test_sincos_within_one_ulp_of_glibc_on_two_turns() -> None:
    rng = np.random.default_rng(0)
    x = np.concatenate(
        [rng.uniform(-2 * math.pi, 2 * math.pi, 200_000), [0.0, -0.0, math.pi, -math.pi]]
    )
    x = np.concatenate([x, np.arange(-8, 9) * (math.pi / 4)])  # quadrant boundaries
    s, c = np.empty_like(x), np.empty_like(x)
    trig.sincos_array(x, s, c)
    assert _ulps(s, _math(math.sin, x)).max() <= 1
    assert _ulps(c, _math(math.cos, x)).max() <= 1
    zero = np.empty(1)
    trig.sincos_array(np.array([-0.0]), zero, np.empty(1))
    assert math.copysign(1.0, zero[0]) < 0  # sin(-0.0) is -0.0


def test_atan2_within_three_ulp_of_glibc() -> None:
    rng = np.random.default_rng(1)
    n = 200_000
    y = rng.normal(size=n) * 10.0 ** rng.integers(-6, 6, n)
    x = rng.normal(size=n) * 10.0 ** rng.integers(-6, 6, n)
    out = np.empty(n)
    trig.atan2_array(y, x, out)
    assert _ulps(out, _math(math.atan2, y, x)).max() <= 3


def test_atan2_special_values_as_c99() -> None:
    special = [0.0, -0.0, 1.0, -1.0, math.inf, -math.inf, 5e-324, -1e300]
    ys, xs = (np.array(v) for v in zip(*[(a, b) for a in special for b in special], strict=True))
    out = np.empty(len(ys))
    trig.atan2_array(ys, xs, out)
    expected = _math(math.atan2, ys, xs)
    assert _ulps(out, expected).max() <= 3, list(zip(ys, xs, out, expected, strict=True))
    nan = np.empty(2)
    trig.atan2_array(np.array([math.nan, 1.0]), np.array([1.0, math.nan]), nan)
    assert np.isnan(nan).all()


@given(st.floats(-2 * math.pi, 2 * math.pi))
def test_sincos_is_a_unit_vector(x: float) -> None:
    s, c = np.empty(1), np.empty(1)
    trig.sincos_array(np.array([x]), s, c)
    assert abs(s[0] ** 2 + c[0] ** 2 - 1.0) <= 4e-16


@given(st.floats(-1e6, 1e6), st.floats(-1e6, 1e6))
def test_atan2_inverts_the_direction(y: float, x: float) -> None:
    out = np.empty(1)
    trig.atan2_array(np.array([y]), np.array([x]), out)
    assert -math.pi <= out[0] <= math.pi
    r = math.hypot(x, y)
    if r > 1e-3:
        assert abs(r * math.cos(out[0]) - x) <= 1e-9 * r
        assert abs(r * math.sin(out[0]) - y) <= 1e-9 * r


def test_exp_within_one_ulp_of_glibc() -> None:
    rng = np.random.default_rng(2)
    x = np.concatenate(
        [rng.uniform(-745.0, 709.0, 100_000), rng.uniform(-40.0, 1.0, 100_000)]
    )  # everywhere it is finite and non-zero, and densely where the planner uses it
    out = np.empty_like(x)
    trig.exp_neg_array(-x, out)
    assert _ulps(out, _math(math.exp, x)).max() <= 1


def test_exp_special_values_as_c99() -> None:
    x = np.array([0.0, -0.0, math.inf, -math.inf, math.nan, 709.78, 709.79, -745.13, -745.14])
    out = np.empty_like(x)
    trig.exp_neg_array(-x, out)
    expected = [1.0, 1.0, math.inf, 0.0, math.nan, math.exp(709.78), math.inf, 5e-324, 0.0]
    np.testing.assert_array_equal(out, expected)


@given(st.floats(-700, 700), st.floats(-700, 700))
def test_exp_turns_sums_into_products(a: float, b: float) -> None:
    out = np.empty(3)
    trig.exp_neg_array(-np.array([a, b, a + b]), out)
    if abs(a + b) < 700:  # a normal result
        assert math.isclose(out[0] * out[1], out[2], rel_tol=1e-13 * (1 + abs(a) + abs(b)))

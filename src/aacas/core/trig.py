"""Vectorisable double-precision ``sin``/``cos``, ``atan2`` and ``exp`` for the compiled engine.

On the development machine (``benchmarks/trig.py``, ns per element) numpy's float64
``sin`` and ``cos`` run scalar code one element at a time (7.2 and 7.8), and glibc's
``atan2`` and ``exp`` cost 10.3 and 4.8 in a compiled loop. These are branch-free
polynomial versions that LLVM vectorises inside a numba loop: ``sin`` and ``cos``
together in 1.7, ``atan2`` in 2.5, ``exp`` in 1.3.

Accuracy, measured against glibc by ``tests/test_trig.py``: ``sincos`` is within
1 ulp over [-2 pi, 2 pi] (the engine's headings are wrapped to [-pi, pi); the
reduction is only valid for ``|x| <= 2 pi``); ``atan2`` within 3 ulp for finite
inputs (the largest error seen, near ``|y/x| = tan(pi/8)``). The paper's maps do
not move under noise of 8 ulp in ``atan2`` and 2 ulp in ``sin``/``cos``
(``docs/performance.md``), and ``tests/test_paper.py`` checks them cell for cell
with this engine.

``exp`` (the adaptive convergence gain's ``exp(-d)``) is within 1 ulp of glibc
wherever its result is finite, with C99's infinities, NaN and underflow to zero.

The polynomials are Taylor series (no fitted coefficients): ``sin`` and ``cos`` to
degree 17 and 18 on ``|r| <= pi/4`` (truncation below 1e-19 relative), ``atan`` to
degree 43 on ``|t| <= tan(pi/8)`` (below 3e-18 relative), ``exp`` to degree 13 on
``|r| <= ln(2)/2`` (below 1e-17 relative).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from llvmlite import ir  # type: ignore[import-untyped]
from numba import types
from numba.extending import intrinsic

# pi/2 in three parts; the first has 33 significant bits so that j * PIO2_1 is exact.
_PIO2_1 = 1.57079632673412561417e00
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_3 = 2.02226624879595063154e-21
_TWO_OVER_PI = 2.0 / math.pi

_S = [(-1.0) ** k / math.factorial(2 * k + 1) for k in range(1, 9)]
_C = [(-1.0) ** k / math.factorial(2 * k) for k in range(2, 10)]
_A = [(-1.0) ** k / (2 * k + 1) for k in range(1, 22)]
S1, S2, S3, S4, S5, S6, S7, S8 = _S
C2, C3, C4, C5, C6, C7, C8, C9 = _C
(A1, A2, A3, A4, A5, A6, A7, A8, A9, A10, A11, A12, A13, A14, A15, A16, A17, A18, A19, A20,
 A21) = _A  # fmt: skip

# ln 2 in two parts; the first has 32 significant bits so that j * LN2_HI is exact.
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.0 / math.log(2.0)
_E = [1.0 / math.factorial(k) for k in range(2, 14)]
E2, E3, E4, E5, E6, E7, E8, E9, E10, E11, E12, E13 = _E

_TAN_PI_8 = 0.41421356237309503
_PIO4_HI = 7.85398163397448278999e-01
_PIO4_LO = 3.06161699786838301793e-17
_PIO2_HI = 1.57079632679489655800e00
_PIO2_LO = 6.12323399573676603587e-17
_PI_HI = 3.14159265358979311600e00
_PI_LO = 1.22464679914735317720e-16


@nb.njit(inline="always", error_model="numpy", cache=True)
def sincos(x: float) -> tuple[float, float]:
    """``(sin x, cos x)`` for ``|x| <= 2 pi`` (rad), within 1 ulp of glibc."""
    j = np.rint(x * _TWO_OVER_PI)
    r = ((x - j * _PIO2_1) - j * _PIO2_2) - j * _PIO2_3
    z = r * r
    ps = r + r * z * (S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * (S6 + z * (S7 + z * S8)))))))
    hz = 0.5 * z
    w = 1.0 - hz
    tail = z * z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * (C6 + z * (C7 + z * (C8 + z * C9)))))))
    pc = w + (((1.0 - w) - hz) + tail)
    # Quadrant j in {-4..4}: (sin, cos) of r + j pi/2, as selects (no branches).
    q = j - 4.0 * np.floor(j * 0.25)  # j mod 4, in {0, 1, 2, 3}
    odd = (q == 1.0) | (q == 3.0)
    a = pc if odd else ps
    b = ps if odd else pc
    sn = -a if q >= 1.5 else a
    sn = x if x == 0.0 else sn  # sin(-0.0) is -0.0
    cs = -b if (q >= 0.5) & (q <= 2.5) else b
    return sn, cs


@nb.njit(inline="always", error_model="numpy", cache=True)
def atan2(y: float, x: float) -> float:
    """``atan2(y, x)`` (rad) within 3 ulp of glibc; signed zeros and infinities as C99."""
    ax = abs(x)
    ay = abs(y)
    swap = ay > ax
    num = ax if swap else ay
    den = ay if swap else ax
    a = num / den
    a = 0.0 if den == 0.0 else a
    a = 1.0 if (ax == math.inf) & (ay == math.inf) else a
    big = a > _TAN_PI_8
    t = (a - 1.0) / (a + 1.0) if big else a
    z = t * t
    p = A21
    p = A20 + z * p
    p = A19 + z * p
    p = A18 + z * p
    p = A17 + z * p
    p = A16 + z * p
    p = A15 + z * p
    p = A14 + z * p
    p = A13 + z * p
    p = A12 + z * p
    p = A11 + z * p
    p = A10 + z * p
    p = A9 + z * p
    p = A8 + z * p
    p = A7 + z * p
    p = A6 + z * p
    p = A5 + z * p
    p = A4 + z * p
    p = A3 + z * p
    p = A2 + z * p
    p = A1 + z * p
    r = t + t * z * p
    r = _PIO4_HI + (r + _PIO4_LO) if big else r
    r = _PIO2_HI - (r - _PIO2_LO) if swap else r
    r = _PI_HI - (r - _PI_LO) if math.copysign(1.0, x) < 0.0 else r
    r = math.nan if (x != x) | (y != y) else r
    return math.copysign(r, y)


@intrinsic
def _float_from_bits(typingctx, bits):  # type: ignore[no-untyped-def]
    """The float64 whose IEEE bit pattern is the int64 ``bits``."""

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        return builder.bitcast(args[0], ir.DoubleType())

    return types.float64(types.int64), codegen


@nb.njit(inline="always", error_model="numpy", cache=True)
def _pow2(k: int) -> float:
    """``2.0 ** k`` for integer ``-1022 <= k <= 1023``."""
    return _float_from_bits((k + 1023) << 52)  # type: ignore[call-arg]


@nb.njit(inline="always", error_model="numpy", cache=True)
def exp(x: float) -> float:
    """``exp(x)`` within 1 ulp of glibc; infinities, NaN and underflow as C99."""
    xc = -1400.0 if x < -1400.0 else (1400.0 if x > 1400.0 else x)
    xc = 0.0 if x != x else xc
    j = np.rint(xc * _INV_LN2)
    r = (xc - j * _LN2_HI) - j * _LN2_LO  # |r| <= ln(2) / 2
    p = E13
    p = E12 + r * p
    p = E11 + r * p
    p = E10 + r * p
    p = E9 + r * p
    p = E8 + r * p
    p = E7 + r * p
    p = E6 + r * p
    p = E5 + r * p
    p = E4 + r * p
    p = E3 + r * p
    p = E2 + r * p
    e = 1.0 + (r + r * r * p)
    k = int(j)
    half = k >> 1
    # Two exact scalings by powers of two: 2**k itself can lie outside the normal range.
    e = e * _pow2(half) * _pow2(k - half)
    return math.nan if x != x else e


@nb.njit(error_model="numpy", fastmath={"contract"}, cache=True)
def exp_neg_array(x: np.ndarray, out: np.ndarray) -> None:
    """``out[:] = exp(-x)`` (vectorised loop)."""
    for i in range(x.shape[0]):
        out[i] = exp(-x[i])


@nb.njit(error_model="numpy", fastmath={"contract"}, cache=True)
def sincos_array(x: np.ndarray, s: np.ndarray, c: np.ndarray) -> None:
    """``s[:] = sin(x)``, ``c[:] = cos(x)`` for ``|x| <= 2 pi`` (vectorised loop)."""
    for i in range(x.shape[0]):
        sn, cs = sincos(x[i])
        s[i] = sn
        c[i] = cs


@nb.njit(error_model="numpy", fastmath={"contract"}, cache=True)
def atan2_array(y: np.ndarray, x: np.ndarray, out: np.ndarray) -> None:
    """``out[:] = atan2(y, x)`` (vectorised loop)."""
    for i in range(x.shape[0]):
        out[i] = atan2(y[i], x[i])


__all__ = ["atan2", "atan2_array", "sincos", "sincos_array"]

"""Capture times of the air3d pursuit game: a compiled semi-Lagrangian solver.

The game is :mod:`aacas.core.hj`'s: one evader and one pursuer with constant speeds
``v_e``, ``v_p`` and turn rates ``|u_e| <= ue_max``, ``|u_p| <= up_max``; the state
``(x, y, psi)`` is the pursuer in the evader's body frame (``x`` ahead, ``y`` to the
left) and ``psi = theta_p - theta_e``::

    dx/dt   = -v_e + v_p cos(psi) + u_e y
    dy/dt   =        v_p sin(psi) - u_e x
    dpsi/dt = u_p - u_e

Capture is ``|(x, y)| <= R``. The capture time ``T*(x, y, psi)`` is the least time in
which the pursuer can force capture whatever the evader does (``inf`` where the evader
can stay clear for the whole ``horizon``), so that ``U(T) = {T* <= T}`` is the
unavoidable set of every horizon ``T <= horizon`` at once; with ``V0 = |(x, y)| - R``
and ``V(., T)`` the tube value of :func:`aacas.core.hj.unavoidable_set`,
``T*(x) = min {T : V(x, T) <= 0}``. World poses map to ``(x, y, psi)`` as in
:func:`aacas.core.hj.to_relative` (``delta = p_p - p_e`` rotated by ``-theta_e``).

Scheme. The tube value is marched forward in the horizon with steps ``dt``
(``horizon / dt`` a whole number) by dynamic programming over a discrete game in which
each step is: both fly straight for ``dt / 2``, the evader turns by ``d_e`` with
``|d_e| <= ue_max dt``, the pursuer (seeing ``d_e``) turns by ``d_p`` with
``|d_p| <= up_max dt``, both fly straight for ``dt / 2``. A turn is instantaneous, so
an unbounded (or very large) ``up_max`` is handled as it is: the pursuer may take any
heading at once. With ``S`` the half-step of straight flight, ``M`` the pursuer's turn
and ``E`` the evader's::

    S[V](x, y, psi) = min(V(x + h w_x, y + h w_y, psi), min_{s in [0, h]} |p + s w| - R)
                      h = dt / 2, w = (-v_e + v_p cos psi, v_p sin psi)
    M[V](x, y, psi) = min_{|d| <= up_max dt} V(x, y, psi + d)
    E[V](x, y, psi) = max_{d in D_e} V(x cos d + y sin d, -x sin d + y cos d, psi - d)
    V_{k+1} = min(V_k, S E M S [V_k]),   V_0 = |(x, y)| - R

(the evader's turn rotates the frame by ``-d``; the second term of ``S`` counts a
capture during the half-step, at the exact closest approach of the straight segment).
``S`` interpolates bilinearly in ``(x, y)`` (``psi`` stays on its node), ``E``
trilinearly (``psi`` periodic); ``M`` is exact for the piecewise-linear interpolant in
``psi`` (the minimum over the nodes of the window and its two interpolated ends).
``D_e`` is ``evader_levels`` equally spaced turns in ``[-ue_max dt, ue_max dt]``
(default: about one per two ``psi`` cells, at least 3, at most 17). Off the domain a foot
point takes the nearest edge value plus its distance from the edge (the value grows
away from the domain, as ``V0`` does), so the table is trustworthy only away from the
edges: the evader's frame rotation carries the far corners out of the domain. Every
operator is monotone and ``V_1 <= V_0``, so ``V_k`` never increases with ``k``; the
capture time is the first crossing of zero, linear between steps,
``T* = (k + V_k / (V_k - V_{k+1})) dt``, which makes ``{T* <= k dt} = {V_k <= 0}``
exactly at the steps.

Discretisation error. The splitting and the piecewise-constant controls make the
discrete game first order in ``dt`` (second order in ``dt`` for the geometry of a
bounded turn, the half-steps placing it at the middle of the step); the pursuer, who
sees each step's evader turn, gains ``O(dt)``. Interpolation adds ``O(Delta^2 / dt)``
(``Delta`` the node spacing) over a horizon. The default step moves the relative
position at most ``courant`` cells (``dt = courant min(Delta_x, Delta_y) / (v_e +
v_p)``), so the error is ``O(Delta)``: about one cell in ``V`` and one step in ``T*``
on the position test's grids (``tests/test_capture.py`` measures it against closed
forms and ``hj_reachability``). The scheme needs no CFL condition: the frame's
rotation far from the origin (``ue_max |(x, y)|``), which sets ``hj_reachability``'s
step, costs nothing here.

Tables are cached on disk beside :mod:`aacas.core.hj`'s (``capture-HASH.npz`` in
:func:`aacas.core.hj.cache_dir`) by a hash of the game, the grid and the scheme's
parameters and version.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numba as nb
import numpy as np
from numpy.typing import NDArray

from aacas.core.errors import ConfigError
from aacas.core.kinematics import Array
from aacas.core.reach_tables import (
    DEFAULT_DOMAIN,
    SCHEME_VERSION,
    TWO_PI,
    ReachKey,
    TableMemory,
    cache_dir,
    load_npz,
    save_npz,
)
from aacas.core.tables import Grid3, interp3, interpolate

#: The most evader turns tried per step.
MAX_EVADER_LEVELS = 17


@dataclass(frozen=True)
class CaptureKey:
    """Everything a capture-time table depends on (its cache key).

    Attributes:
        evader_speed: ``v_e`` (m/s).
        pursuer_speed: ``v_p`` (m/s).
        evader_u_max: ``ue_max`` (rad/s), ``[0, 1e3]``.
        pursuer_u_max: ``up_max`` (rad/s), ``[0, 1e3]`` or ``inf`` (turns at once).
        radius: collision radius ``R`` (m).
        horizon: the longest horizon ``T`` (s): capture times beyond it are ``inf``.
        nodes: nodes along ``x``, ``y``, ``psi`` (an int: the same on every axis).
        domain: ``(x_min, x_max, y_min, y_max)`` (m); ``psi`` covers ``[-pi, pi)``.
        courant: the step moves the relative position at most this many cells.
        evader_levels: evader turns tried per step (odd, at least 1); 0: automatic.
    """

    evader_speed: float
    pursuer_speed: float
    evader_u_max: float = TWO_PI
    pursuer_u_max: float = TWO_PI
    radius: float = 2.0
    horizon: float = 4.75
    nodes: tuple[int, int, int] | int = 51
    domain: tuple[float, float, float, float] = DEFAULT_DOMAIN
    courant: float = 1.0
    evader_levels: int = 0

    def __post_init__(self) -> None:
        up = self.pursuer_u_max
        unbounded = isinstance(up, int | float) and not isinstance(up, bool) and up == math.inf
        # ReachKey checks the game and the grid (a pursuer's inf is checked as 1e3)
        game = ReachKey(
            self.evader_speed,
            self.pursuer_speed,
            self.evader_u_max,
            1e3 if unbounded else up,
            self.radius,
            self.horizon,
            self.nodes,
            self.domain,
        )
        for name in ("evader_speed", "pursuer_speed", "evader_u_max", "radius", "horizon"):
            object.__setattr__(self, name, getattr(game, name))
        object.__setattr__(self, "pursuer_u_max", math.inf if unbounded else game.pursuer_u_max)
        object.__setattr__(self, "nodes", game.shape)
        object.__setattr__(self, "domain", game.domain)
        c = self.courant
        if isinstance(c, bool) or not isinstance(c, int | float) or not 0.05 <= c <= 20.0:
            raise ConfigError(f"courant = {c!r}: must be a number in [0.05, 20]")
        object.__setattr__(self, "courant", float(c))
        n = self.evader_levels
        if isinstance(n, bool) or not isinstance(n, int) or n < 0 or n > MAX_EVADER_LEVELS:
            raise ConfigError(f"evader_levels = {n!r}: expected 0 or an odd number <= 17")
        if n and n % 2 == 0:
            raise ConfigError(f"evader_levels = {n!r}: expected an odd number (0 turns included)")

    @classmethod
    def from_reach_key(cls, key: ReachKey, **scheme: Any) -> CaptureKey:
        """The same game and grid as an ``hj_reachability`` key (``scheme``: courant, ...)."""
        return cls(
            key.evader_speed,
            key.pursuer_speed,
            key.evader_u_max,
            key.pursuer_u_max,
            key.radius,
            key.horizon,
            key.shape,
            key.domain,
            **scheme,
        )

    @property
    def shape(self) -> tuple[int, int, int]:
        """Nodes per axis."""
        assert isinstance(self.nodes, tuple)
        return self.nodes

    @property
    def grid(self) -> Grid3:
        """The table's grid, ``hj_reachability``'s (psi periodic, ``[-pi, pi)``)."""
        return ReachKey(1.0, 1.0, nodes=self.shape, domain=self.domain).grid

    @property
    def steps(self) -> int:
        """Time steps to the horizon."""
        h = self.grid.spacing
        dt = self.courant * min(h[0], h[1]) / (self.evader_speed + self.pursuer_speed)
        return max(1, math.ceil(self.horizon / dt - 1e-9))

    @property
    def dt(self) -> float:
        """The time step (s): ``horizon / steps``."""
        return self.horizon / self.steps

    @property
    def levels(self) -> int:
        """The evader turns tried per step (:attr:`evader_levels`, or the automatic count)."""
        if self.evader_u_max == 0.0:
            return 1
        if self.evader_levels:
            return self.evader_levels
        cells = self.evader_u_max * self.dt / self.grid.spacing[2]  # each side
        return int(min(MAX_EVADER_LEVELS, max(3, 2 * math.ceil(cells / 2.0) + 1)))

    def describe(self) -> dict[str, Any]:
        """The parameters as plain values (JSON), with the scheme's version."""
        out = asdict(self)
        out["nodes"] = list(self.shape)
        out["domain"] = list(self.domain)
        out["pursuer_u_max"] = str(self.pursuer_u_max)  # JSON has no inf
        out["scheme"] = f"semi-lagrangian-{SCHEME_VERSION}"
        out["format"] = 2  # the file holds the horizon of convergence
        return out

    def digest(self) -> str:
        """A hash of :meth:`describe` (names the cache file)."""
        text = json.dumps(self.describe(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:20]


@dataclass(frozen=True)
class CaptureTable:
    """Capture times on the air3d grid, and the tube value at the horizon.

    Attributes:
        key: the parameters it was computed for.
        grid: its grid (psi periodic).
        capture_time: ``T*`` (s), float32; ``inf`` where capture is not forced
            within ``key.horizon``; 0 inside the collision disc.
        value: ``V`` at the horizon (m, like ``|(x, y)| - R``), float32:
            ``{value <= 0} = {capture_time <= horizon}``.
        converged: the horizon (s) from which the march no longer changed any node:
            the tables are then those of every longer horizon too (``U(inf) = U(T)``,
            the infinite-horizon set); ``inf`` where it still changed at the horizon.
        seconds: wall time to compute it (s), or to load it from the cache.
        cached: whether it came from the cache.
    """

    key: CaptureKey
    grid: Grid3
    capture_time: NDArray[np.float32]
    value: NDArray[np.float32]
    converged: float = math.inf
    seconds: float = field(default=0.0, compare=False)
    cached: bool = field(default=False, compare=False)

    def unavoidable(self, horizon: float | None = None) -> NDArray[np.bool_]:
        """Nodes of ``U(T) = {T* <= T}`` (``T`` defaults to the key's horizon).

        Raises:
            ConfigError: ``T`` beyond the horizon the table was computed for.
        """
        t = self.key.horizon if horizon is None else float(horizon)
        if not t <= self.key.horizon * (1.0 + 1e-12):
            raise ConfigError(f"horizon = {horizon!r}: the table stops at {self.key.horizon:g} s")
        if horizon is None:
            return np.asarray(self.value <= 0.0)
        return np.asarray(self.capture_time <= np.float32(t))

    def lookup(self, x: Array, y: Array, psi: Array) -> tuple[Array, NDArray[np.bool_]]:
        """The value at the horizon at relative states (trilinear): values, inside."""
        return interpolate(self.grid, self.value, x, y, psi)


# ---- kernels ---------------------------------------------------------------------------
@nb.njit(inline="always", error_model="numpy")
def _bilinear(v, g, m, fx, fy, x0, y0, hx, hy, nx, ny):  # type: ignore[no-untyped-def]
    """``v[g, :, :, m]`` at ``(fx, fy)``; off the domain: the edge's value plus the distance."""
    u = (fx - x0) / hx
    w = (fy - y0) / hy
    ex = 0.0
    ey = 0.0
    if u < 0.0:
        ex = -u * hx
        u = 0.0
    elif u > nx - 1.0:
        ex = (u - (nx - 1.0)) * hx
        u = nx - 1.0
    if w < 0.0:
        ey = -w * hy
        w = 0.0
    elif w > ny - 1.0:
        ey = (w - (ny - 1.0)) * hy
        w = ny - 1.0
    i = min(int(u), nx - 2)
    j = min(int(w), ny - 2)
    a = u - i
    b = w - j
    out = (1.0 - a) * ((1.0 - b) * v[g, i, j, m] + b * v[g, i, j + 1, m]) + a * (
        (1.0 - b) * v[g, i + 1, j, m] + b * v[g, i + 1, j + 1, m]
    )
    if ex > 0.0 or ey > 0.0:
        out += math.sqrt(ex * ex + ey * ey)
    return out


@nb.njit(inline="always", error_model="numpy")
def _straight(v, g, i, j, m, x, y, r, radius, st, ist, x0, y0, hx, hy, nx, ny):  # type: ignore[no-untyped-def]
    """``S[v]`` at node ``(i, j, m)``: straight flight, capture on the way.

    ``st[g, m]`` holds the displacement ``(w_x, w_y)``, its length and the bicubic
    weights of the foot's offset from the node (4 along x, 4 along y); ``ist[g, m]``
    the offset's whole cells along x and y. The bicubic value is bounded by the four
    nearest nodes; within a node of the edges the value is :func:`_bilinear`'s.
    """
    wx = st[g, m, 0]
    wy = st[g, m, 1]
    p = i + ist[g, m, 0]
    q = j + ist[g, m, 1]
    if p < 1 or q < 1 or p > nx - 3 or q > ny - 3:
        foot = _bilinear(v, g, m, x + wx, y + wy, x0, y0, hx, hy, nx, ny)
    else:
        foot = 0.0
        for d in range(4):
            foot += st[g, m, 3 + d] * (
                st[g, m, 7] * v[g, p - 1 + d, q - 1, m]
                + st[g, m, 8] * v[g, p - 1 + d, q, m]
                + st[g, m, 9] * v[g, p - 1 + d, q + 1, m]
                + st[g, m, 10] * v[g, p - 1 + d, q + 2, m]
            )
        c00 = v[g, p, q, m]
        c01 = v[g, p, q + 1, m]
        c10 = v[g, p + 1, q, m]
        c11 = v[g, p + 1, q + 1, m]
        lo = min(min(c00, c01), min(c10, c11))
        hi = max(max(c00, c01), max(c10, c11))
        foot = lo if foot < lo else (hi if foot > hi else foot)
    # the closest approach of the segment is at least r - |w|: skip it when that is enough
    if r - st[g, m, 2] - radius >= foot:
        return foot
    dd = wx * wx + wy * wy
    s = 0.0
    if dd > 0.0:
        s = -(x * wx + y * wy) / dd
        s = 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)
    cx = x + s * wx
    cy = y + s * wy
    seg = math.sqrt(cx * cx + cy * cy) - radius
    return foot if foot < seg else seg


@nb.njit(inline="always", error_model="numpy")
def _column(v, g, i, j, a, kmax, k, f, res, radius, st, ist, x0, y0, hx, hy):  # type: ignore[no-untyped-def]
    """``res = M S [v]`` along the heading column ``(g, i, j)``; ``a`` is scratch.

    The pursuer turns within ``k`` whole heading nodes each side and ``f`` of the next
    (``k < 0``: to any heading), the minimum of the piecewise-linear interpolant.
    """
    nx, ny, npsi = v.shape[1], v.shape[2], v.shape[3]
    x = x0 + i * hx
    y = y0 + j * hy
    r = math.sqrt(x * x + y * y)
    # a[kmax + m] = S[v] at heading node m, wrapped by kmax nodes on each side
    for m in range(npsi):
        a[kmax + m] = _straight(v, g, i, j, m, x, y, r, radius, st, ist, x0, y0, hx, hy, nx, ny)
    if k < 0:
        lo = a[kmax]
        for m in range(1, npsi):
            lo = min(lo, a[kmax + m])
        for m in range(npsi):
            res[m] = lo
        return
    for d in range(kmax):
        a[d] = a[npsi + d]
        a[kmax + npsi + d] = a[kmax + d]
    for m in range(npsi):
        mm = kmax + m
        best = a[mm]
        for d in range(1, k + 1):
            best = min(best, a[mm + d], a[mm - d])
        if f > 0.0:
            up = (1.0 - f) * a[mm + k] + f * a[mm + k + 1]
            dn = (1.0 - f) * a[mm - k] + f * a[mm - k - 1]
            best = min(best, up, dn)
        res[m] = best


@nb.njit(parallel=True, error_model="numpy", cache=True)
def _pursuer_pass(v, out, active, st, ist, radius, win, frac, x0, y0, hx, hy):  # type: ignore[no-untyped-def]
    """``out = M S [v]`` per game: straight flight, then the pursuer's best turn.

    ``st``, ``ist``: the straight flight (:func:`_straight`); the pursuer's window is
    ``win[g]`` whole heading nodes each side and ``frac[g]`` of the next (``win < 0``:
    any heading).
    """
    ng, nx, ny, npsi = v.shape
    kmax = max(0, win.max()) + 1
    for c in nb.prange(ng * nx * ny):
        g = c // (nx * ny)
        if not active[g]:
            continue
        i = (c // ny) % nx
        j = c % ny
        a = np.empty(npsi + 2 * kmax)
        res = np.empty(npsi)
        _column(v, g, i, j, a, kmax, win[g], frac[g], res, radius[g], st, ist, x0, y0, hx, hy)
        for m in range(npsi):
            out[g, i, j, m] = res[m]


@nb.njit(parallel=True, error_model="numpy", cache=True)
def _evader_pass(v, out, active, first, changed, nlev, cs, sn, shift, wpsi, x0, y0, hx, hy):  # type: ignore[no-untyped-def]
    """``out = min(out, E[v])`` (``first``: ``out = E[v]``): the evader's best turn ``d``.

    ``changed[g]`` is set to 1 where a node of game ``g`` decreased (else left as it is).

    The turn rotates the frame by ``-d``. Per game ``g`` and level ``l < nlev[g]``:
    ``cs, sn = cos, sin(d)``; the heading ``psi - d`` lies ``shift[g, l] + wpsi[g, l]``
    nodes from ``psi`` (``0 <= shift < npsi``, ``0 <= wpsi < 1``).
    """
    ng, nx, ny, npsi = v.shape
    for c in nb.prange(ng * nx * ny):
        g = c // (nx * ny)
        if not active[g]:
            continue
        i = (c // ny) % nx
        j = c % ny
        x = x0 + i * hx
        y = y0 + j * hy
        best = np.full(npsi, -np.inf)
        for lev in range(nlev[g]):
            fx = cs[g, lev] * x + sn[g, lev] * y
            fy = -sn[g, lev] * x + cs[g, lev] * y
            w = wpsi[g, lev]
            # the (x, y) weights are the same for every heading node of this column
            u = (fx - x0) / hx
            q = (fy - y0) / hy
            ex = 0.0
            ey = 0.0
            if u < 0.0:
                ex = -u * hx
                u = 0.0
            elif u > nx - 1.0:
                ex = (u - (nx - 1.0)) * hx
                u = nx - 1.0
            if q < 0.0:
                ey = -q * hy
                q = 0.0
            elif q > ny - 1.0:
                ey = (q - (ny - 1.0)) * hy
                q = ny - 1.0
            ia = min(int(u), nx - 2)
            jb = min(int(q), ny - 2)
            a = u - ia
            b = q - jb
            w00 = (1.0 - a) * (1.0 - b) * (1.0 - w)
            w01 = (1.0 - a) * b * (1.0 - w)
            w10 = a * (1.0 - b) * (1.0 - w)
            w11 = a * b * (1.0 - w)
            z00 = (1.0 - a) * (1.0 - b) * w
            z01 = (1.0 - a) * b * w
            z10 = a * (1.0 - b) * w
            z11 = a * b * w
            extra = math.sqrt(ex * ex + ey * ey)
            m0 = shift[g, lev]
            for m in range(npsi):
                m1 = m0 + 1
                if m1 >= npsi:
                    m1 = 0
                val = (
                    w00 * v[g, ia, jb, m0]
                    + w01 * v[g, ia, jb + 1, m0]
                    + w10 * v[g, ia + 1, jb, m0]
                    + w11 * v[g, ia + 1, jb + 1, m0]
                    + z00 * v[g, ia, jb, m1]
                    + z01 * v[g, ia, jb + 1, m1]
                    + z10 * v[g, ia + 1, jb, m1]
                    + z11 * v[g, ia + 1, jb + 1, m1]
                    + extra
                )
                if val > best[m]:
                    best[m] = val
                m0 = m1
        moved = False
        for m in range(npsi):
            if first or best[m] < out[g, i, j, m]:
                out[g, i, j, m] = best[m]
                moved = True
        if moved:
            changed[g] = 1


@nb.njit(parallel=True, error_model="numpy", cache=True)
def _final_pass(v, w, ttc, active, step, dt, st, ist, radius, win, frac, x0, y0, hx, hy):  # type: ignore[no-untyped-def]
    """``v = min(v, M' S[w])``; where ``v`` crosses zero, the capture time (linear).

    ``S`` is the first half-step, ``M'`` the pursuer's turn before it (``win``,
    ``frac``: a quarter of a step's turn).
    """
    ng, nx, ny, npsi = v.shape
    kmax = max(0, win.max()) + 1
    for c in nb.prange(ng * nx * ny):
        g = c // (nx * ny)
        if not active[g]:
            continue
        i = (c // ny) % nx
        j = c % ny
        a = np.empty(npsi + 2 * kmax)
        res = np.empty(npsi)
        _column(w, g, i, j, a, kmax, win[g], frac[g], res, radius[g], st, ist, x0, y0, hx, hy)
        for m in range(npsi):
            new = res[m]
            old = v[g, i, j, m]
            if new < old:
                if old > 0.0 and new <= 0.0:
                    ttc[g, i, j, m] = (step + old / (old - new)) * dt[g]
                v[g, i, j, m] = new


def _stencils(
    dt: NDArray[np.float64], ve: NDArray[np.float64], vp: NDArray[np.float64], grid: Grid3
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Straight flight for ``dt`` per game and heading node: ``(st, ist)`` of :func:`_straight`."""
    psi = grid.axis(2)
    hx, hy, _ = grid.spacing
    wx = dt[:, None] * (-ve[:, None] + vp[:, None] * np.cos(psi)[None, :])
    wy = dt[:, None] * (vp[:, None] * np.sin(psi)[None, :])
    ox, oy = wx / hx, wy / hy
    ix, iy = np.floor(ox), np.floor(oy)
    tx, ty = ox - ix, oy - iy
    st = np.empty((*wx.shape, 11))
    st[..., 0], st[..., 1], st[..., 2] = wx, wy, np.hypot(wx, wy)
    for base, t in ((3, tx), (7, ty)):
        st[..., base] = -t * (t - 1.0) * (t - 2.0) / 6.0
        st[..., base + 1] = (t + 1.0) * (t - 1.0) * (t - 2.0) / 2.0
        st[..., base + 2] = -(t + 1.0) * t * (t - 2.0) / 2.0
        st[..., base + 3] = (t + 1.0) * t * (t - 1.0) / 6.0
    ist = np.stack([ix, iy], axis=-1).astype(np.int64)
    return st, ist


# ---- solving ---------------------------------------------------------------------------
def _windows(
    keys: Sequence[CaptureKey], part: float, hpsi: float, npsi: int
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """The pursuer's turn of ``part`` of a step in heading nodes: whole nodes (-1: any), rest."""
    win = np.zeros(len(keys), dtype=np.int64)
    frac = np.zeros(len(keys))
    for g, k in enumerate(keys):
        nodes = k.pursuer_u_max * part * k.dt / hpsi  # each side
        if 2.0 * nodes + 1.0 >= npsi:
            win[g] = -1
        else:
            win[g] = math.floor(nodes)
            frac[g] = nodes - win[g]
    return win, frac


def _solve_batch(
    keys: Sequence[CaptureKey],
    progress: Callable[[float], None] | None = None,
    stop: bool = True,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """March every game of ``keys`` (one grid) to its horizon: ``T*``, ``V``, convergence.

    ``T*`` and ``V`` are ``(G, ...)``; the third is the horizon from which each game's
    tables stop changing (``inf``: not before its own horizon).

    A game whose march leaves every node as it was (bit for bit) has reached its fixed
    point: every later step would do the same, so it stops there, with the tables of the
    whole march (``stop=False`` marches on: the same tables, a test's reference).
    ``progress(fraction)``, if given, is called after each step with the
    fraction of the march done (0 to 1).
    """
    grid = keys[0].grid
    nx, ny, npsi = grid.shape
    (x0, y0, _), (hx, hy, hpsi) = grid.lo, grid.spacing
    ng = len(keys)
    xs, ys = grid.axis(0), grid.axis(1)
    v0 = np.hypot(xs[:, None], ys[None, :])[:, :, None] - np.zeros(npsi)
    v = np.empty((ng, nx, ny, npsi))
    ttc = np.full((ng, nx, ny, npsi), np.inf)
    for g, k in enumerate(keys):
        v[g] = v0 - k.radius
        ttc[g][v[g] <= 0.0] = 0.0
    dt = np.array([k.dt for k in keys])
    steps = np.array([k.steps for k in keys])
    radius = np.array([k.radius for k in keys])
    ve = np.array([k.evader_speed for k in keys])
    vp = np.array([k.pursuer_speed for k in keys])
    half, ihalf = _stencils(0.5 * dt, ve, vp, grid)
    full, ifull = _stencils(dt, ve, vp, grid)
    win, frac = _windows(keys, 1.0, hpsi, npsi)
    win0, frac0 = _windows(keys, 0.25, hpsi, npsi)
    nlev = np.array([k.levels for k in keys], dtype=np.int64)
    turns = np.zeros((ng, int(nlev.max())))
    for g, k in enumerate(keys):
        bound = k.evader_u_max * k.dt
        turns[g, : nlev[g]] = np.linspace(-bound, bound, nlev[g]) if nlev[g] > 1 else 0.0
    cs, sn = np.cos(turns), np.sin(turns)
    offset = -turns / hpsi  # the heading psi - d, in nodes from psi
    shift = np.floor(offset).astype(np.int64)
    wpsi = offset - shift
    shift %= npsi
    # V_{k+1} = S_h W_k with W_k = E M S_h V_k: W_{k+1} = min(W_k, E M S_dt W_k) needs
    # one straight-flight interpolation per step; V_k, only read out, is not fed back
    w = np.empty_like(v)
    a = np.empty_like(v)
    converged = np.full(ng, np.inf)
    done = np.zeros(ng, dtype=bool)
    changed = np.zeros(ng, dtype=np.int64)
    for step in range(int(steps.max())):
        active = (steps > step) & ~done
        if not active.any():
            break
        changed[:] = 0
        if step == 0:
            _pursuer_pass(v, a, active, half, ihalf, radius, win, frac, x0, y0, hx, hy)
        else:
            _pursuer_pass(w, a, active, full, ifull, radius, win, frac, x0, y0, hx, hy)
        _evader_pass(a, w, active, step == 0, changed, nlev, cs, sn, shift, wpsi, x0, y0, hx, hy)
        if step > 0:
            # W unchanged: V = min(V, M' S W) is too, now and at every later step
            fixed = active & (changed == 0) & np.isinf(converged)
            converged[fixed] = step * dt[fixed]
            if stop:
                done |= fixed
                active = active & ~fixed
        _final_pass(v, w, ttc, active, step, dt, half, ihalf, radius, win0, frac0, x0, y0, hx, hy)
        if progress is not None:
            progress((step + 1) / int(steps.max()))
    if progress is not None:
        progress(1.0)
    return ttc, v, converged


# ---- optimal play and the domain ---------------------------------------------------------
#: :func:`play`'s outcomes: caught; clear at the horizon; escaped for good (a
#: certificate, outside the trusted part of the domain); left the trusted part undecided.
CAUGHT, CLEAR, ESCAPED, LEFT = 0, 1, 2, 3
OUTCOMES: tuple[str, ...] = ("caught", "clear", "escaped", "left")


@nb.njit(inline="always", error_model="numpy")
def _flee_certificate(x, y, r, ve, vp, ue, radius):  # type: ignore[no-untyped-def]
    """Whether the evader can keep the pursuer behind it for ever (``v_e >= v_p``).

    The bearing ``b`` of the pursuer off dead astern closes at ``ue - (ve + vp) / d``
    at least while the range is ``d``, which falls at ``ve + vp`` at most; once astern
    the evader flies straight away (the line of sight turns at ``vp / d <= ue``) and the
    range never falls again. Tried with the range's floor at 0.5, 0.75 and 0.9 of it.
    """
    if ve < vp or ue <= 0.0:
        return False
    b = abs(math.atan2(y, x))
    b = math.pi - b
    for part in (0.5, 0.75, 0.9):
        floor = part * r
        if floor <= radius or floor * ue < vp:
            continue
        rate = ue - (ve + vp) / floor
        if rate <= 0.0:
            continue
        if r - (ve + vp) * b / rate >= floor:
            return True
    return False


@nb.njit(error_model="numpy", cache=True)
def _play(v, lo, h, n, per, game, xs, ys, ps, horizon, dt, trust, code, when, closest):  # type: ignore[no-untyped-def]
    """Both players steer by the switching functions of ``v`` from each start (Euler).

    ``game = (ve, vp, ue, up, R)`` (``up`` may be ``inf``: the pursuer takes the
    heading of least value at once); ``trust = (x_min, x_max, y_min, y_max)`` the part
    of the domain whose values are trusted. Writes the outcome, its time and the least
    range to ``code``, ``when`` and ``closest``.
    """
    ve, vp, ue, up, radius = game[0], game[1], game[2], game[3], game[4]
    hx, hy, hp = 0.5 * h[0], 0.5 * h[1], 0.5 * h[2]
    steps = int(math.ceil(horizon / dt - 1e-9))
    for k in range(xs.shape[0]):
        x, y, psi = xs[k], ys[k], ps[k]
        c = CLEAR
        t = 0.0
        best = math.sqrt(x * x + y * y)
        for _s in range(steps + 1):
            r = math.sqrt(x * x + y * y)
            best = min(best, r)
            if r <= radius:
                c = CAUGHT
                break
            if t >= horizon - 1e-12:
                break
            if x < trust[0] or x > trust[1] or y < trust[2] or y > trust[3]:
                if r - radius > (ve + vp) * (horizon - t) or _flee_certificate(
                    x, y, r, ve, vp, ue, radius
                ):
                    c = ESCAPED
                else:
                    c = LEFT
                break
            if math.isinf(up):
                # any heading at once: the node of least value at this position
                lowest = math.inf
                for m in range(n[2]):
                    q = lo[2] + m * 2.0 * hp
                    val, _ = interp3(v, lo, h, n, per, x, y, q)
                    if val < lowest:
                        lowest = val
                        psi = q
                u_p = 0.0
            else:
                vp_plus, _ = interp3(v, lo, h, n, per, x, y, psi + hp)
                vp_minus, _ = interp3(v, lo, h, n, per, x, y, psi - hp)
                v_psi = (vp_plus - vp_minus) / (2.0 * hp)
                u_p = -up if v_psi > 0.0 else up
            vx1, _ = interp3(v, lo, h, n, per, x + hx, y, psi)
            vx0, _ = interp3(v, lo, h, n, per, x - hx, y, psi)
            vy1, _ = interp3(v, lo, h, n, per, x, y + hy, psi)
            vy0, _ = interp3(v, lo, h, n, per, x, y - hy, psi)
            a1, _ = interp3(v, lo, h, n, per, x, y, psi + hp)
            a0, _ = interp3(v, lo, h, n, per, x, y, psi - hp)
            s_e = (
                y * (vx1 - vx0) / (2.0 * hx) - x * (vy1 - vy0) / (2.0 * hy) - (a1 - a0) / (2.0 * hp)
            )
            u_e = ue if s_e >= 0.0 else -ue
            # straight flight for dt, capture on the way (the segment's closest approach)
            wx = dt * (-ve + vp * math.cos(psi))
            wy = dt * vp * math.sin(psi)
            ww = wx * wx + wy * wy
            if ww > 0.0:
                f = -(x * wx + y * wy) / ww
                if 0.0 < f < 1.0:
                    cx, cy = x + f * wx, y + f * wy
                    if math.sqrt(cx * cx + cy * cy) <= radius:
                        best = min(best, math.sqrt(cx * cx + cy * cy))
                        t += f * dt
                        c = CAUGHT
                        break
            x, y = x + wx, y + wy
            # then the turns: the evader's rotates the frame by -u_e dt exactly (an Euler
            # step of the rotation would add range r u_e^2 dt / 2 per second)
            d = u_e * dt
            cd, sd = math.cos(d), math.sin(d)
            x, y = x * cd + y * sd, -x * sd + y * cd
            psi = psi + dt * (u_p - u_e)
            psi = (psi + math.pi) % (2.0 * math.pi) - math.pi
            t += dt
        code[k] = c
        when[k] = min(t, horizon)
        closest[k] = best


@dataclass(frozen=True)
class Play:
    """Optimal play from start states on one table (:func:`play`).

    Attributes:
        outcome: per start, an index of :data:`OUTCOMES`.
        time: when it was decided (s): capture, the horizon, or leaving the trusted part.
        closest: the least range (m).
        judged: the table can be trusted at the start: the play stayed in the trusted
            part of the domain, or left it with the evader safe for good (``escaped``).
    """

    outcome: NDArray[np.int8]
    time: NDArray[np.float64]
    closest: NDArray[np.float64]

    @property
    def judged(self) -> NDArray[np.bool_]:
        """Starts whose outcome the table can be trusted with (not ``left``)."""
        return np.asarray(self.outcome != LEFT)


def trusted_part(key: CaptureKey, edge_cells: float = 2.0) -> tuple[float, float, float, float]:
    """The domain less ``edge_cells`` cells on every side: where values are trusted."""
    x0, x1, y0, y1 = key.domain
    hx, hy, _ = key.grid.spacing
    return (x0 + edge_cells * hx, x1 - edge_cells * hx, y0 + edge_cells * hy, y1 - edge_cells * hy)


def play(
    table: CaptureTable,
    x: Array,
    y: Array,
    psi: Array,
    *,
    horizon: float | None = None,
    dt: float | None = None,
    edge_cells: float = 2.0,
) -> Play:
    """Play the game from relative states with both players optimal on ``table``.

    Both steer by :func:`guide` ``F`` (``T*`` in ``U``, ``horizon + V`` outside): the
    pursuer turns by ``-up_max sign(dF/dpsi)``, the evader by ``+ue_max`` where
    ``S_e = y F_x - x F_y - F_psi >= 0`` (central differences of the trilinear ``F``,
    half a cell each way), steps of ``dt`` (straight flight, then the turns, the
    evader's as an exact rotation of the frame) (default: a quarter of the table's step,
    at most 0.01 s), until capture, the horizon (default: the table's) or the play
    leaving :func:`trusted_part`. Leaving it is harmless where the evader is safe for
    good there: farther than ``R + (v_e + v_p)`` times the time left, or (``v_e >= v_p``)
    able to turn the pursuer astern and outrun it (a closed-form certificate). Else the
    start is not judged: the domain is too small for it.
    """
    key = table.key
    t = key.horizon if horizon is None else float(horizon)
    if not 0.0 < t <= key.horizon * (1.0 + 1e-12):
        raise ConfigError(f"horizon = {horizon!r}: must be in (0, {key.horizon:g}] s")
    step = min(0.25 * key.dt, 0.01) if dt is None else float(dt)
    xs, ys, ps = (
        np.ascontiguousarray(np.ravel(a), dtype=np.float64) for a in np.broadcast_arrays(x, y, psi)
    )
    lo, h, n, per = key.grid.arrays()
    game = np.array(
        [key.evader_speed, key.pursuer_speed, key.evader_u_max, key.pursuer_u_max, key.radius]
    )
    code = np.empty(xs.size, dtype=np.int8)
    when = np.empty(xs.size)
    closest = np.empty(xs.size)
    trust = np.array(trusted_part(key, edge_cells))
    values = guide(table)
    _play(values, lo, h, n, per, game, xs, ys, ps, t, step, trust, code, when, closest)
    return Play(code, when, closest)


def guide(table: CaptureTable) -> NDArray[np.float64]:
    """The function both players steer by: ``T*`` in ``U(T)``, ``T + V`` outside it.

    ``V`` alone is flat inside the tube (``-R`` wherever the pursuer can pass through
    the evader), so its gradient cannot steer there; ``T*`` falls toward capture. The
    two meet at ``U``'s edge, where ``T* = T`` and ``V = 0``, and outside ``F`` has
    ``V``'s gradient.
    """
    t = np.float64(table.key.horizon)
    v = table.value.astype(np.float64)
    return np.ascontiguousarray(
        np.where(v <= 0.0, np.minimum(table.capture_time.astype(np.float64), t), t + v)
    )


def start_capture_time(table: CaptureTable, x: Array, y: Array, psi: Array) -> NDArray[np.float64]:
    """``T*`` at relative states: trilinear in ``min(T*, horizon)``, ``inf`` where ``V > 0``."""
    ttc = np.minimum(table.capture_time, np.float32(table.key.horizon))
    t, _ = interpolate(table.grid, ttc, x, y, psi)
    v, _ = table.lookup(x, y, psi)
    return np.asarray(np.where(np.asarray(v) <= 0.0, np.minimum(t, table.key.horizon), np.inf))


def auto_domain(
    x: Array,
    y: Array,
    games: Sequence[tuple[float, float, float, float, float]],
    horizon: float,
    nodes: int | tuple[int, int, int],
) -> tuple[float, float, float, float]:
    """A square domain about the evader for every game of a sweep and its start states.

    Half-width: the farthest start's range, plus ``R``, plus each player's turning room
    (a half turn, ``2 v / u``, or ``v T`` where that is less), plus two cells of the
    resulting grid (the trusted part's edge). Square and centred, because the evader's
    turns rotate the frame: a pursuer ahead is astern once the evader has turned about.
    ``games``: ``(v_e, v_p, ue_max, up_max, R)`` per game.
    """
    r = float(np.max(np.hypot(np.asarray(x, float), np.asarray(y, float)), initial=0.0))
    need = 0.0
    for ve, vp, ue, up, radius in games:
        room = 0.0
        for v, u in ((ve, ue), (vp, up)):
            room += min(2.0 * v / u if u > 0.0 else math.inf, v * horizon)
        need = max(need, r + radius + room)
    cells = nodes if isinstance(nodes, int) else min(nodes[0], nodes[1])
    half = need * (cells - 1) / (cells - 1 - 4.0) if cells > 6 else 2.0 * need
    half = math.ceil(half * 100.0) / 100.0
    return (-half, half, -half, half)


# ---- cache -----------------------------------------------------------------------------
def cache_path(key: CaptureKey) -> Path:
    """The cache file of a key (beside the ``hj_reachability`` tables)."""
    return cache_dir() / f"capture-{key.digest()}.npz"


_MEMORY: dict[CaptureKey, CaptureTable] = TableMemory()
_ARRAYS = ("capture_time", "value")


def _load(key: CaptureKey) -> CaptureTable | None:
    got = load_npz(cache_path(key), key.describe(), _ARRAYS, key.shape, ("converged",))
    if got is None:
        return None
    arrays, seconds = got
    return CaptureTable(key, key.grid, seconds=seconds, cached=True, **arrays)


def _save(table: CaptureTable) -> Path:
    arrays: dict[str, Any] = {k: getattr(table, k) for k in _ARRAYS}
    arrays["converged"] = np.float64(table.converged)
    return save_npz(cache_path(table.key), table.key.describe(), arrays)


def _scaled(progress: Callable[[float], None], done: int, groups: int) -> Callable[[float], None]:
    """``progress`` for the ``done``-th of ``groups`` batches: its fraction of the whole."""
    return lambda f: progress((done + f) / groups)


def capture_tables(
    keys: Sequence[CaptureKey],
    *,
    cache: bool = True,
    progress: Callable[[float], None] | None = None,
) -> list[CaptureTable]:
    """Capture-time tables of several games, solved together (one kernel call per step).

    Games on the same grid (nodes and domain) share each call; tables found in the
    cache (this process's memory, then the disk) are not recomputed.

    Args:
        keys: the games.
        cache: read and write the disk cache (and this process's memory of it).
        progress: called with the fraction (0 to 1) of the solving done, as it
            advances; not called for tables read from the cache.

    Returns:
        One table per key, in order. A table's ``seconds`` is its batch's wall time.
    """
    out: dict[int, CaptureTable] = {}
    todo: dict[tuple[Any, ...], list[int]] = {}
    for n, key in enumerate(keys):
        if not isinstance(key, CaptureKey):
            raise ConfigError(f"keys[{n}] = {key!r}: expected a CaptureKey")
        found = _MEMORY.get(key) if cache else None
        if found is None and cache:
            found = _load(key)
            if found is not None:
                _MEMORY[key] = found
        if found is not None:
            out[n] = found
        else:
            todo.setdefault((key.shape, key.domain), []).append(n)
    groups = list(todo.values())
    for done, group in enumerate(groups):
        unique = list(dict.fromkeys(keys[n] for n in group))
        t0 = time.perf_counter()
        report = None
        if progress is not None:
            report = _scaled(progress, done, len(groups))
        ttc, v, converged = _solve_batch(unique, report)
        seconds = time.perf_counter() - t0
        for g, key in enumerate(unique):
            table = CaptureTable(
                key,
                key.grid,
                ttc[g].astype(np.float32),
                v[g].astype(np.float32),
                float(converged[g]),
                seconds=seconds,
            )
            if cache:
                _save(table)
                _MEMORY[key] = table
            for n in group:
                if keys[n] == key:
                    out[n] = table
    return [out[n] for n in range(len(keys))]


def capture_table(
    evader_speed: float = 4.0,
    pursuer_speed: float = 4.0,
    evader_u_max: float = TWO_PI,
    pursuer_u_max: float = TWO_PI,
    *,
    key: CaptureKey | None = None,
    cache: bool = True,
    progress: Callable[[float], None] | None = None,
    **options: Any,
) -> CaptureTable:
    """The capture times of one game: ``U(T) = {T* <= T}`` for every ``T <= horizon``.

    Args:
        evader_speed: ``v_e`` (m/s).
        pursuer_speed: ``v_p`` (m/s).
        evader_u_max: the evader's turn-rate bound (rad/s).
        pursuer_u_max: the pursuer's turn-rate bound (rad/s; ``inf``: turns at once).
        key: all parameters at once (then the others are ignored).
        cache: read and write the disk cache (and this process's memory of it).
        progress: called with the fraction (0 to 1) of the solve done, as it advances.
        **options: :class:`CaptureKey`'s ``radius`` (m, 2), ``horizon`` (s, 4.75),
            ``nodes`` (51), ``domain`` (m, :data:`aacas.core.hj.DEFAULT_DOMAIN`),
            ``courant`` (1) and ``evader_levels`` (0: automatic).

    Raises:
        ConfigError: a bad parameter.
    """
    if key is None:
        allowed = {"radius", "horizon", "nodes", "domain", "courant", "evader_levels"}
        unknown = set(options) - allowed
        if unknown:
            raise ConfigError(f"{sorted(unknown)[0]}: unknown capture-time option")
        key = CaptureKey(evader_speed, pursuer_speed, evader_u_max, pursuer_u_max, **options)
    return capture_tables([key], cache=cache, progress=progress)[0]


__all__ = [
    "CAUGHT",
    "CLEAR",
    "ESCAPED",
    "LEFT",
    "MAX_EVADER_LEVELS",
    "OUTCOMES",
    "Play",
    "auto_domain",
    "guide",
    "play",
    "start_capture_time",
    "trusted_part",
    "SCHEME_VERSION",
    "CaptureKey",
    "CaptureTable",
    "cache_path",
    "capture_table",
    "capture_tables",
]

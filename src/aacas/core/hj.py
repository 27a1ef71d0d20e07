"""Hamilton-Jacobi ground truth: the air3d pursuit game and its backward reachable tubes.

The relative game (``hj_reachability.systems.Air3d``) has the state ``(x, y, psi)``:
the pursuer's position in the evader's body frame (``x`` ahead, ``y`` to the left) and
its heading relative to the evader's, ``psi = theta_p - theta_e``::

    dx/dt   = -v_e + v_p cos(psi) + u_e y
    dy/dt   =        v_p sin(psi) - u_e x
    dpsi/dt = u_p - u_e

with turn rates ``|u_e| <= ue_max`` (the evader maximises the value) and
``|u_p| <= up_max`` (the pursuer minimises it). The target is the collision disc
``V0 = |(x, y)| - R``. :func:`unavoidable_set` computes the backward reachable tube
``U(T) = {V <= 0}``: from there the pursuer can force a collision within ``T``
whatever the evader does. :func:`closed_loop_set` computes the tube of a fixed
relative-state evader policy against the optimal pursuer (it contains ``U(T)``).

Tables are cached on disk (``$AACAS_CACHE_DIR/reach``, else ``~/.cache/aacas/reach``)
by a hash of their parameters. JAX and ``hj_reachability`` are imported only when a
table has to be computed: install them with ``pip install 'aacas[reach]'``.

World <-> air3d: with ``delta = p_p - p_e`` and ``c, s = cos, sin(theta_e)``,
``x = c delta_x + s delta_y``, ``y = -s delta_x + c delta_y``,
``psi = wrap(theta_p - theta_e)`` (:func:`to_relative`, :func:`to_world`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from aacas.core.errors import ConfigError
from aacas.core.reach_tables import (
    _MEMORY,
    ACCURACIES,
    DEFAULT_DOMAIN,
    INSTALL_HINT,
    MAX_NODES,
    SOLVERS,
    TWO_PI,
    ReachKey,
    ValueTable,
    _cached,
    cache_dir,
    cache_path,
    game_key,
    hj_version,
    to_relative,
    to_world,
)


def _import_hj() -> tuple[Any, Any]:
    """``(hj_reachability, jax.numpy)``, or a ConfigError naming the extra to install."""
    try:
        import hj_reachability as hj
        import jax.numpy as jnp
    except ImportError as exc:
        raise ConfigError(
            f"reachability needs JAX and hj-reachability ({exc}); install them with {INSTALL_HINT}"
        ) from None
    return hj, jnp


# ---- solving ---------------------------------------------------------------------------
class _Hook:
    """``hj_reachability``'s progress-bar protocol, reporting to :attr:`sink`.

    ``hj.step`` takes any object with ``reference_time`` and ``update_to(n)`` as its
    (static) ``progress_bar``, and calls ``update_to`` with the seconds of the horizon
    solved after every time step. One instance serves every solve, so the compiled
    solver is reused; the values it computes are those of ``progress_bar=False``.
    """

    reference_time = 0.0

    def __init__(self) -> None:
        self.sink: Callable[[float], None] | None = None

    def update_to(self, n: Any) -> None:
        from jax.experimental import io_callback

        io_callback(self._report, None, n, ordered=True)

    def _report(self, n: Any) -> None:
        if self.sink is not None:
            self.sink(float(n))


_HOOK = _Hook()


def _solve(
    key: ReachKey, dynamics: Any, progress: Callable[[float], None] | None = None
) -> ValueTable:
    """Run ``hj_reachability`` from ``V0 = |(x, y)| - R`` back to ``-T`` (tube form).

    ``progress(fraction)``, if given, is called after every solver time step with the
    fraction of the horizon solved.
    """
    hj, jnp = _import_hj()
    t0 = time.perf_counter()
    x0, x1, y0, y1 = key.domain
    grid = hj.Grid.from_lattice_parameters_and_boundary_conditions(
        hj.sets.Box(np.array([x0, y0, -math.pi]), np.array([x1, y1, math.pi])),
        key.shape,
        periodic_dims=2,
    )
    v0 = jnp.linalg.norm(grid.states[..., :2], axis=-1) - key.radius
    settings = hj.SolverSettings.with_accuracy(
        key.accuracy, hamiltonian_postprocessor=hj.solver.backwards_reachable_tube
    )
    if progress is None:
        v = hj.step(settings, dynamics, grid, 0.0, v0, -key.horizon, progress_bar=False)
    else:
        horizon = key.horizon
        _HOOK.sink = lambda seconds: progress(min(seconds / horizon, 1.0))
        try:
            v = hj.step(settings, dynamics, grid, 0.0, v0, -horizon, progress_bar=_HOOK)
            v.block_until_ready()
        finally:
            _HOOK.sink = None
    grad = grid.grad_values(v, settings.upwind_scheme)
    x, y = grid.states[..., 0], grid.states[..., 1]
    s_e = y * grad[..., 0] - x * grad[..., 1] - grad[..., 2]
    value = np.asarray(v, dtype=np.float32)
    return ValueTable(
        key,
        key.grid,
        value,
        np.asarray(grad[..., 2], dtype=np.float32),
        np.asarray(s_e, dtype=np.float32),
        seconds=time.perf_counter() - t0,
    )


def unavoidable_set(
    evader_speed: float = 4.0,
    pursuer_speed: float = 4.0,
    evader_u_max: float = TWO_PI,
    pursuer_u_max: float = TWO_PI,
    *,
    key: ReachKey | None = None,
    cache: bool = True,
    progress: Callable[[float], None] | None = None,
    **options: Any,
) -> ValueTable:
    """The air3d tube ``U(T)``: capture within ``T`` is unavoidable where ``V <= 0``.

    Args:
        evader_speed: ``v_e`` (m/s).
        pursuer_speed: ``v_p`` (m/s).
        evader_u_max: the evader's turn-rate bound (rad/s).
        pursuer_u_max: the pursuer's turn-rate bound (rad/s).
        key: all parameters at once (then the others are ignored).
        cache: read and write the disk cache (and this process's memory of it).
        progress: called with the fraction (0 to 1) of the solve done as it advances
            (after every solver time step); not called for a table read from the cache.
        **options: ``radius`` (m, 2), ``horizon`` (s, 4.75), ``nodes`` (51),
            ``domain`` (m, :data:`DEFAULT_DOMAIN`), ``accuracy`` ("medium"),
            ``solver`` ("hj_reachability"; "capture": :mod:`aacas.core.capture`,
            no JAX needed).

    Raises:
        ConfigError: a bad parameter, or JAX / hj-reachability not installed.
    """
    if key is None:
        key = game_key(evader_speed, pursuer_speed, evader_u_max, pursuer_u_max, **options)
    if key.policy:
        raise ConfigError(f"policy = {key.policy!r}: U(T) has no evader policy")

    if key.solver == "capture":
        # derived from the capture table, which has its own disk cache: kept in memory only
        if cache and key in _MEMORY:
            return _MEMORY[key]
        derived = _capture_solve(key, progress, cache)
        if cache:
            _MEMORY[key] = derived
        return derived

    def compute() -> ValueTable:
        hj, _ = _import_hj()
        dynamics = hj.systems.Air3d(
            key.evader_speed, key.pursuer_speed, key.evader_u_max, key.pursuer_u_max
        )
        return _solve(key, dynamics, progress)

    return _cached(key, compute, cache)


def _capture_solve(
    key: ReachKey, progress: Callable[[float], None] | None = None, cache: bool = True
) -> ValueTable:
    """``U(T)`` by the capture-time solver (its own disk cache).

    The switching functions are central differences of ``V``, except the pursuer's
    inside ``U(T)``: there ``V`` is flat (``-R`` wherever the pursuer can pass through
    the evader), and ``S_p`` is ``dT*/dpsi`` instead (the turn that hastens capture).
    """
    from aacas.core.capture import CaptureKey, capture_table

    t0 = time.perf_counter()
    table = capture_table(key=CaptureKey.from_reach_key(key), cache=cache, progress=progress)
    v = table.value.astype(np.float64)
    hx, hy, hpsi = key.grid.spacing

    def d_psi(a: np.ndarray) -> np.ndarray:
        return np.asarray((np.roll(a, -1, axis=2) - np.roll(a, 1, axis=2)) / (2.0 * hpsi))

    v_x, v_y = np.gradient(v, hx, hy, axis=(0, 1))
    v_psi = d_psi(v)
    t_star = np.minimum(table.capture_time.astype(np.float64), key.horizon)
    s_p = np.where(v <= 0.0, d_psi(t_star), v_psi)
    x = key.grid.axis(0)[:, None, None]
    y = key.grid.axis(1)[None, :, None]
    return ValueTable(
        key,
        key.grid,
        table.value,
        s_p.astype(np.float32),
        (y * v_x - x * v_y - v_psi).astype(np.float32),
        seconds=time.perf_counter() - t0,
        cached=table.cached,
    )


def _closed_loop_dynamics(key: ReachKey, policy: Callable[..., Any]) -> Any:
    """Air3d with the evader's turn rate ``policy(x, y, psi)`` folded into the drift."""
    hj, jnp = _import_hj()
    ve, vp, ue = key.evader_speed, key.pursuer_speed, key.evader_u_max

    base: Any = hj.ControlAndDisturbanceAffineDynamics

    class ClosedLoop(base):
        def open_loop_dynamics(self, state: Any, time: Any) -> Any:
            x, y, psi = state
            u = jnp.clip(policy(x, y, psi), -ue, ue)
            return jnp.array([-ve + vp * jnp.cos(psi) + u * y, vp * jnp.sin(psi) - u * x, -u])

        def control_jacobian(self, state: Any, time: Any) -> Any:
            return jnp.zeros((3, 1))

        def disturbance_jacobian(self, state: Any, time: Any) -> Any:
            return jnp.array([[0.0], [0.0], [1.0]])

    return ClosedLoop(
        "max",
        "min",
        hj.sets.Box(jnp.zeros(1), jnp.zeros(1)),
        hj.sets.Box(jnp.array([-key.pursuer_u_max]), jnp.array([key.pursuer_u_max])),
    )


def closed_loop_set(
    policy: Callable[..., Any],
    key: ReachKey,
    *,
    name: str | None = None,
    progress: Callable[[float], None] | None = None,
) -> ValueTable:
    """The tube of a fixed relative-state evader policy against the optimal pursuer.

    ``B = {V <= 0}``: the pursuer can catch this evader within ``T``. It contains
    ``U(T)`` (an evader that plays a fixed policy does no better than the optimal one).

    Args:
        policy: ``u_e = policy(x, y, psi)`` (rad/s), traceable by JAX (``jax.numpy``
            operations on scalars); clipped to ``key.evader_u_max``.
        key: the game's parameters (``key.policy`` is ignored; ``name`` sets it).
        name: a name for the policy: the table is cached under it (the caller
            promises the name identifies the policy); ``None``: no caching.
        progress: called with the fraction (0 to 1) of the solve done as it advances.
    """
    from dataclasses import replace

    cache = name is not None
    if cache and not name:
        raise ConfigError("name = '': a closed-loop set's cache name must not be empty")
    key = replace(key, policy=name or "<uncached>")
    return _cached(key, lambda: _solve(key, _closed_loop_dynamics(key, policy), progress), cache)


def table_policy(table: ValueTable) -> Callable[..., Any]:
    """The optimal evader of ``table`` as a JAX policy: ``+ue_max`` iff ``s_e >= 0``.

    Evaluated at the nodes of the table's grid (where :func:`closed_loop_set` evaluates
    it, on the same grid) it reads the node's own ``s_e``; elsewhere the nearest node's.
    """
    _, jnp = _import_hj()
    grid = table.grid
    s_e = jnp.asarray(table.s_e)
    lo = jnp.asarray(grid.lo)
    h = jnp.asarray(grid.spacing)
    n = np.asarray(grid.shape)
    ue = table.key.evader_u_max

    def policy(x: Any, y: Any, psi: Any) -> Any:
        k = jnp.round((jnp.stack([x, y, psi]) - lo) / h).astype(jnp.int32)
        i = jnp.clip(k[0], 0, n[0] - 1)
        j = jnp.clip(k[1], 0, n[1] - 1)
        m = jnp.mod(k[2], n[2])
        return jnp.where(s_e[i, j, m] >= 0.0, ue, -ue)

    return policy


__all__ = [
    "ACCURACIES",
    "DEFAULT_DOMAIN",
    "INSTALL_HINT",
    "MAX_NODES",
    "TWO_PI",
    "SOLVERS",
    "ReachKey",
    "ValueTable",
    "cache_dir",
    "cache_path",
    "closed_loop_set",
    "game_key",
    "hj_version",
    "table_policy",
    "to_relative",
    "to_world",
    "unavoidable_set",
]

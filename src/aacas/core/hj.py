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

import hashlib
import json
import math
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from aacas.core.atomic import write_file
from aacas.core.errors import ConfigError
from aacas.core.kinematics import Array, wrap_angle
from aacas.core.tables import Grid3, interpolate

#: The solver's accuracy levels (``hj_reachability.SolverSettings.with_accuracy``).
ACCURACIES: tuple[str, ...] = ("low", "medium", "high", "very_high")
#: The default domain ``(x_min, x_max, y_min, y_max)`` (m): the paper's position test
#: (pursuer within x in [0, 20], |y| <= 10 of the evader) with room around it.
DEFAULT_DOMAIN: tuple[float, float, float, float] = (-8.0, 28.0, -18.0, 18.0)
#: A bound that makes the paper's gain-2 heading laws admissible: ``|2 wrap(.)| <= 2 pi``.
TWO_PI = 2.0 * math.pi
INSTALL_HINT = "pip install 'aacas[reach]'"
#: The largest grid (nodes in all) a table may have.
MAX_NODES = 300**3


def hj_version() -> str:
    """The installed ``hj_reachability`` version (without importing it), or ``""``."""
    from importlib import metadata

    try:
        return metadata.version("hj-reachability")
    except metadata.PackageNotFoundError:
        return ""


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


# ---- parameters ------------------------------------------------------------------------
def _positive(name: str, value: Any, upper: float = 1e3, zero: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ConfigError(f"{name} = {value!r}: expected a number")
    v = float(value)
    if not (math.isfinite(v) and (0.0 <= v if zero else 0.0 < v) and v <= upper):
        raise ConfigError(f"{name} = {value!r}: must be in {'[' if zero else '('}0, {upper:g}]")
    return v


@dataclass(frozen=True)
class ReachKey:
    """Everything a value table depends on (its cache key).

    Attributes:
        evader_speed: ``v_e`` (m/s).
        pursuer_speed: ``v_p`` (m/s).
        evader_u_max: ``ue_max``, the evader's turn-rate bound (rad/s).
        pursuer_u_max: ``up_max``, the pursuer's turn-rate bound (rad/s).
        radius: collision radius ``R`` (m).
        horizon: ``T`` (s).
        nodes: nodes along ``x``, ``y``, ``psi`` (an int means the same on every axis).
        domain: ``(x_min, x_max, y_min, y_max)`` (m); ``psi`` covers ``[-pi, pi)``.
        accuracy: the solver's accuracy, one of :data:`ACCURACIES`.
        policy: ``""`` for ``U(T)``; the name of the evader policy of a closed-loop set.
    """

    evader_speed: float
    pursuer_speed: float
    evader_u_max: float = TWO_PI
    pursuer_u_max: float = TWO_PI
    radius: float = 2.0
    horizon: float = 4.75
    nodes: tuple[int, int, int] | int = 51
    domain: tuple[float, float, float, float] = DEFAULT_DOMAIN
    accuracy: str = "medium"
    policy: str = ""

    def __post_init__(self) -> None:
        for name in ("evader_speed", "pursuer_speed", "evader_u_max", "pursuer_u_max"):
            zero = name.endswith("u_max")  # a bound of 0: that player flies straight
            object.__setattr__(self, name, _positive(name, getattr(self, name), zero=zero))
        object.__setattr__(self, "radius", _positive("radius", self.radius, 1e6))
        object.__setattr__(self, "horizon", _positive("horizon", self.horizon, 1e4))
        nodes = self.nodes
        raw = (nodes, nodes, nodes) if not isinstance(nodes, tuple | list) else tuple(nodes)
        if len(raw) != 3 or any(
            isinstance(n, bool) or not isinstance(n, int | np.integer) or not 5 <= n <= 1000
            for n in raw
        ):
            raise ConfigError(f"nodes = {nodes!r}: expected whole numbers in [5, 1000], one or 3")
        shape = (int(raw[0]), int(raw[1]), int(raw[2]))
        if math.prod(shape) > MAX_NODES:
            raise ConfigError(f"nodes = {nodes!r}: more than {MAX_NODES:,} nodes in all")
        object.__setattr__(self, "nodes", shape)
        dom = tuple(self.domain)
        if len(dom) != 4 or any(
            isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating)
            for v in dom
        ):
            raise ConfigError(f"domain = {self.domain!r}: expected (x_min, x_max, y_min, y_max)")
        d = tuple(float(v) for v in dom)
        if not all(math.isfinite(v) and abs(v) <= 1e6 for v in d) or d[0] >= d[1] or d[2] >= d[3]:
            raise ConfigError(
                f"domain = {self.domain!r}: need finite x_min < x_max and y_min < y_max"
            )
        if not (d[0] < 0.0 < d[1] and d[2] < 0.0 < d[3]):
            raise ConfigError(f"domain = {self.domain!r}: must contain the collision disc's centre")
        object.__setattr__(self, "domain", d)
        if self.accuracy not in ACCURACIES:
            raise ConfigError(f"accuracy = {self.accuracy!r}: choose from {', '.join(ACCURACIES)}")
        if not isinstance(self.policy, str):
            raise ConfigError(f"policy = {self.policy!r}: expected a name")

    @property
    def shape(self) -> tuple[int, int, int]:
        """Nodes per axis."""
        assert isinstance(self.nodes, tuple)
        return self.nodes

    @property
    def grid(self) -> Grid3:
        """The table's grid: ``hj_reachability``'s nodes (psi periodic, ``[-pi, pi)``)."""
        nx, ny, npsi = self.shape
        x0, x1, y0, y1 = self.domain
        return Grid3(
            lo=(x0, y0, -math.pi),
            spacing=((x1 - x0) / (nx - 1), (y1 - y0) / (ny - 1), TWO_PI / npsi),
            shape=self.shape,
            periodic=(False, False, True),
        )

    def describe(self) -> dict[str, Any]:
        """The parameters as plain values (JSON), with the solver's version."""
        out = asdict(self)
        out["nodes"] = list(self.shape)
        out["domain"] = list(self.domain)
        out["hj_reachability"] = hj_version()
        return out

    def digest(self) -> str:
        """A hash of :meth:`describe` (names the cache file)."""
        text = json.dumps(self.describe(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:20]

    def steps_estimate(self) -> int:
        """Time steps the solver will take (its CFL rule, 0.75): a cost estimate."""
        x0, x1, y0, y1 = self.domain
        h = self.grid.spacing
        ue, up = self.evader_u_max, self.pursuer_u_max
        ax = self.evader_speed + self.pursuer_speed + ue * max(abs(y0), abs(y1))
        ay = self.pursuer_speed + ue * max(abs(x0), abs(x1))
        rate = ax / h[0] + ay / h[1] + (ue + up) / h[2]
        return math.ceil(self.horizon * rate / 0.75)


@dataclass(frozen=True)
class ValueTable:
    """A value function on the air3d grid and the two players' switching functions.

    Attributes:
        key: the parameters it was computed for.
        grid: its grid (psi periodic).
        value: ``V(x, y, psi)`` at ``-T`` (m-like units of ``|(x, y)| - R``), float32.
        dv_dpsi: ``dV/dpsi``, the pursuer's switching function ``S_p``:
            ``u_p = -up_max sign(S_p)`` (``+up_max`` on a tie).
        s_e: ``y V_x - x V_y - V_psi``, the evader's: ``u_e = +ue_max`` iff ``s_e >= 0``.
        seconds: wall time to compute it (s), or to load it from the cache.
        cached: whether it came from the cache.
    """

    key: ReachKey
    grid: Grid3
    value: NDArray[np.float32]
    dv_dpsi: NDArray[np.float32]
    s_e: NDArray[np.float32]
    seconds: float = field(default=0.0, compare=False)
    cached: bool = field(default=False, compare=False)

    @property
    def unavoidable(self) -> NDArray[np.bool_]:
        """Nodes in the tube, ``V <= 0``."""
        return np.asarray(self.value <= 0.0)

    def lookup(self, name: str, x: Array, y: Array, psi: Array) -> tuple[Array, NDArray[np.bool_]]:
        """A table (``value``, ``dv_dpsi`` or ``s_e``) at relative states: values, inside."""
        if name not in ("value", "dv_dpsi", "s_e"):
            raise ValueError(f"no table {name!r}")
        return interpolate(self.grid, getattr(self, name), x, y, psi)


# ---- transforms ------------------------------------------------------------------------
def to_relative(
    evader_x: Array,
    evader_y: Array,
    evader_heading: Array,
    pursuer_x: Array,
    pursuer_y: Array,
    pursuer_heading: Array,
) -> tuple[Array, Array, Array]:
    """World poses (m, rad) -> air3d ``(x, y, psi)``: the pursuer in the evader's frame."""
    c, s = np.cos(evader_heading), np.sin(evader_heading)
    dx = np.asarray(pursuer_x) - evader_x
    dy = np.asarray(pursuer_y) - evader_y
    return (
        c * dx + s * dy,
        -s * dx + c * dy,
        wrap_angle(np.asarray(pursuer_heading) - evader_heading),
    )


def to_world(
    evader_x: Array, evader_y: Array, evader_heading: Array, x: Array, y: Array, psi: Array
) -> tuple[Array, Array, Array]:
    """Air3d ``(x, y, psi)`` and the evader's pose -> the pursuer's world pose (m, rad)."""
    c, s = np.cos(evader_heading), np.sin(evader_heading)
    return (
        evader_x + c * x - s * y,
        evader_y + s * x + c * y,
        wrap_angle(np.asarray(psi) + evader_heading),
    )


# ---- cache -----------------------------------------------------------------------------
def cache_dir() -> Path:
    """Where tables live: ``$AACAS_CACHE_DIR/reach``, else ``~/.cache/aacas/reach``."""
    root = os.environ.get("AACAS_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "aacas"
    )
    return Path(root) / "reach"


def cache_path(key: ReachKey) -> Path:
    """The cache file of a key."""
    kind = "closed-loop" if key.policy else "unavoidable"
    return cache_dir() / f"{kind}-{key.digest()}.npz"


_MEMORY: dict[ReachKey, ValueTable] = {}


def _load(key: ReachKey) -> ValueTable | None:
    path = cache_path(key)
    if not path.is_file():
        return None
    t0 = time.perf_counter()
    try:
        with np.load(path, allow_pickle=False) as data:
            stored = json.loads(str(data["key"]))
            arrays = {k: np.ascontiguousarray(data[k], dtype=np.float32) for k in _ARRAYS}
    except (OSError, ValueError, KeyError):
        return None  # damaged or foreign: recompute and overwrite
    if stored != key.describe() or any(a.shape != key.shape for a in arrays.values()):
        return None
    return ValueTable(key, key.grid, seconds=time.perf_counter() - t0, cached=True, **arrays)


_ARRAYS = ("value", "dv_dpsi", "s_e")


def _save(table: ValueTable) -> Path:
    path = cache_path(table.key)
    path.parent.mkdir(parents=True, exist_ok=True)

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as f:  # a file object: savez adds no suffix
            np.savez(
                f,
                key=np.array(json.dumps(table.key.describe(), sort_keys=True)),
                **{k: getattr(table, k) for k in _ARRAYS},
            )

    return write_file(path, write)


def _cached(key: ReachKey, compute: Callable[[], ValueTable], cache: bool) -> ValueTable:
    if cache:
        if key in _MEMORY:
            return _MEMORY[key]
        loaded = _load(key)
        if loaded is not None:
            _MEMORY[key] = loaded
            return loaded
    table = compute()
    if cache:
        _save(table)
        _MEMORY[key] = table
    return table


# ---- solving ---------------------------------------------------------------------------
def _solve(key: ReachKey, dynamics: Any) -> ValueTable:
    """Run ``hj_reachability`` from ``V0 = |(x, y)| - R`` back to ``-T`` (tube form)."""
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
    v = hj.step(settings, dynamics, grid, 0.0, v0, -key.horizon, progress_bar=False)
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


def game_key(
    evader_speed: float = 4.0,
    pursuer_speed: float = 4.0,
    evader_u_max: float = TWO_PI,
    pursuer_u_max: float = TWO_PI,
    **options: Any,
) -> ReachKey:
    """A :class:`ReachKey` for ``U(T)`` (``options``: radius, horizon, nodes, domain, accuracy)."""
    unknown = set(options) - {"radius", "horizon", "nodes", "domain", "accuracy"}
    if unknown:
        raise ConfigError(f"{sorted(unknown)[0]}: unknown reachability option")
    return ReachKey(evader_speed, pursuer_speed, evader_u_max, pursuer_u_max, **options)


def unavoidable_set(
    evader_speed: float = 4.0,
    pursuer_speed: float = 4.0,
    evader_u_max: float = TWO_PI,
    pursuer_u_max: float = TWO_PI,
    *,
    key: ReachKey | None = None,
    cache: bool = True,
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
        **options: ``radius`` (m, 2), ``horizon`` (s, 4.75), ``nodes`` (51),
            ``domain`` (m, :data:`DEFAULT_DOMAIN`), ``accuracy`` ("medium").

    Raises:
        ConfigError: a bad parameter, or JAX / hj-reachability not installed.
    """
    if key is None:
        key = game_key(evader_speed, pursuer_speed, evader_u_max, pursuer_u_max, **options)
    if key.policy:
        raise ConfigError(f"policy = {key.policy!r}: U(T) has no evader policy")

    def compute() -> ValueTable:
        hj, _ = _import_hj()
        dynamics = hj.systems.Air3d(
            key.evader_speed, key.pursuer_speed, key.evader_u_max, key.pursuer_u_max
        )
        return _solve(key, dynamics)

    return _cached(key, compute, cache)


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
    """
    from dataclasses import replace

    cache = name is not None
    if cache and not name:
        raise ConfigError("name = '': a closed-loop set's cache name must not be empty")
    key = replace(key, policy=name or "<uncached>")
    return _cached(key, lambda: _solve(key, _closed_loop_dynamics(key, policy)), cache)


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

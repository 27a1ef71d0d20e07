"""The air3d game's value tables: their key, their grid, their disk cache.

What every solver of the relative pursuit game shares (:mod:`aacas.core.hj`, the
``hj_reachability`` solves, and :mod:`aacas.core.capture`, the compiled capture-time
solver): :class:`ReachKey` (the game, the grid and the solver: the cache key),
:class:`ValueTable` (``V`` and the two players' switching functions), the world <->
air3d transforms, and the cache (``$AACAS_CACHE_DIR/reach``, else
``~/.cache/aacas/reach``) by a hash of the key. The game's equations and sign
conventions are in :mod:`aacas.core.hj`.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from collections import OrderedDict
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
#: The solvers of ``U(T)``: ``hj_reachability`` (JAX, the default) and ``capture``, the
#: compiled capture-time solver of :mod:`aacas.core.capture`.
SOLVERS: tuple[str, ...] = ("hj_reachability", "capture")
#: The capture-time solver's scheme version (part of its tables' cache keys).
SCHEME_VERSION = 1


def hj_version() -> str:
    """The installed ``hj_reachability`` version (without importing it), or ``""``."""
    from importlib import metadata

    try:
        return metadata.version("hj-reachability")
    except metadata.PackageNotFoundError:
        return ""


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
        solver: one of :data:`SOLVERS` (``capture`` ignores ``accuracy`` and computes
            ``U(T)`` only).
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
    solver: str = "hj_reachability"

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
        if self.solver not in SOLVERS:
            raise ConfigError(f"solver = {self.solver!r}: choose from {', '.join(SOLVERS)}")
        if self.solver == "capture" and self.policy:
            raise ConfigError("solver = 'capture': closed-loop sets need hj_reachability")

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
        del out["solver"]  # absent for the default: older cache files keep their names
        if self.solver == "capture":
            del out["accuracy"]
            out["solver"] = f"capture, semi-lagrangian-{SCHEME_VERSION}"
        else:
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
        dv_dpsi: ``dV/dpsi``, the pursuer's switching function ``S_p`` (for the
            capture-time solver's tables, ``dT*/dpsi`` inside ``U(T)``, where ``V`` is
            flat):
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


class TableMemory(OrderedDict[Any, Any]):
    """A process's memory of the tables it used: a dict that forgets the least recent.

    Tables are kept while their arrays fit ``max_bytes`` (``$AACAS_TABLE_MEMORY_MB``,
    default 1024 MB); a study of thousands of games then reads each from the disk
    cache again rather than holding them all.
    """

    def __init__(self, max_bytes: int | None = None) -> None:
        super().__init__()
        if max_bytes is None:
            try:
                max_bytes = int(float(os.environ.get("AACAS_TABLE_MEMORY_MB", "1024")) * 2**20)
            except ValueError:
                max_bytes = 2**30
        self.max_bytes = max_bytes

    @staticmethod
    def _size(table: Any) -> int:
        return sum(
            int(getattr(v, "nbytes", 0)) for v in vars(table).values() if isinstance(v, np.ndarray)
        )

    def __getitem__(self, key: Any) -> Any:
        value = super().__getitem__(key)
        self.move_to_end(key)
        return value

    def get(self, key: Any, default: Any = None) -> Any:
        """The table of ``key`` (now the most recent), else ``default``."""
        return self[key] if key in self else default

    def __setitem__(self, key: Any, value: Any) -> None:
        super().__setitem__(key, value)
        self.move_to_end(key)
        total = sum(self._size(t) for t in self.values())
        while len(self) > 1 and total > self.max_bytes:
            _, old = self.popitem(last=False)
            total -= self._size(old)


_MEMORY: dict[ReachKey, ValueTable] = TableMemory()


def load_npz(
    path: Path,
    describe: dict[str, Any],
    names: tuple[str, ...],
    shape: tuple[int, ...],
    scalars: tuple[str, ...] = (),
) -> tuple[dict[str, Any], float] | None:
    """A table cache file's float32 arrays ``names``, float ``scalars``, and load time.

    ``None`` where there is no file, or it is damaged or foreign: written for another
    key than ``describe``, or an array of another shape (the caller recomputes it).
    """
    if not path.is_file():
        return None
    t0 = time.perf_counter()
    try:
        with np.load(path, allow_pickle=False) as data:
            stored = json.loads(str(data["key"]))
            arrays: dict[str, Any] = {
                k: np.ascontiguousarray(data[k], dtype=np.float32) for k in names
            }
            numbers = {k: float(data[k]) for k in scalars}
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if stored != describe or any(a.shape != shape for a in arrays.values()):
        return None
    return {**arrays, **numbers}, time.perf_counter() - t0


def save_npz(path: Path, describe: dict[str, Any], arrays: dict[str, Any]) -> Path:
    """Write a table cache file: its key ``describe`` (JSON) and ``arrays``, atomically."""
    path.parent.mkdir(parents=True, exist_ok=True)

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as f:  # a file object: savez adds no suffix
            np.savez(f, key=np.array(json.dumps(describe, sort_keys=True)), **arrays)

    return write_file(path, write)


def _load(key: ReachKey) -> ValueTable | None:
    got = load_npz(cache_path(key), key.describe(), _ARRAYS, key.shape)
    if got is None:
        return None
    arrays, seconds = got
    return ValueTable(key, key.grid, seconds=seconds, cached=True, **arrays)


_ARRAYS = ("value", "dv_dpsi", "s_e")


def _save(table: ValueTable) -> Path:
    arrays = {k: getattr(table, k) for k in _ARRAYS}
    return save_npz(cache_path(table.key), table.key.describe(), arrays)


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


def game_key(
    evader_speed: float = 4.0,
    pursuer_speed: float = 4.0,
    evader_u_max: float = TWO_PI,
    pursuer_u_max: float = TWO_PI,
    **options: Any,
) -> ReachKey:
    """A :class:`ReachKey` for ``U(T)`` (``options``: radius, ..., accuracy, solver)."""
    unknown = set(options) - {"radius", "horizon", "nodes", "domain", "accuracy", "solver"}
    if unknown:
        raise ConfigError(f"{sorted(unknown)[0]}: unknown reachability option")
    return ReachKey(evader_speed, pursuer_speed, evader_u_max, pursuer_u_max, **options)


__all__ = [
    "ACCURACIES",
    "DEFAULT_DOMAIN",
    "INSTALL_HINT",
    "MAX_NODES",
    "TWO_PI",
    "SCHEME_VERSION",
    "TableMemory",
    "SOLVERS",
    "ReachKey",
    "ValueTable",
    "cache_dir",
    "cache_path",
    "game_key",
    "hj_version",
    "load_npz",
    "save_npz",
    "to_relative",
    "to_world",
]

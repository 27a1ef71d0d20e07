"""The engines that run a batch, and how one is chosen.

Each engine declares what it runs: ``supports(setup)`` returns ``None`` or the
reason it cannot run the batch (naming the component or setting). ``"auto"`` takes
the compiled engine wherever it supports the batch and the numpy engine elsewhere;
:func:`resolve` says which ran and why.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from aacas.core import args
from aacas.core.errors import ComponentError, ConfigError
from aacas.core.kinematics import Array, Unicycle
from aacas.core.lazy import submodule as _submodule
from aacas.core.schema import Outcomes
from aacas.scenario.setup import GameSetup

if TYPE_CHECKING:
    from aacas.scenario.models import Scenario

#: Engine names a user can ask for.
ENGINES = ("auto", "numpy", "numba")
#: The most steps one episode may take (``t_max / dt``).
MAX_STEPS = 10**8
#: The most episode-steps one call of :func:`simulate` may run.
MAX_EPISODE_STEPS = 10**10
#: The most states :func:`record` may step through (episodes x steps).
MAX_FRAMES = 10**6
#: The most frames :func:`record` keeps by default: a longer episode is kept at a stride.
RECORD_FRAMES = 10_000


def episode_steps(setup: GameSetup) -> int:
    """The most steps an episode of ``setup`` can take (``ceil(t_max / dt)``, the longest)."""
    if setup.n == 0:
        return 0
    return int(math.ceil(float(np.max(setup.t_max)) / setup.dt))


def check_size(setup: GameSetup, *, frames: bool = False) -> None:
    """Refuse a run too long to start, with the estimate and a way forward.

    Raises:
        ConfigError: an episode of more than :data:`MAX_STEPS` steps, more than
            :data:`MAX_EPISODE_STEPS` episode-steps, or (``frames``) more than
            :data:`MAX_FRAMES` recorded states.
    """
    steps = episode_steps(setup)
    fix = "raise dt or lower t_max"
    if steps > MAX_STEPS:
        raise ConfigError(
            f"t_max / dt = {steps:,} steps per episode, more than {MAX_STEPS:,}; {fix}"
        )
    total = steps * setup.n
    if total > MAX_EPISODE_STEPS:
        raise ConfigError(
            f"about {total:,} episode-steps ({setup.n:,} episodes x {steps:,} steps), more "
            f"than {MAX_EPISODE_STEPS:,} in one run; run fewer episodes at once or {fix}"
        )
    if frames and (steps + 1) * setup.n > MAX_FRAMES:
        raise ConfigError(
            f"t_max / dt = {steps:,} steps: recording {setup.n:,} episode(s) would keep "
            f"{(steps + 1) * setup.n:,} frames, more than {MAX_FRAMES:,}; {fix}"
        )


def _compiled() -> Any:
    import aacas.engines.compiled

    return aacas.engines.compiled


def numba_available() -> bool:
    """Whether the compiled engine can be imported (numba installed and working)."""
    try:
        _compiled()
    except ImportError:
        return False
    return True


@dataclass(frozen=True)
class Choice:
    """The engine that runs a batch, and why ``auto`` did not take the compiled one."""

    engine: str
    reason: str | None = None


def as_setup(setup: Any, name: str = "setup") -> GameSetup:
    """``setup`` as a batch: a :class:`GameSetup` as it is, else one episode of a game.

    A :class:`~aacas.scenario.models.Scenario` or a preset name (``"paper-v1"``) is
    one episode of that game (``build_setup(scenario)``).

    Raises:
        ConfigError: anything else, or an unknown preset name.
    """
    from aacas.scenario.build import build_setup
    from aacas.scenario.models import Scenario
    from aacas.scenario.presets import preset

    if isinstance(setup, GameSetup):
        return setup
    if isinstance(setup, str):
        return build_setup(preset(setup))
    if isinstance(setup, Scenario):
        return build_setup(setup)
    raise ConfigError(
        f"{name} = {setup!r:.60}: expected a GameSetup (from aacas.build_setup), a Scenario "
        "or a preset name"
    )


def check_engine_name(engine: str) -> None:
    """Raise :class:`ConfigError` for an unknown engine name."""
    if not isinstance(engine, str) or engine not in ENGINES:
        raise ConfigError(f"engine: unknown engine {engine!r}; choose from {', '.join(ENGINES)}")


def choose(engine: str, setup: GameSetup) -> Choice:
    """The engine that runs ``setup`` (``"numpy"`` or ``"numba"``) and, for a fallback, why.

    Raises:
        ConfigError: for an unknown engine, or ``"numba"`` where it cannot run.
    """
    check_engine_name(engine)
    if engine == "numpy":
        return Choice("numpy")
    if not numba_available():
        if engine == "numba":
            raise ConfigError("engine: numba is not installed (pip install numba)")
        return Choice("numpy", "numba is not installed")
    reason = _compiled().supports(setup)
    if reason is None:
        return Choice("numba")
    if engine == "numba":
        raise ConfigError(f"engine: the numba engine cannot run this game: {reason}")
    return Choice("numpy", reason)


def resolve(engine: str, setup: GameSetup) -> str:
    """The name of the engine that runs ``setup`` (see :func:`choose`)."""
    return choose(engine, setup).engine


def simulate(
    setup: GameSetup | Scenario | str,
    *,
    chunk_size: int | None = None,
    workers: int = 1,
    progress: Callable[[int], None] | None = None,
    engine: str = "auto",
) -> Outcomes:
    """Roll out every episode of ``setup`` to its end and return the outcomes.

    Args:
        setup: the batch (:func:`aacas.build_setup`); a scenario or a preset name
            (``"paper-v1"``) runs one episode of it.
        chunk_size: rows of the working batch (episodes simulated together); the
            engine's default if ``None`` (8,192 for numpy; 128 per thread, also the
            most, for the compiled engine).
        workers: how many CPUs to split the episodes over: threads for the compiled
            engine (its kernel releases the GIL), processes for numpy. Results do not
            depend on it.
        progress: called with the number of episodes that just finished.
        engine: ``"numpy"``, ``"numba"`` (the compiled engine) or ``"auto"`` (numba
            where it is installed and supports every component of the game).

    Returns:
        The outcomes; their ``engine`` names the engine that ran (``"numba"`` or
        ``"numpy"``; :func:`choose` says why ``auto`` fell back).
    """
    if chunk_size is not None:
        args.whole("chunk_size", chunk_size, 1)
    args.whole("workers", workers, 1)
    args.callback("progress", progress)
    check_engine_name(engine)
    setup = as_setup(setup)
    check_size(setup)
    name = resolve(engine, setup)
    if name == "numba":
        out = _compiled().run(setup, chunk_size, workers, progress)
    else:
        from aacas.engines import numpy as numpy_engine

        out = numpy_engine.run(setup, chunk_size, workers, progress)
    return replace(_finite(setup, out, name), engine=name)


def _finite(setup: GameSetup, out: Outcomes, engine: str) -> Outcomes:
    """``out``, if every final state is finite.

    Raises:
        ComponentError: some episode's state is not finite, naming the episode and the
            agents whose rules could have caused it (a compiled rule's NaN or inf
            command; the numpy engine names the rule at the step itself).
    """
    states = [out.evader, *out.pursuers]
    bad = np.zeros(len(out.outcome), dtype=bool)
    for st in states:
        bad |= ~(np.isfinite(st.x) & np.isfinite(st.y) & np.isfinite(st.heading))
    if not bad.any():
        return out
    e = int(np.flatnonzero(bad)[0])
    agents = [("evader", setup.evader)] + [
        (f"pursuers[{j}]", p) for j, p in enumerate(setup.pursuers)
    ]
    who = ", ".join(
        f"{n} (kind {a.component.kind!r}, {type(a.component).__module__}."
        f"{type(a.component).__name__})"
        for n, a in agents
    )
    raise ComponentError(
        f"episode {e}: the state became NaN or infinite on the {engine} engine "
        f"({int(bad.sum())} of {len(bad)} episodes); a rule gave a command that is not a "
        f"finite number: {who}"
    )


_whole = args.is_whole


@dataclass(frozen=True)
class Trajectories:
    """Recorded states, ``(F, B)`` arrays, NaN after an episode has ended.

    ``F`` frames: with stride 1 every step (``F = T + 1``); with stride ``s`` the
    steps ``0, s, 2s, ...`` and the batch's last step.

    Attributes:
        t: times (s), ``(F,)``.
        evader: evader states over time.
        pursuers: each pursuer's states over time.
        obstacles_x: scripted obstacles' x (m), ``(F, B, K)``.
        obstacles_y: scripted obstacles' y (m), ``(F, B, K)``.
        steps: the step of each frame, ``(F,)`` (``None``: every step, ``0..F-1``).
        stride: steps between two frames (the last frame may be closer).
    """

    t: Array
    evader: Unicycle
    pursuers: tuple[Unicycle, ...]
    obstacles_x: Array
    obstacles_y: Array
    steps: NDArray[np.int64] | None = None
    stride: int = 1

    @property
    def pursuer(self) -> Unicycle | None:
        """The first pursuer's states (``None`` without a pursuer)."""
        return self.pursuers[0] if self.pursuers else None


def record_stride(setup: GameSetup, frames: int | None = None) -> int:
    """The default stride of :func:`record`: 1 up to ``frames`` steps, then keep <= ``frames``.

    ``frames`` defaults to :data:`RECORD_FRAMES` (10,000).
    """
    most = RECORD_FRAMES if frames is None else frames
    return max(1, math.ceil((episode_steps(setup) + 1) / most))


def record(
    setup: GameSetup | Scenario | str, stride: int | None = None
) -> tuple[Outcomes, Trajectories]:
    """Roll out a (small) batch on the numpy engine and keep its states; for plots.

    The outcomes' ``engine`` is ``"numpy"``: only the numpy engine keeps every state.

    Args:
        setup: the batch; a scenario or a preset name records one episode of it.
        stride: keep the states every ``stride`` steps (and at step 0 and the last
            step); default :func:`record_stride`: every step for episodes of up to
            :data:`RECORD_FRAMES` steps, else at most that many frames, so memory is
            bounded whatever ``t_max / dt``. ``stride=1`` keeps every step.

    Raises:
        ConfigError: ``stride`` is not a whole number >= 1, or the run is too long
            (:func:`check_size`).
    """
    from aacas.engines.batch import clock_table
    from aacas.engines.numpy import rollout

    if stride is not None and (not _whole(stride) or stride < 1):
        raise ConfigError(f"stride = {stride!r}: must be a whole number >= 1")
    setup = as_setup(setup)
    check_size(setup, frames=True)
    stride = record_stride(setup) if stride is None else int(stride)
    frames: list[tuple[Any, ...]] = []
    out = rollout(setup, max(1, setup.n), None, frames=frames, stride=stride)
    kept: list[int] = []
    if setup.n and frames:
        last = int(np.max(out.steps))
        kept = list(range(0, last + 1, stride))
        if kept[-1] != last:
            kept.append(last)
    assert len(kept) == len(frames), (len(kept), len(frames))
    kept_steps = np.asarray(kept, dtype=np.int64)
    steps = kept_steps[:, None]
    ended = steps > out.steps[None, :]

    def stack(cols: list[Array]) -> Array:
        a = np.stack(cols)
        a[ended if a.ndim == 2 else np.broadcast_to(ended[..., None], a.shape)] = np.nan
        return a

    def states(poses: list[tuple[Array, Array, Array]], speed: Array) -> Unicycle:
        x, y, h = (stack([p[i] for p in poses]) for i in range(3))
        return Unicycle(x, y, h, np.broadcast_to(speed, x.shape), np.cos(h), np.sin(h))

    evader = states([f[0] for f in frames], setup.evader.state.speed)
    pursuers = tuple(
        states([f[1][j] for f in frames], p.state.speed) for j, p in enumerate(setup.pursuers)
    )
    ox = stack([f[2] for f in frames])
    oy = stack([f[3] for f in frames])
    t = clock_table(setup.dt, float(np.max(setup.t_max)))[kept_steps]
    return replace(out, engine="numpy"), Trajectories(
        t, evader, pursuers, ox, oy, kept_steps, stride
    )


__all__ = [
    "ENGINES",
    "Choice",
    "as_setup",
    "Trajectories",
    "check_engine_name",
    "check_size",
    "choose",
    "numba_available",
    "record",
    "record_stride",
    "resolve",
    "simulate",
]


def __getattr__(name: str) -> object:
    """Import the module ``name`` of this package on first use."""
    return _submodule(__name__, name)

"""Checks for third-party components: :func:`check_component`, in the spirit of ``check_env``.

``check_component(MyEvader)`` plugs the class into a small game (the paper's, with
random pursuer starts), runs it on every engine that claims it and checks what a
component must give for the rest of aacas to trust it:

- its config: a pydantic model whose fields carry descriptions, and bad values
  rejected with a :class:`aacas.ConfigError` naming the field;
- outcomes of the right shape and codes, separations finite;
- **determinism**: the same batch twice gives the same bytes;
- **batch independence**: an episode's result does not depend on the episodes run
  beside it, nor on the engine's chunk size;
- **parity**: with a compiled rule, the compiled engine agrees with the numpy engine
  outcome for outcome (at most ``tolerance`` of the episodes may part, from last-bit
  differences of ``sin``, ``cos`` and ``atan2``), and its threads do not change a result.

Evaders, pursuers, safety filters, sensors and disturbances are checked the same way.
The class need not be registered: it is registered for the check under its ``kind`` and
the registry is restored afterwards.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from aacas.components.base import _instances, _registry, component, role_of
from aacas.core import args
from aacas.core.errors import ConfigError
from aacas.core.schema import Outcomes
from aacas.engines import simulate
from aacas.scenario.build import build_setup
from aacas.scenario.fields import field_spec, scenario_fields
from aacas.scenario.models import Scenario


class ComponentCheckError(AssertionError):
    """A component failed :func:`check_component`; the message lists every problem."""


@dataclass
class CheckReport:
    """What :func:`check_component` checked and found.

    Attributes:
        kind: the component's kind.
        role: ``evader``, ``pursuer``, ``filter``, ``sensor`` or ``disturbance``.
        engines: the engines it ran on.
        passed: the checks that held.
        problems: the checks that did not, one line each.
    """

    kind: str
    role: str
    engines: list[str] = field(default_factory=list)
    passed: list[str] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)

    def check(self, name: str, ok: bool, why: str = "") -> None:
        """Record one check."""
        if ok:
            self.passed.append(name)
        else:
            self.problems.append(f"{name}: {why}" if why else name)


@contextlib.contextmanager
def _registered(cls: Any, role: str) -> Iterator[None]:
    registry = _registry(role)
    kind = cls.kind
    before = registry.get(kind)
    registry[kind] = cls
    _instances.pop((role, kind), None)
    try:
        yield
    finally:
        if before is None:
            registry.pop(kind, None)
        else:
            registry[kind] = before
        _instances.pop((role, kind), None)


def _scenario(role: str, kind: str, base: Scenario | None) -> Scenario:
    sc = base if base is not None else Scenario.from_dict({"t_max": 6.0})
    if role == "evader":
        return sc.with_values({"evader.kind": kind})
    if role == "pursuer":
        return sc.with_values({"pursuers[0].kind": kind})
    if role == "disturbance":
        return sc.with_values({"turbulence": {"kind": kind}})
    return sc.with_values({f"evader.{role}": {"kind": kind}})


def _starts(sc: Scenario, n: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    over: dict[str, np.ndarray] = {}
    if sc.pursuers:
        over["pursuers[0].x"] = rng.uniform(-2.0, 22.0, n)
        over["pursuers[0].y"] = rng.uniform(-12.0, 12.0, n)
    over["evader.heading"] = rng.uniform(-0.5, 0.5, n)
    return over


def _same(a: Outcomes, b: Outcomes) -> str:
    """Why two outcome sets differ ("" if they do not)."""
    for name in ("outcome", "steps", "min_separation", "filter_infeasible_steps"):
        x, y = getattr(a, name, None), getattr(b, name, None)
        if x is None and y is None:
            continue
        if x is None or y is None or not np.array_equal(np.asarray(x), np.asarray(y)):
            if x is None or y is None:
                return f"{name} is missing from one run"
            bad = np.flatnonzero(np.asarray(x) != np.asarray(y))
            return f"{name} differs (first at episode {bad[0] if len(bad) else '?'})"
    return ""


def _take(o: Outcomes, rows: slice) -> dict[str, np.ndarray]:
    names = ("outcome", "steps", "min_separation", "filter_infeasible_steps")
    return {n: np.asarray(getattr(o, n))[rows] for n in names if getattr(o, n, None) is not None}


def _config_checks(report: CheckReport, cls: Any, role: str, sc: Scenario) -> None:
    model = cls.Config
    undocumented = [n for n, f in model.model_fields.items() if not f.description]
    report.check("every config field has a description", not undocumented, f"{undocumented}")
    prefixes = {"evader": "evader", "pursuer": "pursuers[0]", "disturbance": "turbulence"}
    prefix = prefixes.get(role, f"evader.{role}")
    own = [
        s
        for s in scenario_fields(sc)
        if s.path.startswith(prefix + ".") and s.path.count(".") == prefix.count(".") + 1
    ]
    bounded = [s for s in own if s.bounds is not None and not s.categorical]
    for spec in bounded[:3]:
        low, high = spec.bounds  # type: ignore[misc]
        bad = (high[0] * 2 + 1.0) if np.isfinite(high[0]) else (low[0] - 1.0)
        try:
            sc.with_values({spec.path: bad})
        except ConfigError as exc:
            report.check(f"{spec.path} = {bad!r} is refused", spec.path in str(exc), str(exc))
        else:
            report.check(f"{spec.path} = {bad!r} is refused", False, "accepted")
    try:
        field_spec(prefix + ".kind", sc)
        report.check("its kind is a field of the scenario", True)
    except ConfigError as exc:
        report.check("its kind is a field of the scenario", False, str(exc))


def check_component(
    cls: Any,
    scenario: Scenario | None = None,
    *,
    episodes: int = 96,
    seed: int = 0,
    tolerance: float = 0.02,
    overrides: Mapping[str, Any] | None = None,
    raise_on_failure: bool = True,
) -> CheckReport:
    """Check a component class (any stage) on every engine that claims it.

    Args:
        cls: the component class (an :class:`aacas.Evader`, :class:`aacas.Pursuer`,
            :class:`aacas.SafetyFilter`, :class:`aacas.Sensor` or
            :class:`aacas.Disturbance` subclass with a ``kind`` and a ``Config``).
        scenario: the game to plug it into (default: the paper's, ``t_max = 6``; for a
            filter or a sensor, the evader of ``scenario`` gets it; a disturbance
            replaces its ``turbulence`` table).
        episodes: episodes per run (random pursuer starts and evader headings).
        seed: seed of the starts.
        tolerance: the fraction of episodes whose outcome or step count may differ
            between the numpy and compiled engines.
        overrides: config values for the component's game (paths as ``--set`` takes).
        raise_on_failure: raise :class:`ComponentCheckError` listing every problem.

    Returns:
        The report (also when every check passed).

    Raises:
        ConfigError: ``episodes`` not a whole number >= 1, ``seed`` not one >= 0, or
            ``tolerance`` not a number from 0 to 1.
    """
    args.whole("episodes", episodes, 1)
    args.whole("seed", seed, 0)
    if args.number("tolerance", tolerance) < 0 or tolerance > 1:
        raise ConfigError(f"tolerance = {tolerance!r}: must be a fraction from 0 to 1")
    if overrides is not None:
        args.field_values("overrides", overrides)
    role = role_of(cls)
    if role is None:
        raise ComponentCheckError(
            f"{cls!r} is not an Evader, Pursuer, SafetyFilter, Sensor or Disturbance subclass"
        )
    kind = getattr(cls, "kind", None)
    if not isinstance(kind, str) or not kind or ":" in kind:
        raise ComponentCheckError(f"{cls!r}: kind must be a name without ':', got {kind!r}")
    report = CheckReport(kind, role)
    with _registered(cls, role):
        try:
            sc = _scenario(role, kind, scenario)
            if overrides:
                sc = sc.with_values(dict(overrides))
            component(role, kind)
        except ConfigError as exc:
            report.check("it plugs into a scenario", False, str(exc))
            return _finish(report, raise_on_failure)
        report.check("it plugs into a scenario", True)
        _config_checks(report, cls, role, sc)
        over = _starts(sc, episodes, seed)
        try:
            setup = build_setup(sc, over)
            a = simulate(setup, engine="numpy")
        except Exception as exc:  # noqa: BLE001 - reported, not raised
            report.check("it runs on the numpy engine", False, f"{type(exc).__name__}: {exc}")
            return _finish(report, raise_on_failure)
        report.engines.append("numpy")
        report.check("it runs on the numpy engine", True)
        codes = np.asarray(a.outcome)
        report.check(
            "outcomes are collision, goal or timeout",
            len(codes) == episodes and bool(np.isin(codes, [0, 1, 2]).all()),
            f"codes {sorted(set(codes.tolist()))}",
        )
        report.check(
            "separations are finite",
            bool(np.isfinite(a.min_separation).all()),
            "NaN or inf separations",
        )
        why = _same(a, simulate(build_setup(sc, over), engine="numpy"))
        report.check("the same batch twice gives the same result", not why, why)
        why = _same(a, simulate(build_setup(sc, over), engine="numpy", chunk_size=7))
        report.check("the chunk size changes no result", not why, why)
        half = episodes // 2
        # The second half alone, as the same episodes (their indices key their randomness).
        rest_over = {k: v[half:] for k, v in over.items()}
        ids = np.arange(half, episodes)
        part = simulate(build_setup(sc, rest_over, episodes=ids), engine="numpy")
        whole = _take(a, slice(half, None))
        rest = _take(part, slice(None))
        differ = [n for n in whole if not np.array_equal(whole[n], rest[n])]
        report.check("an episode's result does not depend on its batch", not differ, f"{differ}")
        if setup_compiled(setup):
            _compiled_checks(report, sc, over, a, tolerance)
    return _finish(report, raise_on_failure)


def setup_compiled(setup: Any) -> bool:
    """Whether the compiled engine is installed and runs ``setup``."""
    from aacas.engines import resolve

    try:
        return resolve("auto", setup) == "numba"
    except ConfigError:
        return False


def _compiled_checks(
    report: CheckReport, sc: Scenario, over: dict[str, np.ndarray], a: Outcomes, tol: float
) -> None:
    b = simulate(build_setup(sc, over), engine="numba")
    report.engines.append("numba")
    differ = (np.asarray(a.outcome) != np.asarray(b.outcome)) | (a.steps != b.steps)
    if a.filter_infeasible_steps is not None and b.filter_infeasible_steps is not None:
        differ |= a.filter_infeasible_steps != b.filter_infeasible_steps
    report.check(
        "the compiled engine agrees with the numpy engine",
        differ.mean() <= tol,
        f"{int(differ.sum())} of {len(differ)} episodes part (tolerance {tol:.0%})",
    )
    same = ~differ
    close = np.allclose(a.min_separation[same], b.min_separation[same], atol=1e-6)
    report.check(
        "where they agree, the separations agree to 1e-6 m",
        bool(close),
        "separations differ",
    )
    threads = simulate(build_setup(sc, over), engine="numba", workers=2, chunk_size=16)
    why = _same(b, threads)
    report.check("the compiled engine's threads and rows change no result", not why, why)


def _finish(report: CheckReport, raise_on_failure: bool) -> CheckReport:
    if report.problems and raise_on_failure:
        lines = "\n".join(f"- {p}" for p in report.problems)
        raise ComponentCheckError(f"{report.role} {report.kind!r} failed its checks:\n{lines}")
    return report


__all__ = ["CheckReport", "ComponentCheckError", "check_component"]

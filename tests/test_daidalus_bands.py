"""The DAIDALUS-style direction-bands evader (``evader.kind = "daidalus_bands"``).

Checked against what is known without its code: the bands against a brute-force
simulation of each straight-line encounter on a fine time grid with the ``WCV_TAUMOD``
definition (``tau_mod`` by division), the bands of a head-on and a crossing encounter
worked out by hand, a hysteresis that does not chatter where the bare choice does, and
parity of the two engines (``aacas.check_component``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import aacas
from aacas.components.agents.daidalus_bands import DaidalusBands, bands, daidalus_heading
from aacas.components.agents.velocity_obstacle import grid, walk_order
from aacas.components.base import EvaderView, Goal, Obstacles
from aacas.core.kinematics import Unicycle
from aacas.scenario.build import build_setup

N = 72  # 5-degree tracks


def _obstacles(intruders: list[tuple[float, ...]]) -> Obstacles:
    """Intruders as ``(x, y, vx, vy)`` each, the ownship at the origin: one row."""
    a = np.array(intruders, dtype=float).reshape(len(intruders), 4)
    ex, ey = -a[None, :, 0], -a[None, :, 1]
    vx, vy = a[None, :, 2], a[None, :, 3]
    d2 = ex * ex + ey * ey
    return Obstacles(ex, ey, d2, np.sqrt(d2), vx, vy, np.hypot(vx, vy))


def _params(distance: float = 5.0, tau: float = 2.0, look: float = 60.0, hyst: float = 0.1) -> Any:
    return {k: np.array([v]) for k, v in
            dict(distance=distance, tau=tau, lookahead=look, hysteresis=hyst).items()}  # fmt: skip


def _banded(intruders: list[tuple[float, ...]], **kw: float) -> list[int]:
    """Degrees of the 5-degree tracks (in (-180, 180]) banded at speed 4 m/s."""
    c, s = grid(N)
    p = _params(**kw)
    t, _ = bands(_obstacles(intruders), np.array([4.0]), p, c[None, :], s[None, :])
    deg = [round(math.degrees(2 * math.pi * j / N)) for j in range(N)]
    deg = [d - 360 if d > 180 else d for d in deg]
    return sorted(d for d, tj in zip(deg, t[0], strict=True) if tj <= p["lookahead"][0])


# ---- brute force --------------------------------------------------------------------------
def _wcv_definition(sx: float, sy: float, vx: float, vy: float, dthr: float, tthr: float) -> bool:
    """``WCV_TAUMOD`` as defined: ``|s| <= D`` or (``dcpa <= D`` and ``0 <= tau_mod <= T``)."""
    if math.hypot(sx, sy) <= dthr:
        return True
    sv = sx * vx + sy * vy
    if sv >= 0.0:
        return False  # tau_mod undefined: no violation by time
    vv = vx * vx + vy * vy
    tcpa = -sv / vv
    dcpa = math.hypot(sx + tcpa * vx, sy + tcpa * vy)
    tau_mod = (dthr * dthr - (sx * sx + sy * sy)) / sv
    return dcpa <= dthr and 0.0 <= tau_mod <= tthr


def _brute(
    sx: float, sy: float, vx: float, vy: float, dthr: float, tthr: float, look: float
) -> tuple[float, float]:
    """When the encounter first loses well clear on ``t = 0, 2 ms, ..., look`` (inf: not).

    The margin is how near the case is to flipping: the smallest ``|dcpa - D|`` and
    ``|t - look|`` over the grid's first violation.
    """
    vv = vx * vx + vy * vy
    tcpa = -(sx * vx + sy * vy) / vv if vv > 0 else 0.0
    dcpa = math.hypot(sx + tcpa * vx, sy + tcpa * vy)
    step = 2e-3
    for k in range(int(look / step) + 1):
        t = k * step
        if _wcv_definition(sx + vx * t, sy + vy * t, vx, vy, dthr, tthr):
            return t, min(abs(dcpa - dthr), look - t)
    return math.inf, abs(dcpa - dthr)


@settings(max_examples=30, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(-30, 30), st.floats(-30, 30), st.floats(-4, 4), st.floats(-4, 4)),
        min_size=1,
        max_size=2,
    ),
    st.floats(2.0, 8.0),
    st.floats(0.0, 4.0),
    st.floats(1.0, 6.0),
)
def test_the_bands_equal_a_brute_force_check_of_every_track(
    intruders: list[tuple[float, ...]], dthr: float, tthr: float, look: float
) -> None:
    tracks = 16
    c, s = grid(tracks)
    p = _params(dthr, tthr, look)
    t, _ = bands(_obstacles(intruders), np.array([4.0]), p, c[None, :], s[None, :])
    for j in range(tracks):
        verdicts = []
        for x, y, vx, vy in intruders:
            rvx, rvy = 4.0 * c[j] - vx, 4.0 * s[j] - vy
            verdicts.append(_brute(-x, -y, rvx, rvy, dthr, tthr, look))
        assume(all(margin > 4e-3 for _, margin in verdicts))  # not on an edge of the test
        first = min(v for v, _ in verdicts)
        assert (t[0, j] <= look) == (first <= look), j
        if first <= look:  # the entry time itself, to the grid's step
            assert first - 2e-3 <= t[0, j] <= first + 1e-9, j


# ---- closed cases ---------------------------------------------------------------------
def test_head_on_bands_by_hand() -> None:
    # Intruder 30 m ahead at 4 m/s toward us. The relative velocity of track theta is
    # 4 (1 + cos theta, sin theta), at angle theta / 2 to the line of sight, so the miss
    # is within DTHR = 5 m iff |theta| < 2 asin(5 / 30) = 19.19 deg: tracks 0, +-5, ...,
    # +-15 with a long look-ahead, whatever TTHR (dcpa does not depend on it).
    head_on = [(30.0, 0.0, -4.0, 0.0)]
    assert _banded(head_on) == [-15, -10, -5, 0, 5, 10, 15]
    assert _banded(head_on, tau=0.0) == [-15, -10, -5, 0, 5, 10, 15]
    # Track 0 closes at 8 m/s: tau_mod reaches TTHR = 2 s at range r with
    # r^2 - 16 r - 25 = 0, r = 8 + sqrt(89) = 17.43 m, at t = (30 - r) / 8 = 1.571 s;
    # with TTHR = 0 the distance test alone enters at (30 - 5) / 8 = 3.125 s.
    assert 0 in _banded(head_on, look=1.58) and 0 not in _banded(head_on, look=1.56)
    assert 0 in _banded(head_on, tau=0.0, look=3.13)
    assert 0 not in _banded(head_on, tau=0.0, look=3.12)


def test_crossing_bands_by_hand() -> None:
    # Intruder from the right: at (20, -20) flying +y at 4 m/s; track 0 meets it at
    # (20, 0) after 5 s. The relative velocity of track theta is at theta / 2 - 45 deg,
    # the line of sight at -45 deg, the half-angle asin(5 / (20 sqrt 2)) = 10.18 deg:
    # banded iff |theta| < 20.36 deg.
    crossing = [(20.0, -20.0, 0.0, 4.0)]
    assert _banded(crossing) == [-20, -15, -10, -5, 0, 5, 10, 15, 20]
    # both at once: the union
    both = crossing + [(30.0, 0.0, -4.0, 0.0)]
    assert _banded(both) == [-20, -15, -10, -5, 0, 5, 10, 15, 20]


# ---- hysteresis -----------------------------------------------------------------------------
def _fly(hyst: float, steps: int = 300, dt: float = 0.02) -> list[int]:
    """The choice over ``steps`` steps: the evader flies exactly the chosen track.

    A static intruder 1 cm off the line to the goal: the free tracks nearest the goal
    on either side are about as far from it, and which is nearer flips as it flies.
    """
    c, s = grid(N)
    x, y = 0.0, 0.0
    memory = {"choice": np.array([-1.0])}
    out = []
    for _ in range(steps):
        gx, gy = 40.0 - x, 0.0 - y
        view = EvaderView(
            agent=Unicycle.at(np.array([x]), np.array([y]), np.zeros(1), np.array([4.0])),
            goal=Goal(np.array([gx]), np.array([gy]), np.array([math.hypot(gx, gy)])),
            obstacles=_obstacles([(20.0 - x, 0.01 - y, 0.0, 0.0)]),
            t=np.zeros(1),
            rng=None,  # type: ignore[arg-type]
            tables={"cos": c, "sin": s},
        )
        heading, memory = daidalus_heading(view, _params(look=20.0, hyst=hyst), memory)
        out.append(int(memory["choice"][0]))
        x += 4.0 * math.cos(heading[0]) * dt
        y += 4.0 * math.sin(heading[0]) * dt
    return out


def test_the_hysteresis_does_not_chatter() -> None:
    def back_and_forth(choices: list[int]) -> int:
        """How often the choice goes back to the track it left at its last switch."""
        left = [a for a, b in zip(choices, choices[1:], strict=False) if a != b]
        came = [b for a, b in zip(choices, choices[1:], strict=False) if a != b]
        return sum(c == prev for c, prev in zip(came[1:], left, strict=False))

    bare = _fly(0.0)
    assert back_and_forth(bare) >= 3  # the bare choice flips side to side (4, 70, 4, ...)
    steady = _fly(0.1)
    assert back_and_forth(steady) == 0
    # with 0.1 rad: one side, then back toward the goal direction in a few switches
    assert sum(a != b for a, b in zip(steady, steady[1:], strict=False)) <= 4
    assert steady[-1] == 0  # past the intruder it flies to the goal


def test_both_engines_agree() -> None:
    report = aacas.check_component(DaidalusBands, episodes=64)
    assert report.engines == ["numpy", "numba"] and not report.problems


# ---- the decision period --------------------------------------------------------------------
def _circling_view(k: int, t: float, dt: float = 0.01) -> EvaderView:
    """The ownship at the origin, the goal at (20, 5), a still intruder 7 m away whose
    bearing sweeps past the goal's at 4 rad/s, step by step (the bare choice changes
    every few steps)."""
    b = math.atan2(5.0, 20.0) - 1.2 + 4.0 * k * dt
    c, s = grid(N)
    return EvaderView(
        agent=Unicycle.at(np.zeros(1), np.zeros(1), np.zeros(1), np.array([4.0])),
        goal=Goal(np.array([20.0]), np.array([5.0]), np.array([math.hypot(20.0, 5.0)])),
        obstacles=_obstacles([(7.0 * math.cos(b), 7.0 * math.sin(b), 0.0, 0.0)]),
        t=np.array([t]),
        rng=None,  # type: ignore[arg-type]
        tables={"cos": c, "sin": s},
    )


def _fly_period(period: float, steps: int = 60, dt: float = 0.01) -> tuple[list[float], ...]:
    """The component's headings with ``period``, and the bare rule's run on its own at
    the decision steps of the definition (holding in between) and at every step."""
    ev = DaidalusBands()
    memory = ev.memory(1, 1)
    params = {**_params(look=5.0), "period": np.array([period])}
    bare_memory = {"choice": np.array([-1.0])}
    every_memory = {"choice": np.array([-1.0])}
    got, want, every = [], [], []
    t, last = 0.0, -1
    for k in range(steps):
        view = _circling_view(k, t)
        heading, memory = ev.command(view, params, memory)
        got.append(float(heading[0]))
        if last < 0 or (k - last) * dt >= period - 1e-12:  # whole steps: no clock drift
            last = k
            h, bare_memory = daidalus_heading(view, params, bare_memory)
            want.append(float(h[0]))
        else:
            want.append(want[-1])
        h, every_memory = daidalus_heading(view, params, every_memory)
        every.append(float(h[0]))
        t += dt
    return got, want, every


def test_period_zero_is_the_every_step_rule() -> None:
    got, _, every = _fly_period(0.0)
    assert got == every  # bit for bit
    assert len(set(every)) > 10


def test_a_period_holds_the_track_between_decisions() -> None:
    for period in (0.035, 0.1):
        got, want, every = _fly_period(period)
        assert got == want
        assert got != every  # holding matters here
        changes = [k for k in range(1, len(got)) if got[k] != got[k - 1]]
        step = 4 if period == 0.035 else 10
        assert changes and all(k % step == 0 for k in changes)


@pytest.mark.parametrize("period", [0.0, 0.035])
def test_both_engines_agree_at_other_periods(period: float) -> None:
    report = aacas.check_component(DaidalusBands, episodes=64, overrides={"evader.period": period})
    assert report.engines == ["numpy", "numba"] and not report.problems


# ---- the compiled fallback within DTHR ----------------------------------------------------
def test_walk_order_is_by_score_then_index() -> None:
    # the compiled scans in index order rely on it: the walk visits the grid by score
    # (cos . u, the higher first), then the lower index (an oracle by sorting)
    rng = np.random.default_rng(3)
    for n in (4, 5, 37, 72, 3600):
        c, s = grid(n)
        exact = [2.0 * math.pi * (k + h) / n for k in range(min(n, 40)) for h in (0.0, 0.5)]
        for g in [*rng.uniform(-math.pi, math.pi, 60), *exact]:
            ux, uy = math.cos(g), math.sin(g)
            want = np.lexsort((np.arange(n), -(c * ux + s * uy)))
            assert np.array_equal(walk_order(c, s, ux, uy), want)


def test_compiled_choice_within_dthr_is_the_numpy_rule() -> None:
    # a lead-point pursuer starting within DTHR (5 m) of the ownship: every decision
    # falls back (all tracks banded), mostly within DTHR, where the compiled rule picks
    # the still track nearest the goal without the approaches; the numpy rule takes the
    # argmax of every track's key. Every step decides; 2 s, so that rounding stays small.
    sc = aacas.Scenario.from_dict(
        {"t_max": 2.0, "evader": {"kind": "daidalus_bands", "period": 0.0}}
    )
    b = np.linspace(-math.pi, math.pi, 24, endpoint=False)
    over = {"pursuer.x": 3.5 * np.cos(b), "pursuer.y": 3.5 * np.sin(b)}
    setup = build_setup(sc, over)
    a, n = aacas.simulate(setup, engine="numba"), aacas.simulate(setup, engine="numpy")
    assert np.array_equal(a.outcome, n.outcome) and np.array_equal(a.steps, n.steps)
    for f in ("x", "y", "heading"):
        assert np.allclose(getattr(a.evader, f), getattr(n.evader, f), rtol=0.0, atol=1e-6), f

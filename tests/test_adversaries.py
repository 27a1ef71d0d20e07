"""The pursuers ``pn`` and ``collision_course`` and the ``straight`` evader, against closed forms.

Every check runs the real engines (numpy and numba) where it can: pure pursuit's capture
time and its equal-speed limit, PN and the collision course on a collision triangle, the
turn bound. The stationary-target invariant of PN needs a target that does not move,
which an engine's evader cannot be, so it runs the numpy rule in an Euler loop here.

Timing convention that matters for the triangle checks: in a step the evader moves
first and each pursuer then sees its *new* position from where the pursuer stood before
its own move. A pursuer therefore flies a collision triangle without turning when the
triangle is drawn on the evader one step ahead, ``p_e + v_e dt``; drawn on the
simultaneous positions (``heading = "aim"``) it is off by O(dt) at the first step.
"""

from __future__ import annotations

import math
import re
from typing import Any

import numba as nb
import numpy as np
import pytest

import aacas
from aacas.components.agents.collision_course import CollisionCourse, collision_vector
from aacas.components.agents.pn import PN, PN_U_MAX, pn_turn_rate
from aacas.components.agents.straight import Straight
from aacas.components.base import PursuerView, Randoms, component
from aacas.core.kinematics import Unicycle

ENGINES = ["numpy", "numba"]


def scenario(data: dict[str, Any]) -> aacas.Scenario:
    return aacas.Scenario.from_dict(data, base=aacas.preset("paper-v1"))


def straight_game(pursuer: dict[str, Any], **top: Any) -> aacas.Scenario:
    """The straight evader from the origin along +x (4 m/s), one pursuer."""
    evader = {"kind": "straight", "goal_x": 1e5}
    return scenario({**top, "evader": evader, "pursuers": [pursuer]})


def distance(out: aacas.Outcomes) -> np.ndarray:
    """Final evader-pursuer distance (m)."""
    p = out.pursuers[0]
    return np.asarray(np.hypot(out.evader.x - p.x, out.evader.y - p.y))


# ---- closed forms, computed without the package -------------------------------------------
def pursuit_capture_time(r0: float, a0: float, vp: float, vt: float, R: float) -> float:
    """Ideal pure pursuit of a straight flier: time (s) until the range is ``R``.

    ``T_R = [r0 (vp + vt cos a0) - R (vp + vt cos a_R)] / (vp^2 - vt^2)`` with ``a_R``
    from the invariant ``r sin a / tan(a/2)^(vp/vt) = const`` (bisection on its log).
    """
    n = vp / vt
    if R == 0.0 or a0 in (0.0, math.pi):
        a_r = a0
    else:
        log_c = math.log(r0 * math.sin(a0)) - n * math.log(math.tan(a0 / 2))
        lo, hi = 1e-300, a0  # the log invariant falls from +inf to log(R / r0) < 0 here

        def g(a: float) -> float:
            return math.log(R * math.sin(a)) - n * math.log(math.tan(a / 2)) - log_c

        for _ in range(200):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if g(mid) > 0 else (lo, mid)
        a_r = 0.5 * (lo + hi)
    return (r0 * (vp + vt * math.cos(a0)) - R * (vp + vt * math.cos(a_r))) / (vp * vp - vt * vt)


def triangle_heading(
    px: np.ndarray, py: np.ndarray, ex: float, vp: float, ve: float
) -> tuple[np.ndarray, np.ndarray]:
    """Collision heading (rad) from ``(px, py)`` to an evader at ``(ex, 0)`` along +x; t* (s)."""
    lam = np.arctan2(0.0 - py, ex - px)
    th = lam + np.arcsin(ve / vp * np.sin(0.0 - lam))
    closing = vp * np.cos(th - lam) - ve * np.cos(0.0 - lam)
    return th, np.hypot(ex - px, py) / closing


def contact_time(
    px: np.ndarray, py: np.ndarray, heading: np.ndarray, vp: float, ve: float, R: float
) -> np.ndarray:
    """First time (s) two straight fliers are ``R`` apart: the evader from the origin along +x."""
    d0 = np.stack([-px, -py])
    c = np.stack([ve - vp * np.cos(heading), -vp * np.sin(heading)])
    a, b = (c * c).sum(0), 2.0 * (d0 * c).sum(0)
    cc = (d0 * d0).sum(0) - R * R
    return np.asarray((-b - np.sqrt(b * b - 4.0 * a * cc)) / (2.0 * a))


def test_the_closed_forms_agree_with_the_research_checks() -> None:
    # The published values of the pure-pursuit formula (r0 = 20 m, 6 vs 4 m/s).
    assert pursuit_capture_time(20, 0.0, 6, 4, 0) == pytest.approx(10.0)
    assert pursuit_capture_time(20, math.pi / 2, 6, 4, 0) == pytest.approx(6.0)
    assert pursuit_capture_time(20, math.pi, 6, 4, 0) == pytest.approx(2.0)
    assert pursuit_capture_time(20, math.pi / 2, 6, 4, 2) == pytest.approx(5.0013, abs=1e-4)
    # The triangle closes: both reach the same point at t*.
    px, py = np.array([10.0, -3.0]), np.array([-8.0, 9.0])
    th, ts = triangle_heading(px, py, 0.0, 6.0, 4.0)
    np.testing.assert_allclose(px + 6.0 * ts * np.cos(th), 4.0 * ts, atol=1e-12)
    np.testing.assert_allclose(py + 6.0 * ts * np.sin(th), 0.0, atol=1e-12)


# ---- pure pursuit of the straight flier ------------------------------------------------------
@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize(("dt", "gain"), [(0.004, 50.0), (0.001, 200.0)])
def test_pure_pursuit_capture_time_matches_the_closed_form(
    engine: str, dt: float, gain: float
) -> None:
    # The pursuer starts r0 = 20 m away with the line of sight (pursuer -> target) at
    # a0 to the target's velocity; capture when the range first drops below R = 2 m.
    # The heading controller lags the line of sight by about lambda_dot / gain, the
    # clock is quantised by dt: the capture comes at most dt early and O(dt + 1/gain) late.
    a0 = np.array([0.0, math.pi / 3, math.pi / 2, 2 * math.pi / 3, math.pi])
    sc = straight_game({"kind": "pure_pursuit", "speed": 6.0, "gain": gain}, dt=dt, t_max=20.0)
    over = {"pursuer.x": -20.0 * np.cos(a0), "pursuer.y": -20.0 * np.sin(a0)}
    out = aacas.simulate(aacas.build_setup(sc, over), engine=engine)
    assert (out.outcome == aacas.Outcome.COLLISION).all()
    closed = np.array([pursuit_capture_time(20.0, a, 6.0, 4.0, 2.0) for a in a0])
    late = out.collision_time - closed
    assert (late >= -dt - 1e-9).all()
    assert (late <= dt + 1.5 / gain).all(), late
    # Head-on (a0 = pi) the pursuer never turns: exact to the clock's step.
    assert abs(late[-1]) <= dt + 1e-9


@pytest.mark.parametrize("engine", ENGINES)
def test_equal_speed_pure_pursuit_never_closes_in_and_tends_to_the_limit(engine: str) -> None:
    # v_p = v_t: d/dt [r (1 + cos a)] = 0, so r never increases and tends to
    # r0 (1 + cos a0) / 2 (a -> 0, a tail chase).
    a0 = np.array([math.pi / 3, math.pi / 2, 2 * math.pi / 3])
    r0, dt, gain = 20.0, 0.01, 50.0
    sc = straight_game({"kind": "pure_pursuit", "speed": 4.0, "gain": gain}, dt=dt, t_max=60.0)
    over = {"pursuer.x": -r0 * np.cos(a0), "pursuer.y": -r0 * np.sin(a0)}
    setup = aacas.build_setup(sc, over)
    out = aacas.simulate(setup, engine=engine)
    assert (out.outcome == aacas.Outcome.TIMEOUT).all()
    limit = r0 * (1.0 + np.cos(a0)) / 2.0
    end = distance(out)
    assert (np.abs(end - limit) <= r0 * (dt + 1.0 / gain) / 4.0).all(), end - limit
    assert (end >= limit - 1e-9).all()  # approached from above
    # The final range is the smallest: a range that had come back up would not be.
    np.testing.assert_allclose(end, out.min_separation, rtol=0, atol=1e-9)
    if engine == "numpy":  # every step, recorded
        _, tr = aacas.record(setup)
        r = np.hypot(tr.evader.x - tr.pursuer.x, tr.evader.y - tr.pursuer.y)
        assert np.nanmax(np.diff(r, axis=0)) <= 1e-12


# ---- collision triangles: PN does not turn, the collision course neither ------------------------
TRIANGLE_STARTS = np.array([(10.0, -8.0), (15.0, 5.0), (-3.0, 9.0), (2.0, -12.0), (-8.0, 0.5)])
TRIANGLE_PURSUERS = [
    {"kind": "pn"},
    {"kind": "pn", "variant": "true", "N": 4.0},
    {"kind": "collision_course"},
]


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("pursuer", TRIANGLE_PURSUERS, ids=["pn", "true-pn-4", "collision"])
def test_a_collision_triangle_is_flown_straight_to_the_intercept(
    engine: str, pursuer: dict[str, Any]
) -> None:
    # Started on the triangle of what it first sees (the evader one step ahead), the
    # line of sight keeps its direction: no turn at all, and the hit comes at the
    # closed-form time two straight fliers come within R, to the clock's step.
    vp, ve, R, dt = 6.0, 4.0, 0.5, 0.01
    px, py = TRIANGLE_STARTS[:, 0], TRIANGLE_STARTS[:, 1]
    heading, _ = triangle_heading(px, py, ve * dt, vp, ve)
    sc = straight_game({**pursuer, "speed": vp}, dt=dt, t_max=30.0, collision_radius=R)
    setup = aacas.build_setup(sc, {"pursuer.x": px, "pursuer.y": py, "pursuer.heading": heading})
    out = aacas.simulate(setup, engine=engine)
    assert (out.outcome == aacas.Outcome.COLLISION).all()
    np.testing.assert_allclose(out.pursuers[0].heading, heading, rtol=0, atol=1e-12)
    late = out.collision_time - contact_time(px, py, heading, vp, ve, R)
    assert (late >= -1e-9).all() and (late <= dt + 1e-9).all()


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize(
    "pursuer",
    [{"kind": "pn", "start": "collision"}, {"kind": "collision_course"}],
    ids=["pn-collision-start", "collision"],
)
def test_the_aim_start_is_the_collision_course_and_intercepts_at_t_star(
    engine: str, pursuer: dict[str, Any]
) -> None:
    # heading = "aim" draws the triangle on simultaneous positions: the start heading
    # is theta_c exactly, and the one-step view offset costs a turn and a delay of O(dt).
    vp, ve, R = 6.0, 4.0, 0.5
    px, py = TRIANGLE_STARTS[:, 0], TRIANGLE_STARTS[:, 1]
    theta_c, _ = triangle_heading(px, py, 0.0, vp, ve)
    turns, delays = [], []
    for dt in (0.01, 0.005):
        sc = straight_game({**pursuer, "speed": vp}, dt=dt, t_max=30.0, collision_radius=R)
        setup = aacas.build_setup(sc, {"pursuer.x": px, "pursuer.y": py})
        np.testing.assert_allclose(setup.pursuers[0].state.heading, theta_c, rtol=0, atol=1e-12)
        out = aacas.simulate(setup, engine=engine)
        assert (out.outcome == aacas.Outcome.COLLISION).all()
        hit = contact_time(px, py, theta_c, vp, ve, R)
        assert (np.abs(out.collision_time - hit) <= 2.0 * dt + 1e-9).all()
        turns.append(np.abs(out.pursuers[0].heading - theta_c).max())
        delays.append(np.abs(out.collision_time - hit).max())
    assert 0.0 < turns[0] < 0.02 and 0.4 < turns[1] / turns[0] < 0.6  # O(dt)
    assert delays[1] < delays[0]


def test_pn_from_the_line_of_sight_catches_a_faster_straight_target() -> None:
    # N >= 3 against a constant-velocity target (v_p = 6 > v_e = 4): a hit (miss < R = 2 m)
    # from every start on a ring of 15 m, pure and true PN alike.
    ang = np.linspace(-math.pi, math.pi, 24, endpoint=False)
    over = {"pursuer.x": 15.0 * np.cos(ang), "pursuer.y": 15.0 * np.sin(ang)}
    for variant in ("pure", "true"):
        for n in (3.0, 4.0):
            pursuer = {"kind": "pn", "speed": 6.0, "variant": variant, "N": n}
            out = aacas.simulate(
                aacas.build_setup(straight_game(pursuer, t_max=30.0), over), engine="numba"
            )
            assert (out.outcome == aacas.Outcome.COLLISION).all(), (variant, n)


# ---- PN against a stationary target: sin(sigma) r^-(N-1) is invariant ---------------------------
def _view(agent: Unicycle, target: Unicycle, wind: Any = None) -> PursuerView:
    n = len(agent.x)
    rng = Randoms(np.zeros(n, np.uint64), np.zeros(n, np.int64), 1)
    return PursuerView(agent, target, np.zeros(n), rng, wind)


def _params(n: int, N: Any = 3.0, true_pn: float = 0.0) -> dict[str, np.ndarray]:
    N = np.broadcast_to(np.asarray(N, dtype=float), (n,))
    return {"N": N, "true_pn": np.full(n, true_pn), "collision_start": np.zeros(n)}


def test_pure_pn_keeps_its_invariant_against_a_stationary_target() -> None:
    # sigma = heading - LOS; sigma_dot = (N - 1) lambda_dot and r_dot = -v cos(sigma)
    # give sin(sigma) / r^(N - 1) = const. The numpy rule in an Euler loop (dt = 1e-4 s),
    # from r = 10 m until r < 0.5 m, each row stopped there.
    pn = component("pursuer", "pn")
    N = np.repeat([2.0, 3.0, 4.0], 3)
    sigma0 = np.tile([0.3, 0.8, -0.5], 3)
    n, v, dt = len(N), 4.0, 1e-4
    x, y = np.full(n, -10.0), np.zeros(n)
    heading = sigma0.copy()  # the LOS from (-10, 0) to the origin is 0
    target = Unicycle.at(np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n))
    params = _params(n, N)
    live = np.ones(n, bool)
    first = np.sin(sigma0) * 10.0 ** -(N - 1.0)
    spread = np.zeros(n)
    while live.any():
        u, _ = pn.command(_view(Unicycle.at(x, y, heading, np.full(n, v)), target), params, {})
        r = np.hypot(x, y)
        sigma = heading - np.arctan2(-y, -x)
        drift = np.abs(np.sin(sigma) * r ** -(N - 1.0) / first - 1.0)
        spread = np.where(live, np.maximum(spread, drift), spread)
        live &= r >= 0.5
        x = np.where(live, x + v * np.cos(heading) * dt, x)
        y = np.where(live, y + v * np.sin(heading) * dt, y)
        heading = np.where(live, heading + u * dt, heading)
    # Euler's O(dt) drift: 1.5e-3 at most here (N = 4), 2.4e-5 for N = 3.
    assert spread[N == 3.0].max() < 1e-4, spread
    assert spread.max() < 3e-3, spread
    # The invariant is not trivially so: sigma itself shrinks by (r / r0)^(N - 1).
    r = np.hypot(x, y)
    sin_end = np.sin(heading - np.arctan2(-y, -x))
    np.testing.assert_allclose(sin_end, np.sin(sigma0) * (r / 10.0) ** (N - 1.0), rtol=3e-3)
    assert (np.abs(sin_end) < 0.06 * np.abs(np.sin(sigma0))).all()


# ---- the compiled rules are the numpy rules ------------------------------------------------
_R = 64  # rows of the harness's flat state
_A = (0, _R, 2 * _R, 3 * _R, 4 * _R, 5 * _R, 64)
_E = (6 * _R, 7 * _R, 8 * _R, 9 * _R, 10 * _R, 11 * _R, 0)
_P = (12 * _R, 13 * _R)
_W = (0, 0, 0, 0, -1, -1, 0, 0, 0)


def _harness(row: Any) -> Any:
    """A numba loop calling a pursuer's row rule on each row of the harness's flat state."""
    A, E, P, W = _A, _E, _P, _W

    @nb.njit
    def run(s):  # type: ignore[no-untyped-def]
        ints = np.zeros(5 * _R, np.int64)
        out = np.empty((_R, 2))
        for i in range(_R):
            a, b, _ = row(s, ints, i, W, A, P, (), E)
            out[i, 0] = a
            out[i, 1] = b
        return out

    return run


def _random_pair(seed: int) -> tuple[Unicycle, Unicycle]:
    """Random pursuers and evaders; row 0 coincident, rows 1-3 a stationary evader."""
    g = np.random.default_rng(seed)
    px, py, ex, ey = (g.uniform(-20, 20, _R) for _ in range(4))
    ph, eh = g.uniform(-3, 3, _R), g.uniform(-3, 3, _R)
    vp, ve = g.uniform(1, 8, _R), g.uniform(0, 8, _R)
    ex[0], ey[0] = px[0], py[0]
    ve[1:4] = 0.0
    return Unicycle.at(px, py, ph, vp), Unicycle.at(ex, ey, eh, ve)


def _flat(agent: Unicycle, target: Unicycle, *params: np.ndarray) -> np.ndarray:
    cols = [agent.x, agent.y, agent.heading, agent.cos, agent.sin, agent.speed]
    cols += [target.x, target.y, target.heading, target.cos, target.sin, target.speed]
    cols += list(params) + [np.zeros(_R)] * (2 - len(params))
    return np.concatenate(cols)


def _numeric_rates(agent: Unicycle, target: Unicycle) -> tuple[np.ndarray, np.ndarray]:
    """LOS rate (rad/s) and range rate (m/s) by central differences of the straight motion."""
    h = 1e-6

    def rel(t: float) -> tuple[np.ndarray, np.ndarray]:
        dx = target.x + t * target.speed * target.cos - (agent.x + t * agent.speed * agent.cos)
        dy = target.y + t * target.speed * target.sin - (agent.y + t * agent.speed * agent.sin)
        return dx, dy

    (ax, ay), (bx, by) = rel(-h), rel(h)
    lam = np.angle(np.exp(1j * (np.arctan2(by, bx) - np.arctan2(ay, ax)))) / (2 * h)
    return lam, (np.hypot(bx, by) - np.hypot(ax, ay)) / (2 * h)


def test_pn_compiled_rule_gives_the_numpy_command_and_both_the_formulas() -> None:
    run = _harness(PN.compiled.row)
    for seed in range(3):
        agent, target = _random_pair(seed)
        N = np.random.default_rng(seed + 10).uniform(2, 5, _R)
        true_pn = (np.arange(_R) % 2).astype(float)
        u, lam_dot, closing = pn_turn_rate(agent, target, N, true_pn)
        got = run(_flat(agent, target, N, true_pn))[:, 0]
        np.testing.assert_allclose(got, u, rtol=1e-13, atol=1e-13)
        assert u[0] == 0.0 and got[0] == 0.0  # |d| = 0: no command
        # The formulas: lambda_dot and V_c are the LOS angle's and the range's rates.
        lam_num, range_rate = _numeric_rates(agent, target)
        np.testing.assert_allclose(lam_dot[1:], lam_num[1:], rtol=1e-5, atol=1e-7)
        np.testing.assert_allclose(closing[1:], -range_rate[1:], rtol=1e-5, atol=1e-7)
        expect = np.where(true_pn == 1.0, N * closing * lam_dot / agent.speed, N * lam_dot)
        np.testing.assert_allclose(u, expect, rtol=1e-12, atol=1e-14)
        # The component's rule is this function.
        rule, _ = PN().command(_view(agent, target), {"N": N, "true_pn": true_pn}, {})
        assert rule.tobytes() == u.tobytes()


def test_collision_course_compiled_rule_gives_the_numpy_heading_and_the_formula() -> None:
    run = _harness(CollisionCourse.compiled.row)
    seen = np.zeros(2, int)
    for seed in range(3):
        agent, target = _random_pair(seed)
        tx, ty, ok = collision_vector(
            target.x - agent.x,
            target.y - agent.y,
            target.cos,
            target.sin,
            target.speed,
            agent.speed,
        )
        got = run(_flat(agent, target))
        np.testing.assert_allclose(got[:, 0], tx, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(got[:, 1], ty, rtol=1e-13, atol=1e-13)
        # The formula with the trigonometric functions, decided independently.
        lam = np.arctan2(target.y - agent.y, target.x - agent.x)
        s = target.speed / agent.speed * np.sin(target.heading - lam)
        with np.errstate(invalid="ignore"):
            theta_c = lam + np.arcsin(s)
            closing = agent.speed * np.cos(theta_c - lam) - target.speed * np.cos(
                target.heading - lam
            )
        expect_ok = (np.abs(s) <= 1.0) & (closing > 0.0)
        rows = np.arange(1, _R)
        assert np.array_equal(ok[rows] == 1.0, expect_ok[rows])
        want = np.where(expect_ok, theta_c, lam)
        heading = CollisionCourse().command(_view(agent, target), {}, {})[0]
        err = np.angle(np.exp(1j * (heading - want)))
        assert np.abs(err[rows]).max() < 1e-9
        seen += [expect_ok[rows].sum(), (~expect_ok[rows]).sum()]
    assert (seen > 10).all()  # both branches were tested


def test_straight_compiled_rule_and_numpy_rule_are_zero() -> None:
    assert Straight.compiled.row(np.zeros(4), np.zeros(4, np.int64), 0, (), (), (), (), ())[0] == 0
    view = aacas.EvaderView(
        Unicycle.at(np.zeros(3), np.zeros(3), np.ones(3), np.ones(3)), None, None, np.zeros(3), None
    )
    u, _ = Straight().command(view, {}, {})
    assert u.tolist() == [0.0, 0.0, 0.0]


# ---- invariants: mirror symmetry, wind, the turn bound ------------------------------------------
def _mirror(u: Unicycle) -> Unicycle:
    return Unicycle(u.x, -u.y, -u.heading, u.speed, u.cos, -u.sin)


def test_mirrored_views_give_mirrored_commands() -> None:
    # Reflecting y and every heading reflects the geometry: PN's turn rate changes sign
    # exactly, the collision course's heading too (to atan2's rounding).
    for seed in range(3):
        agent, target = _random_pair(seed)
        m_agent, m_target = _mirror(agent), _mirror(target)
        for variant in (0.0, 1.0):
            params = _params(_R, 3.5, variant)
            u, _ = PN().command(_view(agent, target), params, {})
            v, _ = PN().command(_view(m_agent, m_target), params, {})
            assert np.array_equal(v, -u)
            assert np.abs(u).max() > 0.1
        h, _ = CollisionCourse().command(_view(agent, target), {}, {})
        g, _ = CollisionCourse().command(_view(m_agent, m_target), {}, {})
        err = np.angle(np.exp(1j * (g + h)))
        assert np.abs(err).max() < 1e-12


MIRROR_PURSUERS = [
    {"kind": "pn"},
    {"kind": "pn", "variant": "true", "N": 4.0, "start": "collision"},
    {"kind": "collision_course"},
]


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("pursuer", MIRROR_PURSUERS, ids=["pn", "true-pn", "collision"])
@pytest.mark.parametrize("evader", ["straight", "aacas"])
def test_the_position_test_is_mirror_symmetric(
    engine: str, pursuer: dict[str, Any], evader: str
) -> None:
    ev = {"kind": evader, "variant": "both"} if evader == "aacas" else {"kind": evader}
    sc = scenario({"t_max": 8.0, "evader": ev, "pursuers": [pursuer]})
    xs, ys = np.meshgrid(np.linspace(0, 20, 9), np.linspace(-10, 10, 11), indexing="ij")
    xs, ys = xs.ravel(), ys.ravel()
    a = aacas.simulate(aacas.build_setup(sc, {"pursuer.x": xs, "pursuer.y": ys}), engine=engine)
    b = aacas.simulate(aacas.build_setup(sc, {"pursuer.x": xs, "pursuer.y": -ys}), engine=engine)
    for f in ("outcome", "steps", "collided_with"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f
    assert 0 in a.outcome and len(np.unique(a.outcome)) >= 2
    np.testing.assert_allclose(a.min_separation, b.min_separation, rtol=0, atol=1e-8)
    off = ys != 0.0
    for u, v in ((a.evader, b.evader), (a.pursuers[0], b.pursuers[0])):
        np.testing.assert_allclose(u.x[off], v.x[off], rtol=0, atol=1e-8)
        np.testing.assert_allclose(u.y[off], -v.y[off], rtol=0, atol=1e-8)


def test_collision_course_ignores_a_uniform_wind_in_its_rule() -> None:
    # The triangle uses the evader's air heading and the airspeeds: the same relative
    # positions under any wind give the same course, bit for bit (PN's d_v likewise).
    agent, target = _random_pair(4)
    wind = (np.full(_R, 3.0), np.full(_R, -2.0))
    calm, _ = CollisionCourse().command(_view(agent, target), {}, {})
    windy, _ = CollisionCourse().command(_view(agent, target, wind), {}, {})
    assert calm.tobytes() == windy.tobytes()
    params = _params(_R, 3.0, 1.0)
    calm, _ = PN().command(_view(agent, target), params, {})
    windy, _ = PN().command(_view(agent, target, wind), params, {})
    assert calm.tobytes() == windy.tobytes()


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("kind", ["collision_course", "pn"])
def test_a_uniform_wind_leaves_the_relative_track_to_first_order_in_dt(
    engine: str, kind: str
) -> None:
    # Wind carries both aircraft alike; what it changes is the pursuer's one-step view
    # offset (it sees the evader's wind drift over the step, not its own yet): the
    # relative tracks with and without wind differ by O(dt), and the intercept agrees.
    px, py = TRIANGLE_STARTS[:, 0], TRIANGLE_STARTS[:, 1]
    gaps = []
    for dt in (0.01, 0.005):
        runs = []
        for wind in ((0.0, 0.0), (1.5, -0.7)):
            sc = straight_game(
                {"kind": kind, "speed": 6.0, **({"start": "collision"} if kind == "pn" else {})},
                dt=dt,
                t_max=4.0,
                collision_radius=0.5,
                wind_x=wind[0],
                wind_y=wind[1],
            )
            setup = aacas.build_setup(sc, {"pursuer.x": px, "pursuer.y": py})
            runs.append(aacas.simulate(setup, engine=engine))
        calm, windy = runs
        assert (calm.outcome == aacas.Outcome.COLLISION).all()
        assert (windy.outcome == aacas.Outcome.COLLISION).all()
        assert (np.abs(windy.collision_time - calm.collision_time) <= 2 * dt + 1e-9).all()
        rel = [
            np.stack([o.pursuers[0].x - o.evader.x, o.pursuers[0].y - o.evader.y])
            for o in (calm, windy)
        ]
        same = calm.steps == windy.steps
        assert same.sum() >= 3
        gaps.append(np.abs(rel[0] - rel[1])[:, same].max())
    assert 1e-5 < gaps[0] < 0.1, gaps
    assert gaps[1] < 0.7 * gaps[0], gaps


@pytest.mark.parametrize("engine", ENGINES)
def test_the_turn_bound_is_respected(engine: str) -> None:
    # PN with N = 5 wants more than u_max = 1 rad/s from starts across the line of
    # sight. Recorded (numpy): every step turns by exactly clip(demand, u_max) dt, the
    # demand recomputed from the recorded states, and the bound acts. The engine's final
    # headings are those, and no run turns faster than u_max on average.
    u_max, dt = 1.0, 0.01
    ang = np.linspace(0.3, 2.8, 12)
    over = {"pursuer.x": 6.0 * np.cos(ang), "pursuer.y": 6.0 * np.sin(ang), "pursuer.heading": ang}
    pursuer = {"kind": "pn", "N": 5.0, "u_max": u_max, "speed": 6.0}
    setup = aacas.build_setup(straight_game(pursuer, dt=dt, t_max=1.0), over)
    rec, tr = aacas.record(setup)
    p, e = tr.pursuer, tr.evader
    k = len(tr.t) - 1

    def rows(u: Unicycle, a: int, b: int) -> Unicycle:
        return Unicycle(*(np.ravel(getattr(u, f)[a:b]) for f in Unicycle.__dataclass_fields__))

    demand, _, _ = pn_turn_rate(rows(p, 0, k), rows(e, 1, k + 1), 5.0, 0.0)
    turned = np.angle(np.exp(1j * np.diff(p.heading, axis=0))).ravel()
    ok = np.isfinite(turned) & np.isfinite(demand)
    np.testing.assert_allclose(turned[ok], np.clip(demand, -u_max, u_max)[ok] * dt, atol=1e-12)
    assert (np.abs(demand[ok]) > 1.5 * u_max).sum() > 50  # the bound acts
    out = aacas.simulate(setup, engine=engine)
    np.testing.assert_allclose(out.pursuers[0].heading, rec.pursuers[0].heading, atol=1e-9)
    total = np.abs(np.angle(np.exp(1j * (out.pursuers[0].heading - ang))))
    assert (total <= out.steps * u_max * dt + 1e-9).all()


# ---- configuration -------------------------------------------------------------------------
def test_the_kinds_defaults_and_engine_choice() -> None:
    sc = scenario({"evader": {"kind": "straight"}, "pursuers": [{"kind": "pn"}]})
    assert sc.pursuers[0].u_max == PN_U_MAX == 2 * math.pi
    assert (sc.pursuers[0].N, sc.pursuers[0].variant, sc.pursuers[0].start) == (3.0, "pure", "los")
    assert sc.evader.u_max == 2 * math.pi  # the preset's unset u_max gives way to the kind's
    assert aacas.engines.choose("auto", aacas.build_setup(sc)).engine == "numba"
    # The preset's pursuer switched to PN by path takes PN's bound too; an explicit one stays.
    assert aacas.preset("paper-v1").with_values({"pursuer.kind": "pn"}).pursuers[0].u_max == (
        PN_U_MAX
    )
    v2 = aacas.preset("paper-v2").with_values({"evader.kind": "straight"})
    assert v2.evader.u_max == 2.0 and "variant" not in type(v2.evader).model_fields
    # Unbounded is allowed, and runs on numpy, saying why.
    free = aacas.build_setup(sc.with_values({"pursuer.u_max": None}))
    choice = aacas.engines.choose("auto", free)
    assert choice.engine == "numpy" and "u_max * dt < pi" in (choice.reason or "")


@pytest.mark.parametrize(
    ("data", "needle"),
    [
        ({"pursuers": [{"kind": "pn", "N": 0.0}]}, "pursuers[0].N = 0.0"),
        ({"pursuers": [{"kind": "pn", "variant": "augmented"}]}, "pursuers[0].variant"),
        ({"pursuers": [{"kind": "pn", "start": "lead"}]}, "pursuers[0].start"),
        ({"pursuers": [{"kind": "collision_course", "N": 3.0}]}, "pursuers[0].N"),
        ({"evader": {"kind": "straight", "radius": 3.0}}, "evader.radius"),
    ],
)
def test_bad_fields_name_the_field(data: dict[str, Any], needle: str) -> None:
    with pytest.raises(aacas.ConfigError, match=re.escape(needle)):
        scenario(data)


def test_variant_and_start_vary_per_episode() -> None:
    # The variant and the start are flags per episode: one batch runs both, and each
    # row is the run of its own scenario.
    sc = straight_game({"kind": "pn", "speed": 6.0})
    over = {
        "pursuer.x": np.array([10.0, 10.0, 12.0, 12.0]),
        "pursuer.y": np.array([-8.0, -8.0, 6.0, 6.0]),
        "pursuer.variant": np.array(["pure", "true", "pure", "true"], dtype=object),
        "pursuer.start": np.array(["los", "collision", "collision", "los"], dtype=object),
    }
    both = aacas.simulate(aacas.build_setup(sc, over), engine="numba")
    for i in range(4):
        one = sc.with_values({k: v[i] for k, v in over.items()})
        alone = aacas.simulate(aacas.build_setup(one), engine="numba")
        assert alone.steps[0] == both.steps[i]
        assert alone.min_separation[0] == both.min_separation[i]
        assert alone.pursuers[0].x[0] == both.pursuers[0].x[i]
    assert len(set(both.pursuers[0].x.tolist())) == 4  # four different pursuits


def test_a_new_kinds_own_fields_can_be_set_with_it(
    tmp_path: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    # One set of values may choose a kind and then set its own fields, from Python
    # and on the command line, where a bad value is one line and exit status 2.
    sc = aacas.preset("paper-v1").with_values({"pursuer.kind": "pn", "pursuer.N": 4.0})
    assert (sc.pursuers[0].kind, sc.pursuers[0].N, sc.pursuers[0].start) == ("pn", 4.0, "los")
    from typer.testing import CliRunner

    from aacas.cli import app

    monkeypatch.chdir(tmp_path)
    r = CliRunner().invoke(app, ["simulate", "--set", "pursuer.kind=pn", "--set", "pursuer.N=0"])
    assert r.exit_code == 2
    assert r.output.strip() == "error: pursuers[0].N = 0: Input should be greater than 0"
    assert not list(tmp_path.iterdir())

"""The evader's noisy sensor and Dryden turbulence, on both engines."""

from __future__ import annotations

import math
import os
from typing import Any

import numba as nb
import numpy as np
import pytest
import scipy.linalg

import aacas
from aacas.components.base import episode_keys
from aacas.components.disturbances.base import GustView
from aacas.components.disturbances.dryden import _lateral, dryden_parameters, lateral
from aacas.components.sensors.base import FAR, EvaderSensor, Truth
from aacas.components.sensors.noisy import TRACKERS, sense_row
from aacas.engines.compiled import _build
from aacas.scenario.build import build_setup
from aacas.scenario.fields import scenario_fields
from aacas.scenario.models import Scenario
from aacas.scenario.presets import preset
from aacas.studies.experiments import position_test
from aacas.sweeps.sweep import SweepConfig, run_sweep

ENGINES = ["numpy", "numba"]
FLIGHT = {"evader": {"sensor": {"preset": "flight"}}}
TURB = {"turbulence": {"w20": 7.72, "altitude": 10.0}}


def _with(base: Scenario, data: dict[str, Any]) -> Scenario:
    return Scenario.from_dict(data, base)


def _random_starts(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {"pursuer.x": rng.uniform(-5.0, 25.0, n), "pursuer.y": rng.uniform(-15.0, 15.0, n)}


# ---- configs --------------------------------------------------------------------------------
def test_flight_preset_fills_the_flight_values_and_fields_override_them() -> None:
    s = Scenario.from_dict({"evader": {"sensor": {"preset": "flight", "sigma": 0.1}}}).evader
    assert s.sensor is not None
    assert (s.sensor.sigma, s.sensor.p_detect, s.sensor.range, s.sensor.rate) == (
        0.1,
        0.9,
        10.0,
        10.0,
    )
    assert s.sensor.latency == 0.0
    setup = build_setup(Scenario.from_dict({"evader": {"sensor": s.sensor.model_dump()}}), n=3)
    assert setup.sensor is not None
    assert (setup.sensor.params["period"] == 10).all()
    assert dict(setup.sensor.static)["latency"] == 0


def test_absent_sensor_and_turbulence_dump_as_before_and_round_trip() -> None:
    dump = preset("paper-v1").model_dump()
    assert "turbulence" not in dump and "sensor" not in dump["evader"]
    sc = _with(preset("paper-v1"), {**FLIGHT, **TURB})
    again = Scenario.from_dict(sc.model_dump())
    assert again == sc
    assert "evader.sensor.sigma" in [f.path for f in scenario_fields(sc)]


@pytest.mark.parametrize(
    ("data", "field"),
    [
        ({"evader": {"sensor": {"sigma": -1.0}}}, "evader.sensor.sigma"),
        ({"evader": {"sensor": {"p_detect": 1.5}}}, "evader.sensor.p_detect"),
        ({"evader": {"sensor": {"tracker": "ekf"}}}, "evader.sensor.tracker"),
        ({"evader": {"sensor": {"bogus": 1.0}}}, "evader.sensor.bogus"),
        ({"turbulence": {"kind": "von_karman"}}, "turbulence.kind"),
        ({"turbulence": {"altitude": 1000.0}}, "turbulence.altitude"),
    ],
)
def test_bad_sensor_or_turbulence_fields_are_config_errors_naming_them(
    data: dict[str, Any], field: str
) -> None:
    with pytest.raises(aacas.ConfigError, match=field.replace(".", r"\.")):
        Scenario.from_dict(data)


def test_kernel_text_has_no_sensor_or_turbulence_when_they_are_off() -> None:
    src = _build(build_setup(preset("paper-v1"), n=2))[0]
    assert "S_ROW" not in src and "gust" not in src and "aacas.components.sensors" not in src
    on = _build(build_setup(_with(preset("paper-v1"), {**FLIGHT, **TURB}), n=2))[0]
    assert "noisy_row as S_ROW" in on and "move_gust" in on


# ---- perfect sensing is the truth, bit for bit -------------------------------------------------
PERFECT = [
    {"sigma": 0.0},
    {"sigma": 0.0, "p_detect": 1.0, "latency": 0.0, "rate": 100.0, "tracker": "none"},
]


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("sensor", PERFECT)
def test_a_perfect_sensor_reproduces_the_position_test_bit_for_bit(
    engine: str, sensor: dict[str, Any]
) -> None:
    n = 50 if engine == "numba" else 20
    cfg = position_test(n=n)
    sensed = SweepConfig(
        name="position",
        scenario=_with(cfg.scenario, {"evader": {"sensor": sensor}}),
        axes=cfg.axes,
    )
    a = run_sweep(cfg, engine=engine)
    b = run_sweep(sensed, engine=engine)
    for var in ("outcome", "steps", "min_separation", "end_time"):
        assert np.array_equal(a[var].values, b[var].values, equal_nan=True), var
    assert (a["outcome"].values == 0).any() and (a["outcome"].values != 0).any()


# ---- the sensor's statistics -------------------------------------------------------------------
Arrays = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _truth(n: int, k: int, t: float) -> Arrays:
    """A constant-velocity target per episode: x = 3 + 2 t, y = -1 - 1.5 t."""
    x = np.full((n, k), 3.0 + 2.0 * t)
    y = np.full((n, k), -1.0 - 1.5 * t)
    return x, y, np.full((n, k), 2.0), np.full((n, k), -1.5), np.full((n, k), 2.5), np.hypot(x, y)


def _sensor(n: int, **fields: Any) -> EvaderSensor:
    setup = build_setup(Scenario.from_dict({"evader": {"sensor": fields}}), n=n)
    assert setup.sensor is not None and setup.dt == 0.01
    return setup.sensor  # type: ignore[no-any-return]


def _track(
    setup: EvaderSensor, n: int, steps: int, seed: int = 1
) -> tuple[dict[str, np.ndarray], list[Any]]:
    state = setup.memory(n, 1)
    key = episode_keys(seed, np.arange(n))
    out = []
    for k in range(steps):
        truth = Truth(*_truth(n, 1, 0.01 * k), key, np.full(n, k), 0.01)
        est = setup.observe(truth, state)
        out.append(tuple(a.copy() for a in est))
    return state, out


def test_measurement_noise_has_std_sigma_and_mean_zero() -> None:
    n = 100_000
    setup = _sensor(n, sigma=0.3, tracker="none")
    _, out = _track(setup, n, 1)
    x, y, _, _, _ = out[0]
    tx, ty, *_ = _truth(n, 1, 0.0)
    for err in ((x - tx)[:, 0], (y - ty)[:, 0]):
        assert abs(err.std() / 0.3 - 1.0) < 0.015  # std error of the std: 0.2 %
        assert abs(err.mean()) < 4 * 0.3 / math.sqrt(n)
    assert abs(np.corrcoef((x - tx)[:, 0], (y - ty)[:, 0])[0, 1]) < 0.02


def test_detection_probability_range_frames_and_latency() -> None:
    n = 20_000
    st, out = _track(_sensor(n, p_detect=0.7), n, 1)
    assert abs(st["track"].mean() - 0.7) < 4 * math.sqrt(0.21 / n)
    # Undetected: far away, still.
    miss = st["track"][:, 0] == 0
    assert (out[0][0][miss] == FAR).all() and (out[0][2][miss] == 0.0).all()
    # Out of range: never detected.
    st, _ = _track(_sensor(50, range=1.0), 50, 30)
    assert (st["track"] == 0).all()
    # 10 Hz at dt 0.01: the estimate changes at frames only; with latency 0.05 s it is the
    # truth five steps old, coasted at the reported velocity.
    _, out = _track(_sensor(4, rate=10.0, latency=0.05), 4, 40)
    xs = np.array([o[0][0, 0] for o in out])
    assert (xs[:5] == FAR).all()
    for k in range(5, 40):
        frame = (k // 10) * 10
        if frame < 5:
            continue
        exact = 3.0 + 2.0 * 0.01 * (frame - 5)
        assert xs[k] == pytest.approx(exact + 2.0 * 0.01 * (k - frame), abs=1e-12)


@pytest.mark.parametrize("tracker", ["alpha_beta", "kalman"])
def test_trackers_converge_to_a_constant_velocity_targets_velocity(tracker: str) -> None:
    # Noiseless: the estimate converges to the true velocity.
    _, out = _track(_sensor(1, tracker=tracker, rate=10.0), 1, 1500)
    vx, vy = out[-1][2][0, 0], out[-1][3][0, 0]
    assert (vx, vy) == (pytest.approx(2.0, abs=1e-6), pytest.approx(-1.5, abs=1e-6))
    assert out[-1][4][0, 0] == pytest.approx(2.5, abs=1e-6)
    assert out[-1][0][0, 0] == pytest.approx(3.0 + 2.0 * 0.01 * 1499, abs=1e-5)
    # Flight noise: unbiased over episodes, and far better than differenced positions
    # (sqrt(2) sigma / T = 4.2 m/s).
    n = 4000
    _, out = _track(_sensor(n, preset="flight", tracker=tracker, p_detect=1.0, range=1e3), n, 1500)
    err = out[-1][2][:, 0] - 2.0
    assert abs(err.mean()) < 4 * err.std() / math.sqrt(n)
    assert err.std() < 1.5


@nb.njit
def _compiled_track(sv, key, tracker, n_steps, dt, out):  # type: ignore[no-untyped-def]
    # The kernel's sense_row on one row: fields 0-7 the sensor's columns, 8-16 the estimate.
    s = np.zeros(17)
    s[:8] = sv
    s[8] = 1e9
    s[9] = 1e9
    S = (0, 1, 2, 3, 4, 5, 6, 7)
    E = (8, 9, 10, 11, 12, 13, 14, 15, 16)
    for k in range(n_steps):
        t = 0.01 * k
        tx = 3.0 + 2.0 * t
        ty = -1.0 - 1.5 * t
        per = int(s[3])
        frame = k % per == 0
        sense_row(s, 0, key, k, frame, dt, 1024, tracker, S, E, tx, ty, 2.0, -1.5, 2.5,
                  math.hypot(tx, ty))  # fmt: skip
        out[k, 0] = s[8]
        out[k, 1] = s[9]
        out[k, 2] = s[10]
        out[k, 3] = s[11]
        out[k, 4] = s[12]


@pytest.mark.parametrize("tracker", TRACKERS)
def test_the_compiled_sensor_row_gives_the_numpy_estimates(tracker: str) -> None:
    setup = _sensor(1, preset="flight", tracker=tracker, range=1e3)
    _, out = _track(setup, 1, 300, seed=5)
    sv = np.array(
        [
            setup.params[c][0]
            for c in ("sigma", "range", "p_detect", "period", "alpha", "beta", "q", "v0")
        ],
        dtype=float,
    )
    got = np.zeros((300, 5))
    key = int(episode_keys(5, np.arange(1)).view(np.int64)[0])
    _compiled_track(sv, key, TRACKERS.index(tracker), 300, 0.01, got)
    want = np.array([[o[c][0, 0] for c in range(5)] for o in out])
    # The same operations; Box-Muller's log and cos may differ in the last bit.
    assert np.allclose(got, want, rtol=1e-12, atol=1e-12)


# ---- engines ------------------------------------------------------------------------------------
CASES = [
    FLIGHT,
    {"evader": {"sensor": {"preset": "flight", "tracker": "alpha_beta", "latency": 0.05}}},
    {"evader": {"sensor": {"preset": "flight", "tracker": "none"}}},
    TURB,
    {**TURB, **FLIGHT, "wind_x": 1.0},
    {  # two pursuers and a scripted obstacle, all sensed with latency, all in gusts
        "evader": {"sensor": {"preset": "flight", "latency": 0.03}},
        "turbulence": {},
        "pursuers": [{}, {"kind": "pure_pursuit", "x": 20.0, "y": 8.0}],
        "obstacles": [{"coeffs_x": [15.0, -1.0, 0.01], "coeffs_y": [-3.0, 0.5, 0.0]}],
    },
]


@pytest.mark.parametrize("case", CASES)
def test_numpy_and_compiled_agree_with_noise_and_turbulence(case: dict[str, Any]) -> None:
    sc = _with(preset("paper-v1", evader__variant="both"), case)
    setup = build_setup(sc, _random_starts(300), n=300)
    a = aacas.simulate(setup, engine="numpy")
    b = aacas.simulate(setup, engine="numba")
    assert (a.outcome == b.outcome).mean() >= 0.99
    assert (a.steps == b.steps).mean() >= 0.98
    assert np.median(np.abs(a.min_separation - b.min_separation)) < 1e-9
    calm = aacas.simulate(build_setup(preset("paper-v1", evader__variant="both"),
                                      _random_starts(300), n=300), engine="numba")  # fmt: skip
    assert not np.array_equal(calm.min_separation, b.min_separation)


@pytest.mark.parametrize("engine", ENGINES)
def test_an_episode_alone_gives_the_bits_it_gives_in_a_batch(engine: str) -> None:
    sc = _with(preset("paper-v1", evader__variant="both"), {**FLIGHT, **TURB})
    starts = _random_starts(64, seed=3)
    batch = aacas.simulate(build_setup(sc, starts, n=64), engine=engine)
    for i in (0, 17, 63):
        one = {k: v[i : i + 1] for k, v in starts.items()}
        alone = aacas.simulate(build_setup(sc, one, n=1, episodes=np.array([i])), engine=engine)
        assert alone.outcome[0] == batch.outcome[i]
        assert alone.steps[0] == batch.steps[i]
        assert alone.min_separation[0] == batch.min_separation[i]


# ---- Dryden turbulence ------------------------------------------------------------------------
def test_dryden_low_altitude_parameters() -> None:
    sigma_u, sigma_v, lu, lv = dryden_parameters(15.0, 100.0 * 0.3048)
    base = 0.177 + 0.000823 * 100.0
    assert sigma_u == pytest.approx(1.5 / base**0.4) and sigma_v == sigma_u
    assert lu == pytest.approx(100.0 / base**1.2 * 0.3048) and lv == lu


@pytest.mark.parametrize("h", [1e-3, 0.1, 3.0])
def test_lateral_discretisation_is_exact(h: float) -> None:
    # Against scipy's matrix exponential and Van Loan's method, in the unscaled states.
    tau, dt = 2.0, 2.0 * h
    f11, f12, f21, f22, l11, l21, l22 = (float(a) for a in _lateral(np.array(tau), dt))
    F = np.array([[0.0, 1.0], [-1 / tau**2, -2 / tau]])
    D = np.diag([tau**1.5 / 2, tau**0.5 / 2])
    phi = np.linalg.inv(D) @ scipy.linalg.expm(F * dt) @ D
    assert np.allclose([[f11, f12], [f21, f22]], phi, rtol=1e-12, atol=1e-14)
    G = np.array([[0.0], [1.0]])
    M = scipy.linalg.expm(np.block([[-F, G @ G.T], [np.zeros((2, 2)), F.T]]) * dt)
    Q = M[2:, 2:].T @ M[:2, 2:]
    Qz = np.linalg.inv(D) @ Q @ np.linalg.inv(D)
    L = np.array([[l11, 0.0], [l21, l22]])
    assert np.allclose(L @ L.T, Qz, rtol=1e-9, atol=1e-15)
    # Stationary: Phi Phi^T + Q = I (unit-variance states).
    assert np.allclose(phi @ phi.T + L @ L.T, np.eye(2), atol=1e-12)


def _gust_run(n: int, steps: int, speed: float = 4.0) -> tuple[np.ndarray, np.ndarray, Any]:
    # The evader's gusts (aircraft 0) in episodes of the given airspeed.
    sc = _with(preset("paper-v1"), {**TURB, "evader": {"speed": speed}})
    turb = build_setup(sc, n=n, episodes=np.arange(n)).turbulence
    assert turb is not None
    key = episode_keys(7, np.arange(n))
    st = turb.memory(key)
    u = np.empty((steps, n))
    v = np.empty((steps, n))
    for k in range(steps):
        u[k] = st["u"][:, 0]
        v[k] = lateral(turb.params, st, 0)
        view = GustView(np.zeros(n), key, np.full(n, k), 0.01, ())
        turb.advance(view, st)
    return u, v, turb


def test_dryden_gusts_have_the_mil_spec_variances_and_autocorrelations() -> None:
    # Every time slice is an independent sample over episodes (stationary start):
    # 20,000 episodes give the variance to about 1 % (std error); we allow 5 %.
    n, speed = 20_000, 20.0
    sigma, _, length, _ = dryden_parameters(7.72, 10.0)
    tau = length / speed  # 3.4 s
    lags = [0, 170, 340, 680]  # 0, 0.5, 1, 2 tau
    u, v, _ = _gust_run(n, lags[-1] + 1, speed)
    for k in (0, lags[-1]):
        assert u[k].var() == pytest.approx(sigma**2, rel=0.05)
        assert v[k].var() == pytest.approx(sigma**2, rel=0.05)
    for m in lags[1:]:
        t = m * 0.01 / tau
        ru = np.mean(u[0] * u[m]) / sigma**2
        rv = np.mean(v[0] * v[m]) / sigma**2
        assert ru == pytest.approx(math.exp(-t), abs=0.03)  # exp(-V tau / L_u)
        assert rv == pytest.approx((1 - t / 2) * math.exp(-t), abs=0.03)  # Dryden lateral
    # Different agents and episodes are uncorrelated.
    assert abs(np.corrcoef(u[0], v[0])[0, 1]) < 0.03


def test_turbulence_moves_the_aircraft_by_the_integrated_lateral_gust() -> None:
    # A straight-flying evader heading +x drifts in y by the integral of its lateral gust:
    # var = 2 int_0^T (T - s) R_v(s) ds, R_v(s) = sigma^2 (1 - s / (2 tau)) exp(-s / tau).
    calm_data = {
        "t_max": 5.0,
        "evader": {"kind": "straight", "goal_x": 1e5},
        "pursuer": {"x": 80.0, "y": 80.0},
    }
    sigma, _, length, _ = dryden_parameters(7.72, 10.0)
    tau, horizon = length / 4.0, 5.0
    s = np.linspace(0.0, horizon, 20001)
    r = sigma**2 * (1 - s / (2 * tau)) * np.exp(-s / tau)
    f = (horizon - s) * r
    expected = math.sqrt(2 * float(np.sum((f[1:] + f[:-1]) / 2) * (s[1] - s[0])))
    n = 400
    for engine in ENGINES:
        calm = aacas.simulate(build_setup(Scenario.from_dict(calm_data), n=n), engine=engine)
        gusty = aacas.simulate(build_setup(Scenario.from_dict({**calm_data, **TURB}), n=n),
                               engine=engine)  # fmt: skip
        drift = gusty.evader.y - calm.evader.y
        assert drift.std() == pytest.approx(expected, rel=0.15)  # std error about 3.5 %


# ---- uniform wind -------------------------------------------------------------------------------
def _windy_pair(evader: dict[str, Any], engine: str, n: int = 40) -> list[Any]:
    rng = np.random.default_rng(4)
    starts = {"pursuer.x": rng.uniform(6.0, 12.0, n), "pursuer.y": rng.uniform(-5.0, 5.0, n)}
    out = []
    for wind in ((0.0, 0.0), (1.5, -0.7)):
        sc = Scenario.from_dict(
            {
                "t_max": 2.0,
                "wind_x": wind[0],
                "wind_y": wind[1],
                "evader": {"goal_x": 1e5, **evader},
                "pursuer": {"kind": "turn_sequence", "rates": [1.0, -1.0], "segment": 0.5},
            }
        )
        out.append(aacas.simulate(build_setup(sc, starts, n=n), engine=engine))
    calm, windy = out
    assert (calm.outcome == windy.outcome).all()
    assert np.median(np.abs(windy.evader.x - calm.evader.x)) > 0.5  # the wind carried them
    return out


def _gaps(out: list[Any]) -> np.ndarray:
    calm, windy = out
    rel = [o.pursuers[0].x - o.evader.x for o in out]
    return np.maximum(np.abs(calm.min_separation - windy.min_separation), np.abs(rel[0] - rel[1]))


@pytest.mark.parametrize(
    ("engine", "evader"),
    [
        ("numpy", {"kind": "examples.turn_away:TurnAway", "radius": 1e3}),
        ("numpy", {"kind": "straight"}),
        ("numba", {"kind": "straight"}),
    ],
)
def test_a_uniform_wind_leaves_a_relative_state_game_unchanged(
    engine: str, evader: dict[str, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.syspath_prepend(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    # turn_away with a huge radius always heads straight away from the pursuer (relative
    # positions only); the scripted pursuer reads nothing. A constant wind carries both
    # alike: the relative tracks and the separations agree to rounding. (A pursuer that
    # reads the evader's position is not invariant in this engine order: it sees the
    # evader after its wind-carried move and itself before its own, an offset of wind dt.)
    out = _windy_pair(evader, engine)
    assert (out[0].steps == out[1].steps).all()
    assert _gaps(out).max() < 1e-9

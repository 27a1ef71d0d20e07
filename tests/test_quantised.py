"""The quantised, biased position sensor (``evader.sensor.kind = "quantised"``).

Its estimate has a closed form: ``q floor((x + b) / q + 1/2)`` per axis, exact
velocities, within range; out of range a tracked obstacle coasts and an untracked one
stays at FAR. Both engines run the same operations.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import aacas
from aacas.components.base import episode_keys
from aacas.components.sensors.base import FAR, EvaderSensor, Truth
from aacas.components.sensors.quantised import Quantised, quantised_row
from aacas.scenario.build import build_setup
from aacas.scenario.fields import scenario_fields
from aacas.scenario.models import Scenario
from aacas.scenario.presets import preset
from aacas.testing import check_component


def _sensor(n: int, **fields: object) -> EvaderSensor:
    sc = Scenario.from_dict({"evader": {"sensor": {"kind": "quantised", **fields}}})
    setup = build_setup(sc, n=n)
    assert setup.sensor is not None
    return setup.sensor  # type: ignore[no-any-return]


def _truth(x: np.ndarray, y: np.ndarray, d: np.ndarray, step: int = 0) -> Truth:
    n = x.shape[0]
    vx, vy = np.full_like(x, 1.5), np.full_like(x, -0.5)
    return Truth(x, y, vx, vy, np.hypot(vx, vy), d, episode_keys(0, np.arange(n)),
                 np.full(n, step), 0.01)  # fmt: skip


@settings(max_examples=60, deadline=None)
@given(
    q=st.floats(0.01, 20.0),
    bx=st.floats(-5.0, 5.0),
    by=st.floats(-5.0, 5.0),
    seed=st.integers(0, 2**16),
)
def test_reports_lie_on_the_grid_within_half_a_step_of_the_biased_truth(
    q: float, bx: float, by: float, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    x, y = rng.uniform(-300.0, 300.0, (2, 64, 2))
    sensor = _sensor(64, resolution=q, bias_x=bx, bias_y=by)
    ex, ey, vx, vy, speed = sensor.observe(_truth(x, y, np.hypot(x, y)), sensor.memory(64, 2))
    for est, true, b in ((ex, x, bx), (ey, y, by)):
        err = est - (true + b)
        assert (np.abs(err) <= q / 2 * (1 + 1e-12) + 1e-9).all()
        cells = est / q
        assert np.allclose(cells, np.round(cells), rtol=0, atol=1e-6)
    assert (vx == 1.5).all() and (vy == -0.5).all()
    assert np.array_equal(speed, np.hypot(1.5, -0.5) * np.ones_like(speed))


def test_out_of_range_an_obstacle_is_far_until_seen_then_coasts() -> None:
    sensor = _sensor(1, resolution=1.0, range=10.0)
    mem = sensor.memory(1, 1)
    far = _truth(np.array([[30.0]]), np.array([[0.0]]), np.array([[30.0]]))
    ex, ey, vx, *_ = sensor.observe(far, mem)
    assert (ex[0, 0], ey[0, 0], vx[0, 0]) == (FAR, FAR, 0.0)
    near = _truth(np.array([[4.4]]), np.array([[-2.6]]), np.array([[5.0]]))
    ex, ey, *_ = sensor.observe(near, mem)
    assert (ex[0, 0], ey[0, 0]) == (4.0, -3.0)
    for k in range(1, 4):  # out of range again: coasts at the last report's velocity
        ex, ey, *_ = sensor.observe(far, mem)
        assert ex[0, 0] == pytest.approx(4.0 + 1.5 * 0.01 * k, abs=1e-12)
        assert ey[0, 0] == pytest.approx(-3.0 - 0.5 * 0.01 * k, abs=1e-12)


@nb.njit
def _rows(P, x, y, d, out):  # type: ignore[no-untyped-def]
    # One working row: fields 0-3 the parameters, 4-9 the memory (FAR, FAR, 0, ...).
    s = np.zeros(10)
    s[:4] = P
    s[4] = 1e9
    s[5] = 1e9
    M = (4, 5, 6, 7, 8, 9)
    for k in range(len(x)):
        out[k] = quantised_row(s, 0, 0, k, 0.01, 1, 1024, (0, 1, 2, 3), M, x[k], y[k],
                               1.5, -0.5, 1.25, d[k])  # fmt: skip


def test_the_compiled_row_gives_the_numpy_estimates_exactly() -> None:
    rng = np.random.default_rng(3)
    n = 400
    x, y = rng.uniform(-40.0, 40.0, (2, n))
    d = rng.uniform(0.0, 20.0, n)  # in range (<= 12 m) about 60 % of the steps
    sensor = _sensor(1, resolution=0.7, bias_x=0.2, bias_y=-1.1, range=12.0)
    mem = sensor.memory(1, 1)
    want = np.zeros((n, 5))
    for k in range(n):
        t = Truth(x[k : k + 1, None], y[k : k + 1, None], np.full((1, 1), 1.5),
                  np.full((1, 1), -0.5), np.full((1, 1), 1.25), d[k : k + 1, None],
                  episode_keys(0, np.arange(1)), np.full(1, k), 0.01)  # fmt: skip
        want[k] = [a[0, 0] for a in sensor.observe(t, mem)]
    got = np.zeros((n, 5))
    _rows(np.array([0.7, 0.2, -1.1, 12.0]), x, y, d, got)
    assert np.array_equal(got, want)


def test_its_fields_are_per_episode_and_one_batch_equals_separate_batches() -> None:
    base = preset("paper-v1", evader__variant="both")
    sc = Scenario.from_dict({"evader": {"sensor": {"kind": "quantised"}}}, base)
    specs = {s.path: s for s in scenario_fields(sc)}
    assert specs["evader.sensor.resolution"].per_episode
    assert not specs["evader.sensor.kind"].per_episode
    rng = np.random.default_rng(1)
    n = 40
    px, py = rng.uniform(0.0, 20.0, n), rng.uniform(-10.0, 10.0, n)
    q = np.where(np.arange(n) % 2 == 0, 0.25, 4.0)
    mixed = aacas.simulate(
        build_setup(sc, {"pursuer.x": px, "pursuer.y": py, "evader.sensor.resolution": q}),
        engine="numpy",
    )
    for value in (0.25, 4.0):
        rows = np.flatnonzero(q == value)
        alone = aacas.simulate(
            build_setup(
                sc.with_values({"evader.sensor.resolution": value}),
                {"pursuer.x": px[rows], "pursuer.y": py[rows]},
            ),
            engine="numpy",
        )
        assert np.array_equal(alone.outcome, mixed.outcome[rows])
        assert np.array_equal(alone.min_separation, mixed.min_separation[rows])
    # A 4 m grid is coarse enough to change some episodes of the paper's game.
    exact = aacas.simulate(build_setup(base, {"pursuer.x": px, "pursuer.y": py}), engine="numpy")
    assert not np.array_equal(exact.min_separation, mixed.min_separation)


def test_it_passes_check_component_on_both_engines() -> None:
    report = check_component(Quantised, episodes=48, overrides={"evader.sensor.resolution": 0.5})
    assert not report.problems
    assert report.engines == ["numpy", "numba"]
    assert math.isinf(Scenario.from_dict({"evader": {"sensor": {"kind": "quantised"}}})
                      .evader.sensor.range)  # type: ignore[union-attr]  # fmt: skip

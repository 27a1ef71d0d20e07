"""Property tests (hypothesis): invariants that hold for any scenario."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import aacas
from aacas.engines.game import record

scenarios = st.fixed_dictionaries(
    {
        "evader.variant": st.sampled_from(aacas.scenario.models.VARIANTS),
        "evader.heading": st.floats(-1.5, 1.5),
        "evader.speed": st.floats(1.0, 10.0),
        "evader.goal_y": st.floats(-8.0, 8.0),
        "pursuer.x": st.floats(-5.0, 25.0),
        # Off the goal line: exactly on it the orbit rule's tie-break (w = +1 at a
        # predicted lateral offset of 0) is not mirror symmetric.
        "pursuer.y": st.one_of(st.floats(-12.0, -0.05), st.floats(0.05, 12.0)),
        "pursuer.speed": st.floats(1.0, 10.0),
        "pursuer.lead": st.floats(0.0, 1.0),
    }
)
SETTINGS = settings(
    max_examples=40,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)


def _mirror(values: dict) -> dict:
    out = dict(values)
    for key in ("evader.heading", "evader.goal_y", "pursuer.y"):
        out[key] = -values[key]
    return out


@SETTINGS
@given(scenarios)
def test_mirror_image_has_the_same_outcome(values: dict) -> None:
    base = aacas.preset("paper-v1")
    a = aacas.simulate(aacas.build_setup(base.with_values(values)))
    b = aacas.simulate(aacas.build_setup(base.with_values(_mirror(values))))
    assert a.outcome[0] == b.outcome[0] and a.steps[0] == b.steps[0]
    assert abs(a.evader.y[0] + b.evader.y[0]) < 1e-6


@SETTINGS
@given(scenarios, st.sampled_from([None, 0.5, 2.0]))
def test_trajectories_are_finite_wrapped_and_move_at_constant_speed(
    values: dict, u_max: float | None
) -> None:
    sc = aacas.preset("paper-v1").with_values({**values, "evader.u_max": u_max})
    out, traj = record(aacas.build_setup(sc))
    n = int(out.steps[0])
    for agent in (traj.evader, traj.pursuer):
        assert agent is not None
        x, y, h = agent.x[: n + 1, 0], agent.y[: n + 1, 0], agent.heading[: n + 1, 0]
        assert np.isfinite(x).all() and np.isfinite(y).all()
        assert ((h >= -math.pi) & (h < math.pi)).all()
        step = np.hypot(np.diff(x), np.diff(y))
        assert np.allclose(step, agent.speed[0, 0] * sc.dt, rtol=1e-9)
    if u_max is not None:
        turn = np.diff(np.unwrap(traj.evader.heading[: n + 1, 0]))
        assert np.all(np.abs(turn) <= u_max * sc.dt * (1 + 1e-9))
    assert out.min_separation[0] <= 1e-12 + np.hypot(
        traj.evader.x[n, 0] - traj.pursuer.x[n, 0], traj.evader.y[n, 0] - traj.pursuer.y[n, 0]
    )

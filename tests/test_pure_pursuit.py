"""Pure pursuit: the lead-point pursuer with lead 0, on both engines."""

from __future__ import annotations

import numpy as np
import pytest

import aacas


def _setup(kind: str, lead: float | None = None) -> aacas.GameSetup:
    pursuer = {"kind": kind} if lead is None else {"kind": kind, "lead": lead}
    sc = aacas.Scenario.from_dict(
        {"evader": {"variant": "both"}, "pursuers": [pursuer]}, base=aacas.preset("paper-v1")
    )
    xs, ys = np.meshgrid(np.linspace(0, 20, 15), np.linspace(-10, 10, 15), indexing="ij")
    return aacas.build_setup(sc, {"pursuer.x": xs.ravel(), "pursuer.y": ys.ravel()})


@pytest.mark.parametrize("engine", ["numpy", "numba"])
def test_pure_pursuit_is_the_lead_point_with_lead_zero_bit_for_bit(engine: str) -> None:
    assert aacas.engines.resolve("auto", _setup("pure_pursuit")) == "numba"
    a = aacas.simulate(_setup("pure_pursuit"), engine=engine)
    b = aacas.simulate(_setup("lead_point", lead=0.0), engine=engine)
    for name in ("outcome", "steps", "min_separation", "collided_with"):
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), name
    assert a.pursuers[0].x.tobytes() == b.pursuers[0].x.tobytes()
    # ... and not the paper's pursuer: an engine that ran lead_point would fail here.
    paper = aacas.simulate(_setup("lead_point"), engine=engine)
    assert not np.array_equal(a.outcome, paper.outcome)


def test_engines_agree_and_the_start_heading_points_at_the_evader() -> None:
    setup = _setup("pure_pursuit")
    p, e = setup.pursuers[0].state, setup.evader.state
    np.testing.assert_allclose(p.heading, np.arctan2(e.y - p.y, e.x - p.x))
    a = aacas.simulate(setup, engine="numba")
    b = aacas.simulate(setup, engine="numpy")
    assert np.array_equal(a.outcome, b.outcome) and np.array_equal(a.steps, b.steps)
    np.testing.assert_allclose(a.min_separation, b.min_separation, atol=1e-7)


def test_aim_lead_starts_any_kind_at_the_papers_start_heading() -> None:
    paper = _setup("lead_point")
    sc = aacas.Scenario.from_dict(
        {"evader": {"variant": "both"}, "pursuers": [{"kind": "pure_pursuit", "aim_lead": 0.5}]},
        base=aacas.preset("paper-v1"),
    )
    xs, ys = np.meshgrid(np.linspace(0, 20, 15), np.linspace(-10, 10, 15), indexing="ij")
    setup = aacas.build_setup(sc, {"pursuer.x": xs.ravel(), "pursuer.y": ys.ravel()})
    own = _setup("pure_pursuit").pursuers[0].state.heading
    got = setup.pursuers[0].state.heading
    assert got.tobytes() == paper.pursuers[0].state.heading.tobytes()
    assert not np.allclose(got, own)
    # An explicit heading wins over aim_lead; per episode, None keeps the kind's own aim.
    fixed = aacas.build_setup(sc.with_values({"pursuer.heading": 1.0}), n=3)
    np.testing.assert_array_equal(fixed.pursuers[0].state.heading, 1.0)
    mixed = aacas.build_setup(
        sc,
        {
            "pursuer.x": xs.ravel()[:2],
            "pursuer.y": ys.ravel()[:2],
            "pursuer.aim_lead": np.array([0.5, None], dtype=object),
        },
    )
    assert mixed.pursuers[0].state.heading[0] == got[0]
    assert mixed.pursuers[0].state.heading[1] == own[1]

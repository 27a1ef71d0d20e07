"""Encounter distributions: the CPA placement, the densities, and the engine's margins."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from aacas.core.errors import ConfigError
from aacas.scenario.models import Scenario
from aacas.studies.estimate.encounter import PRESETS, Encounter
from aacas.studies.estimate.problem import EncounterProblem

STRAIGHT = {
    "collision_check": "swept",
    "evader": {"kind": "straight"},
    "pursuers": [{"kind": "turn_sequence", "rates": [0.0]}],
}


def _geometry(**fixed: object) -> dict[str, object]:
    base: dict[str, object] = {
        "t_cpa": {"dist": "uniform", "low": 0.5, "high": 4.0},
        "miss_distance": {"dist": "normal", "mean": 0.0, "std": 6.0},
        "relative_heading": {"dist": "uniform", "low": -math.pi, "high": math.pi},
        "intruder_speed": {"dist": "lognormal", "median": 4.0, "sigma": 0.3},
    }
    return {**base, **fixed}


def test_the_cpa_geometry_places_the_closest_approach_where_it_says() -> None:
    """Straight lines from the placed starts pass at |miss| at t_cpa (closed form)."""
    sc = Scenario.from_dict({"evader": {"x": 1.0, "y": -2.0, "heading": 0.7, "speed": 3.0}})
    enc = Encounter.from_table({"variables": _geometry()})
    z = np.random.default_rng(1).standard_normal((500, enc.dim))
    vals = enc.values(z)
    over = enc.overrides(sc, z)
    e0 = np.array([1.0, -2.0])
    ve = 3.0 * np.array([math.cos(0.7), math.sin(0.7)])
    for k in range(len(z)):
        hi = float(over["pursuers[0].heading"][k])
        vi = float(over["pursuers[0].speed"][k]) * np.array([math.cos(hi), math.sin(hi)])
        d0 = np.array([over["pursuers[0].x"][k], over["pursuers[0].y"][k]]) - e0
        w = vi - ve
        t_star = -float(d0 @ w) / float(w @ w)  # the CPA of the two straight lines
        miss = float(np.linalg.norm(d0 + w * t_star))
        assert t_star == pytest.approx(vals["t_cpa"][k], abs=1e-9)
        assert miss == pytest.approx(abs(vals["miss_distance"][k]), abs=1e-9)
        assert math.remainder(hi - 0.7 - vals["relative_heading"][k], 2 * math.pi) == (
            pytest.approx(0.0, abs=1e-12)
        )


def test_the_miss_sign_says_which_side_the_intruder_passes() -> None:
    """Positive miss: the intruder is to the left of the relative velocity at CPA."""
    sc = Scenario()
    enc = Encounter.from_table(
        {
            "variables": _geometry(
                t_cpa=2.0, miss_distance=3.0, relative_heading=math.pi, intruder_speed=4.0
            )
        }
    )
    over = enc.overrides(sc, np.zeros((1, 0)))
    # head-on along x: relative velocity (-8, 0), left normal (0, -8)/8: below the path
    assert over["pursuers[0].y"][0] == pytest.approx(-3.0)
    assert over["pursuers[0].x"][0] == pytest.approx(16.0)


@pytest.mark.parametrize(
    ("table", "frozen"),
    [
        ({"dist": "normal", "mean": 2.0, "std": 3.0}, stats.norm(2.0, 3.0)),
        ({"dist": "uniform", "low": -1.0, "high": 5.0}, stats.uniform(-1.0, 6.0)),
        ({"dist": "lognormal", "median": 4.0, "sigma": 0.25}, stats.lognorm(0.25, scale=4.0)),
    ],
)
def test_each_distribution_has_its_law_and_its_density(table: dict, frozen: object) -> None:
    """Values of latent normals follow scipy's law; the physical density is scipy's pdf."""
    enc = Encounter.from_table({"variables": {"evader.speed": table}})
    z = np.random.default_rng(2).standard_normal((20_000, 1))
    x = enc.values(z)["evader.speed"]
    assert stats.kstest(x, frozen.cdf).pvalue > 1e-3  # type: ignore[attr-defined]
    zs = np.linspace(-3, 3, 13)[:, None]
    xs = enc.values(zs)["evader.speed"]
    np.testing.assert_allclose(
        enc.physical_log_density(zs),
        frozen.logpdf(xs),
        rtol=1e-9,
        atol=1e-9,  # type: ignore[attr-defined]
    )
    np.testing.assert_allclose(enc.log_density(zs), stats.norm.logpdf(zs[:, 0]), rtol=1e-12)


def test_presets_load_and_extend() -> None:
    enc = Encounter.from_table({"preset": "uncorrelated-suas", "variables": {"t_cpa": 2.0}})
    assert enc.variables["t_cpa"] == 2.0
    assert enc.dim == len(PRESETS["uncorrelated-suas"]) - 1
    again = Encounter.from_table(enc.model_dump())
    assert again == enc


@pytest.mark.parametrize(
    ("table", "scenario", "message"),
    [
        ({"variables": {"t_cpa": 1.0}}, {}, "given without miss_distance"),
        ({"variables": {"pursuer.speedy": 1.0}}, {}, "unknown scenario field"),
        ({"variables": {**_geometry(), "pursuer.x": 3.0}}, {}, "the CPA geometry sets it"),
        ({"variables": {"pursuer.x": 3.0, "pursuers[0].x": 2.0}}, {}, "are one field"),
        (
            {"variables": {"evader.speed": {"dist": "uniform", "low": 2.0, "high": 1.0}}},
            {},
            "must be above low",
        ),
        ({"variables": {"evader.speed": {"dist": "normal", "mean": 2.0, "std": -1.0}}}, {}, "std"),
        ({"preset": "nope"}, {}, "preset"),
    ],
)
def test_bad_encounters_name_the_field(table: dict, scenario: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        enc = Encounter.from_table(table)
        EncounterProblem(Scenario.from_dict(scenario), enc)


def test_loss_of_well_clear_needs_the_metrics() -> None:
    enc = Encounter.from_table({"variables": {"pursuer.x": 3.0}})
    with pytest.raises(ConfigError, match=r"needs the DAA metrics"):
        EncounterProblem(Scenario(), enc, failure="loss_of_well_clear")


@pytest.fixture(scope="module")
def toy() -> EncounterProblem:
    """A straight evader and a straight crossing intruder, miss ~ N(6, 2^2) m, r = 2 m."""
    enc = Encounter.from_table(
        {
            "variables": {
                "t_cpa": 2.0,
                "relative_heading": math.pi / 2,
                "intruder_speed": 4.0,
                "miss_distance": {"dist": "normal", "mean": 6.0, "std": 2.0},
            }
        }
    )
    return EncounterProblem(Scenario.from_dict(STRAIGHT), enc, engine="numba", batch=3000)


def test_the_engine_margin_is_the_closed_form_miss(toy: EncounterProblem) -> None:
    """With the swept check the margin is |miss| - r wherever no collision ended the episode."""
    z = np.random.default_rng(3).standard_normal((10_000, 1))
    m = toy.margin(z, np.arange(len(z)))
    miss = np.abs(6.0 + 2.0 * z[:, 0])
    clear = miss > 2.0
    np.testing.assert_allclose(m[clear], miss[clear] - 2.0, atol=1e-9)
    assert np.all(m[~clear] <= 0.0)
    assert np.all(m[clear] > 0.0)


def test_margins_do_not_depend_on_batches_or_workers(toy: EncounterProblem) -> None:
    z = np.random.default_rng(4).standard_normal((4_000, 1))
    ids = np.arange(100, 4_100)
    one = toy.margin(z, ids)
    small = EncounterProblem(toy.scenario, toy.encounter, engine="numba", batch=37, workers=2)
    np.testing.assert_array_equal(one, small.margin(z, ids))


def test_loss_of_well_clear_margins_are_negative_exactly_when_it_was_lost() -> None:
    sc = Scenario.from_dict({**STRAIGHT, "well_clear": {}})
    enc = Encounter.from_table(
        {
            "variables": {
                "t_cpa": 2.0,
                "relative_heading": math.pi / 2,
                "intruder_speed": 4.0,
                "miss_distance": {"dist": "normal", "mean": 6.0, "std": 3.0},
            }
        }
    )
    pb = EncounterProblem(sc, enc, failure="loss_of_well_clear", engine="numba")
    z = np.random.default_rng(5).standard_normal((3_000, 1))
    m = pb.margin(z, np.arange(len(z)))
    from aacas.engines import simulate
    from aacas.scenario.build import build_setup

    out = simulate(build_setup(sc, enc.overrides(sc, z), len(z)), engine="numba")
    lost = ~np.isnan(out.lowc_time)
    assert lost.any() and (~lost).any()
    np.testing.assert_array_equal(m <= 0, lost)


def test_a_point_replays_alone_to_the_same_bits_noise_and_gusts_included() -> None:
    """The scenario of (z, id) run alone gives the margin it had in its batch."""
    sc = Scenario.from_dict(
        {
            "evader": {"variant": "both", "sensor": {"preset": "flight"}},
            "turbulence": {"kind": "dryden"},
        }
    )
    enc = Encounter.from_table({"preset": "paper-grid"})
    pb = EncounterProblem(sc, enc, engine="numba")
    z = np.random.default_rng(6).standard_normal((64, enc.dim))
    ids = np.arange(1000, 1064)
    m = pb.margin(z, ids)
    assert len(np.unique(pb.margin(z, ids + 1))) > 1
    assert not np.array_equal(m, pb.margin(z, ids + 1))  # the id keys the noise
    from aacas.engines import simulate
    from aacas.scenario.build import build_setup
    from aacas.studies.estimate.problem import margins

    for k in (0, 17, 63):
        alone = pb.replay(z[k], int(ids[k]))
        out = simulate(build_setup(alone), engine="numba")
        assert margins(out, alone, "collision")[0] == m[k]

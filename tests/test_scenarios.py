"""Scenarios: the registry, names and versions, settings, validation, sampling, description."""

from __future__ import annotations

import json
import math

import gymnasium as gym
import numpy as np
import pytest

import quad_ftc_gym  # noqa: F401  (registers the env)
from quad_ftc_gym.disturbances import Disturbance, RandomSinusoids
from quad_ftc_gym.faults import FaultSchedule, HeldOutFaults, RandomFaults
from quad_ftc_gym.params import NO_UNCERTAINTY, PAPER_UNCERTAINTY, QuadParams
from quad_ftc_gym.references import Reference
from quad_ftc_gym.scenarios import (
    InitialStates,
    RewardWeights,
    Scenario,
    UniformInitialState,
    make_scenario,
    register_scenario,
    scenario_names,
)

NAMES = ["heldout-faults", "nominal", "paper-regulation", "paper-tracking", "random-faults"]


def test_registry_names():
    assert set(NAMES) <= set(scenario_names())
    assert scenario_names() == sorted(scenario_names())


@pytest.mark.parametrize("name", NAMES)
def test_every_registered_scenario_builds_and_describes_itself_as_json(name):
    scen = make_scenario(name)
    assert scen.name == name
    assert scen.id == f"{name}-v0"
    assert make_scenario(f"{name}-v0") == scen
    text = json.dumps(scen.describe())
    assert json.loads(text)["id"] == scen.id
    assert scen.max_steps == round(scen.horizon / scen.control_dt)


def test_paper_tracking_is_section_iv():
    scen = make_scenario("paper-tracking")
    assert scen.faults == FaultSchedule.paper()
    assert scen.disturbance == Disturbance.paper()
    assert scen.uncertainty == PAPER_UNCERTAINTY
    np.testing.assert_allclose(
        scen.sample_initial_state(np.random.default_rng(0)), [0.0, math.pi / 21, -math.pi / 20, 0, 0, 0, 0, 0]
    )
    plant = scen.plant
    assert (plant.Ix, plant.Iy, plant.Iz, plant.kt) == pytest.approx((1.29, 1.30, 2.44, 0.19))
    assert scen.nominal == QuadParams()


def test_nominal_scenario_has_no_faults_disturbance_or_uncertainty():
    scen = make_scenario("nominal")
    assert scen.uncertainty == NO_UNCERTAINTY
    assert scen.plant == scen.nominal
    assert scen.faults == FaultSchedule.none()
    np.testing.assert_array_equal(scen.sample_disturbance(np.random.default_rng(0))(np.linspace(0, 5, 11)), 0.0)


def test_random_and_heldout_sources():
    rnd = make_scenario("random-faults")
    assert isinstance(rnd.faults, RandomFaults)
    assert isinstance(rnd.disturbance, RandomSinusoids)
    held = make_scenario("heldout-faults")
    assert isinstance(held.faults, HeldOutFaults)
    assert held.sample_faults(np.random.default_rng(0), 5) == held.faults.schedule(5)


def test_unknown_scenario_and_wrong_version():
    with pytest.raises(ValueError, match=r"unknown scenario 'hover'; valid scenarios: \[.*'paper-tracking'.*\]"):
        make_scenario("hover")
    with pytest.raises(ValueError, match="has version v0, not v3"):
        make_scenario("nominal-v3")
    with pytest.raises(TypeError, match="must be a name or a Scenario"):
        make_scenario(3)  # type: ignore[arg-type]


def test_scenarios_are_fresh_and_frozen():
    a, b = make_scenario("nominal"), make_scenario("nominal")
    assert a == b
    with pytest.raises(AttributeError):
        a.horizon = 1.0  # type: ignore[misc]
    short = a.replace(horizon=0.05)
    assert short.max_steps == 50
    assert a.horizon == 20.0


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"control_dt": 0.0}, "control_dt must be > 0"),
        ({"n_substeps": 0}, "n_substeps must be an integer >= 1"),
        ({"n_substeps": 2.5}, "n_substeps must be an integer >= 1"),
        ({"horizon": 1e-4}, "horizon must be >= control_dt"),
        ({"horizon": math.inf}, "horizon must be >= control_dt"),
        ({"attitude_limit": math.pi / 2}, r"attitude_limit must be in \(0, pi/2\)"),
        ({"rate_limit": -1.0}, "rate_limit must be > 0"),
        ({"faults": "paper"}, "faults must have a sample"),
    ],
)
def test_scenario_validation(changes, match):
    with pytest.raises((ValueError, TypeError), match=match):
        make_scenario("nominal").replace(**changes)


def test_unphysical_plant_is_rejected():
    with pytest.raises(ValueError, match=r"QuadParams\.Ix must be a finite number > 0"):
        Scenario("bad", uncertainty=PAPER_UNCERTAINTY.__class__(dIx=-2.0))


def test_register_scenario_rejects_duplicates():
    with pytest.raises(ValueError, match="already registered"):
        register_scenario("nominal", lambda: make_scenario("nominal"))


def test_initial_states():
    states = InitialStates(((0.0, 0.1, 0.2, 0.3), (1, 0, 0, 0, 0.5, 0, 0, 0)))
    assert len(states) == 2
    np.testing.assert_array_equal(states.sample(np.random.default_rng(0), 0), [0, 0.1, 0.2, 0.3, 0, 0, 0, 0])
    np.testing.assert_array_equal(states.sample(np.random.default_rng(0), 1), [1, 0, 0, 0, 0.5, 0, 0, 0])
    drawn = {tuple(states.sample(np.random.default_rng(s))) for s in range(20)}
    assert drawn == set(states.states)
    with pytest.raises(ValueError, match=r"out of range \[0, 2\)"):
        states.sample(np.random.default_rng(0), 2)
    with pytest.raises(ValueError, match="must have 8 entries"):
        InitialStates(((0.0, 0.1),))
    with pytest.raises(ValueError, match="must be finite"):
        InitialStates(((0.0, math.nan, 0, 0),))
    with pytest.raises(ValueError, match="at least one state"):
        InitialStates(())


def test_uniform_initial_state_stays_in_its_box_and_is_seeded():
    box = UniformInitialState(low=(-1, -0.2, -0.2, -0.2, 0, 0, 0, 0), high=(1, 0.2, 0.2, 0.2, 0, 0, 0, 0.5))
    for seed in range(50):
        x = box.sample(np.random.default_rng(seed))
        assert np.all(x >= box.low)
        assert np.all(x <= box.high)
    np.testing.assert_array_equal(box.sample(np.random.default_rng(4)), box.sample(np.random.default_rng(4)))
    with pytest.raises(ValueError, match="low <= high"):
        UniformInitialState(low=(1, 0, 0, 0), high=(0, 0, 0, 0))


def test_reward_weights_validation():
    with pytest.raises(ValueError, match="finite and >= 0"):
        RewardWeights(rate=-1.0)
    with pytest.raises(ValueError, match="finite and >= 0"):
        RewardWeights(track=(1.0, 1.0, 1.0))  # type: ignore[arg-type]


def test_replace_keeps_the_reference_type():
    scen = make_scenario("nominal").replace(reference=Reference.constant(z=0.0))
    assert scen.reference == Reference.constant()


def test_an_initial_attitude_at_the_models_singularity_is_refused():
    """Seen as a new user would: ``options={"initial_state": ...}`` took a roll of 2 rad without a word."""
    env = gym.make("QuadAttitudeFault-v0")
    with pytest.raises(ValueError, match=r"roll phi = 2\.0 rad, at or beyond the model's singularity at pi/2"):
        env.reset(seed=0, options={"initial_state": [1.0, 2.0, 0.0, 0.0]})
    with pytest.raises(ValueError, match="pitch theta"):
        env.reset(seed=0, options={"initial_state": [1.0, 0.0, -1.6, 0.0, 0, 0, 0, 0]})
    env.reset(seed=0, options={"initial_state": [1.0, 1.5, 0.0, 0.0]})  # inside: accepted

"""Settings are registered, validated data; a scenario holds one (quad_ftc_gym/settings.py)."""

from __future__ import annotations

import json
import re

import gymnasium as gym
import pytest

from quad_ftc_gym import make_scenario
from quad_ftc_gym.actuators import ActuatorModel, RotorDynamics
from quad_ftc_gym.sensors import SensorModel
from quad_ftc_gym.settings import (
    _SETTINGS,
    DIGITAL_DT,
    DIGITAL_SUBSTEPS,
    IDEAL_DT,
    Setting,
    make_setting,
    register_setting,
    setting_names,
)


@pytest.fixture
def third_setting():
    """Another setting, registered for one test."""
    s = register_setting(Setting("slow-computer", control_dt=4e-3, n_substeps=4, description="250 Hz"))
    yield s
    del _SETTINGS[s.name]


def test_the_registered_settings_are_the_papers_two_and_the_realistic_one_in_table_order():
    assert setting_names() == ["ideal", "digital", "realistic"]
    ideal, digital, realistic = make_setting("ideal"), make_setting("digital"), make_setting("realistic")
    # realistic: the digital setting plus the three effects at their defaults
    assert realistic == digital.replace(name="realistic", rotor=RotorDynamics(), sensor=SensorModel(), delay=1,
                                        description=realistic.description, in_main_evaluation=False)  # fmt: skip
    assert realistic.rotor == RotorDynamics(0.05, None) and realistic.delay == 1
    assert (ideal.control_dt, ideal.n_substeps, ideal.actuator, ideal.continuous_time) == (
        IDEAL_DT, 1, ActuatorModel.ideal(), True,
    )  # fmt: skip
    assert (digital.control_dt, digital.n_substeps, digital.actuator, digital.continuous_time) == (
        DIGITAL_DT, DIGITAL_SUBSTEPS, ActuatorModel.digital(), False,
    )  # fmt: skip


def test_a_scenario_holds_its_setting_and_switches_it():
    scen = make_scenario("paper-tracking")
    assert scen.setting is make_setting("digital")
    ideal = make_scenario("paper-tracking", setting="ideal")
    assert ideal == scen.with_setting("ideal") == scen.with_setting(make_setting("ideal"))
    assert (ideal.control_dt, ideal.n_substeps, ideal.setting.name) == (IDEAL_DT, 1, "ideal")
    assert not ideal.actuator.limited
    assert ideal.max_steps == round(35.0 / IDEAL_DT)
    assert ideal.with_setting("digital") == scen
    assert scen.physics_dt == pytest.approx(1e-4)
    assert json.loads(json.dumps(ideal.describe()))["setting"] == "ideal"
    fields = json.loads(json.dumps(make_scenario("paper-tracking", "realistic").describe()))["setting_fields"]
    assert Setting.from_dict(fields) == make_setting("realistic")  # a result file says what the effects were


def test_replacing_a_setting_field_through_the_scenario_keeps_the_name():
    scen = make_scenario("nominal").replace(n_substeps=3, horizon=1.0)
    assert (scen.setting.name, scen.n_substeps, scen.horizon) == ("digital", 3, 1.0)
    assert scen.setting.control_dt == DIGITAL_DT
    both = make_scenario("nominal").replace(setting="ideal", n_substeps=2)
    assert (both.setting.name, both.control_dt, both.n_substeps) == ("ideal", IDEAL_DT, 2)


def test_the_record_is_what_a_trained_agent_depends_on():
    digital = make_setting("digital")
    assert digital.record() == {
        "setting": "digital",
        "actuator": ActuatorModel.digital().to_dict(),
        "control_dt": DIGITAL_DT,
        "rate_limit": 50.0,
    }
    assert digital.replace(n_substeps=1).record() == digital.record()  # integration accuracy only
    assert digital.replace(rate_limit=60.0).record() != digital.record()
    assert make_scenario("nominal").setting_record() == digital.record()


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"control_dt": 0.0}, "control_dt must be > 0 s, got 0.0"),
        ({"control_dt": float("nan")}, "control_dt must be > 0 s, got nan"),
        ({"n_substeps": 0}, "n_substeps must be an integer >= 1, got 0"),
        ({"n_substeps": 2.5}, "n_substeps must be an integer >= 1, got 2.5"),
        ({"rate_limit": -1.0}, r"rate_limit must be > 0 \(rad/s, m/s\), got -1.0"),
        ({"name": ""}, "non-empty name"),
    ],
)
def test_bad_setting_values_are_named(changes, match):
    with pytest.raises(ValueError, match=match):
        make_setting("digital").replace(**changes)


def test_unknown_and_duplicate_settings_name_the_registry():
    valid = str(setting_names())
    with pytest.raises(ValueError, match=f"unknown setting 'analog'; valid settings: {valid}".replace("[", r"\[")):
        make_scenario("paper-tracking").with_setting("analog")
    with pytest.raises(ValueError, match="already registered"):
        register_setting(make_setting("digital"))
    with pytest.raises(TypeError, match="actuator must be an ActuatorModel"):
        Setting("x", actuator="ideal")  # type: ignore[arg-type]


def test_a_registered_setting_reaches_the_cli_and_the_table_order(third_setting):
    from eval.evaluate import parse_args
    from eval.tables import table_i

    assert setting_names()[-1] == "slow-computer"
    scen = make_scenario("paper-tracking", setting="slow-computer")
    assert (scen.control_dt, scen.max_steps) == (4e-3, round(35.0 / 4e-3))
    cfg = parse_args(["--policies", "pid", "--settings", "slow-computer", "digital", "--no-figures"])
    assert cfg.settings == ["slow-computer", "digital"]
    row = {"scenario": "paper-tracking", "policy": "pid", "convergence_time": 1.0, "itae": 0.5}
    rows = [{**row, "setting": s, "channel": ch} for s in ("slow-computer", "digital") for ch in ("phi", "z")]
    head = table_i(rows).splitlines()[0]
    assert head.index("T digital") < head.index("T slow-computer")  # registry order, not input order


@pytest.mark.parametrize("tau", [1e-6, 3e-5, 7e-6])
def test_a_rotor_too_fast_for_the_physics_step_names_the_fewest_substeps_that_resolve_it(tau):
    scen = make_scenario("paper-tracking")
    with pytest.raises(ValueError, match=r"raise n_substeps to at least (\d+)") as err:
        scen.replace(rotor=RotorDynamics(tau=tau))
    n = int(re.search(r"at least (\d+)", str(err.value)).group(1))  # type: ignore[union-attr]
    assert scen.replace(rotor=RotorDynamics(tau=tau), n_substeps=n).setting.n_substeps == n
    with pytest.raises(ValueError, match="RK4 does not resolve"):
        scen.replace(rotor=RotorDynamics(tau=tau), n_substeps=n - 1)


def test_a_rotor_dict_with_an_unknown_field_names_the_fields():
    with pytest.raises(ValueError, match=r"unknown RotorDynamics field\(s\) \['taux'\]; fields: \['slew', 'tau'\]"):
        RotorDynamics.from_dict({"taux": 0.1})
    with pytest.raises(ValueError, match="unknown RotorDynamics field"):
        gym.make("QuadAttitudeFault-v0", rotor={"taux": 0.1})

"""Measured observations (``sensors.SensorModel``, issue 12 item 2): each effect's statistics against
its definition, reproducibility from the env's seed, and the true state in ``info``."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
from scipy import stats

import quad_ftc_gym  # noqa: F401  (registers the envs)
from quad_ftc_gym.controllers import NPFTC
from quad_ftc_gym.disturbances import Disturbance
from quad_ftc_gym.faults import FaultSchedule
from quad_ftc_gym.rollout import simulate
from quad_ftc_gym.scenarios import make_scenario
from quad_ftc_gym.sensors import SensorModel, standard_normals
from quad_ftc_gym.settings import Setting, make_setting

N_ENVS = 400
CALM = make_scenario("paper-tracking").replace(faults=FaultSchedule.none(), disturbance=Disturbance.none())


def only(**fields):
    """A sensor model with every noise zero but ``fields``."""
    return SensorModel.perfect().__class__(**{**SensorModel.perfect().to_dict(), **fields})


def errors(model, steps, seed=0, n=N_ENVS, action=0.0):
    """Measurement minus truth (steps + 1, n, 8) of ``n`` envs under a constant action, the
    reset's first (float32 observations: exact to about 1e-7)."""
    envs = gym.make_vec("QuadAttitudeFault-v0", num_envs=n, vectorization_mode="vector_entry_point",
                        scenario=CALM.replace(sensor=model))  # fmt: skip
    obs, _ = envs.reset(seed=seed)
    out = [obs[:, :8] - envs.unwrapped._sim.x]
    for _ in range(steps):
        _, _, _, _, info = envs.step(np.full((n, 4), action, np.float32))
        out.append(info["measurement"] - info["state"])
    return np.array(out)


def within(sample_var, var, n, z=4.0):
    """A sample variance of ``n`` normal draws is within ``z`` standard errors of ``var``."""
    return abs(sample_var / var - 1.0) < z * np.sqrt(2.0 / n)


def test_the_generator_draws_standard_normals():
    x = standard_normals(np.array([2026], np.uint64), 2_000_000)
    n = x.size
    assert abs(x.mean()) < 4 / np.sqrt(n)
    assert within(x.var(), 1.0, n)
    assert stats.kstest(x, "norm").pvalue > 1e-3
    for c in (2.0, 3.442619855899, 4.0):  # the ziggurat's base strip and its tail beyond R
        p = 2 * stats.norm.sf(c)
        assert abs((np.abs(x) > c).sum() - n * p) < 4 * np.sqrt(n * p)


def test_the_generator_continues_where_it_stopped():
    a = np.array([7], np.uint64)
    whole = standard_normals(a.copy(), 1000)
    first = standard_normals(a, 400)
    np.testing.assert_array_equal(np.concatenate([first, standard_normals(a, 600)]), whole)


def test_gyro_white_noise_has_the_density_of_the_model():
    model = only(gyro_noise=2.44e-4)
    e = errors(model, 50)[1:, :, 5:8].ravel()
    sigma = model.gyro_noise / np.sqrt(CALM.control_dt)  # 7.7e-3 rad/s at 1 kHz
    assert abs(e.mean()) < 4 * sigma / np.sqrt(e.size)
    assert within(e.var(), sigma**2, e.size)
    assert np.all(np.abs(errors(model, 5)[:, :, 1:5]) < 1e-6)  # nothing else is noisy (z: held, not noisy)


def test_the_turn_on_bias_is_drawn_per_env_and_held():
    model = only(gyro_bias=8.7e-3)
    e = errors(model, 30)[:, :, 5:8]
    np.testing.assert_allclose(e, np.broadcast_to(e[0], e.shape), atol=1e-6)  # held within an episode
    assert within(e[0].var(), model.gyro_bias**2, e[0].size)


def test_the_bias_random_walk_variance_grows_linearly_in_time():
    model = only(gyro_walk=3.8785e-5)
    e = errors(model, 400)[:, :, 5:8]
    dt = CALM.control_dt
    for k in (50, 200, 400):
        # the measurement after k steps carries the bias after k increments (it walks after use)
        assert within(e[k].var(), model.gyro_walk**2 * k * dt, e[k].size, z=5), k
    ks = np.arange(50, 401, 50)
    slope = np.polyfit(ks * dt, [e[k].var() for k in ks], 1)[0]
    assert slope == pytest.approx(model.gyro_walk**2, rel=0.25)


def test_the_attitude_error_is_gauss_markov_with_the_stated_std_and_correlation_time():
    model = only(attitude_drift=np.radians(0.5), attitude_tau=0.1)
    e = errors(model, 200)[:, :, 1:4]
    assert within(e[0].var(), model.attitude_drift**2, e[0].size)  # a stationary start
    assert within(e[200].var(), model.attitude_drift**2, e[200].size)
    lag = 100  # one correlation time (0.1 s at 1 kHz)
    rho = np.corrcoef(e[0].ravel(), e[lag].ravel())[0, 1]
    assert rho == pytest.approx(np.exp(-1.0), abs=4 / np.sqrt(e[0].size))


def test_the_barometer_is_sampled_at_its_rate_and_held():
    """Climbing under a constant action (the truth does not depend on the measurement): the
    altitude error is the held sample's noise plus how far the truth moved since the sample."""
    noisy = errors(only(altitude_noise=0.1), 100, n=100, action=0.05)[:, :, 0]
    hold = errors(only(), 100, n=100, action=0.05)[:, :, 0]  # no noise: the hold alone
    assert np.max(np.abs(hold)) > 1e-4  # the truth moves between samples
    noise = noisy - hold
    start = (np.arange(101) // 20) * 20  # 50 Hz at 1 kHz: a new sample every 20 periods
    np.testing.assert_allclose(noise, noise[start], atol=1e-6)
    assert np.all(np.abs(noise[20] - noise[19]) > 0)
    assert within(noise[::20].var(), 0.1**2, noise[::20].size)


def test_the_same_seed_gives_the_same_noise_and_the_episode_draws_of_no_sensing():
    realistic = make_scenario("random-faults", "realistic")
    a = gym.make("QuadAttitudeFault-v0", scenario=realistic)
    b = gym.make("QuadAttitudeFault-v0", scenario=realistic)
    plain = gym.make("QuadAttitudeFault-v0", scenario=realistic.replace(sensor=None))
    for seed in (3, 4):
        oa, ia = a.reset(seed=seed)
        ob, _ = b.reset(seed=seed)
        op, ip = plain.reset(seed=seed)
        np.testing.assert_array_equal(oa, ob)
        assert ia["fault_schedule"] == ip["fault_schedule"]  # same episode, measured differently
        np.testing.assert_array_equal(ia["initial_state"], ip["initial_state"])
        assert not np.array_equal(oa, op)
        for _ in range(30):
            act = np.full(4, 0.01, np.float32)
            np.testing.assert_array_equal(a.step(act)[0], b.step(act)[0])
    assert not np.array_equal(a.reset(seed=5)[0], b.reset(seed=6)[0])


def test_single_env_equals_vector_env_step_for_step_in_the_realistic_setting():
    n, steps = 3, 60
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.2, 0.2, (steps, n, 4)).astype(np.float32)
    vec = gym.make_vec("QuadAttitudeFault-v0", num_envs=n, vectorization_mode="vector_entry_point",
                       scenario="random-faults", setting="realistic")  # fmt: skip
    vobs, _ = vec.reset(seed=10)
    vout, vinfo = [vobs], []
    for a in actions:
        o, _, _, _, info = vec.step(a)
        vout.append(o)
        vinfo.append(info["state"].copy())
    for i in range(n):
        env = gym.make("QuadAttitudeFault-v0", scenario="random-faults", setting="realistic")
        obs, _ = env.reset(seed=10 + i)
        np.testing.assert_array_equal(obs, vout[0][i])
        for k, a in enumerate(actions):
            obs, _, _, _, info = env.step(a[i])
            np.testing.assert_array_equal(obs, vout[k + 1][i])
            np.testing.assert_array_equal(info["state"], vinfo[k][i])


def test_controllers_see_the_measurement_and_metrics_the_truth():
    scen = make_scenario("paper-tracking", "realistic").replace(horizon=0.5)
    c = NPFTC(scen.nominal, scen.control_dt)
    a = simulate(c, scen, seeds=[0, 1])
    b = simulate(c, scen, seeds=[0, 1], policy=c.act)  # the law in Python, on the observations
    np.testing.assert_array_equal(a.obs, b.obs)
    np.testing.assert_array_equal(a.state, b.state)
    reference = a.obs[:, :, 8:12].astype(np.float64)
    np.testing.assert_allclose(a.error, a.state[:, :, :4] - reference, atol=1e-6)  # the truth
    measured = a.obs[:, 1:, 20:24].astype(np.float64)
    assert np.max(np.abs(measured - a.error[:, 1:])) > 1e-3  # what the law saw: off by the noise


def test_with_the_effects_off_the_realistic_setting_is_the_digital_one_bit_for_bit():
    digital = make_scenario("paper-tracking", "digital").replace(horizon=2.0)
    off = make_scenario("paper-tracking", "realistic").replace(horizon=2.0, rotor=None, sensor=None, delay=0)
    assert off.setting.record() == {**digital.setting.record(), "setting": "realistic"}
    a = simulate(NPFTC(digital.nominal, digital.control_dt), digital, seeds=[0, 1])
    b = simulate(NPFTC(off.nominal, off.control_dt), off, seeds=[0, 1])
    np.testing.assert_array_equal(a.obs, b.obs)
    np.testing.assert_array_equal(a.info, b.info)
    np.testing.assert_array_equal(a.error, b.error)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"gyro_noise": -1e-4}, "gyro_noise must be a finite number >= 0 \\(0: no such effect\\), got -0.0001"),
        ({"altitude_noise": float("nan")}, "altitude_noise must be a finite number"),
        ({"attitude_tau": 0.0}, "attitude_tau must be > 0"),
        ({"altitude_rate": 0.0}, "altitude_rate must be > 0"),
        ({"climb_noise": "0.1"}, "climb_noise must be a finite number"),
    ],
)
def test_bad_sensor_values_name_the_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SensorModel(**kwargs)


def test_effects_through_make_keywords_and_reset_options():
    env = gym.make("QuadAttitudeFault-v0", setting="realistic", sensor=False, rotor={"tau": 0.02}, delay=0)
    setting = env.unwrapped.scenario.setting
    assert (setting.sensor, setting.rotor.tau, setting.delay) == (None, 0.02, None)
    _, info = env.reset(seed=0, options={"sensor": {"gyro_noise": 1e-3}, "delay": 2})
    assert info["sensor"]["gyro_noise"] == 1e-3 and info["delay"] == 2
    assert info["sensor"]["altitude_noise"] == SensorModel().altitude_noise  # the rest: defaults
    with pytest.raises(ValueError, match="unknown SensorModel field"):
        env.reset(options={"sensor": {"gyro": 1e-3}})
    with pytest.raises(TypeError, match="sensor must be a SensorModel or None"):
        gym.make("QuadAttitudeFault-v0", sensor="noisy")


def test_the_realistic_setting_survives_a_json_round_trip():
    setting = make_setting("realistic")
    again = Setting.from_dict(json.loads(json.dumps(setting.to_dict())))
    assert again == setting
    assert set(setting.record()) >= {"rotor", "sensor", "delay"}

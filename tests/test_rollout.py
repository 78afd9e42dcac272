"""rollout.simulate: the compiled closed loop equals stepping the env, and records what it says."""

import numpy as np

from quad_ftc_gym import dynamics as D
from quad_ftc_gym.controllers import NPFTC
from quad_ftc_gym.envs import QuadAttitudeFaultEnv
from quad_ftc_gym.rollout import simulate
from quad_ftc_gym.scenarios import make_scenario


def test_compiled_and_python_paths_agree_bit_for_bit():
    scen = make_scenario("paper-tracking").replace(horizon=0.3)
    a = simulate(NPFTC(scen.nominal, scen.control_dt), scen, seeds=[0, 1], record_every=3)
    c = NPFTC(scen.nominal, scen.control_dt)
    b = simulate(c, scen, seeds=[0, 1], record_every=3, policy=c.act)
    assert np.array_equal(a.obs, b.obs)
    assert np.array_equal(a.info, b.info)
    assert a.obs.shape == (2, 101, D.OBS_DIM)
    np.testing.assert_allclose(a.t, np.arange(101) * 3e-3)


def test_simulate_equals_the_gymnasium_env_loop():
    scen = make_scenario("random-faults").replace(horizon=0.2)
    tr = simulate(NPFTC(scen.nominal, scen.control_dt), scen, seeds=7)
    env = QuadAttitudeFaultEnv(scen)
    ctrl = NPFTC.for_env(env)
    obs, _ = env.reset(seed=7)
    ctrl.reset(1)
    rows = [obs]
    for _ in range(scen.max_steps):
        obs, *_ = env.step(ctrl.act(obs))
        rows.append(obs)
    assert np.array_equal(tr.obs[0], np.array(rows))


def test_an_episode_that_ends_early_is_recorded_with_its_reason():
    scen = make_scenario("nominal").replace(horizon=1.0)
    start = np.array([scen.z_floor + 0.05, 0, 0, 0, -5.0, 0, 0, 0])  # falling through the floor
    tr = simulate(NPFTC(scen.nominal, scen.control_dt), scen, seeds=[0, 0], options=[{"initial_state": start}, {}])
    assert tr.reason == ["ground", ""]
    assert 0 < tr.end_step[0] < scen.max_steps
    assert tr.end_step[1] == scen.max_steps
    k = int(tr.end_step[0])
    assert np.all(tr.obs[0, k:] == tr.obs[0, k])  # the last observation is held after the end


def test_each_episode_stops_at_its_own_scenarios_horizon():
    base = make_scenario("nominal").replace(horizon=0.5)
    short = base.replace(name="nominal-short", horizon=0.1)
    tr = simulate(NPFTC(base.nominal, base.control_dt), base, seeds=[0, 0], options=[{"scenario": short}, {}])
    assert list(tr.end_step) == [100, 500]
    assert tr.reason == ["", ""]
    assert [s.horizon for s in tr.scenarios] == [0.1, 0.5]
    assert tr.obs[0, -1, D.O_T] == np.float32(0.1)  # held after its end

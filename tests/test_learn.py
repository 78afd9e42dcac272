"""The learning task (QuadAttitudeFaultLearn-v0): action modes, observation, reward, episodes, and the
training env equal to the evaluation policy, observation for observation."""

import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import quad_ftc_gym  # noqa: F401  (registers the envs)
from quad_ftc_gym import dynamics as D
from quad_ftc_gym.envs.learn import LearnVectorEnv
from quad_ftc_gym.interface import Episodes, Interface, LearnedPolicy, env_actions
from quad_ftc_gym.rollout import simulate
from quad_ftc_gym.scenarios import make_scenario

CALM = make_scenario("nominal").replace(horizon=3.0)  # no faults, no disturbance, no uncertainty


def hover_start() -> dict:
    return {"initial_state": np.zeros(8)}


def fly(interface: Interface, action, steps: int, scenario=CALM, options=None):
    """Observations (true state in the nominal scenario) of one env holding ``action``."""
    env = LearnVectorEnv(1, scenario, interface=interface)
    env.reset(seed=0, options=options or hover_start())
    states = [env.sim.x[0].copy()]
    for _ in range(steps):
        _, _, te, tr, _ = env.step(np.asarray(action, dtype=np.float64)[None])
        assert not (te[0] or tr[0])
        states.append(env.sim.x[0].copy())
    return np.array(states)


@pytest.mark.parametrize("mode", ["hover", "ctbr", "raw"])
def test_zero_action_is_hover(mode):
    x = fly(Interface(action_mode=mode), np.zeros(4), 50)
    assert np.abs(x).max() < 1e-9, "0.5 s of zero actions from hover moved the vehicle"


def test_hover_mode_scales_the_action_map():
    lp = Interface(action_mode="hover", scale=(0.1, 0.2, 0.3, 0.4)).pack(CALM.nominal, CALM.control_dt)
    out = np.zeros((1, 4))
    env_actions(lp, np.array([[1.0, -1.0, 0.5, 1.0]]), np.zeros((1, D.OBS_DIM), dtype=np.float32), out)
    np.testing.assert_allclose(out[0], [0.1, -0.2, 0.15, 0.4])


@pytest.mark.parametrize("axis", [1, 2, 3])
def test_ctbr_rate_loop_tracks_a_rate_step_at_its_bandwidth(axis):
    """On the nominal plant the rate loop is first order: omega(t) = w (1 - exp(-K t))."""
    iface = Interface()
    a = np.zeros(4)
    a[axis] = 0.05  # a small step: within the torque authority
    setpoint = iface.rate_max[axis - 1] * a[axis]
    k = iface.rate_bandwidth[axis - 1]
    env = LearnVectorEnv(1, CALM, interface=iface, agent_period=1)
    env.reset(seed=0, options=hover_start())
    rates = []
    for _ in range(round(5 / k / CALM.control_dt)):
        env.step(a[None])
        rates.append(env.sim.x[0, 4 + axis])
    rates = np.array(rates) / setpoint
    t_tau = round(1 / k / CALM.control_dt) - 1  # after 1/K seconds
    assert abs(rates[t_tau] - (1 - math.exp(-1))) < 0.02
    assert abs(rates[-1] - 1.0) < 0.01  # 5 time constants: 99.3 %


PULL = {"pull": (2.0, 1.0, 1.0, 1.5), "rate_channels": (0.0, 1.0, 1.0, 1.0)}


@pytest.mark.parametrize("reward", [{}, PULL], ids=["rho", "pull"])
def test_reward_is_bounded_per_second_and_crashing_never_pays(reward):
    iface = Interface(action_mode="hover", **reward)
    env = LearnVectorEnv(32, "random-faults", interface=iface, episodes="explore", n_substeps=1)
    env.reset(seed=1)
    rng = np.random.default_rng(0)
    period_s = env.dt
    for _ in range(200):
        _, r, te, _tr, _ = env.step(rng.uniform(-1, 1, (32, 4)))
        assert np.all(r <= period_s + 1e-12)
        assert np.all(r[~te] >= 0.0)
        assert np.all(r[te] >= -iface.failure - 1e-12)

    # A policy that tips over at once returns less than one that flies the whole window far off
    # the reference (a constant climb: a large, bounded altitude error).
    def episode_return(action) -> tuple[float, bool]:
        e = LearnVectorEnv(1, CALM, interface=iface, episodes=Episodes.benchmark().replace(window=3.0))
        e.reset(seed=0, options=hover_start())
        total = 0.0
        while True:
            _, r, te, tr, _ = e.step(np.asarray(action, dtype=np.float64)[None])
            total += float(r[0])
            if te[0] or tr[0]:
                return total, bool(te[0])

    crash, crashed = episode_return([0.0, 1.0, 0.0, 0.0])
    far, far_crashed = episode_return([0.3, 0.0, 0.0, 0.0])
    assert crashed and not far_crashed
    assert crash < far


@pytest.mark.parametrize("attitude", ["sincos", "euler"])
@pytest.mark.parametrize("history", [0, 3])
@pytest.mark.parametrize("privileged", [False, True])
@pytest.mark.parametrize("fine", [None, (0.5, 0.01, 0.02, 0.03)])
def test_observation_has_the_documented_layout(attitude, history, privileged, fine):
    fine_rate = None if fine is None else (0.05, 0.1, 0.2, 0.3)
    iface = Interface(
        attitude=attitude, history=history, privileged=privileged, integral=(1e3, 1e3, 1e3, 1e3), fine=fine,
        fine_rate=fine_rate,
    )  # fmt: skip
    env = LearnVectorEnv(1, "paper-tracking", interface=iface)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (1, iface.obs_dim) and iface.obs_dim == sum(n for _, n in iface.obs_layout())
    actions = [np.array([0.1, 0.2, -0.3, 0.4]), np.array([-0.5, 0.0, 0.25, 0.1])]
    for a in actions:
        obs, *_ = env.step(a[None])
    o, x = env.sim.obs[0].astype(np.float64), obs[0]
    fields = {}
    k = 0
    for name, size in iface.obs_layout():
        fields[name] = x[k : k + size]
        k += size
    e = o[D.O_E : D.O_E + 4]
    assert fields["e_z"][0] == np.float32(e[0])
    if attitude == "sincos":
        np.testing.assert_allclose(
            fields["sin_cos_error"], np.ravel([[math.sin(v), math.cos(v)] for v in e[1:]]), rtol=1e-6
        )
        tilt = o[D.O_Q + 1 : D.O_Q + 3]
        np.testing.assert_allclose(
            fields["sin_cos_tilt"], np.ravel([[math.sin(v), math.cos(v)] for v in tilt]), rtol=1e-6
        )
    else:
        np.testing.assert_allclose(fields["error"], np.angle(np.exp(1j * e[1:])), rtol=1e-6)
    np.testing.assert_allclose(fields["ref_rate"], o[D.O_RD : D.O_RD + 4], rtol=1e-6)
    np.testing.assert_allclose(fields["ref_accel"], o[D.O_RDD : D.O_RDD + 4], rtol=1e-6)
    if fine is None:
        assert fields["fine_error"].size == fields["fine_rate_error"].size == 0
    else:
        edot = o[D.O_ED : D.O_ED + 4]
        np.testing.assert_allclose(fields["fine_rate_error"], np.tanh(edot / np.array(fine_rate)), rtol=1e-5)
        wrapped = np.r_[e[0], np.angle(np.exp(1j * e[1:]))]
        np.testing.assert_allclose(fields["fine_error"], np.tanh(wrapped / np.array(fine)), rtol=1e-5)
        assert np.abs(fields["fine_error"]).max() > 0.05  # the scales resolve errors the raw entries barely move
    # the integrals of the measured errors over every observation (the reset's and 20 periods')
    assert np.all(np.abs(fields["error_integral"]) > 0) and np.all(np.abs(fields["error_integral"]) < 1e-3)
    if history:
        want = np.ravel([actions[1], actions[0], np.zeros(4)][:history])
        np.testing.assert_allclose(fields["last_actions"], want, rtol=1e-6)
    if privileged:
        np.testing.assert_allclose(fields["privileged"][:4], env.sim.info[0, D.I_SIGMA : D.I_SIGMA + 4], rtol=1e-6)
    assert "t" not in dict(iface.obs_layout())


def test_error_integrals_sum_the_measured_errors_and_saturate():
    iface = Interface(action_mode="hover", integral=(0.01, 1.0, 1.0, 1.0))
    env = LearnVectorEnv(1, CALM, interface=iface)
    x0 = [-0.5, 0.0, 0.0, 0.0, 0, 0, 0, 0]  # 1.5 m below the reference (1 m), held by hover thrust
    obs, _ = env.reset(seed=0, options={"initial_state": x0})
    k = dict(iface.obs_layout())
    start = sum(n for name, n in iface.obs_layout()[: [f for f, _ in iface.obs_layout()].index("error_integral")])
    assert k["error_integral"] == 4
    assert obs[0, start] == pytest.approx(-1.5e-3 / 0.01, rel=1e-4)  # one control period of -1.5 m
    for _ in range(2):
        obs, *_ = env.step(np.zeros((1, 4)))
    assert obs[0, start] == -1.0  # saturated at -0.01 m s


def test_a_clipped_integral_sums_the_errors_clipped():
    iface = Interface(action_mode="hover", integral=(1.0, 1.0, 1.0, 1.0), integral_clip=(0.1, 1.0, 1.0, 1.0))
    env = LearnVectorEnv(1, CALM, interface=iface)
    x0 = [-0.5, 0.0, 0.0, 0.0, 0, 0, 0, 0]  # 1.5 m below the reference: clipped to 0.1 m
    obs, _ = env.reset(seed=0, options={"initial_state": x0})
    start = sum(n for name, n in iface.obs_layout()[: [f for f, _ in iface.obs_layout()].index("error_integral")])
    assert obs[0, start] == pytest.approx(-0.1e-3, rel=1e-9)  # one control period of -0.1 m, seen / 1 m s
    with pytest.raises(ValueError, match="integral_clip"):
        Interface(integral_clip=(0.1, 0.0, 1.0, 1.0))


@pytest.mark.parametrize("reward", [{}, PULL], ids=["rho", "pull"])
def test_the_tracking_cost_of_a_held_offset_is_its_formula(reward):
    """0.5 m below the reference at hover, nothing else off: the cost is the altitude term's (to
    the reference's motion during the first control period; the two forms differ by 2.5 %)."""
    iface = Interface(action_mode="hover", effort=0.0, smooth=0.0, rate=0.0, **reward)
    env = LearnVectorEnv(1, CALM, interface=iface, agent_period=1)
    env.reset(seed=0, options={"initial_state": [0.5, 0.0, 0.0, 0.0, 0, 0, 0, 0]})
    _, r, *_ = env.step(np.zeros((1, 4)))
    e, s, w = 0.5, iface.track_scale[0], iface.track[0]
    far = e / (10 * s + e) if iface.pull is None else e / iface.pull[0]
    assert r[0] == pytest.approx(env.dt * (1 - w * 0.5 * (e / (s + e) + far)), rel=2e-3)


def test_the_rate_term_weighs_each_channel_by_rate_channels():
    base = Interface(action_mode="hover", effort=0.0, smooth=0.0, track=(0.0, 0.0, 0.0, 0.0), rate=1.0)

    def reward(channels, roll_rate):
        env = LearnVectorEnv(1, CALM, interface=dataclasses.replace(base, rate_channels=channels), agent_period=1)
        env.reset(seed=0, options={"initial_state": [0, 0, 0, 0, 0, roll_rate, 0, 0]})
        return env.step(np.zeros((1, 4)))[1][0]

    every, no_roll = (1.0, 1.0, 1.0, 1.0), (1.0, 0.0, 1.0, 1.0)
    assert reward(every, 0.5) < reward(every, 0.0) - 2e-4  # 0.5 rad/s of roll rate: a third of the step
    assert reward(no_roll, 0.5) == pytest.approx(reward(no_roll, 0.0), rel=1e-4)  # roll rate unpaid


def test_euler_attitude_wraps_the_yaw_error():
    iface = Interface(attitude="euler")
    env = LearnVectorEnv(1, CALM, interface=iface)
    obs, _ = env.reset(seed=0, options={"initial_state": [0, 0, 0, 2 * math.pi - 0.1, 0, 0, 0, 0]})
    assert obs[0, 4] == pytest.approx(-0.1, abs=1e-6)  # e_z, edot_z, then roll, pitch, yaw errors


def test_leaving_the_box_ends_a_training_episode_as_a_failure():
    iface = Interface(action_mode="hover")
    env = LearnVectorEnv(1, CALM, interface=iface, episodes=Episodes(random_start=False, tilt=0, rate=0, dz=0, dvz=0,
                                                                     yaw=0, error_limit=(0.5, 1, 1, 1)))  # fmt: skip
    env.reset(seed=0, options=hover_start())
    for _ in range(300):
        _, r, te, _, info = env.step(np.array([[0.3, 0.0, 0.0, 0.0]]))  # a steady climb
        if te[0]:
            break
    assert te[0] and info["final_info"]["termination_reason"][0] == "error_limit"
    assert r[0] < 0


def test_exploring_starts_and_windows():
    ep = Episodes(window=2.0)
    env = LearnVectorEnv(32, "random-faults", episodes=ep, n_substeps=1)
    _, info = env.reset(seed=3)
    sim, dt = env.sim, env.scenario.control_dt
    t0 = info["t"]
    assert np.all((t0 >= 0) & (t0 <= env.scenario.horizon - 2.0 + 1e-9)) and len(set(t0.round(6))) > 16
    np.testing.assert_array_equal(sim.steps * dt, t0)
    err = sim.ebuf[:, :8]  # true errors from the reference at the start
    assert np.all(np.abs(err[:, 1:3]) <= ep.tilt) and np.all(np.abs(err[:, 5:8]) <= ep.rate)
    assert np.abs(err[:, 1:3]).max() > 0.5 * ep.tilt
    np.testing.assert_array_equal(sim.max_steps, sim.steps + round(2.0 / dt))
    assert np.all(sim.x[:, 0] >= env.scenario.z_floor + ep.floor_margin)


def test_curriculum_raises_the_share_of_faulty_episodes():
    env = LearnVectorEnv(4, "random-faults", episodes=Episodes(fault_ramp=1000, fault_start=0.0))
    assert env.fault_share() == 0.0
    env.agent_steps = 500
    assert env.fault_share() == 0.5
    env.agent_steps = 10**6
    assert env.fault_share() == 1.0


@pytest.mark.parametrize(("mode", "setting"), [("ctbr", "digital"), ("hover", "digital"), ("ctbr", "realistic")])
def test_training_env_equals_the_evaluation_policy(mode, setting):
    """What the agent sees in the training env is what LearnedPolicy gives it in rollout.simulate:
    the same observations, bit for bit, up to the same end."""
    rng = np.random.default_rng(0)
    iface = Interface(action_mode=mode)
    w = rng.normal(0, 0.3, (iface.obs_dim, 4))

    def agent(o):
        return np.tanh(o.astype(np.float64) @ w)

    scen = make_scenario("heldout-faults", setting).replace(horizon=2.0)
    env = LearnVectorEnv(1, scen, interface=iface)
    obs, _ = env.reset(seed=[903], options={"fault_index": 903})
    seen_env = [obs[0].copy()]
    while True:
        obs, _, te, tr, info = env.step(agent(obs))
        if te[0] or tr[0]:
            seen_env.append(info["final_obs"][0].copy())
            break
        seen_env.append(obs[0].copy())
    seen_policy = []

    def logged(o):
        seen_policy.append(o[0].copy())
        return agent(o)

    pol = LearnedPolicy(logged, iface, 10, scen.nominal, scen.control_dt)
    traj = simulate(pol, scen, seeds=[903], options=[{"fault_index": 903}], policy=pol.act)
    assert len(seen_policy) == len(seen_env) - 1  # the policy never sees the last observation
    for a, b in zip(seen_policy, seen_env):
        np.testing.assert_array_equal(a, b)
    assert traj.end_step[0] * scen.control_dt == pytest.approx(info["final_info"]["t"][0])


def test_gym_make_v1_passes_the_env_checker():
    env = gym.make("QuadAttitudeFaultLearn-v0", episodes="explore")
    check_env(env.unwrapped, skip_render_check=True)
    envs = gym.make_vec("QuadAttitudeFaultLearn-v0", num_envs=4, episodes="explore")
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (4, Interface().obs_dim)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"action_mode": "rpm"}, "action_mode"),
        ({"history": 40}, "history"),
        ({"track": (0.5, 0.5, 0.5, 0.5)}, "sum"),
        ({"scale": (0.0, 1, 1, 1)}, "scale"),
    ],
)
def test_bad_interfaces_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Interface(**kwargs)


def test_bad_actions_are_refused():
    env = LearnVectorEnv(2, CALM)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="not finite"):
        env.step(np.array([[0, 0, 0, 0], [np.nan, 0, 0, 0]]))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(4))


def test_the_parallel_agent_step_equals_the_serial_one():
    """Large batches step with the package's parallel env kernel inside the agent step."""
    rng = np.random.default_rng(1)
    envs = [LearnVectorEnv(96, "random-faults", episodes="explore", n_substeps=1, parallel=p) for p in (False, True)]
    outs = [env.reset(seed=5)[0] for env in envs]
    np.testing.assert_array_equal(*outs)
    ended = 0
    for _ in range(60):
        a = rng.uniform(-1, 1, (96, 4))
        (o1, r1, te1, tr1, _), (o2, r2, te2, tr2, _) = (env.step(a) for env in envs)
        for x, y in ((o1, o2), (r1, r2), (te1, te2), (tr1, tr2)):
            np.testing.assert_array_equal(x, y)
        ended += int((te1 | tr1).sum())
    assert ended > 10  # episodes ended inside agent steps and restarted


def _filtered(itf: Interface, e: np.ndarray, edot: np.ndarray) -> np.ndarray:
    """The fine altitude entry's filtered error after each of a sequence of measurements."""
    from quad_ftc_gym.interface import S_ZFILTER, STATE_DIM, integrate

    lp = itf.pack(make_scenario("random-faults").nominal, 1e-3)
    state = np.zeros((1, STATE_DIM))
    obs = np.zeros((1, D.OBS_DIM), dtype=np.float32)
    out = []
    for ek, vk in zip(e, edot, strict=True):
        obs[0, D.O_E], obs[0, D.O_ED] = ek, vk
        integrate(obs, state, lp)
        out.append(state[0, S_ZFILTER])
    return np.array(out)


def test_the_altitude_filter_follows_a_climb_exactly_and_averages_barometer_noise():
    itf = Interface(fine=(0.02, 0.01, 0.01, 0.01), altitude_filter=0.5)
    dt, t = 1e-3, np.arange(3000) * 1e-3
    # Without noise, a climb at 0.5 m/s from 0.3 m: the filter starts at the first measurement
    # and lags the error by dt times the climb rate at most (its steady state).
    e = (0.3 + 0.5 * t).astype(np.float32)
    got = _filtered(itf, e, np.full_like(e, 0.5))
    assert np.abs(got - e).max() <= dt * 0.5 * 1.01
    # A barometer's white noise held for 20 ms: averaged over tau = 0.5 s, its standard deviation
    # falls by about sqrt(0.02 / (2 * 0.5)) = 0.14 (first-order filter of a 50 Hz sequence).
    noise = np.repeat(np.random.default_rng(0).normal(0.0, 0.1, 150), 20).astype(np.float32)
    got = _filtered(itf, noise, np.zeros_like(noise))
    assert 0.07 < got[1000:].std() / 0.1 < 0.25
    # The fine entry reads the filter (and without the option, the measurement).
    lp = itf.pack(make_scenario("random-faults").nominal, 1e-3)
    from quad_ftc_gym.interface import S_ZFILTER, STATE_DIM, features

    state = np.zeros((1, STATE_DIM))
    state[0, S_ZFILTER] = 0.01
    obs = np.zeros((1, D.OBS_DIM), dtype=np.float32)
    obs[0, D.O_E] = 0.5
    agent = np.zeros((1, itf.obs_dim), dtype=np.float32)
    features(obs, np.zeros((1, itf.history, 4)), state, lp, np.zeros((1, D.INFO_DIM)), agent)
    k = dict(itf.obs_layout())
    start = sum(size for name, size in itf.obs_layout()[: [n for n, _ in itf.obs_layout()].index("fine_error")])
    assert k["fine_error"] == 4 and agent[0, start] == pytest.approx(math.tanh(0.01 / 0.02))
    assert agent[0, 0] == pytest.approx(0.5)  # the raw entry stays the measurement
    with pytest.raises(ValueError, match=r"altitude_filter must be a time constant > 0 \[s\] or None, got 0.0"):
        Interface(altitude_filter=0.0)

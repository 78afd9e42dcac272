"""The residual mechanism: a zero residual is the base controller, bit for bit."""

import gymnasium as gym
import numpy as np
import pytest

from quad_ftc_gym import make_scenario
from quad_ftc_gym.controllers import BASES, NPFTC, NSMPDC, CompiledController, Controller
from quad_ftc_gym.residual import ResidualPolicy, ResidualVectorEnv, ResidualWrapper
from quad_ftc_gym.rollout import simulate

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


@pytest.mark.parametrize("setting", ["digital", "ideal"])
@pytest.mark.parametrize("period", [1, 7])
def test_zero_residual_reproduces_the_base_controller_bit_for_bit(setting, period):
    scen = make_scenario("paper-tracking", setting).replace(horizon=0.2 if setting == "digital" else 0.002)
    plain = gym.make("QuadAttitudeFault-v0", scenario=scen)
    ctrl = NPFTC.for_env(plain)
    obs, _ = plain.reset(seed=3)
    ctrl.reset(1)
    expected = [obs]
    done = False
    while not done:
        obs, _, te, tr, _ = plain.step(ctrl.act(obs))
        expected.append(obs)
        done = te or tr
    env = ResidualWrapper(gym.make("QuadAttitudeFault-v0", scenario=scen), NPFTC.for_env(plain), agent_period=period)
    obs, _ = env.reset(seed=3)
    got = [obs[:30]]
    done = False
    while not done:
        obs, _, te, tr, _ = env.step(np.zeros(4, dtype=np.float32))
        got.append(obs[:30])
        done = te or tr
    # The agent sees every period-th observation, and the last one.
    idx = list(range(0, len(expected), period))
    if idx[-1] != len(expected) - 1:
        idx.append(len(expected) - 1)
    assert np.array_equal(np.array(got), np.array(expected)[idx])


def test_the_residual_moves_the_command_by_beta():
    scen = make_scenario("paper-tracking").replace(horizon=0.1)
    env_plain = gym.make("QuadAttitudeFault-v0", scenario=scen)
    beta = np.array([0.1, 0.02, 0.02, 0.02])
    env = ResidualWrapper(
        gym.make("QuadAttitudeFault-v0", scenario=scen), NSMPDC.for_env(env_plain), beta=tuple(beta), agent_period=1
    )
    obs, _ = env.reset(seed=0)
    residual = np.array([1.0, -1.0, 0.0, 0.5])
    _, _, _, _, info = env.step(residual.astype(np.float32))
    base = NSMPDC.for_env(env_plain).act(obs[:30])  # NSMPDC has no state: the same base action
    expected = env.unwrapped.action_map.to_physical(np.clip(base + beta * residual, -1.0, 1.0))
    np.testing.assert_allclose(info["u_cmd"], expected, rtol=1e-12, atol=1e-12)


def test_the_agent_reward_is_the_sum_over_its_period():
    scen = make_scenario("paper-tracking").replace(horizon=0.1)
    plain = gym.make("QuadAttitudeFault-v0", scenario=scen)
    ctrl = NSMPDC.for_env(plain)
    obs, _ = plain.reset(seed=1)
    expected = 0.0
    for _ in range(5):
        obs, r, *_ = plain.step(ctrl.act(obs))
        expected += r
    env = ResidualWrapper(gym.make("QuadAttitudeFault-v0", scenario=scen), NSMPDC.for_env(plain), agent_period=5)
    env.reset(seed=1)
    _, reward, *_ = env.step(np.zeros(4, dtype=np.float32))
    assert reward == expected


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"beta": (0.1, 0.1, 0.1)}, "beta"),
        ({"beta": (0, 1, 1, 1)}, "beta"),
        ({"agent_period": 0}, "agent_period"),
        ({"agent_period": True}, "agent_period"),  # was taken as 1
    ],
)
def test_bad_arguments_are_rejected(kwargs, match):
    env = gym.make("QuadAttitudeFault-v0")
    with pytest.raises(ValueError, match=match):
        ResidualWrapper(env, NPFTC.for_env(env), **kwargs)


def test_nan_residual_raises():
    env = gym.make("QuadAttitudeFault-v0")
    w = ResidualWrapper(env, NPFTC.for_env(env))
    w.reset(seed=0)
    with pytest.raises(ValueError, match="not finite"):
        w.step(np.array([np.nan, 0, 0, 0]))


def _linear_agent(seed: int):
    """A deterministic, non-trivial residual: a fixed random linear map of the agent observation."""
    w = np.random.default_rng(seed).normal(scale=0.3, size=(34, 4))

    def fn(agent_obs):
        return np.tanh(np.asarray(agent_obs, dtype=np.float64) @ w)

    return fn


@pytest.mark.parametrize("base", ["npftc", "pid"])
def test_vector_residual_env_equals_single_wrapped_envs_across_autoresets(base):
    # Short random-fault episodes, some end inside an agent period (horizon not a multiple of 7).
    scen = make_scenario("random-faults").replace(horizon=0.1, n_substeps=1)
    n, period = 3, 7
    venv = ResidualVectorEnv(n, base, scenario=scen, agent_period=period)
    singles = [
        ResidualWrapper(gym.make("QuadAttitudeFault-v0", scenario=scen), base, agent_period=period) for _ in range(n)
    ]
    agent = _linear_agent(0)
    obs, _ = venv.reset(seed=10)
    s_obs = [env.reset(seed=10 + i)[0] for i, env in enumerate(singles)]
    ends = 0
    for _ in range(40):  # about 2.7 episodes each
        assert np.array_equal(obs, np.array(s_obs))
        action = agent(obs)
        obs, reward, te, tr, info = venv.step(action)
        for i, env in enumerate(singles):
            o, r, ste, str_, _ = env.step(action[i])
            assert (te[i], tr[i]) == (ste, str_)
            assert reward[i] == r
            if ste or str_:
                ends += 1
                assert np.array_equal(info["final_obs"][i], o)
                o, _ = env.reset()
            s_obs[i] = o
    assert ends >= 2 * n


def assert_same(a, b, where="output"):
    """``a`` and ``b`` equal bit for bit: arrays (dtype included), dicts (keys too), tuples, scalars."""
    assert type(a) is type(b), f"{where}: {type(a).__name__} vs {type(b).__name__}"
    if isinstance(a, dict):
        assert a.keys() == b.keys(), f"{where}: keys {sorted(a)} vs {sorted(b)}"
        for key in a:
            assert_same(a[key], b[key], f"{where}[{key!r}]")
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b), where
        for k, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{where}[{k}]")
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape, f"{where}: {a.dtype}{a.shape} vs {b.dtype}{b.shape}"
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), f"{where} differs"
    else:
        assert a == b, f"{where}: {a!r} vs {b!r}"


def base_state(env):
    """The base controller's per-episode state and sliding variables (none for Hover)."""
    base = env.base
    return (tuple(base.law_args()[1]), base.s) if isinstance(base, CompiledController) else ()


def run_side_by_side(base, setting, parallel=False, n=5, agent_steps=300, period=7):
    """The compiled agent step and the Python loop, stepped in lockstep with the same random
    residuals, compared bit for bit after every step; returns how the episodes ended."""
    # 100 control steps per episode: the time limit falls at step 2 of an agent period of 7, and
    # random residuals of this authority tilt some sub-envs past the (lowered) attitude limit
    # at other steps.
    scen = make_scenario("random-faults", setting).replace(horizon=0.1, n_substeps=1, attitude_limit=0.2)
    beta = (0.3, 1.0, 1.0, 0.3)
    compiled, python = (
        ResidualVectorEnv(n, base, scenario=scen, beta=beta, agent_period=period, parallel=parallel, compiled=c)
        for c in (True, False)
    )
    assert compiled.law is not None and python.law is None
    assert compiled.venv.sim.parallel == parallel
    assert_same(compiled.reset(seed=5), python.reset(seed=5), "reset")
    rng = np.random.default_rng(0)
    ends = {"terminated": 0, "truncated": 0, "inside a period": 0}
    for k in range(agent_steps):
        action = rng.uniform(-1.0, 1.0, (n, 4)).astype(np.float32)
        out = compiled.step(action)
        assert_same(out, python.step(action), f"agent step {k}")
        assert_same(base_state(compiled), base_state(python), f"base state after agent step {k}")
        _, _, terminated, truncated, info = out
        ends["terminated"] += int(terminated.sum())
        ends["truncated"] += int(truncated.sum())
        if "final_info" in info:
            steps = np.rint(info["final_info"]["t"][terminated | truncated] / scen.control_dt).astype(int)
            ends["inside a period"] += int(np.count_nonzero(steps % period))
    return ends


@pytest.mark.parametrize("setting", ["digital", "realistic"])
@pytest.mark.parametrize("base", sorted(BASES))
def test_the_compiled_agent_step_equals_the_python_loop(base, setting):
    """Observations, rewards, flags, infos (final and reset ones too), base actions and the base's
    own state: bit for bit, with episodes that end inside an agent period (and restart at its end)."""
    ends = run_side_by_side(base, setting)
    assert ends["truncated"] >= 5 and ends["terminated"] >= 5 and ends["inside a period"] >= 10, ends


def test_the_compiled_agent_step_with_the_parallel_env_kernel_equals_the_python_loop():
    # Few agent steps: a parallel call waits for a busy core on a loaded machine (ms per call).
    ends = run_side_by_side("pid", "digital", parallel=True, agent_steps=40)
    assert ends["terminated"] >= 5 and ends["inside a period"] >= 10, ends


def test_a_base_reset_for_another_batch_size_starts_again_in_both_paths():
    """A base shared with another batch (reset there for 7 envs) has arrays of 7 rows: both paths
    start its episodes again, as ``act_where`` does, instead of running the law past them."""
    scen = make_scenario("random-faults").replace(horizon=0.05, n_substeps=1)
    outs = []
    for compiled in (True, False):
        base = NPFTC.for_scenario(scen)
        env = ResidualVectorEnv(3, base, scenario=scen, agent_period=4, compiled=compiled)
        env.reset(seed=0)
        env.step(np.full((3, 4), 0.3))
        base.reset(7)
        outs.append([env.step(np.full((3, 4), 0.3)) for _ in range(5)])
        assert base.n_envs == 3
    assert_same(*outs)


def test_a_base_without_a_compiled_law_runs_the_python_loop():
    scen = make_scenario("nominal").replace(horizon=0.05)

    class Zero(Controller):
        def command(self, obs):
            return np.broadcast_to(self._center, (obs.shape[0], 4)).copy()

        def _reset_state(self, mask, fresh):
            pass

    base = Zero(scen.nominal, scen.control_dt)
    env = ResidualVectorEnv(3, base, scenario=scen, agent_period=4)
    assert env.law is None
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros((3, 4)))
    assert np.array_equal(info["base_action"], np.zeros((3, 4)))


@pytest.mark.parametrize("setting", ["digital", "ideal"])
def test_a_non_finite_base_action_raises_in_the_compiled_step_as_in_the_python_loop(setting):
    """A base law that blows up (here a NaN in its nominal airframe) gives NaN base actions, which
    the clip keeps and the env kernel refuses."""
    scen = make_scenario("nominal", setting).replace(horizon=0.1)
    messages = []
    for compiled in (True, False):
        env = ResidualVectorEnv(2, "pid", scenario=scen, agent_period=3, compiled=compiled)
        env.reset(seed=0)
        env.step(np.zeros((2, 4)))
        assert isinstance(env.base, CompiledController)
        env.base.params[0][:] = np.nan  # PIDParams.p, the nominal airframe
        with pytest.raises(ValueError, match="not finite") as err:
            env.step(np.zeros((2, 4)))
        messages.append(str(err.value))
    assert messages[0] == messages[1]


def test_residual_policy_replays_the_residual_env():
    """Evaluation's path (ResidualPolicy in rollout.simulate) takes the same actions as training's."""
    scen = make_scenario("heldout-faults").replace(horizon=0.2)
    period = 5
    agent = _linear_agent(1)
    env = ResidualWrapper(gym.make("QuadAttitudeFault-v0", scenario=scen), "nsmpdc", agent_period=period)
    obs, _ = env.reset(seed=4, options={"fault_index": 2})
    expected = [obs[:30]]
    done = False
    while not done:
        obs, _, te, tr, _ = env.step(agent(obs[None])[0])
        expected.append(obs[:30])
        done = te or tr
    base = NSMPDC(scen.nominal, scen.control_dt)
    policy = ResidualPolicy(agent, base, agent_period=period)
    traj = simulate(policy, scen, seeds=[4], options=[{"fault_index": 2}], policy=policy.act, record_every=period)
    assert np.array_equal(traj.obs[0], np.array(expected))


def test_vector_residual_env_trains_with_stable_baselines3():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO

    from agents.vec_env import Sb3VecEnv

    scen = make_scenario("random-faults").replace(horizon=0.05, n_substeps=1)
    env = Sb3VecEnv(ResidualVectorEnv(4, "nsmpdc", scenario=scen, agent_period=5))
    model = PPO("MlpPolicy", env, n_steps=16, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(128)
    assert model.num_timesteps >= 128


def test_vector_residual_env_rejects_bad_input():
    venv = ResidualVectorEnv(2, "npftc", scenario=make_scenario("nominal").replace(horizon=0.01))
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="not finite"):
        venv.step(np.array([[0, 0, 0, 0], [0, np.inf, 0, 0]]))
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros(4))
    with pytest.raises(TypeError, match=r"residual action must be real numbers .* got dtype complex128"):
        venv.step(np.zeros((2, 4), complex))  # was accepted, its imaginary part dropped with a warning
    with pytest.raises(ValueError, match="unknown base controller 'lqr'"):
        ResidualVectorEnv(2, "lqr")


def test_the_residual_env_is_registered_for_single_and_vector_use():
    env = gym.make("QuadAttitudeFaultResidual-v0", base="nsmpdc", scenario="paper-tracking")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (34,) and env.unwrapped.scenario.name == "paper-tracking"
    envs = gym.make_vec("QuadAttitudeFaultResidual-v0", num_envs=3, base="pid")
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (3, 34) and envs.base.name == "pid"

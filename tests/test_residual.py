"""The residual mechanism: a zero residual is the base controller, bit for bit."""

import gymnasium as gym
import numpy as np
import pytest

from quad_ftc_gym import make_scenario
from quad_ftc_gym.controllers import NPFTC, NSMPDC
from quad_ftc_gym.residual import ResidualWrapper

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
    env = ResidualWrapper(gym.make("QuadAttitudeFault-v0", scenario=scen), NSMPDC.for_env(env_plain), beta=tuple(beta))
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
    [({"beta": (0.1, 0.1, 0.1)}, "beta"), ({"beta": (0, 1, 1, 1)}, "beta"), ({"agent_period": 0}, "agent_period")],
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

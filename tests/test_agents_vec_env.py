"""The stable-baselines3 adapter of the native vector env."""

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecMonitor

from agents.vec_env import Sb3VecEnv, make_sb3_vec_env
from quad_ftc_gym import QuadAttitudeFaultVectorEnv, make_scenario


def short(horizon: float = 0.005):
    return make_scenario("random-faults").replace(horizon=horizon)


def test_time_limit_gives_terminal_observation_and_truncation_flag():
    env = make_sb3_vec_env(3, scenario=short())
    env.seed(1)
    obs = env.reset()
    assert obs.shape == (3, 30)
    for _ in range(4):
        obs, rew, dones, infos = env.step(np.zeros((3, 4), dtype=np.float32))
        assert not dones.any()
        assert all("terminal_observation" not in i for i in infos)
    obs, rew, dones, infos = env.step(np.zeros((3, 4), dtype=np.float32))
    assert dones.all()
    for i, info in enumerate(infos):
        assert info["TimeLimit.truncated"] is True
        term = info["terminal_observation"]
        assert term[29] == pytest.approx(0.005)  # the ended episode's last observation ...
        assert obs[i, 29] == 0.0  # ... while the returned one starts the next episode (same-step reset)
    assert rew.dtype == np.float32


def test_termination_is_not_a_truncation():
    scen = short(1.0)
    env = make_sb3_vec_env(2, scenario=scen)
    env.set_options({"initial_state": [scen.z_floor - 0.5, 0, 0, 0, 0, 0, 0, 0]})
    env.reset()
    _, _, dones, infos = env.step(np.zeros((2, 4), dtype=np.float32))
    assert dones.all()
    assert [i["TimeLimit.truncated"] for i in infos] == [False, False]
    assert [i["termination_reason"] for i in infos] == ["ground", "ground"]


def test_requires_same_step_autoreset():
    with pytest.raises(ValueError, match="SameStep"):
        Sb3VecEnv(QuadAttitudeFaultVectorEnv(2))


def test_ppo_trains_on_the_adapter():
    env = VecMonitor(make_sb3_vec_env(4, scenario=short(0.05)))
    model = PPO("MlpPolicy", env, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(256)
    assert model.num_timesteps == 256
    # VecMonitor saw complete episodes of the native env.
    assert len(model.ep_info_buffer) > 0


def test_runs_with_neighbouring_seeds_share_no_sub_env_stream():
    env = make_sb3_vec_env(4, scenario=short())
    a, b = env.seed(0), env.seed(1)
    assert len(set(a) | set(b)) == 8
    assert env.seed(0) == a  # and a seed still means the same streams

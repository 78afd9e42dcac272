"""The asymmetric actor-critic: the actor never depends on the privileged entries."""

import numpy as np
import pytest
import torch

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.vec_env import VecNormalize

from agents.policies import AsymmetricActorCriticPolicy
from agents.residual import ALGOS, ResidualSpec, build_agent, make_train_env
from quad_ftc_gym.interface import PRIVILEGED_DIM, Interface


def test_the_actor_ignores_the_privileged_entries_and_the_critic_reads_them(tmp_path):
    iface = Interface(privileged=True)
    spec = ResidualSpec("ppo", "none", interface=iface)
    env = make_train_env(spec, 4, {"norm_obs": False, "norm_reward": False})
    hp = {"policy": "AsymmetricPolicy", "n_steps": 16, "batch_size": 32, "policy_kwargs": {"net_arch": [8, 8]}}
    model = build_agent("ppo", env, hp, seed=0, actor_dim=iface.actor_dim)
    assert isinstance(model.policy, AsymmetricActorCriticPolicy)
    with torch.no_grad():
        for p in model.policy.action_net.parameters():  # not the zeroed head: outputs that can differ
            p.normal_()
    obs = np.random.default_rng(0).normal(size=(5, iface.obs_dim)).astype(np.float32)
    other = obs.copy()
    other[:, -PRIVILEGED_DIM:] += 10.0
    pol = model.policy
    with torch.no_grad():
        a1, v1 = pol._predict(torch.as_tensor(obs), True), pol.predict_values(torch.as_tensor(obs))
        a2, v2 = pol._predict(torch.as_tensor(other), True), pol.predict_values(torch.as_tensor(other))
    assert torch.equal(a1, a2)
    assert not torch.equal(v1, v2)
    model.learn(64)
    model.save(tmp_path / "m.zip")
    loaded = ALGOS["ppo"].load(tmp_path / "m.zip", device="cpu")
    assert isinstance(loaded.policy, AsymmetricActorCriticPolicy) and loaded.policy.actor_dim == iface.actor_dim
    assert isinstance(env, VecNormalize)


def test_the_asymmetric_policy_needs_the_privileged_task():
    spec = ResidualSpec("ppo", "none", interface=Interface())
    env = make_train_env(spec, 2, False)
    with pytest.raises(ValueError, match="privileged"):
        build_agent("ppo", env, {"policy": "AsymmetricPolicy", "n_steps": 16, "batch_size": 32})

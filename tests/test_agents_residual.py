"""Residual PPO and SAC: zero start, training, checkpoints that restore the same actions, bad input."""

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents.hyperparams import load_hyperparams, parse_expression
from agents.residual import (
    ResidualSpec,
    build_agent,
    deterministic_actions,
    live_policy,
    load_checkpoint,
    make_train_env,
    save_checkpoint,
)
from quad_ftc_gym import ActuatorModel, make_scenario
from quad_ftc_gym.controllers import CONTROLLERS
from quad_ftc_gym.rollout import simulate

pytestmark = pytest.mark.slow  # most tests here train an agent

SHORT = make_scenario("random-faults").replace(horizon=0.3, n_substeps=1)


def small_hyperparams(algo):
    hp = load_hyperparams(algo)
    if algo == "ppo":
        hp.update(n_steps=32, batch_size=64, n_epochs=2)
    else:
        hp.update(learning_starts=50, batch_size=32, buffer_size=2000)
    return hp


def trained(algo, base="nsmpdc", steps=256):
    spec = ResidualSpec(algo, base, agent_period=5)
    hp = small_hyperparams(algo)
    env = make_train_env(spec, 4, hp["normalize"], scenario=SHORT)
    model = build_agent(algo, env, hp, seed=0)
    model.learn(steps)
    return spec, model, env


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_a_fresh_agent_is_its_base_controller(algo):
    spec = ResidualSpec(algo, "npftc", agent_period=5)
    hp = load_hyperparams(algo)
    env = make_train_env(spec, 2, hp["normalize"], scenario=SHORT)
    model = build_agent(algo, env, hp, seed=1)
    scen = make_scenario("paper-tracking").replace(horizon=0.2)
    policy = live_policy(model, env, spec, scen)
    got = simulate(policy, scen, seeds=[0, 1], policy=policy.act)
    base = simulate(CONTROLLERS["npftc"](scen.nominal, scen.control_dt), scen, seeds=[0, 1])
    assert np.array_equal(got.obs, base.obs)


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_train_save_load_gives_identical_actions(algo, tmp_path):
    spec, model, env = trained(algo)
    assert model.num_timesteps >= 256
    path = save_checkpoint(tmp_path / "ckpt", model, env, spec)
    ckpt = load_checkpoint(path)
    assert ckpt.spec == spec and ckpt.num_timesteps == model.num_timesteps
    scen = make_scenario("heldout-faults").replace(horizon=0.3)
    live = live_policy(model, env, spec, scen)
    loaded = ckpt.policy(scen)
    a = simulate(live, scen, seeds=[3, 4], options=[{"fault_index": 3}, {"fault_index": 4}], policy=live.act)
    b = simulate(loaded, scen, seeds=[3, 4], options=[{"fault_index": 3}, {"fault_index": 4}], policy=loaded.act)
    assert np.array_equal(a.obs, b.obs)
    # The agent learnt something: its residual is no longer identically zero.
    obs = env.get_original_obs()
    assert np.abs(ckpt.residual(obs)).max() > 0


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_validating_a_live_agent_leaves_trainings_random_stream_alone(algo):
    # The validation copy is built by the policy's constructor, which draws initial weights.
    import torch

    spec, model, env = trained(algo)
    before = torch.random.get_rng_state()
    live_policy(model, env, spec, make_scenario("heldout-faults").replace(horizon=0.05))
    assert torch.equal(torch.random.get_rng_state(), before)


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_a_checkpoints_action_for_a_row_does_not_depend_on_the_rest_of_the_batch(algo, tmp_path):
    # torch's matrix product gives a row a result that depends on the batch size (batches of 5 and
    # 100 differed by 8e-10): an episode's actions depended on the episodes evaluated beside it.
    spec, model, env = trained(algo)
    ckpt = load_checkpoint(save_checkpoint(tmp_path / "ckpt", model, env, spec))
    obs = np.random.default_rng(0).normal(size=(101, 34))
    whole = ckpt.residual(obs)
    for size in (1, 2, 3, 5, 8, 17, 33, 64):
        parts = np.concatenate([ckpt.residual(obs[i : i + size]) for i in range(0, len(obs), size)])
        assert np.array_equal(parts, whole), size
    sb3, _ = model.predict(ckpt.normalize(obs), deterministic=True)  # the same network, up to rounding
    np.testing.assert_allclose(whole, sb3, rtol=0, atol=1e-6)
    # the shortcut past predict's per-call checks gives predict's bits on the same (row-wise) layers
    assert np.array_equal(whole, ckpt.model.predict(ckpt.normalize(obs), deterministic=True)[0])
    ckpt.model.policy.set_training_mode(True)  # and it does not act in training mode
    assert np.array_equal(ckpt.residual(obs), whole) and not ckpt.model.policy.training
    assert np.array_equal(ckpt.residual(obs[::-1])[::-1], whole)  # any strides
    with pytest.raises(ValueError, match=r"shape \(N, 34\), got shape \(34,\)"):
        ckpt.residual(obs[0])
    with pytest.raises(ValueError, match=r"got shape \(101, 1\)"):
        deterministic_actions(ckpt.model.policy)(obs[:, :1].astype(np.float32))


def test_a_checkpoint_refuses_another_control_rate(tmp_path):
    spec, model, env = trained("ppo", steps=64)
    ckpt = load_checkpoint(save_checkpoint(tmp_path / "c", model, env, spec))
    with pytest.raises(ValueError, match="Evaluate it in the digital setting"):
        ckpt.policy(make_scenario("paper-tracking", "ideal"))


def test_a_checkpoint_records_its_whole_setting_and_refuses_another_at_the_same_rate(tmp_path):
    spec, model, env = trained("ppo", steps=64)
    ckpt = load_checkpoint(save_checkpoint(tmp_path / "c", model, env, spec))
    digital = make_scenario("paper-tracking", "digital")
    assert ckpt.setting == digital.setting_record()
    assert json.loads((ckpt.path / "checkpoint.json").read_text())["setting"] == digital.setting_record()
    ckpt.policy(digital.replace(n_substeps=3))  # integration accuracy is not the setting
    same_rate = digital.replace(actuator=ActuatorModel.ideal())  # 1 kHz, no rotor limits
    assert same_rate.control_dt == digital.control_dt
    with pytest.raises(ValueError, match=r"differs \(actuator: trained .*'limited': True.*here .*'limited': False"):
        ckpt.policy(same_rate)
    with pytest.raises(ValueError, match=r"differs \(rate_limit: trained"):
        ckpt.policy(digital.replace(rate_limit=2 * digital.rate_limit))


@pytest.fixture
def checkpoint(tiny_checkpoint):
    return tiny_checkpoint


def copy(src, dst):
    import shutil

    shutil.copytree(src, dst)
    return dst


def test_missing_checkpoints_get_clear_errors(tmp_path, checkpoint):
    with pytest.raises(FileNotFoundError, match=r"no checkpoint at .*python -m train"):
        load_checkpoint(tmp_path / "nowhere")
    with pytest.raises(FileNotFoundError, match=r"has no checkpoint\.json"):
        load_checkpoint(tmp_path)
    c = copy(checkpoint, tmp_path / "c")
    (c / "model.zip").unlink()
    with pytest.raises(FileNotFoundError, match=r"missing model\.zip"):
        load_checkpoint(c)


@pytest.mark.parametrize("damage", ["truncate-model", "json", "format", "spec"])
def test_corrupt_checkpoints_get_clear_errors(tmp_path, checkpoint, damage):
    c = copy(checkpoint, tmp_path / "c")
    meta = json.loads((c / "checkpoint.json").read_text())
    if damage == "truncate-model":
        data = (c / "model.zip").read_bytes()
        (c / "model.zip").write_bytes(data[: len(data) // 2])
        match = "corrupt checkpoint .*model.zip does not match the sha256"
    elif damage == "json":
        (c / "checkpoint.json").write_text('{"format": ')
        match = "checkpoint.json is not valid JSON"
    elif damage == "format":
        (c / "checkpoint.json").write_text(json.dumps({"something": "else"}))
        match = "is not a 'quad-ftc-gym residual checkpoint' file"
    else:
        meta["spec"]["base"] = "lqr"
        (c / "checkpoint.json").write_text(json.dumps(meta))
        match = "unknown base controller 'lqr'"
    with pytest.raises((ValueError, FileNotFoundError), match=match):
        load_checkpoint(c)


def test_saving_over_a_checkpoint_is_atomic(tmp_path, checkpoint):
    spec, model, env = trained("ppo", steps=64)
    target = copy(checkpoint, tmp_path / "c")
    before = (target / "model.zip").read_bytes()

    class SaveError(RuntimeError):
        pass

    def explode(*args, **kwargs):
        raise SaveError

    env.save = explode  # fails after model.zip was written into the temporary folder
    with pytest.raises(SaveError):
        save_checkpoint(target, model, env, spec)
    assert (target / "model.zip").read_bytes() == before  # the old checkpoint is untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c"]  # and no temporary folder is left


def test_zoo_expressions_are_parsed_without_eval():
    from torch import nn

    assert parse_expression("dict(net_arch=[64, 64], activation_fn=nn.Tanh, log_std_init=-2.0)") == {
        "net_arch": [64, 64],
        "activation_fn": nn.Tanh,
        "log_std_init": -2.0,
    }
    with pytest.raises(ValueError, match="unsupported expression"):
        parse_expression("__import__('os').system('true')")
    with pytest.raises(ValueError, match="has no entry"):
        load_hyperparams("ppo", env_id="CartPole-v1")


def test_zoo_normalize_false_trains_and_evaluates_on_raw_observations(tmp_path):
    spec = ResidualSpec("ppo", "pid", agent_period=5)
    env = make_train_env(spec, 2, False, scenario=SHORT)
    assert not env.norm_obs and not env.norm_reward
    model = build_agent("ppo", env, small_hyperparams("ppo"), seed=0)
    model.learn(64)
    ckpt = load_checkpoint(save_checkpoint(tmp_path / "c", model, env, spec))
    obs = env.get_original_obs()
    assert np.array_equal(ckpt.normalize(obs), obs.astype(np.float32))


def _step_change(model, n=512):
    """Mean |mu(s) - mu(s')| of the deterministic policy over replayed transitions."""
    import torch

    torch.manual_seed(0)
    data = model.replay_buffer.sample(n, env=model._vec_normalize_env)
    with torch.no_grad():
        mu = model.actor(data.observations, deterministic=True)
        nxt = model.actor(data.next_observations, deterministic=True)
    return float((mu - nxt).norm(dim=1).mean())


def test_caps_makes_sacs_policy_change_less_between_consecutive_states():
    spec = ResidualSpec("sac", "nsmpdc", agent_period=5)
    changes = {}
    for caps in (0.0, 50.0):
        hp = {**small_hyperparams("sac"), "caps_temporal": caps, "caps_spatial": caps}
        env = make_train_env(spec, 4, hp["normalize"], scenario=SHORT)
        model = build_agent("sac", env, hp, seed=0)
        model.learn(600)
        assert model.caps_temporal == caps
        changes[caps] = _step_change(model)
    assert changes[0.0] > 0  # plain SAC's policy moved ...
    assert changes[50.0] < 0.5 * changes[0.0]  # ... and the penalised one varies far less


def test_caps_weights_are_checked():
    from agents.hyperparams import check_hyperparams

    with pytest.raises(ValueError, match=r"caps_temporal = -1\.0 must be >= 0"):
        check_hyperparams("sac", {**load_hyperparams("sac"), "caps_temporal": -1.0})
    with pytest.raises(ValueError, match="caps_temporal is not an argument of PPO"):
        check_hyperparams("ppo", {**load_hyperparams("ppo"), "caps_temporal": 1.0})
    assert check_hyperparams("sac", {**load_hyperparams("sac"), "caps_temporal": 1, "gamma": 0.9})["gamma"] == 0.9

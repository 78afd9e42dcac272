"""Hyperparameter files: every shipped one passes the check, and bad keys and values are refused
when the file is read, naming the file, the key, the value and what it must be."""

from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

from agents.hyperparams import ENV_ID, HYPERPARAMS_DIR, check_hyperparams, load_hyperparams

SHIPPED = sorted(HYPERPARAMS_DIR.rglob("*.yml"))


def algo_of(path: Path) -> str:
    return "sac" if "sac" in path.name else "ppo"


def write(folder: Path, algo: str, lines: str) -> Path:
    """A hyperparameter file: the shipped one of ``algo`` with ``lines`` (YAML) added to its entry."""
    path = folder / f"{algo}-test.yml"
    path.write_text(
        (HYPERPARAMS_DIR / f"{algo}.yml").read_text() + "".join(f"  {line}\n" for line in lines.split("\n"))
    )
    return path


@pytest.mark.parametrize("path", SHIPPED, ids=[str(p.relative_to(HYPERPARAMS_DIR)) for p in SHIPPED])
def test_every_shipped_hyperparameter_file_passes_the_check(path):
    hp = load_hyperparams(algo_of(path), path)
    assert hp["policy"] == "MlpPolicy" and hp["n_envs"] >= 1


@pytest.mark.parametrize(
    ("algo", "lines", "match"),
    [("sac", 'batch_size: "big"', "batch_size = 'big' must be an integer >= 1"),
     ("sac", "batch_size: 2.5", "batch_size = 2.5 must be an integer >= 1"),
     ("ppo", "batch_size: 0", "batch_size = 0 must be >= 1"),
     ("ppo", "n_steps: -5", "n_steps = -5 must be >= 1"),
     ("ppo", "n_epochs: 0", "n_epochs = 0 must be >= 1"),
     ("ppo", "learning_rate: 1e-4", r"learning_rate = '1e-4' must be a number > 0 \(YAML reads 1e-4 as a string: "
                                    r"write 1.0e-4, with a dot, or !!float 1e-4\)"),
     ("ppo", "learning_rate: .nan", "learning_rate = nan must be finite"),
     ("ppo", "learning_rate: -0.001", "learning_rate = -0.001 must be > 0"),
     ("sac", "gamma: 1.5", r"gamma = 1.5 must be in \[0, 1\]"),
     ("sac", "tau: -0.1", r"tau = -0.1 must be in \[0, 1\]"),
     ("ppo", "use_sde: 1", "use_sde = 1 must be true or false"),
     ("ppo", "bacth_size: 64", "bacth_size is not an argument of PPO nor a Zoo key; did you mean 'batch_size'?"),
     ("sac", "n_epochs: 3", "n_epochs is not an argument of SAC"),  # a PPO key in a SAC file
     ("sac", "seed: 3", "seed is set by python -m train --seed, not by a hyperparameter file"),
     ("sac", "train_freq: [4, epoch]", r"train_freq = \[4, 'epoch'\] must be \[n >= 1, 'step' or 'episode'\]"),
     ("sac", "train_freq: 0", "train_freq = 0 must be >= 1"),
     ("sac", "target_update_interval: 0", "target_update_interval = 0 must be >= 1"),
     ("sac", "ent_coef: big", "ent_coef = 'big' must be 'auto', 'auto_<initial value > 0>' or a number"),
     ("sac", "target_entropy: lots", "target_entropy = 'lots' must be 'auto' or a number"),
     ("sac", "action_noise: normal", "action_noise = 'normal' must be an object of class ActionNoise"),
     ("sac", "policy: FancyPolicy", "policy = 'FancyPolicy' is not a policy of SAC"),
     ("sac", "n_envs: 0", "n_envs = 0 must be >= 1"),
     ("sac", "normalize: {norm_ob: true}", "normalize.norm_ob is not an argument of VecNormalize; did you mean 'norm_obs'"),
     ("sac", "normalize: {gamma: 2.0}", r"normalize.gamma = 2.0 must be in \[0, 1\]"),
     ("sac", 'policy_kwargs: "dict(net_arch=[64, 64]"', r"policy_kwargs: 'dict\(net_arch=\[64, 64\]' is not a Python "
                                                      "expression"),
     ("sac", 'policy_kwargs: "dict(log_std_int=-2.0)"', "policy_kwargs.log_std_int is not an argument of SAC's "
                                                        "MlpPolicy; did you mean 'log_std_init'?"),
     ("sac", 'policy_kwargs: "dict(net_arch=[64, 0])"', r"policy_kwargs.net_arch = \[64, 0\] must list layer sizes"),
     ("ppo", 'policy_kwargs: "dict(net_arch=dict(pi=[64], qf=[64]))"', r"net_arch has the keys \['qf'\]; valid: "
                                                                        r"\['pi', 'vf'\]"),
     ("ppo", 'policy_kwargs: "dict(use_sde=True)"', "policy_kwargs.use_sde is set by the top-level use_sde"),
     ("ppo", "policy_kwargs: {activation_fn: Tanhh}", r"policy_kwargs.activation_fn = 'Tanhh' must be a Module class "
                                                       r"\(nn.<Name>\)"),
     ("ppo", 'policy_kwargs: "dict(optimizer_kwargs=dict(lr=0.1))"', "optimizer_kwargs.lr is set by learning_rate")],
)  # fmt: skip
def test_a_bad_key_or_value_is_refused_when_the_file_is_read(tmp_path, algo, lines, match):
    path = write(tmp_path, algo, lines)
    with pytest.raises(ValueError, match=match) as e:
        load_hyperparams(algo, path)
    assert str(e.value).startswith(f"hyperparameter file {path}: ")


def test_values_sb3_takes_are_kept_in_the_form_it_needs(tmp_path):
    """A YAML float that is an integer (1e5 with !!float), a train_freq list and an activation by
    name are what SB3 accepts once converted: an int, a tuple, the nn class."""
    from torch import nn

    lines = "buffer_size: !!float 1e5\ntrain_freq: [2, episode]\npolicy_kwargs: {activation_fn: nn.Tanh, net_arch: [8]}"
    hp = load_hyperparams("sac", write(tmp_path, "sac", lines))
    assert hp["buffer_size"] == 100_000 and isinstance(hp["buffer_size"], int)
    assert hp["train_freq"] == (2, "episode")
    assert hp["policy_kwargs"] == {"activation_fn": nn.Tanh, "net_arch": [8]}
    assert hp["n_timesteps"] == 3e5 and hp["ent_coef"] == "auto_0.01"  # everything else as it was


def test_a_sweep_override_is_checked_like_a_file(tmp_path):
    hp = {**load_hyperparams("ppo"), "clip_range": 0}
    with pytest.raises(ValueError, match=r"^sweep 'x': clip_range = 0 must be > 0$"):
        check_hyperparams("ppo", hp, "sweep 'x'")


def test_a_file_that_is_not_a_hyperparameter_file_says_so(tmp_path):
    with pytest.raises(FileNotFoundError, match="is a folder, not a hyperparameter file"):
        load_hyperparams("ppo", tmp_path)
    bad = tmp_path / "bad.yml"
    bad.write_text(f"{ENV_ID}: [unclosed\n")
    with pytest.raises(ValueError, match=f"hyperparameter file {bad} is not valid YAML"):
        load_hyperparams("ppo", bad)
    bad.write_text(f"{ENV_ID}: 5\n")
    with pytest.raises(ValueError, match="must be a mapping of hyperparameters, got 5"):
        load_hyperparams("ppo", bad)

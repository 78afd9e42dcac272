"""Any user's policy through the command line: a factory by import path and a stable-baselines3
model file (eval.external, docs/your-policy.md)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from eval.evaluate import main as evaluate
from eval.external import ExternalPolicy, load_external

REPO = Path(__file__).resolve().parents[1]


def _scores(run: Path) -> dict:
    return json.loads((run / "scores.json").read_text())


@pytest.mark.slow
def test_the_documented_example_evaluates_a_hand_written_policy(tmp_path):
    """Exactly the command of docs/your-policy.md, as a user runs it from the repository."""
    doc = (REPO / "docs" / "your-policy.md").read_text()
    command = "python -m eval --policies docs.examples.hand_policy:make_policy --tasks paper-tracking-digital"
    assert command in doc
    out = subprocess.run(
        [sys.executable, *command.split()[1:], "--no-figures", "--out", str(tmp_path)],
        check=False, cwd=REPO, capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    (run,) = tmp_path.iterdir()
    rec = _scores(run)
    (row,) = rec["rows"]
    assert row["policy"] == "hand-pd" and row["kind"] == "external" and row["task"] == "paper-tracking-digital-v1"
    assert row["failures"] == 0 and row["episodes"] == 1 and np.isfinite(row["score"])
    assert rec["tasks"]["paper-tracking-digital-v1"]["digest"]
    assert rec["command"].startswith("python -m eval --policies docs.examples.hand_policy:make_policy")
    assert "hand-pd" in out.stdout and "paper-tracking-digital-v1" in out.stdout
    rows = json.loads((run / "results.json").read_text())
    assert {r["channel"] for r in rows} == {"z", "phi", "theta", "psi"} and {r["task"] for r in rows} == {row["task"]}


@pytest.fixture(scope="module")
def sb3_model(tmp_path_factory) -> Path:
    """A plain SB3 PPO on QuadAttitudeFault-v0 (untrained; weights fixed by the seed) with the
    VecNormalize statistics of a few hundred steps beside it."""
    pytest.importorskip("stable_baselines3")
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    import quad_ftc_gym  # noqa: F401

    folder = tmp_path_factory.mktemp("sb3")
    venv = VecNormalize(DummyVecEnv([lambda: gym.make("QuadAttitudeFault-v0", scenario="paper-tracking")]))
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, seed=0, device="cpu")
    model.learn(64)
    model.save(folder / "model.zip")
    venv.save(str(folder / "vecnormalize.pkl"))
    return folder / "model.zip"


@pytest.mark.slow
def test_an_sb3_model_file_is_evaluated_through_the_command_line(sb3_model, tmp_path):
    run = evaluate(["--policies", str(sb3_model), "pid", "--tasks", "paper-tracking-digital", "--no-figures",
                    "--out", str(tmp_path)])  # fmt: skip
    rows = {r["policy"]: r for r in _scores(run)["rows"]}
    assert set(rows) == {sb3_model.parent.name, "pid"}  # a model.zip is named after its folder
    agent = rows[sb3_model.parent.name]
    assert agent["kind"] == "external" and agent["episodes"] == 1
    assert rows["pid"]["score"] == pytest.approx(0.0, abs=1e-9)  # the reference itself
    # The loaded policy is the saved one, with the saved normalisation: same actions as SB3's own.
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    policy = load_external(str(sb3_model))
    obs = np.random.default_rng(0).normal(size=(5, 30)).astype(np.float32)
    venv = DummyVecEnv([lambda: gym.make("QuadAttitudeFault-v0")])
    vecnorm = VecNormalize.load(str(sb3_model.with_name("vecnormalize.pkl")), venv)
    vecnorm.training = False
    expected, _ = PPO.load(sb3_model, device="cpu").predict(vecnorm.normalize_obs(obs), deterministic=True)
    # (to float32 rounding: the loaded layers sum row by row, eval.external, SB3's multiply batches)
    np.testing.assert_allclose(policy.act(obs), expected, rtol=1e-6, atol=1e-7)


def test_a_policy_of_one_observation_is_called_per_episode():
    calls = []

    class One:
        def act(self, obs):
            assert obs.shape == (30,)
            calls.append(1)
            return np.full(4, 0.1)

    p = ExternalPolicy(One(), "one")
    np.testing.assert_array_equal(p.act(np.zeros((3, 30), dtype=np.float32)), np.full((3, 4), 0.1))
    assert len(calls) == 3


@pytest.mark.parametrize("batched", [True, False])
def test_a_stateful_policy_is_called_once_per_step_and_sees_each_observation_once(batched):
    """Finding out whether a policy takes batches called it on the first batch, then again row by row."""

    class Stateful:
        def __init__(self):
            self.calls = 0
            self.seen = []

        def act(self, obs):
            self.calls += 1
            if obs.shape != ((3, 30) if batched else (30,)):
                raise ValueError(f"observations {obs.shape}")
            self.seen.extend(np.atleast_2d(obs)[:, 0])
            return np.full(obs.shape[:-1] + (4,), 0.1)

    obj = Stateful()
    p = ExternalPolicy(obj, "stateful")
    steps = [np.full((3, 30), 10 * k + np.arange(3)[:, None], dtype=np.float32) for k in range(2)]
    for obs in steps:
        np.testing.assert_array_equal(p.act(obs), np.full((3, 4), 0.1))
    assert obj.calls == (2 if batched else 6)  # once per step (per episode and step, one at a time)
    assert obj.seen == [0, 1, 2, 10, 11, 12]


def test_predict_style_and_wrong_outputs():
    class Predict:
        def predict(self, obs):
            return np.zeros((obs.shape[0], 4)), None

    assert ExternalPolicy(Predict(), "p").act(np.zeros((2, 30))).shape == (2, 4)

    class Wrong:
        def act(self, obs):
            return np.zeros(3)

    with pytest.raises(
        ValueError, match=r"returned actions of shape \(3,\) for observations of shape \(30,\); expected \(4,\)"
    ):
        ExternalPolicy(Wrong(), "w").act(np.zeros((2, 30)))

    class ThreeChannels:  # a batch in, a batch out, one channel short
        def act(self, obs):
            return np.zeros((obs.shape[0], 3))

    with pytest.raises(
        ValueError, match=r"returned actions of shape \(2, 3\) for observations of shape \(2, 30\); expected \(2, 4\)"
    ):
        ExternalPolicy(ThreeChannels(), "three").act(np.zeros((2, 30)))
    with pytest.raises(TypeError, match="neither act"):
        ExternalPolicy(object(), "x")

    class Complex:  # was taken with numpy's ComplexWarning, the imaginary part dropped
        def act(self, obs):
            return np.zeros((obs.shape[0], 4), complex)

    with pytest.raises(
        TypeError, match=r"the actions policy .c. returned must be real numbers .* got dtype complex128"
    ):
        ExternalPolicy(Complex(), "c").act(np.zeros((2, 30)))


@pytest.mark.parametrize(
    "name, match",
    [
        ("no_such_module_xyz:make", "cannot import module 'no_such_module_xyz'"),
        ("eval.external:no_such_factory", "has no callable 'no_such_factory'"),
        ("missing/model.zip", "no stable-baselines3 model file"),
    ],
)
def test_bad_external_policies_get_clear_errors(name, match, capsys):
    with pytest.raises(SystemExit):
        evaluate(["--policies", name, "--tasks", "paper-tracking-digital", "--no-figures"])
    assert match in capsys.readouterr().err


@pytest.mark.parametrize("n", [1, 3, 4, 5])
def test_a_policy_of_one_observation_is_told_apart_from_a_batched_one(n):
    """Two policies of one observation that the batched probe mistook for batched ones: one that
    cannot be copied (it was then handed the batch), and one whose answer to a batch of up to four
    observations, a slice of it, has one row per observation."""
    import threading

    class Locked:
        def __init__(self):
            self.lock = threading.Lock()  # cannot be deep-copied

        def act(self, obs):
            assert obs.shape == (30,), obs.shape
            return np.full(4, 0.2)

    class Slicing:
        def act(self, obs):
            return -0.1 * obs[0:4]

    obs = np.ones((n, 30), dtype=np.float32)
    np.testing.assert_array_equal(ExternalPolicy(Locked(), "locked").act(obs), np.full((n, 4), 0.2))
    np.testing.assert_allclose(ExternalPolicy(Slicing(), "slicing").act(obs), np.full((n, 4), -0.1), rtol=1e-6)

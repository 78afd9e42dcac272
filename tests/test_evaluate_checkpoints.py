"""Trained residual agents as evaluation policies: paired with their base, clear errors."""

import csv
import json
import re
import shutil
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

from eval.evaluate import main
from quad_ftc_gym import make_scenario
from quad_ftc_gym.controllers import CONTROLLERS


@pytest.fixture
def checkpoint(tiny_checkpoint):
    return tiny_checkpoint


def test_a_checkpoint_is_evaluated_beside_its_base_on_the_same_episodes(tmp_path, checkpoint):
    out = main(["--policies", str(checkpoint), "--scenarios", "heldout-faults", "--settings", "digital",
                "--heldout", "2", "--out", str(tmp_path), "--no-figures"])  # fmt: skip
    with (out / "results.csv").open() as f:
        rows = list(csv.DictReader(f))
    policies = {r["policy"] for r in rows}
    assert policies == {"ppo-nsmpdc", "nsmpdc"}  # the base joined the evaluation by itself
    for pol in policies:
        assert sorted({r["options"] for r in rows if r["policy"] == pol}) == sorted(
            json.dumps({"fault_index": k}) for k in (0, 1)
        )
    pairs = (out / "residual_vs_base.md").read_text()
    assert "| heldout-faults | digital | ppo-nsmpdc | nsmpdc | z | 2 |" in pairs


def test_a_checkpoint_is_skipped_in_the_setting_it_was_not_trained_in(tmp_path, checkpoint, capsys):
    out = main(["--policies", str(checkpoint), "--scenarios", "paper-tracking", "--settings", "ideal", "digital",
                "--out", str(tmp_path), "--no-figures"])  # fmt: skip
    table = (out / "table.md").read_text()
    assert "| phi | ppo-nsmpdc | - | - |" in table  # no ideal-setting numbers
    assert "skipped on paper-tracking (ideal): ppo-nsmpdc: trained in the digital setting" in capsys.readouterr().out


def test_missing_and_corrupt_checkpoints_are_refused_before_anything_runs(tmp_path, checkpoint, capsys):
    with pytest.raises(SystemExit):
        main(["--policies", str(tmp_path / "nope"), "--out", str(tmp_path / "runs")])
    err = capsys.readouterr().err
    assert "no checkpoint at" in err and f"Fixed controllers: {sorted(CONTROLLERS)}" in err
    bad = shutil.copytree(checkpoint, tmp_path / "bad")
    (bad / "model.zip").write_bytes(b"PK\x03\x04 not really a zip")
    with pytest.raises(SystemExit):
        main(["--policies", str(bad), "--out", str(tmp_path / "runs")])
    assert "corrupt checkpoint" in capsys.readouterr().err
    unlisted = shutil.copytree(checkpoint, tmp_path / "unlisted")
    meta = json.loads((unlisted / "checkpoint.json").read_text())
    (unlisted / "checkpoint.json").write_text(json.dumps({**meta, "sha256": {}}))
    (unlisted / "model.zip").unlink()
    with pytest.raises(SystemExit):
        main(["--policies", str(unlisted), "--out", str(tmp_path / "runs")])
    assert "is missing model.zip" in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()  # nothing was started


@pytest.mark.parametrize(
    ("key", "value", "match"),
    [("var", -1.0, "obs_norm.var must be finite and >= 0 (entry 3 is -1.0)"),
     ("var", float("inf"), "obs_norm.var must be finite and >= 0 (entry 3 is inf)"),
     ("mean", float("nan"), "obs_norm.mean must be finite (entry 3 is nan)"),
     ("agent_period", 0, "agent_period must be an integer >= 1 control steps, got 0"),
     ("epsilon", -1e-8, "obs_norm.epsilon must be finite and > 0 (entry 0 is -1e-08)"),
     ("clip_obs", 0.0, "obs_norm.clip_obs must be finite and > 0 (entry 0 is 0.0)")],
)  # fmt: skip
def test_impossible_observation_statistics_and_agent_period_are_refused_before_anything_runs(
    tmp_path, checkpoint, capsys, key, value, match
):
    from agents.checkpoint import read_checkpoint

    bad = shutil.copytree(checkpoint, tmp_path / "bad")
    meta = json.loads((bad / "checkpoint.json").read_text())
    if key == "agent_period":
        meta["spec"][key] = value
    elif key in ("epsilon", "clip_obs"):
        meta["obs_norm"][key] = value
    else:
        meta["obs_norm"][key][3] = value
    (bad / "checkpoint.json").write_text(json.dumps(meta))  # (not hashed: the files' hashes still match)
    with pytest.raises(ValueError, match=f"corrupt checkpoint {re.escape(str(bad))}: .*{re.escape(match)}"):
        read_checkpoint(bad)
    with pytest.raises(SystemExit):
        main(["--policies", str(bad), "--scenarios", "heldout-faults", "--settings", "digital", "--heldout", "1",
              "--out", str(tmp_path / "runs"), "--no-figures"])  # fmt: skip
    assert match in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()  # nothing was started


def test_results_doc_reports_the_residual_experiments_of_several_folders(tmp_path, capsys):
    from eval.results_doc import main as results_doc
    from train.train import main as train

    tiny = tmp_path / "tiny.yml"
    tiny.write_text(
        "QuadAttitudeFaultResidual-v0:\n  policy: 'MlpPolicy'\n  normalize: true\n  n_steps: 64\n  batch_size: 64\n"
        '  n_epochs: 1\n  policy_kwargs: "dict(log_std_init=-2.0, net_arch=[16, 16])"\n'
    )
    # Two experiments (folders), each with its own evaluation run: the section pools their seeds.
    common = ["--out", str(tmp_path / "runs"), "--no-figures"]
    folders, evals = [tmp_path / "first", tmp_path / "second"], []
    for seed, training in enumerate(folders):
        train(["--algo", "ppo", "--base", "pid", "--seed", str(seed), "--timesteps", "128", "--n-envs", "2",
               "--eval-freq", "64", "--eval-episodes", "1", "--hyperparams", str(tiny), "--out", str(training),
               "--name", f"ppo-pid-seed{seed}", "--no-progress"])  # fmt: skip
        evals.append(main(["--policies", str(training / f"ppo-pid-seed{seed}" / "best"), "--scenarios",
                           "heldout-faults", "--settings", "digital", "--heldout", "2", *common]))  # fmt: skip
    paper = main(["--policies", "pid", "--scenarios", "paper-tracking", "--settings", "digital", *common])
    docs = tmp_path / "docs"
    results_doc([str(paper), str(evals[0]), "--residual", *map(str, evals), "--training", *map(str, folders),
                 "--docs", str(docs)])  # fmt: skip
    text = (docs / "results.md").read_text()
    row = next(line for line in text.splitlines() if line.startswith("| ppo+pid | 2 | 2 |"))
    assert row.endswith("of 2 seeds |")
    assert "| ppo-pid-seed0 | 128 |" in text and "| ppo-pid-seed1 | 128 |" in text
    assert f"--residual {evals[0]} {evals[1]} --training {folders[0]} {folders[1]}" in text
    assert (docs / "figures" / "training_curves.png").stat().st_size > 10_000
    with pytest.raises(SystemExit):  # a folder without finished runs is named, not silently empty
        results_doc([str(paper), str(evals[0]), "--residual", str(evals[0]), "--training", str(tmp_path / "runs")])
    with pytest.raises(SystemExit):  # one seed passed twice would shrink the spread
        results_doc([str(paper), str(evals[0]), "--residual", str(evals[0]), str(evals[0]),
                     "--training", *map(str, folders), "--docs", str(tmp_path / "docs2")])  # fmt: skip
    assert "evaluated twice" in capsys.readouterr().err


def test_the_shipped_checkpoints_load_and_fly():
    import numpy as np

    from agents.residual import load_checkpoint
    from eval.evaluate import SHIPPED_CHECKPOINTS, shipped_checkpoints
    from quad_ftc_gym.rollout import simulate

    shipped = shipped_checkpoints()
    # Every residual agent the provenance table lists is shipped, and nothing else is.
    rows = [line.split("`")[1] for line in (SHIPPED_CHECKPOINTS / "README.md").read_text().splitlines()
            if line.startswith("| `")]  # fmt: skip
    scratch = [name for name in rows if load_checkpoint(SHIPPED_CHECKPOINTS / name).spec.base == "none"]
    listed = [name for name in rows if name not in scratch]
    assert {"ppo-scratch", "ppo-ctbr"} <= set(scratch)  # the from-scratch agents are on the board, not in the table
    assert sorted(Path(p).name for p in shipped) == sorted(listed) and len(listed) >= 4
    scen = make_scenario("paper-tracking").replace(horizon=0.5)
    for path in shipped:
        ckpt = load_checkpoint(path)  # hashes match
        assert ckpt.spec.setting == "digital" and ckpt.spec.base in CONTROLLERS
        policy = ckpt.policy(scen)
        traj = simulate(policy, scen, seeds=[0], policy=policy.act)
        assert traj.reason == [""] and np.isfinite(traj.obs).all()


def test_planning_an_evaluation_of_checkpoints_imports_neither_torch_nor_the_models(checkpoint):
    """The parent process reads what each agent is from checkpoint.json; the workers load them."""
    import subprocess
    import sys

    code = (
        "import sys; from eval.evaluate import parse_args, validate; from eval.runs import skip_reason; "
        f"cfg = parse_args(['--policies', {str(checkpoint)!r}, 'pid']); validate(cfg); "
        "assert cfg.policies[-1] == 'nsmpdc', cfg.policies; "
        f"assert skip_reason({str(checkpoint)!r}, 'paper-tracking', 'ideal'); "
        "print(sorted(m for m in ('torch', 'stable_baselines3') if m in sys.modules))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]"


def test_the_checkpoint_format_knows_every_algorithm_and_no_other():
    from agents.checkpoint import ALGO_NAMES
    from agents.residual import ALGOS

    assert tuple(ALGOS) == ALGO_NAMES

"""The training command: run folder, validation against the base, resume, bad input."""

import csv
import json
import shutil
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

from agents.residual import load_checkpoint
from train.train import main

pytestmark = pytest.mark.slow  # every test here trains an agent

TINY = ["--n-envs", "2", "--eval-freq", "128", "--eval-episodes", "1", "--checkpoint-freq", "128", "--no-progress"]


def rows(run):
    with (run / "evaluations.csv").open() as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("train")
    return main(["--algo", "ppo", "--base", "nsmpdc", "--timesteps", "256", "--out", str(out), "--name", "r", *TINY,
                 "--hyperparams", str(small_ppo(out))])  # fmt: skip


def small_ppo(folder):
    text = (
        "QuadAttitudeFaultResidual-v0:\n  n_envs: 2\n  policy: 'MlpPolicy'\n  normalize: true\n"
        "  n_steps: 64\n  batch_size: 64\n  n_epochs: 1\n"
        '  policy_kwargs: "dict(log_std_init=-2.0, net_arch=[16, 16])"\n'
    )
    path = folder / "tiny.yml"
    path.write_text(text)
    return path


def test_a_run_folder_has_everything_evaluation_and_resume_need(run):
    for name in ("config.json", "hyperparams.yml", "evaluations.csv", "summary.json"):
        assert (run / name).is_file(), name
    for ckpt in ("best", "final", "checkpoints/latest", "checkpoints/step_128"):
        assert load_checkpoint(run / ckpt).spec.base == "nsmpdc"
    assert any((run / "tb").rglob("events.out.tfevents.*"))
    evals = rows(run)
    assert [int(r["step"]) for r in evals] == [0, 128, 256]
    # Step 0 is the base controller itself: its own reference, so exactly 1.
    assert float(evals[0]["score"]) == 1.0 and evals[0]["best"] == "True"
    summary = json.loads((run / "summary.json").read_text())
    assert summary["timesteps"] == 256 and summary["agent_steps_per_s"] > 0


def test_resume_continues_the_step_count(run):
    main(["--resume", str(run), "--timesteps", "512", "--no-progress"])
    assert load_checkpoint(run / "final").num_timesteps == 512
    steps = [int(r["step"]) for r in rows(run)]
    assert steps[:3] == [0, 128, 256] and steps[-1] == 512 and steps == sorted(steps)
    assert json.loads((run / "config.json").read_text())["config"]["timesteps"] == 256  # the original record


def test_from_scratch_has_full_authority_and_is_measured_against_pid(tmp_path):
    """--base none: the agent's action is the env's (beta 1), its scores are ITAE / PID's, and the
    checkpoint evaluates with its zero base (python -m eval takes it like any agent)."""
    from quad_ftc_gym.controllers import PID
    from quad_ftc_gym.residual import VALIDATION_START, validation_metrics
    from quad_ftc_gym.scenarios import make_scenario

    run = main(["--algo", "ppo", "--base", "none", "--timesteps", "128", "--out", str(tmp_path), "--name", "s",
                *TINY, "--hyperparams", str(small_ppo(tmp_path))])  # fmt: skip
    ckpt = load_checkpoint(run / "best")
    assert ckpt.spec.base == "none" and ckpt.spec.beta == (1.0, 1.0, 1.0, 1.0)
    scen = make_scenario("heldout-faults")
    pid = validation_metrics(PID.for_scenario(scen), scen, [VALIDATION_START])
    agent = validation_metrics(ckpt.policy(scen), scen, [VALIDATION_START])
    val = ckpt.meta["validation"]
    # (the live agent normalises with VecNormalize, the checkpoint with its saved statistics: 1e-9 apart)
    assert val["score"] == pytest.approx(float((agent["itae"] / pid["itae"]).mean()), rel=1e-6)
    assert val["itae_ratio"] == pytest.approx((agent["itae"] / pid["itae"]).tolist(), rel=1e-6)  # per channel
    best_row = [r for r in rows(run) if r["best"] == "True"][-1]
    assert float(best_row["itae_z"]) == pytest.approx(agent["itae"][0], rel=1e-6)  # the csv: the ITAE itself
    assert val["survival"] == pytest.approx(agent["survival"], abs=0.01) and val["failures"] == agent["failures"]
    assert float(rows(run)[0]["survival_s"]) < 5.0  # a fresh agent commands hover and falls over


def test_from_scratch_on_the_learning_task_trains_saves_and_evaluates_its_interface(tmp_path, monkeypatch):
    """--interface ctbr: the agent trains on QuadAttitudeFaultLearn-v0's batch, its checkpoint records
    the interface, and it evaluates as a LearnedPolicy with the scores validation gave it."""
    from quad_ftc_gym.interface import Interface, LearnedPolicy
    from quad_ftc_gym.residual import VALIDATION_START, validation_metrics
    from quad_ftc_gym.scenarios import make_scenario

    hp = tmp_path / "learn.yml"
    hp.write_text(
        "QuadAttitudeFaultLearn-v0:\n  n_envs: 4\n  policy: 'MlpPolicy'\n  normalize: true\n"
        "  n_steps: 32\n  batch_size: 64\n  n_epochs: 1\n"
        '  policy_kwargs: "dict(log_std_init=-1.0, net_arch=[16, 16])"\n'
    )
    run = main(["--algo", "ppo", "--base", "none", "--interface", "ctbr", "--timesteps", "128", "--out", str(tmp_path),
                "--name", "l", *TINY, "--n-envs", "4", "--hyperparams", str(hp)])  # fmt: skip
    ckpt = load_checkpoint(run / "best")
    assert ckpt.spec.interface == Interface() and ckpt.spec.label == "ppo+ctbr"
    assert len(ckpt.meta["obs_norm"]["mean"]) == Interface().obs_dim
    scen = make_scenario("heldout-faults")
    policy = ckpt.policy(scen)
    assert isinstance(policy, LearnedPolicy)
    agent = validation_metrics(policy, scen, [VALIDATION_START])
    val = ckpt.meta["validation"]
    assert val["survival"] == pytest.approx(agent["survival"], abs=0.01) and val["failures"] == agent["failures"]
    assert json.loads((run / "config.json").read_text())["config"]["interface"] == "ctbr"

    # The learning study evaluates the run once and keeps its scores beside it under a digest
    import eval.studies.learning as study

    first = study.measure(tmp_path)
    assert (run / study.CACHE).is_file() and [r["run"] for r in first] == [f"{tmp_path.name}/l"]  # folder/run
    with monkeypatch.context() as m:
        m.setattr(study, "measure_runs", lambda *a, **k: pytest.fail("a cached run was evaluated again"))
        assert study.measure(tmp_path) == first
    (run / study.CACHE).write_text(json.dumps({"digest": "stale", "record": {}}))  # another checkpoint's
    assert study.measure(tmp_path) == first


def test_an_existing_run_folder_is_never_overwritten(run):
    with pytest.raises(SystemExit, match="exists; continue it with --resume"):
        main(["--algo", "ppo", "--base", "nsmpdc", "--out", str(run.parent), "--name", run.name, *TINY])


@pytest.mark.parametrize(
    ("args", "match"),
    [(["--base", "lqr"], "unknown base controller 'lqr'"), (["--scenario", "mars"], "unknown scenario 'mars'"),
     (["--eval-freq", "0"], "--eval-freq must be >= 1")],
)  # fmt: skip
def test_bad_arguments_name_the_value_and_the_choices(args, match, capsys):
    with pytest.raises(SystemExit):
        main(args)
    assert match in capsys.readouterr().err


@pytest.mark.parametrize(
    ("args", "match"),
    [(["--beta", "0", "0", "0", "0"], "beta = (0.0, 0.0, 0.0, 0.0) must be 4 numbers in (0, 2]"),
     (["--beta", "nan", "1", "1", "1"], "beta = (nan, 1.0, 1.0, 1.0) must be 4 numbers in (0, 2]"),
     (["--seed", "-1"], "--seed must be in [0, 2**32 - 1], got -1")],
)  # fmt: skip
def test_bad_input_is_refused_before_the_run_folder_is_made(args, match, tmp_path, capsys):
    out = tmp_path / "runs"
    out.mkdir()
    with pytest.raises(SystemExit):
        main(["--algo", "ppo", "--base", "pid", "--timesteps", "10", "--out", str(out), *TINY, *args])
    assert list(out.iterdir()) == []  # nothing to resume or to clear away by hand
    assert match in capsys.readouterr().err


@pytest.mark.parametrize(
    ("line", "match"),
    [('batch_size: "big"', "batch_size = 'big' must be an integer >= 1"),
     ("batch_size: 2.5", "batch_size = 2.5 must be an integer >= 1"),
     ("bacth_size: 32", "bacth_size is not an argument of SAC nor a Zoo key; did you mean 'batch_size'?"),
     ('policy_kwargs: "dict(net_arch=[16, 16]"', "policy_kwargs: 'dict(net_arch=[16, 16]' is not a Python expression")],
)  # fmt: skip
def test_a_bad_hyperparameter_is_refused_before_the_run_folder_is_made(line, match, tmp_path, capsys):
    """A SAC run shorter than learning_starts never reaches a gradient step: it used to train,
    exit 0 and record batch_size "big" (a longer one failed at its first update, without the key)."""
    out = tmp_path / "runs"
    out.mkdir()
    hp = tmp_path / "bad.yml"
    hp.write_text("QuadAttitudeFaultResidual-v0:\n  n_envs: 2\n  buffer_size: 1000\n  learning_starts: 1000\n"
                  f"  {line}\n")  # fmt: skip
    with pytest.raises(SystemExit) as e:
        main(
            ["--algo", "sac", "--base", "pid", "--timesteps", "64", "--out", str(out), *TINY, "--hyperparams", str(hp)]
        )
    assert f"hyperparameter file {hp}: {match}" in str(e.value.code)
    assert list(out.iterdir()) == []


def test_resume_below_the_steps_done_is_refused_and_changes_nothing(run, tmp_path):
    run = shutil.copytree(run, tmp_path / "r")
    done = json.loads((run / "summary.json").read_text())["timesteps"]
    before = {p: p.read_bytes() for p in run.rglob("*") if p.is_file()}
    with pytest.raises(SystemExit, match=f"it has trained {done} already .*give --timesteps above {done}"):
        main(["--resume", str(run), "--timesteps", str(done // 2), "--no-progress"])
    assert {p: p.read_bytes() for p in run.rglob("*") if p.is_file()} == before


def test_resume_of_a_finished_run_to_its_own_total_leaves_its_summary_alone(run, tmp_path, capsys):
    run = shutil.copytree(run, tmp_path / "r")
    summary = (run / "summary.json").read_text()
    done = json.loads(summary)["timesteps"]
    for extra in ([], ["--timesteps", str(done)]):  # the run's total (it may have been resumed past it), and N = done
        main(["--resume", str(run), *extra, "--no-progress"])
        assert "nothing to do" in capsys.readouterr().out
        assert (run / "summary.json").read_text() == summary


def test_resume_of_a_run_cut_off_after_its_last_step_finishes_it(run, tmp_path):
    """latest at the total but no summary.json (killed while saving final/): the resume trains
    nothing and writes the summary with the throughput the run trained at, not 0."""
    run = shutil.copytree(run, tmp_path / "r")
    done = json.loads((run / "summary.json").read_text())["timesteps"]
    (run / "summary.json").unlink()
    main(["--resume", str(run), "--timesteps", str(done), "--no-progress"])
    summary = json.loads((run / "summary.json").read_text())
    assert (
        summary["timesteps"] == done and summary["agent_steps_per_s"] == float(rows(run)[-1]["agent_steps_per_s"]) > 0
    )


@pytest.mark.parametrize(
    ("args", "match"),
    [(["--seed", "3"], "--seed cannot change it"), (["--algo", "ppo", "--n-envs", "4"], "--algo, --n-envs cannot"),
     (["--timesteps", "0"], "--timesteps must be >= 1, got 0"), (["--timesteps", "-5"], "--timesteps must be >= 1")],
)  # fmt: skip
def test_resume_refuses_options_it_would_ignore(args, match, tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["--resume", str(tmp_path), *args])
    assert match in capsys.readouterr().err


def test_hyperparameters_sb3_refuses_together_are_refused_before_the_run_folder_is_made(tmp_path):
    """Each value fits, the pair does not (PPO's n_steps * n_envs > 1): SB3's own assertion, as a message."""
    hp = tmp_path / "bad.yml"
    hp.write_text("QuadAttitudeFaultResidual-v0:\n  n_steps: 1\n  batch_size: 2\n")
    with pytest.raises(SystemExit, match=f"stable-baselines3 refuses the hyperparameters of {hp} .*n_steps"):
        main(["--algo", "ppo", "--base", "pid", "--out", str(tmp_path / "runs"), *TINY, "--n-envs", "1",
              "--hyperparams", str(hp)])  # fmt: skip
    assert not (tmp_path / "runs").exists()


def test_resume_of_a_folder_that_is_not_a_run(tmp_path):
    with pytest.raises(SystemExit, match="not a training run folder"):
        main(["--resume", str(tmp_path)])


def test_ship_copies_the_best_run_by_validation_score(tmp_path):
    from train.experiment import ship

    out = tmp_path / "experiment"
    for seed, score in ((0, 0.9), (1, 0.8), (2, 0.95)):
        run = out / f"sac-npftc-seed{seed}"
        (run / "best").mkdir(parents=True)
        (run / "config.json").write_text(json.dumps({"config": {"algo": "sac", "base": "npftc", "seed": seed}}))
        (run / "summary.json").write_text(json.dumps({"best_score": score}))
        (run / "best" / "checkpoint.json").write_text(json.dumps({"num_timesteps": 100 * seed}))
        (run / "best" / "model.zip").write_text(f"weights of seed {seed}")
        (run / "best" / "vecnormalize.pkl").write_text("stats")
    (shipped,) = ship(out, tmp_path / "checkpoints")
    assert shipped.name == "sac-npftc"
    assert (shipped / "model.zip").read_text() == "weights of seed 1"
    assert (
        "| `sac-npftc` | `sac-npftc-seed1` | 100 | 0.800 | - | 3 |"
        in (tmp_path / "checkpoints" / "README.md").read_text()
    )


def test_ship_learns_below_leaves_out_and_removes_agents_that_do_not_learn(tmp_path, capsys):
    from train.experiment import main as experiment_main
    from train.experiment import ship

    out, dest = tmp_path / "every-base", tmp_path / "checkpoints"
    for algo, base, score in (("ppo", "indi", 0.97), ("ppo", "pid", 0.6), ("sac", "indi", 0.77)):
        run = out / f"{algo}-{base}-seed0"
        (run / "best").mkdir(parents=True)
        (run / "config.json").write_text(json.dumps({"config": {"algo": algo, "base": base, "seed": 0}}))
        (run / "summary.json").write_text(json.dumps({"best_score": score}))
        (run / "best" / "checkpoint.json").write_text(json.dumps({"num_timesteps": 10}))
    assert {p.name for p in ship(out, dest)} == {"ppo-indi", "ppo-pid", "sac-indi"}  # no rule: every agent
    assert {p.name for p in ship(out, dest, learns_below=0.95)} == {"ppo-pid", "sac-indi"}
    assert "not shipping ppo-indi: its best seed (ppo-indi-seed0) scores 0.970" in capsys.readouterr().out
    assert not (dest / "ppo-indi").exists() and "`ppo-indi`" not in (dest / "README.md").read_text()
    assert "| `ppo-pid` | `ppo-pid-seed0` | 10 | 0.600 | - | 1 |" in (dest / "README.md").read_text()
    with pytest.raises(ValueError, match="learns_below must be in"):
        ship(out, dest, learns_below=95)
    with pytest.raises(SystemExit):
        experiment_main(["--ship", "--out", str(out), "--learns-below", "nan"])
    assert "learns_below must be in (0, 1]" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # not silently ignored without --ship
        experiment_main(["--out", str(out), "--learns-below", "0.9"])
    assert "pass it with --ship" in capsys.readouterr().err


def test_ship_picks_from_scratch_runs_by_failures_then_flight_and_keeps_other_rows(tmp_path):
    from train.experiment import ship

    out = tmp_path / "scratch"
    dest = tmp_path / "checkpoints"
    dest.mkdir()
    (dest / "README.md").write_text("| `sac-npftc` | `sac-npftc-seed1` | 100 | 0.800 | 3 |\n")  # an older row
    # seed 0: lowest score but crashes sooner; seed 1 flies longest; seed 2 fails fewer episodes
    for seed, score, failures, survival in ((0, 0.1, 8, 2.0), (1, 5.0, 8, 20.0), (2, 9.0, 7, 3.0)):
        run = out / f"sac-none-seed{seed}"
        (run / "best").mkdir(parents=True)
        (run / "config.json").write_text(json.dumps({"config": {"algo": "sac", "base": "none", "seed": seed}}))
        (run / "summary.json").write_text(json.dumps({"best_score": score}))
        meta = {"num_timesteps": seed, "validation": {"score": score, "failures": failures, "survival": survival}}
        (run / "best" / "checkpoint.json").write_text(json.dumps(meta))
        (run / "best" / "model.zip").write_text(f"weights of seed {seed}")
    (shipped,) = ship(out, dest)
    assert shipped.name == "sac-scratch" and (shipped / "model.zip").read_text() == "weights of seed 2"
    readme = (dest / "README.md").read_text()
    assert "| `sac-scratch` | `sac-none-seed2` | 2 | 9.000 | 7 failed, 3.0 s | 3 |" in readme
    assert "| `sac-npftc` | `sac-npftc-seed1` | 100 | 0.800 | - | 3 |" in readme


def test_resume_after_an_unclean_exit_drops_rows_newer_than_latest(tmp_path):
    out = tmp_path / "t"
    args = ["--algo", "ppo", "--base", "pid", "--timesteps", "128", "--out", str(out), "--name", "r", *TINY,
            "--hyperparams", str(small_ppo(tmp_path))]  # fmt: skip
    run = main(args)
    with (run / "evaluations.csv").open("a") as f:  # a validation written after latest, then a crash
        f.write(f"{10**9}" + ",0" * (len(rows(run)[0]) - 1) + "\n")
    main(["--resume", str(run), "--timesteps", "256", "--no-progress"])
    assert [int(r["step"]) for r in rows(run)] == [0, 128, 256]


@pytest.fixture(scope="module")
def sac_run(tmp_path_factory):
    """A tiny SAC run (so checkpoints/latest keeps a replay buffer), with step_128 and step_256."""
    out = tmp_path_factory.mktemp("sac")
    tiny = out / "tiny-sac.yml"
    tiny.write_text(
        "QuadAttitudeFaultResidual-v0:\n  n_envs: 2\n  policy: 'MlpPolicy'\n  normalize: true\n"
        "  buffer_size: 1000\n  learning_starts: 64\n  batch_size: 32\n"
        '  policy_kwargs: "dict(log_std_init=-2.0, net_arch=[16, 16])"\n'
    )
    return main(["--algo", "sac", "--base", "pid", "--timesteps", "256", "--out", str(out), "--name", "r", *TINY,
                 "--hyperparams", str(tiny)])  # fmt: skip


def _truncate(path):
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def _unlisted_truncated_replay_buffer(latest):
    meta = json.loads((latest / "checkpoint.json").read_text())
    del meta["sha256"]["replay_buffer.pkl"]
    (latest / "checkpoint.json").write_text(json.dumps(meta))
    _truncate(latest / "replay_buffer.pkl")


@pytest.mark.parametrize(
    ("damage", "match"),
    [(lambda latest: _truncate(latest / "replay_buffer.pkl"),
      "latest: replay_buffer.pkl does not match the sha256 recorded in checkpoint.json"),
     (lambda latest: _truncate(latest / "vecnormalize.pkl"),
      "latest: vecnormalize.pkl does not match the sha256 recorded in checkpoint.json"),
     (lambda latest: (latest / "checkpoint.json").write_text(""), "latest: checkpoint.json is not valid JSON"),
     (_unlisted_truncated_replay_buffer,
      "checkpoints/latest/replay_buffer.pkl cannot be loaded (UnpicklingError: pickle data was truncated)")],
    ids=["replay-buffer", "vecnormalize", "checkpoint-json", "unlisted-replay-buffer"],
)  # fmt: skip
def test_resume_from_a_damaged_latest_names_the_file_and_the_checkpoints_to_resume_from(sac_run, tmp_path, damage,
                                                                                        match):  # fmt: skip
    run = shutil.copytree(sac_run, tmp_path / "r")
    damage(run / "checkpoints" / "latest")
    with pytest.raises(SystemExit) as e:
        main(["--resume", str(run), "--timesteps", "384", "--no-progress"])
    msg = str(e.value.code)
    assert f"cannot resume {run}" in msg and match in msg
    ckpts = run / "checkpoints"
    assert "step_128, step_256" in msg and f"cp -r {ckpts / 'step_256'} {ckpts / 'latest'}" in msg


def test_resume_of_a_run_whose_config_is_damaged_says_so(sac_run, tmp_path):
    run = shutil.copytree(sac_run, tmp_path / "r")
    _truncate(run / "config.json")
    with pytest.raises(SystemExit, match=f"corrupt run {run}: config.json is not valid JSON .*start a new run"):
        main(["--resume", str(run), "--timesteps", "384", "--no-progress"])


@pytest.mark.parametrize("damage", ["hyperparams.yml cut short", "config.json without a key"])
def test_resume_of_a_run_whose_hyperparameters_or_config_keys_are_damaged_says_so(sac_run, tmp_path, damage):
    run = shutil.copytree(sac_run, tmp_path / "r")
    if damage.startswith("hyperparams"):
        text = (run / "hyperparams.yml").read_text()
        (run / "hyperparams.yml").write_text(text[: len(text) // 2] + "\n  bad: [unclosed\n")
    else:
        saved = json.loads((run / "config.json").read_text())
        del saved["config"]["beta"]
        (run / "config.json").write_text(json.dumps(saved))
    with pytest.raises(SystemExit, match=f"corrupt run {run}: its config.json or hyperparams.yml cannot be read"):
        main(["--resume", str(run), "--timesteps", "384", "--no-progress"])


def test_resume_refuses_a_latest_of_another_agent(sac_run, tmp_path):
    run = shutil.copytree(sac_run, tmp_path / "r")
    meta_file = run / "checkpoints" / "latest" / "checkpoint.json"
    meta = json.loads(meta_file.read_text())
    meta["spec"]["beta"] = [0.5, 0.5, 0.5, 0.5]  # as if copied in from a run of another authority
    meta_file.write_text(json.dumps(meta))
    with pytest.raises(SystemExit, match=r"is an agent of ResidualSpec\(.*but the run's config.json trains"):
        main(["--resume", str(run), "--timesteps", "384", "--no-progress"])


def test_a_run_resumes_from_an_earlier_checkpoint_copied_over_latest(sac_run, tmp_path):
    """What the message for a damaged latest suggests: step_N keeps the training state (the base's
    validation numbers), so the resumed run measures against the same base."""
    run = shutil.copytree(sac_run, tmp_path / "r")
    latest = run / "checkpoints" / "latest"
    base_itae = json.loads((latest / "checkpoint.json").read_text())["train_state"]["base_itae"]
    shutil.rmtree(latest)
    shutil.copytree(run / "checkpoints" / "step_128", latest)
    main(["--resume", str(run), "--timesteps", "384", "--no-progress"])
    assert [int(r["step"]) for r in rows(run)] == [0, 128, 256, 384]  # the 256 of the first try dropped, redone
    assert json.loads((latest / "checkpoint.json").read_text())["train_state"]["base_itae"] == base_itae


def test_a_run_whose_sweep_has_died_stops_before_it_starts(tmp_path):
    # A sweep killed by SIGKILL before its run got going (the kernel's parent-death signal comes
    # only for a parent that dies after it was asked for): the run sees it and stops as on SIGTERM.
    import os
    import signal
    import subprocess
    import sys
    from pathlib import Path

    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    root = Path(__file__).resolve().parents[1]
    env = {**os.environ, "PYTHONPATH": str(root), "QUAD_FTC_GYM_PARENT_PID": str(gone.pid)}  # _orphan.child_env
    cmd = [sys.executable, "-m", "train", "--algo", "ppo", "--base", "pid", "--timesteps", "256", "--out",
           str(tmp_path), "--name", "r", *TINY]  # fmt: skip
    proc = subprocess.run(cmd, cwd=root, env=env, capture_output=True, timeout=300, check=False)
    assert proc.returncode == -signal.SIGTERM, proc.stderr.decode()[-2000:]
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize(
    ("args", "match"),
    [(["--budget", "inf"], "--budget must be > 0 and finite, got inf"),
     (["--out", "."], "--out . names no folder of its own"),
     (["--jobs", "0"], "--jobs must be >= 1, got 0"),  # it started nothing and waited for ever
     (["--engine", "ray", "--jobs", "3"], "--jobs is for --engine local"),
     (["--ship", "--reselect"], "--ship and --reselect are two steps"),
     (["--ship", "--seeds", "0"], "--ship works on every run in --out; --seeds would be ignored"),
     (["--reselect", "--budget", "5"], "--reselect works on every run in --out; --budget would be ignored")],
)  # fmt: skip
def test_experiment_options_that_would_crash_hang_or_be_ignored_are_refused(args, match, tmp_path, capsys):
    from train.experiment import main as experiment_main

    with pytest.raises(SystemExit):
        experiment_main(["--out", str(tmp_path / "exp"), *args])
    assert match in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("args", "match"),
    [(["--seeds", "-1"], r"trial \{'algo': 'sac', 'base': 'pid', 'seed': -1\}: --seed must be in"),
     (["--seeds", "0", "0"], r"search.seed = \[0, 0\] lists a value twice"),
     (["--budget", "1e-9"], "--timesteps must be >= 1, got 0")],
)  # fmt: skip
def test_an_experiment_with_a_bad_trial_is_refused_before_its_folder_is_made(args, match, tmp_path):
    from train.experiment import main as experiment_main

    with pytest.raises(SystemExit, match=match):
        experiment_main(["--algos", "sac", "--bases", "pid", "--out", str(tmp_path / "exp"), *args])
    assert list(tmp_path.iterdir()) == []


def test_a_config_from_a_caller_or_a_sweep_file_is_type_checked():
    from train.train import TrainConfig

    for kw, match in (({"seed": "0"}, "--seed must be an integer, got '0'"), ({"eval_freq": 1.5}, "--eval-freq must"),
                      ({"timesteps": True}, "--timesteps must be an integer, got True"),
                      ({"energy_margin": "0.1"}, "--energy-margin must be a number"),
                      ({"base": 3}, "--base must be a name, got 3")):  # fmt: skip
        with pytest.raises(ValueError, match=match):
            TrainConfig(**kw).validate()


def test_a_learning_run_is_named_by_its_interface_episodes_and_setting():
    from train.experiment import experiment_sweep, ship_name

    spec = experiment_sweep(Path("runs/learn"), ["ppo"], ["none"], [0], 2.0, "ctbr", None, "realistic")
    assert [spec.folder_name(c) for c in spec.grid()] == ["ppo-ctbr-realistic-seed0-x2"]
    default = experiment_sweep(Path("runs/learn"), ["ppo"], ["none"], [1], 1.0, "ctbr", "explore-curriculum")
    assert [default.folder_name(c) for c in default.grid()] == ["ppo-ctbr-explore-curriculum-seed1"]
    assert ship_name("ppo", "none", 1.0, "ctbr", None, "realistic") == "ppo-ctbr-realistic"
    assert ship_name("ppo", "none", 1.0, "ctbr", None, "digital") == ship_name("ppo", "none", 1.0, "ctbr") == "ppo-ctbr"

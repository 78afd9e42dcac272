"""``python -m train.sweep`` on a local Ray (2 CPUs): a 2-trial sweep, and one interrupted and resumed.

Tiny budgets (a few hundred SAC steps on PID, one validation episode): these check the mechanics
(run folders, ``best``, the sweep summary, Tune's restore), never what an agent learns.
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
import yaml
from processes import alive, children

from train.sweep import SweepSpec, load_sweep, main, run_local

TRAIN = {"algo": "sac", "base": "pid", "n_envs": 2, "eval_freq": 200, "eval_episodes": 1, "checkpoint_freq": 10**6}
HP = {"sac": {"learning_starts": 100, "buffer_size": 4000, "batch_size": 32}}


def sweep_file(tmp: Path, name: str, timesteps: int) -> Path:
    path = tmp / f"{name}.yml"
    path.write_text(yaml.safe_dump({"name": name, "search": {"seed": [0, 1]},
                                    "train": {**TRAIN, "timesteps": timesteps}, "hyperparams": HP}))  # fmt: skip
    return path


def steps(run: Path) -> list[int]:
    with (run / "evaluations.csv").open(newline="") as f:
        return [int(r["step"]) for r in csv.DictReader(f)]


def scores(run: Path) -> list[tuple[str, ...]]:
    with (run / "evaluations.csv").open(newline="") as f:
        return [(r["step"], r["score"], r["itae_phi"], r["failures"]) for r in csv.DictReader(f)]


@pytest.fixture(scope="module")
def ray_session():
    ray = pytest.importorskip("ray")
    pytest.importorskip("stable_baselines3")
    yield
    ray.shutdown()


@pytest.mark.long
def test_a_two_trial_sweep_leaves_two_run_folders_and_a_summary(tmp_path, ray_session):
    cfg = sweep_file(tmp_path, "two", 400)
    folder = Path(main([str(cfg), "--storage", str(tmp_path / "store"), "--num-cpus", "2"]))
    assert folder == tmp_path / "store" / "two"
    for seed in (0, 1):
        run = folder / f"sac-pid-seed{seed}"
        assert json.loads((run / "best" / "checkpoint.json").read_text())["validation"]["failures"] == 0
        assert json.loads((run / "config.json").read_text())["config"]["seed"] == seed
        assert json.loads((run / "summary.json").read_text())["timesteps"] >= 400
        assert steps(run) == [0, 200, 400]
        assert (run / "final" / "model.zip").is_file() and any((run / "tb").rglob("events.out.tfevents*"))
    summary = json.loads((folder / "sweep.json").read_text())
    assert sorted(t["trial"] for t in summary["trials"]) == ["sac-pid-seed0", "sac-pid-seed1"]
    assert {t["status"] for t in summary["trials"]} == {"finished"}
    assert all(t["best_score"] <= 1.0 + 1e-9 for t in summary["trials"])  # best is never worse than the base
    assert "| sac-pid-seed1 | finished |" in (folder / "sweep.md").read_text()
    # The same command on a finished sweep trains nothing.
    before = (folder / "sac-pid-seed0" / "evaluations.csv").read_text()
    main([str(cfg), "--storage", str(tmp_path / "store")])
    assert (folder / "sac-pid-seed0" / "evaluations.csv").read_text() == before
    # The local engine (python -m train processes, no Ray) trains the same runs to the same numbers.
    local = Path(main([str(cfg), "--storage", str(tmp_path / "local"), "--engine", "local"]))
    for seed in (0, 1):
        assert scores(local / f"sac-pid-seed{seed}") == scores(folder / f"sac-pid-seed{seed}")


@pytest.mark.long
def test_an_interrupted_sweep_resumes_its_unfinished_trials(tmp_path, ray_session):
    cfg = sweep_file(tmp_path, "cut", 1600)
    store = tmp_path / "store"
    log = (tmp_path / "first.log").open("w")
    cmd = [sys.executable, "-m", "train.sweep", str(cfg), "--storage", str(store), "--num-cpus", "2"]
    proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    run = store / "cut" / "sac-pid-seed0"
    deadline = time.monotonic() + 600
    try:
        # Interrupt once the trial has reported its validation at step 400 (and synced its run folder).
        while not ((run / "evaluations.csv").is_file() and 400 in steps(run)):
            assert proc.poll() is None, (tmp_path / "first.log").read_text()[-3000:]
            assert time.monotonic() < deadline, "the sweep never reached step 400"
            time.sleep(0.5)
        os.kill(proc.pid, signal.SIGINT)  # the driver only, like Ctrl-C in its terminal
        proc.wait(timeout=300)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert not (run / "summary.json").is_file(), "the trial finished before the interrupt; raise its budget"
    started = json.loads((run / "config.json").read_text())["started"]
    cut = json.loads((store / "cut" / "sweep.json").read_text())
    assert {t["status"] for t in cut["trials"]} <= {"unfinished", "finished"} and len(cut["calls"]) == 1

    main([str(cfg), "--storage", str(store), "--num-cpus", "2"])
    for seed in (0, 1):
        r = store / "cut" / f"sac-pid-seed{seed}"
        assert json.loads((r / "summary.json").read_text())["timesteps"] >= 1600
        assert steps(r) == list(range(0, 1601, 200)), f"seed {seed} validated some steps twice or never"
    assert json.loads((run / "config.json").read_text())["started"] == started  # resumed, not started again
    summary = json.loads((store / "cut" / "sweep.json").read_text())
    assert {t["status"] for t in summary["trials"]} == {"finished"}
    assert len(summary["calls"]) == 2
    assert summary["wall_time_s"] == round(sum(c["wall_time_s"] for c in summary["calls"]), 1)  # as it rounds


def test_sweep_files_are_checked_before_anything_runs(tmp_path):
    bad = tmp_path / "bad.yml"
    bad.write_text(yaml.safe_dump({"search": {"algo": ["ppo", "dqn"], "base": ["npftc"], "seed": [0]}}))
    with pytest.raises(ValueError, match=r"bad\.yml.*unknown algorithm 'dqn'"):
        load_sweep(bad)
    with pytest.raises(ValueError, match="cannot search 'gamma'"):
        SweepSpec("x", {"gamma": [0.9], "algo": ["sac"], "base": ["pid"], "seed": [0]})
    with pytest.raises(ValueError, match=r"must be a list .* or one of"):
        SweepSpec("x", {"algo": ["sac"], "base": ["pid"], "seed": {"normal": [0, 1]}})
    with pytest.raises(ValueError, match=r"scheduler\.type"):
        SweepSpec("x", {"algo": ["sac"], "base": ["pid"], "seed": [0]}, scheduler={"type": "pbt"})
    with pytest.raises(FileNotFoundError, match="shipped in agents/sweeps/"):
        load_sweep(tmp_path / "missing.yml")


def test_the_shipped_sweep_files_are_valid():
    for path in sorted((Path(__file__).parents[1] / "agents" / "sweeps").glob("*.yml")):
        load_sweep(path)


# A stand-in for `python -m train`: it saves (writes `saved`) when it gets SIGTERM, and watches
# the sweep that started it, as train.main does.
FAKE_TRAIN = """
import pathlib, signal, sys, time
from quad_ftc_gym._orphan import die_with_parent, parent_from_env
die_with_parent(parent_from_env(), signal.SIGTERM, grace=60.0)
run = pathlib.Path(sys.argv[1]); run.mkdir(parents=True, exist_ok=True)
def stop(*args):
    (run / "saved").write_text("yes")
    sys.exit(1)
signal.signal(signal.SIGTERM, stop)
(run / "started").write_text("yes")
time.sleep(120)
"""

LOCAL_SWEEP = """
import sys
import train.sweep as sweep
sweep.local_command = lambda spec, config, run: [sys.executable, "-c", sys.argv[2], str(run)]
spec = sweep.SweepSpec("fake", {"algo": ["sac"], "base": ["pid"], "seed": [0, 1, 2]})
sweep.run_local(spec, storage=sys.argv[1], jobs=2)
"""


def _start_fake_sweep(tmp_path: Path, **popen: Any) -> tuple[subprocess.Popen[str], list[Path]]:
    """A local sweep of FAKE_TRAIN runs, two at a time, once both of its first runs have started."""
    root = Path(__file__).resolve().parents[1]
    proc = subprocess.Popen([sys.executable, "-c", LOCAL_SWEEP, str(tmp_path), FAKE_TRAIN], cwd=root, text=True,
                            **popen)  # fmt: skip
    runs = [tmp_path / "fake" / f"sac-pid-seed{s}" for s in (0, 1)]
    deadline = time.monotonic() + 120
    while not all((r / "started").is_file() for r in runs):
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            raise AssertionError(proc.stdout.read() if proc.stdout else "the sweep ended before its runs started")
        time.sleep(0.2)
    return proc, runs


def test_a_killed_local_sweep_passes_the_kill_on_so_that_its_runs_save(tmp_path):
    # Killing the local engine used to leave its `python -m train` processes running as orphans.
    proc, runs = _start_fake_sweep(tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode != 0 and "Continue with the same command" in out
    assert all((r / "saved").is_file() for r in runs), "a run was not told to save"
    assert not (tmp_path / "fake" / "sac-pid-seed2").exists()  # nothing new started after the kill


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="finds the runs' processes through /proc")
def test_a_local_sweep_killed_by_sigkill_still_stops_its_runs_and_they_save(tmp_path):
    # kill -9 or the out-of-memory killer run no handler to pass the kill on: the runs used to
    # train on as orphans. Each now gets SIGTERM when the sweep dies, and saves as on a kill.
    proc, runs = _start_fake_sweep(tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                   start_new_session=True)  # fmt: skip
    try:
        runs_pids = children(proc.pid)
        assert len(runs_pids) == 2
        proc.kill()
        proc.wait()
        t0 = time.monotonic()
        while any(alive(c) for c in runs_pids) and time.monotonic() - t0 < 10:
            time.sleep(0.2)
        assert not [c for c in runs_pids if alive(c)], "a run outlived the sweep"
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)  # whatever is left of the sweep's session
    assert all((r / "saved").is_file() for r in runs), "a run was not told to save"


@pytest.mark.parametrize(
    ("content", "match"),
    [({"hyperparams": {"sac": {"batch_size": "big"}}}, r"trial \{'seed': 0\}: sac.yml with the sweep's hyperparams "
                                                      r"\{'batch_size': 'big'\}: batch_size = 'big' must be an integer"),
     ({"search": {"seed": [0, 0]}}, r"search.seed = \[0, 0\] lists a value twice"),
     ({"search": {"seed": [-1]}}, r"trial \{'seed': -1\}: --seed must be in \[0, 2\*\*32 - 1\], got -1"),
     ({"search": {"seed": ["a"]}}, "--seed must be an integer, got 'a'"),
     ({"budget": 1e-9}, "--timesteps must be >= 1, got 0"),
     ({"train": {"algo": "sac", "base": "pid", "eval_freq": 0}}, "--eval-freq must be >= 1, got 0"),
     ({"search": {"seed": [0], "hyperparams.gamma": {"uniform": [0.9, 1.5]}}}, r"gamma = 1.5 must be in \[0, 1\]"),
     ({"search": {"seed": [0], "hyperparams.tau": {"uniform": [0.5, 0.1]}}}, r"uniform takes \[low, high\] with low < "
                                                                            "high"),
     ({"resources": {"cpu": 1, "gpu": 1}}, r"resources has \['gpu'\]"),
     ({"num_samples": True}, "num_samples must be an integer >= 1, got True")],
)  # fmt: skip
def test_every_trial_of_a_sweep_file_is_checked_before_anything_runs(tmp_path, content, match):
    """A bad trial used to fail only when its turn came: after the sweep's folder, its log and the
    trials before it (with Ray, inside a trial)."""
    path = tmp_path / "bad.yml"
    path.write_text(yaml.safe_dump({"search": {"seed": [0]}, "train": {"algo": "sac", "base": "pid"}, **content}))
    with pytest.raises(ValueError, match=match):
        load_sweep(path)


@pytest.mark.parametrize(
    ("args", "match"),
    [(["--engine", "local", "--jobs", "0"], "--jobs must be >= 1, got 0"),
     (["--num-cpus", "0"], "--num-cpus must be >= 1, got 0"), (["--max-concurrent", "-1"], "--max-concurrent must be"),
     (["--engine", "local", "--num-cpus", "2"], "--num-cpus needs --engine ray"),
     (["--engine", "local", "--max-concurrent", "1"], "--max-concurrent needs --engine ray"),
     (["--jobs", "3"], "--jobs is for --engine local"),
     (["--address", "auto", "--num-cpus", "2"], "a cluster (--address) has its own CPUs")],
)  # fmt: skip
def test_sweep_options_that_would_hang_or_be_ignored_are_refused(tmp_path, args, match, capsys):
    with pytest.raises(SystemExit):
        main([str(sweep_file(tmp_path, "opts", 400)), "--storage", str(tmp_path / "store"), *args])
    assert match in capsys.readouterr().err
    assert not (tmp_path / "store").exists()
    with pytest.raises(ValueError, match=r"jobs .* must be an integer >= 1, got 0"):  # it waited for ever
        run_local(load_sweep(sweep_file(tmp_path, "opts", 400)), str(tmp_path / "store"), jobs=0)


def test_local_runs_share_the_cores_for_numba_and_keep_a_callers_setting(monkeypatch):
    from train.sweep import _run_env

    monkeypatch.delenv("NUMBA_NUM_THREADS", raising=False)
    monkeypatch.setattr(os, "cpu_count", lambda: 8)
    assert [_run_env(j)["NUMBA_NUM_THREADS"] for j in (1, 2, 3, 16)] == ["8", "4", "2", "1"]
    monkeypatch.setenv("NUMBA_NUM_THREADS", "3")
    assert _run_env(2)["NUMBA_NUM_THREADS"] == "3"

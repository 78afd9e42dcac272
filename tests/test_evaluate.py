"""The evaluation command: outputs, errors and the never-overwrite guarantee."""

import contextlib
import csv
import importlib.util
import itertools
import json
import os
import re
import signal
import struct
import subprocess
import sys
import time
import warnings
from pathlib import Path
from types import FrameType

import pytest
from processes import alive, children

from eval.evaluate import PAPER_TABLE_I, main, parse_args
from quad_ftc_gym.channels import CHANNELS
from quad_ftc_gym.controllers import CONTROLLERS
from quad_ftc_gym.metrics import EPISODE_METRICS

ROOT = Path(__file__).resolve().parents[1]


def test_a_small_evaluation_writes_a_complete_run_folder(tmp_path):
    out = main(["--policies", "npftc", "nsmpdc", "--scenarios", "paper-tracking", "--settings", "digital",
                "--out", str(tmp_path), "--tag", "t"])  # fmt: skip
    assert out.parent == tmp_path and out.name.endswith("-t")
    names = {p.name for p in out.iterdir()}
    assert {
        "config.json",
        "results.csv",
        "results.json",
        "table.md",
        "fig3_attitude.png",
        "fig4_altitude.png",
        "fig5_inputs.png",
    } <= names
    rows = list(csv.DictReader((out / "results.csv").open()))
    assert len(rows) == 2 * 4  # policy x channel (one episode)
    assert {r["channel"] for r in rows} == {"z", "phi", "theta", "psi"}
    assert all(r["failed"] == "False" for r in rows)
    table = (out / "table.md").read_text()
    assert f"{PAPER_TABLE_I[('phi', 'npftc')][1]:.5f}" in table  # the paper's number beside ours
    # Every metric of the table is a column, the chatter ones too, and the extended Table I shows them.
    assert set(EPISODE_METRICS) <= set(rows[0])
    chatter = {(r["policy"], r["channel"]): float(r["input_tv_rate"]) for r in rows}
    assert all(v > 0 for v in chatter.values())
    assert 0.0 <= float(rows[0]["saturated_fraction"]) <= 1.0
    assert "## Table I, extended" in table and "| digital | z | nsmpdc |" in table
    assert json.loads((out / "config.json").read_text())["policies"] == ["npftc", "nsmpdc"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".incomplete")]


def test_an_interrupted_run_leaves_no_folder_and_keeps_earlier_runs(tmp_path, monkeypatch):
    earlier = tmp_path / "20200101-000000"
    earlier.mkdir()
    (earlier / "table.md").write_text("done")
    import eval.runs

    def boom(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(eval.runs, "run_one", boom)
    with pytest.raises(KeyboardInterrupt):
        main(["--policies", "npftc", "--scenarios", "nominal", "--out", str(tmp_path), "--no-figures"])
    assert [p.name for p in tmp_path.iterdir()] == ["20200101-000000"]
    assert (earlier / "table.md").read_text() == "done"


def test_many_episodes_keep_their_rows_not_their_traces_and_chunks_change_nothing(monkeypatch):
    # 900 held-out schedules of traces are 4.5 GB per worker: runs of scenarios the figures do not
    # draw keep only their metric rows, simulated CHUNK episodes at a time, with the same numbers.
    from eval import runs

    traced = runs._simulate_run(
        "nsmpdc", "heldout-faults", "digital", "nsmpdc", runs.episodes("heldout-faults", [0], 5), ""
    )
    monkeypatch.setattr(runs, "CHUNK", 2)
    light = runs.run_one("nsmpdc", "heldout-faults", "digital", [0], heldout=5)
    assert light is not None and light.rows is not None and light.error.shape == (5, 0, 4)
    assert runs.metric_rows(light) == runs.metric_rows(traced)
    shards = [runs.run_one("nsmpdc", "heldout-faults", "digital", [0], heldout=5, part=p) for p in ((0, 3), (3, 5))]
    assert runs.metric_rows(runs.merge_runs([r for r in shards if r is not None])) == runs.metric_rows(traced)
    figure = runs.run_one("nsmpdc", "paper-tracking", "digital", [0])
    assert figure is not None and figure.rows is None and figure.error.shape[1] > 1000  # the figures' traces


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="finds the worker processes through /proc")
def test_a_killed_run_stops_its_workers_at_once_and_leaves_no_folder(tmp_path):
    # A cluster scheduler's time limit sends SIGTERM, then SIGKILL seconds later: the run must
    # clean up within them, not wait for its running jobs (minutes each) or leave .incomplete-*.
    out = tmp_path / "runs"
    cmd = [sys.executable, "-m", "eval", "--policies", "pid", "nsmpdc", "--scenarios", "heldout-faults",
           "--settings", "digital", "--heldout", "400", "--jobs", "2", "--no-figures", "--out", str(out)]  # fmt: skip
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        workers: set[str] = set()
        deadline = time.monotonic() + 240
        while len(workers) < 2 and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.5)  # the pool spawns its workers once the run folder exists
            workers = {c for t in Path(f"/proc/{proc.pid}/task").glob("*")
                       for c in (t / "children").read_text().split()}  # fmt: skip
            workers -= {c for c in workers if "multiprocessing" in _cmdline(c) and "resource_tracker" in _cmdline(c)}
        assert proc.poll() is None and len(workers) >= 2, (
            f"no workers seen: {proc.stderr.read() if proc.stderr else ''}"
        )
        time.sleep(2.0)  # the workers are inside their first jobs
        proc.send_signal(signal.SIGTERM)
        started = time.monotonic()
        proc.wait(timeout=30)
        assert time.monotonic() - started < 15
    finally:
        proc.kill()
    assert proc.returncode != 0
    assert not out.exists() or not list(out.iterdir())  # neither a run folder nor a .incomplete-* one
    time.sleep(1.0)
    assert not [w for w in workers if Path(f"/proc/{w}").exists() and _cmdline(w)], "a worker outlived the run"


# A policy slow enough that the workers are mid-job when the run is killed.
SLOW_POLICY = """
import time
import numpy as np

class Slow:
    name = "slow"

    def act(self, obs):
        time.sleep(0.01)
        return np.zeros(obs.shape[:-1] + (4,))

def make():
    return Slow()
"""


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc").is_dir(), reason="finds the worker processes through /proc")
def test_a_run_killed_by_sigkill_takes_its_workers_with_it_and_its_folder_is_cleared_later(tmp_path, capsys):
    # kill -9 or the out-of-memory killer run no clean-up: the workers used to stay, reparented,
    # one blocked for ever writing its result into the pool's pipe.
    from eval.evaluate import new_run_folder

    (tmp_path / "slowpol.py").write_text(SLOW_POLICY)
    out = tmp_path / "runs"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(tmp_path)])}
    cmd = [sys.executable, "-m", "eval", "--policies", "slowpol:make", "npftc", "pid", "--tasks",
           "heldout-faults-digital", "--jobs", "2", "--no-figures", "--out", str(out)]  # fmt: skip
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)  # fmt: skip
    try:
        workers: set[int] = set()
        deadline = time.monotonic() + 240
        while len(workers) < 3 and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.5)  # two workers and multiprocessing's resource tracker
            workers = children(proc.pid)
        assert proc.poll() is None and len(workers) >= 3, proc.stderr.read() if proc.stderr else ""
        time.sleep(3.0)  # the workers are inside their first jobs
        proc.kill()
        proc.wait()
        t0 = time.monotonic()
        while any(alive(c) for c in workers) and time.monotonic() - t0 < 10:
            time.sleep(0.2)
        left = [f"{c}: {_cmdline(str(c))}" for c in workers if alive(c)]
        assert not left, f"outlived the run: {left}"
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)  # whatever is left of the run's session
    # Its hidden folder stays behind (nothing ran to remove it); the next run removes it and says so.
    (left_behind,) = [p for p in out.iterdir() if p.name.startswith(".incomplete-")]
    assert json.loads((left_behind / "owner.json").read_text())["pid"] == proc.pid
    tmp, _ = new_run_folder(out, "next")
    assert not left_behind.exists() and tmp.is_dir()
    assert f"removed {left_behind}: the unfinished folder of a run that was killed" in capsys.readouterr().out


def test_only_the_folders_of_runs_that_have_ended_are_removed(tmp_path, capsys):
    from eval.evaluate import new_run_folder
    from quad_ftc_gym._orphan import process_token

    ended = subprocess.Popen([sys.executable, "-c", "pass"])
    ended.wait()
    folders = {"ended": {**process_token(), "pid": ended.pid}, "running": process_token(),
               "elsewhere": {**process_token(), "host": "another-machine"}, "unowned": None}  # fmt: skip
    for name, owner in folders.items():
        (tmp_path / f".incomplete-{name}").mkdir()
        if owner is not None:
            (tmp_path / f".incomplete-{name}" / "owner.json").write_text(json.dumps(owner))
    tmp, _ = new_run_folder(tmp_path, "")
    assert json.loads((tmp / "owner.json").read_text())["pid"] == os.getpid()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([tmp.name, *(f".incomplete-{n}" for n in
                                                                 ("running", "elsewhere", "unowned"))])  # fmt: skip
    said = capsys.readouterr().out
    assert "removed" in said and ".incomplete-ended" in said
    assert "pid" in said and "another-machine" in said and "an unknown process" in said
    assert "incomplete-running" not in said


def _half_sent_result(started: str) -> None:
    """A pool task that begins its result and never ends it, like a worker killed while sending."""
    frame: FrameType | None = sys._getframe()
    while frame is not None and "result_queue" not in frame.f_locals:  # concurrent.futures' worker loop
        frame = frame.f_back
    assert frame is not None
    writer = frame.f_locals["result_queue"]._writer
    os.write(writer.fileno(), struct.pack("!i", 1 << 20))  # the length of a message that never comes
    Path(started).touch()
    time.sleep(600)


def test_a_pool_stops_even_when_a_worker_dies_halfway_through_its_result(tmp_path):
    import multiprocessing as mp
    import threading
    from concurrent.futures import ProcessPoolExecutor

    from eval.runs import _stop_now

    pool = ProcessPoolExecutor(1, mp_context=mp.get_context("spawn"))
    started = tmp_path / "started"
    pool.submit(_half_sent_result, str(started))
    deadline = time.monotonic() + 120
    while not started.exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert started.exists()
    stopper = threading.Thread(target=_stop_now, args=(pool,), daemon=True)
    stopper.start()
    stopper.join(20)
    hung = stopper.is_alive()
    if hung:  # unblock the pool's reader so that this process can still exit
        getattr(pool, "_result_queue")._writer.close()  # noqa: B009 (private to concurrent.futures)
    assert not hung, "stopping the pool waited for the rest of a dead worker's result"


def _cmdline(pid: str) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["--policies", "lqr"], "unknown policy 'lqr'.*valid policies: " + re.escape(str(sorted(CONTROLLERS)))),
        (["--policies", "runs/agent.zip"], r"no stable-baselines3 model file at 'runs/agent.zip'"),
        (["--scenarios", "mars"], r"unknown scenario 'mars'.*valid scenarios"),
        (["--seeds", "0", "-1"], r"--seeds must be >= 0, got -1"),
        (
            ["--scenarios", "heldout-faults", "--seeds", "3", "950"],
            r"schedules 900-999 are the training validation set\), got 950",
        ),
        # Issue 27: options that did nothing, silently.
        (
            ["--tasks", "all", "--seeds", "1"],
            r"--tasks fixes each task's scenario, setting and episodes: leave out --seeds",
        ),
        (
            ["--tasks", "paper-tracking-digital", "--scenarios", "nominal", "--settings", "ideal", "--heldout", "3"],
            r"leave out --scenarios, --settings, --heldout$",
        ),
        (["--scenarios", "heldout-faults", "--heldout", "0"], r"--heldout must be in \[1, 900\].* got 0$"),
        (["--scenarios", "heldout-faults", "--heldout", "3", "--seeds", "4"], r"instead of --seeds: give one of them"),
        (
            ["--heldout", "3"],
            r"--scenarios paper-tracking paper-regulation has none: add heldout-faults to --scenarios",
        ),
        (["--seeds", "1", "2", "1"], r"--seeds 1 2 1 repeats a seed"),
        (["--policies", "pid", "npftc", "pid"], r"--policies 'pid' and 'pid' are both 'pid' in the results"),
        (["--tag", "a/b"], r"--tag 'a/b' must be a plain name"),  # it ran, then lost its results to a failed rename
        (["--shard", "5"], r"--shard needs --engine ray"),
        (
            ["--tasks", "paper-tracking-digital", "paper-tracking-digital-v1"],
            r"--tasks names paper-tracking-digital-v1 twice \(its episodes would be evaluated twice\)",
        ),
        (["--scenarios", "nominal", "nominal"], r"--scenarios names nominal twice"),
    ],
)
def test_bad_input_names_the_valid_choices(argv, match, capsys):
    with pytest.raises(SystemExit):
        parse_args(argv)
    assert __import__("re").search(match, capsys.readouterr().err)


def test_an_out_that_cannot_hold_a_run_folder_is_refused_before_anything_runs(tmp_path, capsys):
    """Issue 27: a raw FileExistsError or NotADirectoryError traceback instead (root ignores
    permission bits, so the unwritable case here is a folder whose parent is a file)."""
    file = tmp_path / "results.csv"
    file.write_text("x")
    for out in (file, file / "runs"):
        with pytest.raises(SystemExit):
            main(["--policies", "pid", "--scenarios", "nominal", "--out", str(out), "--no-figures"])
        assert f"--out {out}: {file} is a file, not a folder; pass a folder" in capsys.readouterr().err
    assert [p.name for p in tmp_path.iterdir()] == ["results.csv"]


def test_a_run_where_every_job_would_be_skipped_is_refused_before_it_starts(tmp_path, capsys):
    """It made a run folder, ran nothing and died on the first row of no results (IndexError)."""
    out = tmp_path / "runs"
    hand = "docs.examples.hand_policy:make_policy"
    with pytest.raises(SystemExit):
        main(["--policies", hand, "--scenarios", "paper-regulation", "--settings", "ideal", "--out", str(out)])
    err = capsys.readouterr().err
    assert f"nothing to evaluate: {hand}: ideal paper-regulation runs the continuous-time yardstick" in err
    if importlib.util.find_spec("stable_baselines3") is not None:  # checkpoint policies need the rl extra
        agent = str(ROOT / "checkpoints" / "sac-scratch")  # no base controller: nothing joins it
        with pytest.raises(SystemExit):
            main(["--policies", agent, "--scenarios", "nominal", "--settings", "ideal", "--out", str(out)])
        assert f"nothing to evaluate: {agent}: trained in the digital setting" in capsys.readouterr().err
    assert not out.exists()


def test_monte_carlo_over_heldout_schedules_is_paired_and_aggregated(tmp_path):
    out = main(["--policies", "npftc", "pid", "--scenarios", "heldout-faults", "--settings", "digital",
                "--heldout", "3", "--out", str(tmp_path), "--no-figures"])  # fmt: skip
    rows = list(csv.DictReader((out / "results.csv").open()))
    for pol in ("npftc", "pid"):
        assert sorted({r["options"] for r in rows if r["policy"] == pol}) == [
            '{"fault_index": 0}',
            '{"fault_index": 1}',
            '{"fault_index": 2}',
        ]  # both policies flew the same three schedules
    mc = (out / "montecarlo.md").read_text()
    assert mc.count("| heldout-faults | digital |") == 2 * 4
    assert "+-" in mc


def test_a_policy_that_fails_every_episode_gets_a_row_not_a_crash(tmp_path):
    """Found running `python -m eval` with the realistic setting: NPFTC crashed every regulation
    episode there, and the Monte Carlo table died on the maximum of nothing."""
    from eval.tables import monte_carlo

    rows = [{"scenario": "s", "setting": "realistic", "policy": "p", "episode": e, "channel": ch, "failed": True,
             **dict.fromkeys(EPISODE_METRICS, float("nan"))} for e in range(3) for ch in ("z", "phi", "theta", "psi")]  # fmt: skip
    table = monte_carlo(rows)
    assert table.count("| s | realistic | p |") == 4
    assert "| 3 | 3 | all failed |" in table


def test_the_monte_carlo_row_says_what_is_missing_and_warns_about_nothing():
    """Seen running `python -m eval` as a new user would: numpy's "Mean of empty slice" and "Degrees
    of freedom" warnings, "not recovered" for episodes without any fault, "nan" for the energy of
    the continuous-time yardstick (which records no inputs)."""
    from eval.tables import monte_carlo

    metrics = {**dict.fromkeys(EPISODE_METRICS, 0.5), "convergence_time": float("nan"), "max_abs_in_faults": float("nan"),
               "recovery_time": float("nan"), "control_energy": float("nan")}  # fmt: skip
    rows = [{"scenario": "s", "setting": "ideal", "policy": "p", "episode": e, "channel": ch, "failed": False, **metrics}
            for e in range(3) for ch in ("z", "phi", "theta", "psi")]  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        table = monte_carlo(rows)
    row = next(line for line in table.splitlines() if line.startswith("| s | ideal | p | z |"))
    assert "| not converged | no fault | no fault | - (yardstick) |" in row
    assert "nan" not in table
    rows[0]["convergence_time"] = 0.25  # one of three episodes converged: its mean, and how many
    assert "| 0.250 +- 0.000 (1 of 3) |" in monte_carlo(rows)


def test_table_i_says_an_episode_failed_instead_of_showing_its_cut_short_itae():
    """A failed episode's ITAE stops at its end, so it looked better than a flown one."""
    from eval.tables import table_i, table_i_extended

    rows = [{"scenario": "paper-tracking", "setting": "realistic", "policy": "npftc", "episode": 0, "channel": ch,
             "failed": True, "reason": "ground", "end_time": 0.843, **dict.fromkeys(EPISODE_METRICS, 0.1)}
            for ch in ("z", "phi", "theta", "psi")]  # fmt: skip
    assert table_i(rows).count("| failed: ground at 0.84 s | - |") == 4
    assert table_i_extended(rows).count("| failed: ground at 0.84 s | - | - | - | - |") == 4
    assert "0.10000" not in table_i(rows)


def test_results_doc_is_generated_from_run_folders(tmp_path):
    from eval.results_doc import main as results_doc

    paper = main(["--policies", "npftc", "nsmpdc", "--scenarios", "paper-tracking", "--settings", "digital",
                  "--out", str(tmp_path / "runs"), "--tag", "paper"])  # fmt: skip
    mc = main(["--policies", "npftc", "--scenarios", "heldout-faults", "--settings", "digital", "--heldout", "2",
               "--out", str(tmp_path / "runs"), "--no-figures", "--tag", "mc"])  # fmt: skip
    docs = tmp_path / "docs"
    results_doc([str(paper), str(mc), "--docs", str(docs)])
    text = (docs / "results.md").read_text()
    assert (paper / "table.md").read_text() in text
    assert (mc / "montecarlo.md").read_text() in text
    assert (docs / "figures" / "fig3_attitude.png").is_file()
    # Regenerated without residual runs, an existing residual section is kept, marked, with its command.
    residual = "## Residual agents: PPO and SAC\n\nThis section: `python -m eval.results_doc ... --residual r --training t`.\n\n| a |\n"
    (docs / "results.md").write_text(text + "\n" + residual)
    results_doc([str(paper), str(mc), "--docs", str(docs)])
    again = (docs / "results.md").read_text()
    assert "*Kept from the previous docs/results.md" in again and "--residual r --training t" in again
    assert again.count("## Residual agents") == 1 and "| a |" in again
    assert again.index("## Residual agents") < again.index("## Figures")
    results_doc([str(paper), str(mc), "--docs", str(docs)])
    assert (docs / "results.md").read_text() == again  # a kept section is kept as it is, blank lines too


def test_the_same_command_gives_the_same_numbers(tmp_path):
    argv = ["--policies", "npftc", "--scenarios", "random-faults", "--settings", "digital", "--seeds", "3", "4",
            "--no-figures", "--out", str(tmp_path)]  # fmt: skip
    a, b = main(argv), main(argv)
    assert a != b  # two run folders, neither overwritten
    assert (a / "results.csv").read_text() == (b / "results.csv").read_text()


def test_worker_processes_give_the_same_numbers_as_one(tmp_path):
    argv = ["--policies", "npftc", "pid", "--scenarios", "nominal", "paper-tracking", "--settings", "digital",
            "--no-figures", "--out", str(tmp_path)]  # fmt: skip
    serial, parallel = main([*argv, "--jobs", "1"]), main([*argv, "--jobs", "2"])
    assert (serial / "results.csv").read_text() == (parallel / "results.csv").read_text()


def test_results_doc_has_a_realistic_section_that_checks_the_papers_claims(tmp_path):
    from eval.results_doc import main as results_doc

    runs = tmp_path / "runs"
    common = ["--policies", "npftc", "nsmpdc", "--no-figures", "--out", str(runs)]
    paper = main([*common, "--scenarios", "paper-tracking", "--settings", "digital", "--tag", "p"])
    mc = main([*common, "--scenarios", "heldout-faults", "--settings", "digital", "--heldout", "2", "--tag", "m"])
    real = main([*common, "--scenarios", "paper-tracking", "--settings", "realistic", "--tag", "rp"])
    real_mc = main(
        [*common, "--scenarios", "heldout-faults", "--settings", "realistic", "--heldout", "2", "--tag", "rm"]
    )
    docs = tmp_path / "docs"
    results_doc([str(paper), str(mc), "--docs", str(docs), "--realistic", str(real), str(real_mc)])
    text = (docs / "results.md").read_text()
    section = text[text.index("## The realistic setting") :]
    assert (real_mc / "montecarlo.md").read_text() in section
    assert (real / "table.md").read_text().replace("## Table I, extended", "#### Table I, extended") in section
    rows = json.loads((real / "results.json").read_text())
    npftc_failed = any(r["failed"] for r in rows if r["policy"] == "npftc")
    assert f"| npftc | {int(npftc_failed)} of 1 |" in section  # the survival table, from the rows
    itae = {(r["policy"], r["channel"]): r["itae"] for r in rows}
    holds = not any(r["failed"] for r in rows) and all(itae["npftc", c] < itae["nsmpdc", c] for c in CHANNELS)
    assert ("paper-tracking (Table I):* **holds**" in section) == holds
    # regenerated without --realistic, the section is kept and marked, not lost
    results_doc([str(paper), str(mc), "--docs", str(docs)])
    again = (docs / "results.md").read_text()
    assert "given no realistic runs" in again and again[again.index("## The realistic setting") :].count("\n## ") == 0


def test_the_pool_starts_the_slow_jobs_first_and_the_two_kinds_of_compile_side_by_side():
    from eval.runs import pool_order

    jobs = [
        (p, s, st) for s in ("paper-tracking", "paper-regulation") for st in ("digital", "ideal") for p in CONTROLLERS
    ]
    order = pool_order(jobs)
    assert sorted(order) == list(range(len(jobs)))
    started = [jobs[i] for i in order]
    n = len(CONTROLLERS)
    assert all(st == "ideal" for _, _, st in started[: 2 * n])  # 10 us steps and the yardstick first
    # The two workers' first jobs: a closed loop (the env kernels) and the yardstick, INDI's the longest.
    assert started[0][1] == "paper-tracking" and started[1] == ("indi", "paper-regulation", "ideal")
    kinds = [s for _, s, _ in started[: 2 * n]]
    assert kinds == ["paper-tracking", "paper-regulation"] * n


def test_two_runs_started_in_the_same_second_keep_both_results(tmp_path, monkeypatch):
    """Both picked the same name: the second one's rename failed and its finished results were deleted."""
    import eval.evaluate
    from eval.evaluate import new_run_folder

    now = time.gmtime()
    monkeypatch.setattr(time, "gmtime", lambda *args: now)
    monkeypatch.setattr(os, "getpid", itertools.count(1000).__next__)  # two processes
    monkeypatch.setattr(eval.evaluate, "process_gone", lambda owner: False)  # both still running
    (first_tmp, first), (second_tmp, second) = new_run_folder(tmp_path, "t"), new_run_folder(tmp_path, "t")
    assert first != second
    (first_tmp / "table.md").write_text("first")
    (second_tmp / "table.md").write_text("second")
    second_tmp.rename(second)  # as main() finishes, the later run first
    first_tmp.rename(first)
    assert (first / "table.md").read_text() == "first" and (second / "table.md").read_text() == "second"
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([first.name, second.name])


NAN_POLICY = """
import numpy as np


class NanPolicy:
    name = "nan-policy"

    def act(self, obs):
        return np.full(obs.shape[:-1] + (4,), np.nan)


def make_policy():
    return NanPolicy()
"""


def _with_nan_policy(tmp_path, monkeypatch):
    """Makes ``nan_policy:make_policy`` importable: a policy whose every action is nan."""
    (tmp_path / "nan_policy.py").write_text(NAN_POLICY)
    monkeypatch.syspath_prepend(str(tmp_path))
    return "nan_policy:make_policy"


def test_a_policy_that_fails_on_its_first_step_loses_no_other_policys_results(tmp_path, monkeypatch):
    """Issue 27: an episode that ends on its first step has one sample, rmse raised after the
    simulation, and the command wrote no run folder, losing every other policy's results too
    (in a run of many episodes in chunks, as in heldout-faults-digital, on a later chunk's first step)."""
    from eval import runs

    bad = _with_nan_policy(tmp_path, monkeypatch)
    monkeypatch.setattr(runs, "CHUNK", 2)  # three episodes in two chunks
    argv = ["--scenarios", "paper-regulation", "heldout-faults", "--settings", "digital", "--heldout", "3",
            "--no-figures", "--out", str(tmp_path / "runs")]  # fmt: skip
    good = main(["--policies", "pid", "npftc", *argv])
    mixed = main(["--policies", "pid", bad, "npftc", *argv])
    lines = (mixed / "results.csv").read_text().splitlines()
    assert [ln for ln in lines if not ln.startswith("nan-policy,")] == (good / "results.csv").read_text().splitlines()
    rows = [r for r in csv.DictReader((mixed / "results.csv").open()) if r["policy"] == "nan-policy"]
    assert len(rows) == (6 + 3) * 4  # six regulation starts and three held-out schedules, per channel
    assert all((r["failed"], r["reason"], r["end_time"]) == ("True", "non_finite_action", "0.0") for r in rows)
    mc = (mixed / "montecarlo.md").read_text()
    assert "| heldout-faults | digital | nan-policy | z | 3 | 3 | all failed |" in mc


RAISING_POLICY = """
import numpy as np


class Raising:
    name = "raising"

    def __init__(self):
        self.calls = 0

    def act(self, obs):
        self.calls += 1
        if self.calls > 3:  # after the batch probe and a step or two
            raise RuntimeError("the policy's own bug")
        return np.zeros(obs.shape[:-1] + (4,))


def make_policy():
    return Raising()
"""


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_policy_that_raises_loses_no_other_policys_results(tmp_path, monkeypatch, capsys, jobs):
    """A policy whose act raised ended the whole command without a run folder, losing the other
    policies' results; now its runs have no rows, the folder keeps every other run's, errors.txt
    holds the traceback and the command's status is 1 (on one process and on a pool alike)."""
    (tmp_path / "raising_policy.py").write_text(RAISING_POLICY)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))  # for the pool's spawned workers
    out = tmp_path / "runs"
    argv = ["--scenarios", "paper-regulation", "--settings", "digital", "--no-figures", "--jobs", str(jobs),
            "--out", str(out)]  # fmt: skip
    good = main(["--policies", "pid", *argv])
    with pytest.raises(SystemExit, match=r"1 of 2 runs raised .* every other run's are in"):
        main(["--policies", "raising_policy:make_policy", "pid", *argv])
    (mixed,) = (p for p in out.iterdir() if p != good)
    assert (mixed / "results.csv").read_text() == (good / "results.csv").read_text()
    assert "RuntimeError: the policy's own bug" in (mixed / "errors.txt").read_text()
    assert "ERROR: raising on paper-regulation (digital) raised RuntimeError: the policy's own bug" in (
        capsys.readouterr().err
    )


def test_metrics_that_raise_anyway_keep_the_other_rows_and_fail_the_command(tmp_path, monkeypatch, capsys):
    """Should a metric raise on some episode (a bug), the run folder still holds every other row,
    those episodes are failed rows that say why, and the command's status is 1."""
    import quad_ftc_gym.metrics

    bad = _with_nan_policy(tmp_path, monkeypatch)

    def fragile_rmse(ep):
        if ep.t.size < 2:
            raise ValueError("rmse needs at least two distinct times")
        return quad_ftc_gym.metrics.rmse(ep.t, ep.e)

    monkeypatch.setitem(quad_ftc_gym.metrics.EPISODE_METRICS, "rmse", fragile_rmse)
    out = tmp_path / "runs"
    with pytest.raises(SystemExit, match=r"the metrics of some episodes of nan-policy on heldout-faults \(digital\)"):
        main(["--policies", "pid", bad, "--scenarios", "heldout-faults", "--settings", "digital", "--heldout", "2",
              "--no-figures", "--out", str(out)])  # fmt: skip
    (folder,) = out.iterdir()
    rows = list(csv.DictReader((folder / "results.csv").open()))
    assert {r["policy"] for r in rows} == {"pid", "nan-policy"} and len(rows) == 2 * 2 * 4
    broken = [r for r in rows if r["policy"] == "nan-policy"]
    reason = "non_finite_action; metrics_error: ValueError: rmse needs at least two distinct times"
    assert all(r["reason"] == reason and r["failed"] == "True" and r["itae"] == "nan" for r in broken)
    assert all(r["failed"] == "False" for r in rows if r["policy"] == "pid")
    assert (folder / "table.md").is_file() and "wrote " in capsys.readouterr().out

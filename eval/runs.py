"""Evaluation runs: one policy x scenario x setting on its episodes, and their per-episode rows.

A policy is a fixed controller's name (``quad_ftc_gym.controllers.CONTROLLERS``), a checkpoint
folder, a factory's import path (``module:function``) or a stable-baselines3 model file
(``eval.external``). :func:`run_one` simulates one policy on the episodes of one scenario in one setting
(:class:`Run`, the true errors and states on a common grid); :func:`metric_rows` turns a run into
the rows of ``results.csv`` (``quad_ftc_gym.metrics.EPISODE_METRICS`` per episode and channel);
:func:`run_all` runs many on a process pool. ``eval.evaluate`` is the command around them.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import time
import traceback
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from eval.external import ExternalPolicy, is_external, load_external
from quad_ftc_gym._orphan import die_with_parent
from quad_ftc_gym.benchmark import make_task
from quad_ftc_gym.channels import CHANNELS
from quad_ftc_gym.continuous import simulate_continuous
from quad_ftc_gym.controllers import CONTROLLERS
from quad_ftc_gym.metrics import EPISODE_METRICS, episode_metrics, episode_samples
from quad_ftc_gym.rollout import simulate
from quad_ftc_gym.scenarios import make_scenario
from quad_ftc_gym.settings import make_setting

__all__ = [
    "METRICS",
    "METRICS_ERROR",
    "JobError",
    "Run",
    "episodes",
    "load_policy_checkpoint",
    "load_policy_spec",
    "metric_rows",
    "policy_kind",
    "policy_label",
    "run_all",
    "run_one",
    "merge_runs",
    "job_episodes",
    "SHARD",
    "skip_reason",
]

METRICS = tuple(EPISODE_METRICS)  # results.csv columns, in the table's order


_LOADED: dict[str, Any] = {}


def load_policy_checkpoint(path: str) -> Any:
    """A checkpoint policy (cached per path for the run)."""
    if path not in _LOADED:
        try:
            from agents.residual import load_checkpoint
        except ImportError as e:
            raise ImportError(f"checkpoint policies need the rl extra: pip install -e '.[rl]' ({e})") from None
        _LOADED[path] = load_checkpoint(path)
    return _LOADED[path]


_SPECS: dict[str, Any] = {}


def load_policy_spec(path: str) -> Any:
    """A checkpoint's ``ResidualSpec`` (cached per path), from its ``checkpoint.json`` and file
    hashes alone: what the parent process needs to plan the jobs, without torch or the model."""
    if path not in _SPECS:
        from agents.checkpoint import read_checkpoint

        _SPECS[path] = read_checkpoint(path)[1]
    return _SPECS[path]


def load_external_policy(name: str) -> ExternalPolicy:
    """An external policy (cached per name for the run)."""
    if name not in _LOADED:
        _LOADED[name] = load_external(name)
    return _LOADED[name]


def policy_label(name: str) -> str:
    """Table name of a policy: the controller's name, the checkpoint's folder (with its run's
    name for best/final/latest folders of a training run), or an external policy's name."""
    if name in CONTROLLERS:
        return name
    if is_external(name):
        return load_external_policy(name).name
    folder = Path(name)
    folder = folder.parent if folder.name == "checkpoint.json" else folder
    folder = folder.resolve()
    if folder.name in ("best", "final", "latest") or folder.name.startswith("step_"):
        parent = folder.parent.parent if folder.parent.name == "checkpoints" else folder.parent
        return f"{parent.name}/{folder.name}"
    return folder.name


def policy_kind(name: str) -> str:
    """What a policy is, for the leaderboard: ``fixed controller``, ``residual on <base>``,
    ``from scratch``, ``external``."""
    if name in CONTROLLERS:
        return "fixed controller"
    if is_external(name):
        return "external"
    base = load_policy_spec(name).base
    return "from scratch" if base == "none" else f"residual on {base}"


def episodes(scenario: str, seeds: Sequence[int], heldout: int = 0) -> list[tuple[int, dict[str, Any]]]:
    """(seed, reset options) of every episode of ``scenario``: one per seed (and per fixed initial
    state), or held-out schedules ``0..heldout-1`` for ``heldout-faults`` when ``heldout > 0``."""
    scen = make_scenario(scenario)
    if scenario == "heldout-faults" and heldout > 0:
        return [(k, {"fault_index": k}) for k in range(heldout)]
    states = getattr(scen.initial_state, "states", None)
    if states is not None and len(states) > 1:
        return [(s, {"initial_index": k}) for s in seeds for k in range(len(states))]
    return [(s, {"fault_index": s} if scenario == "heldout-faults" else {}) for s in seeds]


@dataclass
class Run:
    """One policy x scenario x setting: its episodes on a common grid."""

    policy: str
    scenario: str
    setting: str
    t: np.ndarray
    error: np.ndarray  # (E, R, 4)
    state: np.ndarray  # (E, R, 8)
    reference: np.ndarray  # (E, R, 4)
    u: np.ndarray  # (E, R, 4) applied inputs (nan where not recorded)
    saturated: np.ndarray  # (E, R) rotor-limit flag of each sample's step (nan where not recorded)
    reason: list[str]
    end_time: np.ndarray  # (E,)
    windows: list[list[tuple[str, float, float]]]
    episodes: list[tuple[int, dict[str, Any]]]
    wall: float
    task: str = ""
    """The benchmark task (``quad_ftc_gym.benchmark``) these episodes are, with its version; "" if none."""
    rows: list[dict[str, Any]] | None = None
    """``metric_rows`` computed where the episodes ran, for a run without traces (``TRACED_SCENARIOS``:
    its ``error``, ``state``, ``reference``, ``u`` and ``saturated`` then have no samples)."""


#: Scenarios whose runs keep their sampled traces (the figures draw them: few episodes). The others'
#: episodes run ``CHUNK`` at a time and keep only their metric rows: 100 held-out schedules at 1 kHz
#: are about 500 MB of traces, 900 would be 4.5 GB per worker and as much again in the parent.
TRACED_SCENARIOS = frozenset({"paper-regulation", "paper-tracking"})

#: Episodes simulated at once in a run without traces: bounds a worker's memory whatever the run's size.
CHUNK = 25


def skip_reason(policy: str, scenario: str, setting: str) -> str | None:
    """Why a checkpoint or external policy is not evaluated on ``scenario`` in ``setting`` (None: it is)."""
    if policy in CONTROLLERS:
        return None
    if not is_external(policy) and (trained := load_policy_spec(policy).setting) != setting:
        return f"trained in the {trained} setting (a checkpoint runs only in its training setting)"
    if _yardstick(scenario, setting):
        return f"{setting} paper-regulation runs the continuous-time yardstick, which takes fixed controllers only"
    return None


def _yardstick(scenario: str, setting: str) -> bool:
    """``paper-regulation`` (initial errors up to 1 rad and 1.5 m) in a setting that stands for
    continuous time runs ``simulate_continuous``: no fixed step resolves those transients."""
    return scenario == "paper-regulation" and make_setting(setting).continuous_time


def job_episodes(
    scenario: str, seeds: Sequence[int], heldout: int = 0, task: str = ""
) -> list[tuple[int, dict[str, Any]]]:
    """The (seed, reset options) a job runs: the benchmark ``task``'s episodes, else ``episodes``."""
    if task:
        return [(s, dict(o)) for s, o in make_task(task).episodes]
    return episodes(scenario, seeds, heldout)


@dataclass(frozen=True)
class JobError:
    """A job whose simulation raised (most often an external policy's own bug): what
    ``run_all(errors=[...])`` collects in its place, so that the other jobs keep their results.
    ``error``: the exception in one line; ``trace``: its traceback."""

    policy: str
    scenario: str
    setting: str
    task: str
    error: str
    trace: str
    job: int = -1  # its index among run_all's jobs


def _run_guarded(*args: Any, **kwargs: Any) -> Run | JobError | None:
    """``run_one``, with an ``Exception`` it raises returned as a :class:`JobError`."""
    try:
        return run_one(*args, **kwargs)
    except Exception as e:
        policy, scenario, setting = (str(a) for a in args[:3])
        task = str(args[5]) if len(args) > 5 else ""
        return JobError(policy, scenario, setting, task, f"{type(e).__name__}: {e}", traceback.format_exc())


def run_one(
    policy: str,
    scenario: str,
    setting: str,
    seeds: Sequence[int],
    heldout: int = 0,
    task: str = "",
    part: tuple[int, int] | None = None,
    label: str | None = None,
) -> Run | None:
    """Evaluate one policy on the ``episodes`` of one scenario and setting, or on the episodes of
    a benchmark ``task`` (its id; ``scenario`` and ``setting`` are then the task's); None where
    ``skip_reason`` gives one. ``part=(start, stop)``: only those episodes (a shard; ``merge_runs``
    joins shards into the run of all of them). ``label``: the policy's name in the rows (default
    ``policy_label(policy)``)."""
    if skip_reason(policy, scenario, setting) is not None:
        return None
    label = label or policy_label(policy)
    eps = job_episodes(scenario, seeds, heldout, task)
    first = 0 if part is None else part[0]
    if part is not None:
        eps = eps[part[0] : part[1]]
    if scenario in TRACED_SCENARIOS:
        return _simulate_run(policy, scenario, setting, label, eps, task)
    rows: list[dict[str, Any]] = []
    runs = []
    for a in range(0, len(eps), CHUNK):  # a fresh policy per chunk, as in a shard of its own
        run = _simulate_run(policy, scenario, setting, label, eps[a : a + CHUNK], task)
        rows += metric_rows(run, first_episode=first + a)
        runs.append(_without_traces(run))
    return replace(merge_runs(runs), rows=rows)


def _without_traces(run: Run) -> Run:
    def empty(a: np.ndarray) -> np.ndarray:
        return np.empty((a.shape[0], 0, *a.shape[2:]), a.dtype)

    return replace(run, t=run.t[:0], error=empty(run.error), state=empty(run.state), reference=empty(run.reference),
                   u=empty(run.u), saturated=empty(run.saturated))  # fmt: skip


def _simulate_run(
    policy: str, scenario: str, setting: str, label: str, eps: list[tuple[int, dict[str, Any]]], task: str
) -> Run:
    """The ``eps`` episodes of one policy x scenario x setting, with their traces."""
    scen = make_scenario(scenario, setting)
    t0 = time.perf_counter()
    agent: Any = None
    if is_external(policy):
        agent = load_external_policy(policy)
    elif policy not in CONTROLLERS:
        agent = load_policy_checkpoint(policy).policy(scen, name=label)
    if agent is None and _yardstick(scenario, setting):
        ctrl_cls = CONTROLLERS[policy]
        trajs = [simulate_continuous(ctrl_cls.for_scenario(scen), scen, seed=s, options=o) for s, o in eps]
        t = trajs[0].t
        x = np.stack([tr.x for tr in trajs])
        err = np.stack([tr.error for tr in trajs])
        ref = x[:, :, :4] - err
        u = np.full(err.shape, np.nan)
        sat = np.full((len(eps), t.size), np.nan)
        reason = [""] * len(eps)
        end_time = np.full(len(eps), t[-1])
        sched = [make_scenario(scenario).faults.sample(np.random.default_rng(s)) for s, _ in eps]
    else:
        every = max(1, round(1e-4 / scen.control_dt))  # 0.1 ms grid in the ideal setting
        tr = simulate(
            agent if agent is not None else CONTROLLERS[policy].for_scenario(scen),
            scen,
            seeds=[s for s, _ in eps],
            options=[o for _, o in eps],
            record_every=every,
            policy=agent.act if agent is not None else None,
        )
        t = tr.t
        x = tr.state  # the true state and errors, not the observation (a measurement in general)
        err = tr.error
        ref = x[:, :, :4] - err
        u = tr.u_applied
        sat = tr.saturated
        reason = tr.reason
        end_time = tr.end_step * scen.control_dt
        sched = tr.schedules
    return Run(label, scenario, setting, t, err, x, ref, u, sat, reason, end_time,
               [s.windows for s in sched], eps, time.perf_counter() - t0, task)  # fmt: skip


def merge_runs(parts: Sequence[Run]) -> Run:
    """The run of all the episodes of its shards (``run_one(..., part=...)``), in the shards' order."""
    first = parts[0]
    if any(not np.array_equal(p.t, first.t) for p in parts):
        raise ValueError(f"shards of {first.policy} on {first.scenario} ({first.setting}) have different time grids")

    def cat(name: str) -> np.ndarray:
        return np.concatenate([getattr(p, name) for p in parts])

    if len({p.rows is None for p in parts}) > 1:
        raise ValueError(
            f"shards of {first.policy} on {first.scenario} ({first.setting}) mix traced and trace-less runs"
        )
    rows = None if first.rows is None else [r for p in parts for r in (p.rows or [])]
    return replace(first, error=cat("error"), state=cat("state"), reference=cat("reference"), u=cat("u"),
                   saturated=cat("saturated"), end_time=cat("end_time"), reason=[r for p in parts for r in p.reason],
                   windows=[w for p in parts for w in p.windows], episodes=[e for p in parts for e in p.episodes],
                   wall=sum(p.wall for p in parts), rows=rows)  # fmt: skip


#: Start of the ``reason`` of an episode whose metrics raised (``metric_rows``): a bug, not a result.
METRICS_ERROR = "metrics_error"


def metric_rows(run: Run, first_episode: int = 0) -> list[dict[str, Any]]:
    """One row per episode and channel: ``EPISODE_METRICS`` on the episode's grid up to its end
    (episodes numbered from ``first_episode``); a run without traces has its rows already.

    Every metric has a value on an episode of any length (``quad_ftc_gym.metrics``); should one
    raise anyway, that episode's rows are failed ones with ``nan`` metrics and the reason
    ``metrics_error: <the exception>`` (after the episode's own reason, if it had one), so that
    the other episodes and policies keep their rows; ``python -m eval`` then writes its run
    folder and exits with status 1."""
    if run.rows is not None:
        return run.rows
    rows = []
    for k, (seed, opts) in enumerate(run.episodes):
        end = run.end_time[k]
        sat = run.saturated[k] if np.isfinite(run.saturated[k]).all() else None
        reason = run.reason[k]
        try:
            vals = episode_metrics(episode_samples(run.t, run.error[k], run.u[k], end, run.windows[k], sat))
        except Exception as e:  # reported in the rows and by the command's exit status
            vals = {m: np.full(len(CHANNELS), np.nan) for m in METRICS}
            reason = "; ".join(filter(None, [reason, f"{METRICS_ERROR}: {type(e).__name__}: {e}"]))
        for ch, name in enumerate(CHANNELS):
            rows.append({
                "policy": run.policy, "task": run.task, "scenario": run.scenario, "setting": run.setting, "seed": seed,
                "episode": first_episode + k, "options": json.dumps(opts), "channel": name,
                **{m: float(vals[m][ch]) for m in METRICS},
                "failed": bool(reason),
                "reason": reason, "end_time": float(end),
            })  # fmt: skip
    return rows


#: Runs with at least this many jobs use one worker process per core by default.
PARALLEL_FROM = 8


def _init_worker(parent: int | None = None) -> None:
    """A worker's set-up; ``parent``: the pool's process, whose death (even by SIGKILL) ends the
    worker (``die_with_parent``) instead of leaving it blocked on the pool's pipe for ever."""
    die_with_parent(parent, signal.SIGKILL)  # nothing to save: its results went with the parent
    try:
        import torch

        torch.set_num_threads(1)  # one process per core already
    except ImportError:
        pass


def _args(job: Sequence[str], seeds: Sequence[int], heldout: int) -> tuple[str, str, str, list[int], int, str]:
    """``run_one``'s arguments for a (policy, scenario, setting[, task]) job."""
    return job[0], job[1], job[2], list(seeds), heldout, job[3] if len(job) > 3 else ""


#: Episodes per Ray task of ``run_all(engine="ray")``.
SHARD = 25


def run_all(
    jobs: Sequence[tuple[str, ...]],
    seeds: Sequence[int],
    heldout: int = 0,
    processes: int = 0,
    engine: str = "local",
    shard: int = SHARD,
    address: str | None = None,
    errors: list[JobError] | None = None,
) -> list[Run | None]:
    """``run_one`` for every (policy, scenario, setting[, task]) job, in job order.

    ``engine="local"``: on ``processes`` worker processes (0: one per core for PARALLEL_FROM jobs
    or more, else 1; a progress bar counts finished jobs). Workers are spawned, not forked: the
    parent may hold torch threads; they end when this process does, even by SIGKILL
    (``_init_worker``). ``engine="ray"``: every job's episodes in shards of ``shard``,
    one Ray task each (one CPU), on the cluster at ``address`` or a Ray started here
    (``quad_ftc_gym._ray.init_ray``), joined by ``merge_runs``: the same numbers as a local run,
    since every episode is simulated from its own seed and options alone. Policies given by path
    travel to the workers as bytes (``_pack``); import-path policies must be importable there.
    ``errors``: a list, to keep going past a job that raises an ``Exception``: its
    :class:`JobError` is appended there, its result is None, and the other jobs run on (without
    one, the first error stops every job and is raised)."""
    keep_going = errors is not None
    if engine == "ray":
        results = _run_on_ray(jobs, seeds, heldout, shard, address, keep_going)
    elif engine != "local":
        raise ValueError(f"unknown engine {engine!r}; valid: local, ray")
    else:
        results = _run_local(jobs, seeds, heldout, processes, keep_going)
    if errors is not None:
        # The job's own policy: a Ray worker's is the copy it unpacked (a temporary path).
        errors += [replace(r, job=i, policy=jobs[i][0]) for i, r in enumerate(results) if isinstance(r, JobError)]
    return [r if isinstance(r, Run) else None for r in results]


def _run_local(
    jobs: Sequence[tuple[str, ...]], seeds: Sequence[int], heldout: int, processes: int, keep_going: bool
) -> list[Run | JobError | None]:
    n = processes or ((os.cpu_count() or 1) if len(jobs) >= PARALLEL_FROM else 1)
    one = _run_guarded if keep_going else run_one
    if n <= 1:
        return [one(*_args(job, seeds, heldout)) for job in tqdm(jobs, desc="evaluating", unit="run")]
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    order = pool_order(jobs)
    results: list[Run | JobError | None] = [None] * len(jobs)
    pool = ProcessPoolExecutor(n, mp_context=mp.get_context("spawn"), initializer=_init_worker,
                               initargs=(os.getpid(),))  # fmt: skip
    try:
        futures = {pool.submit(one, *_args(jobs[i], seeds, heldout)): i for i in order}
        for fut in tqdm(as_completed(futures), total=len(jobs), desc=f"evaluating ({n} processes)", unit="run"):
            results[futures[fut]] = fut.result()
    except BaseException:
        _stop_now(pool)
        raise
    pool.shutdown()
    return results


def pool_order(jobs: Sequence[tuple[str, ...]]) -> list[int]:
    """The order in which a local pool starts ``jobs`` (indices into them).

    The slow jobs go first: short control periods, and among them the continuous-time yardstick,
    longest law first. Yardstick jobs alternate with the others, so that on an empty kernel cache
    one worker compiles the env kernels for its closed loop while the next compiles the
    yardstick's, instead of both compiling the same env kernels at once (22 s of CPU each on the
    AMD EPYC of docs/benchmarks.md)."""
    dt = {i: make_setting(job[2]).control_dt for i, job in enumerate(jobs)}
    order: list[int] = []
    for step in sorted(set(dt.values())):
        same = [i for i in dt if dt[i] == step]
        yard = sorted(
            (i for i in same if _yardstick(jobs[i][1], jobs[i][2])),
            key=lambda i: _YARDSTICK_COST.get(jobs[i][0], 0),
            reverse=True,
        )
        rest = [i for i in same if not _yardstick(jobs[i][1], jobs[i][2])]
        for k in range(max(len(yard), len(rest))):
            order += rest[k : k + 1] + yard[k : k + 1]
    return order


#: Relative run time of a law in the yardstick (its right-hand sides on paper-regulation, 6
#: starts), to start the longest first.
_YARDSTICK_COST = {"indi": 5, "npftc-implicit": 4, "npftc": 3, "nsmpdc": 2, "pid": 1}


def _stop_now(pool: Any) -> None:
    """End a process pool's workers at once and cancel what has not started: a Ctrl-C, a kill or a
    failed job must not wait for the running jobs, which can take minutes (``shutdown`` alone
    would, and a scheduler's kill grace period is seconds)."""
    terminate = getattr(pool, "terminate_workers", None)  # Python 3.14
    if terminate is not None:
        terminate()
        return
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for proc in procs:
        proc.terminate()
    for proc in procs:
        proc.join(5.0)
    # A worker killed while sending a large result leaves the pool's reader waiting for the rest
    # of the message; closing this process's copy of the pipe's write end gives it end-of-file.
    writer = getattr(getattr(pool, "_result_queue", None), "_writer", None)
    if writer is not None:
        writer.close()
    pool.shutdown(wait=True, cancel_futures=True)


def _pack(policy: str) -> dict[str, Any] | None:
    """The files of a policy given by path (a checkpoint folder, a model file with its
    ``VecNormalize`` pickle), to send to Ray workers through Ray's object store: the nodes need not
    share a file system. None for a controller's name or an import path."""
    path = Path(policy)
    if policy in CONTROLLERS or not path.exists():
        return None
    path = path.parent if path.name == "checkpoint.json" else path
    if path.is_dir():
        root, files = path.parent, [f for f in sorted(path.rglob("*")) if f.is_file()]
    else:
        root = path.parent
        files = [
            path,
            *(root / n for n in ("vecnormalize.pkl", f"{path.stem}_vecnormalize.pkl") if (root / n).is_file()),
        ]
    return {"path": path.name, "files": {str(f.relative_to(root)): f.read_bytes() for f in files}}


def _unpack(pack: dict[str, Any]) -> str:
    """Write a ``_pack``ed policy into this node's temporary folder (once per content); its path."""
    import hashlib
    import tempfile

    digest = hashlib.sha256(b"".join(k.encode() + v for k, v in sorted(pack["files"].items()))).hexdigest()[:16]
    parent = Path(tempfile.gettempdir()) / f"quad-ftc-gym-policies-{os.getuid()}"
    parent.mkdir(mode=0o700, exist_ok=True)
    root = parent / digest
    if not root.is_dir():  # written beside, then renamed: shards starting together never see half a policy
        tmp = Path(tempfile.mkdtemp(dir=parent))
        for rel, data in pack["files"].items():
            (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
            (tmp / rel).write_bytes(data)
        try:
            tmp.rename(root)
        except OSError:  # another shard won the race: its copy is the same bytes
            shutil.rmtree(tmp, ignore_errors=True)
    return str(root / pack["path"])


def _run_shard(
    args: tuple[str, str, str, list[int], int, str],
    part: tuple[int, int],
    pack: dict[str, Any] | None,
    label: str,
    keep_going: bool = False,
) -> Run | JobError | None:
    _init_worker()
    policy = _unpack(pack) if pack is not None else args[0]
    return (_run_guarded if keep_going else run_one)(policy, *args[1:], part=part, label=label)


def _run_on_ray(
    jobs: Sequence[tuple[str, ...]],
    seeds: Sequence[int],
    heldout: int,
    shard: int,
    address: str | None,
    keep_going: bool = False,
) -> list[Run | JobError | None]:
    from quad_ftc_gym._ray import init_ray, require_ray

    if shard < 1:
        raise ValueError(f"shard must be >= 1 episode, got {shard}")
    ray = require_ray()
    init_ray(address)
    remote = ray.remote(num_cpus=1)(_run_shard)
    packs = {p: ray.put(_pack(p)) for p in dict.fromkeys(job[0] for job in jobs)}
    pending: dict[Any, tuple[int, int]] = {}  # ray reference -> (job, shard index)
    for j, job in enumerate(jobs):
        args = _args(job, seeds, heldout)
        n = len(job_episodes(args[1], args[3], args[4], args[5]))
        for k, start in enumerate(range(0, n, shard)):
            part = (start, min(n, start + shard))
            pending[remote.remote(args, part, packs[job[0]], policy_label(job[0]), keep_going)] = (j, k)
    parts: dict[int, dict[int, Run | JobError | None]] = {j: {} for j in range(len(jobs))}
    with tqdm(total=len(pending), desc="evaluating (Ray tasks)", unit="shard") as bar:
        waiting = list(pending)
        while waiting:
            done, waiting = ray.wait(waiting, num_returns=1)
            j, k = pending[done[0]]
            parts[j][k] = ray.get(done[0])
            bar.update()
    results: list[Run | JobError | None] = []
    for j in range(len(jobs)):
        runs = [parts[j][k] for k in sorted(parts[j])]
        errors = [r for r in runs if isinstance(r, JobError)]
        if errors:
            results.append(errors[0])
        else:
            results.append(
                None if any(r is None for r in runs) else merge_runs([r for r in runs if isinstance(r, Run)])
            )
    return results

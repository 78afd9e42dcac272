"""Evaluate fixed controllers and trained residual agents: tidy metrics, Table I, figures.

    python -m eval                       # the paper evaluation: every fixed controller and the shipped
                                         # residual agents (checkpoints/); ideal and digital
    python -m eval --policies npftc --scenarios heldout-faults --settings digital --seeds 0 1 2
    python -m eval --settings realistic  # rotors that lag, measured states, a late command
    python -m eval --policies runs/train/<run>/best --scenarios heldout-faults --heldout 100
    python -m eval --tasks all                   # the benchmark tasks: scores.json and scores.md
    python -m eval --policies my_pkg.my_module:make_policy model.zip --tasks heldout-faults-digital
    python -m eval --tasks all --engine ray --address auto    # episodes in shards on a Ray cluster

A policy is a fixed controller's name, a checkpoint folder written by ``python -m train``, a
factory's import path (``module:function``, returning an object with ``act(obs)`` or
``predict(obs)``) or a stable-baselines3 model file (``.zip``, with ``vecnormalize.pkl`` beside it
if it was trained with one; ``eval.external``). A residual agent runs only in the setting it was
trained in (its control rate), and its base controller is evaluated with it on the same episodes:
``residual_vs_base.md`` compares the pairs.

``--tasks`` runs benchmark tasks (``quad_ftc_gym.benchmark``, docs/benchmark.md) instead of
``--scenarios``: each fixes its scenario, setting and episodes; the run adds ``scores.json`` (the
score of every policy on every task, with the tasks' definitions and this command) and
``scores.md``. ``python -m eval.leaderboard`` builds docs/leaderboard.md from such files.
This module is the command; the runs are in ``eval.runs``, the tables in ``eval.tables`` and the
paper's numbers in ``eval.paper``.

Every run writes a new folder ``<out>/<UTC time>[-<tag>]/`` with ``config.json``, ``results.csv``
and ``results.json`` (one row per policy x scenario x setting x episode x channel), ``table.md``
(Table I's layout, the paper's numbers beside ours) and the figures. The folder is assembled under
a hidden temporary name and renamed when complete, so an interrupted run never leaves a partial
folder under a real name and never touches an earlier run; the hidden name claims the real one, so
runs started in the same second get different names (``-1``, ``-2``, ...). A run killed by SIGKILL
(``kill -9``, the out-of-memory killer), which no clean-up sees, leaves its hidden folder behind;
its ``owner.json`` names the process, and the next run in the same ``--out`` removes it once that
process has ended on this machine, and says so. (Its worker processes end with it.) An episode
that ends early (it crashed, or its policy's action was not finite, even on its first step) is a
failed row with its reason; should an episode's metrics raise (a bug), its rows are failed ones
with the reason ``metrics_error: ...``, the folder is written with every other row, and the
command exits with status 1. So does a run whose simulation raises (an external policy's own
bug): it has no rows, its traceback is in ``errors.txt``, and every other run keeps its rows.

Ideal setting: ``paper-tracking`` runs the env's fixed 10 us step (within 0.001 % of continuous
time there, docs/integration.md); ``paper-regulation`` (Fig. 2, initial errors up to 1 rad and
1.5 m) runs the continuous-time yardstick, since no fixed step stands for continuous time from
errors that large.
"""

from __future__ import annotations

import argparse
import csv
import importlib.util
import json
import os
import shlex
import shutil
import sys
import time
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from eval.external import is_external
from eval.paper import PAPER_TABLE_I
from eval.runs import (
    METRICS,
    METRICS_ERROR,
    SHARD,
    JobError,
    Run,
    load_external_policy,
    load_policy_spec,
    metric_rows,
    policy_kind,
    policy_label,
    run_all,
    skip_reason,
)
from eval.scores import scores_record, scores_table
from eval.tables import monte_carlo, residual_vs_base, table_i, table_i_extended
from quad_ftc_gym._interrupt import sigterm_as_interrupt
from quad_ftc_gym._orphan import process_gone, process_token
from quad_ftc_gym._ray import require_ray
from quad_ftc_gym.benchmark import make_task, task_names
from quad_ftc_gym.controllers import CONTROLLERS
from quad_ftc_gym.residual import VALIDATION_START
from quad_ftc_gym.scenarios import scenario_names
from quad_ftc_gym.settings import main_evaluation_settings, setting_names

__all__ = ["METRICS", "PAPER_TABLE_I", "EvalConfig", "main", "parse_args", "validate"]

#: Residual agents shipped with the repository (python -m eval includes them by default).
SHIPPED_CHECKPOINTS = Path(__file__).resolve().parents[1] / "checkpoints"


def _rl_installed() -> bool:
    """Whether the rl extra (torch, stable-baselines3) is installed, without importing it."""
    return all(importlib.util.find_spec(name) is not None for name in ("torch", "stable_baselines3"))


def shipped_checkpoints() -> list[str]:
    """The shipped residual agents' folders, if this is a source checkout with the RL extra
    installed. (The from-scratch agents, base ``none``, are on the leaderboard, docs/leaderboard.md,
    and in docs/from-scratch.md, not in the paper's table: they have no base to be paired with.)"""
    if not SHIPPED_CHECKPOINTS.is_dir():
        return []
    if not _rl_installed():  # not imported here: the workers load the agents
        print("note: the shipped residual agents need the rl extra (pip install -e '.[rl]'); skipping them")
        return []
    return [
        os.path.relpath(p.parent)
        for p in sorted(SHIPPED_CHECKPOINTS.glob("*/checkpoint.json"))
        if json.loads(p.read_text())["spec"]["base"] != "none"
    ]


@dataclass
class EvalConfig:
    policies: list[str] = field(default_factory=lambda: [*CONTROLLERS, *shipped_checkpoints()])
    """Fixed controllers by name (quad_ftc_gym.controllers.CONTROLLERS) or checkpoint folders."""
    scenarios: list[str] = field(default_factory=lambda: ["paper-tracking", "paper-regulation"])
    """Registered scenario names."""
    settings: list[str] = field(default_factory=main_evaluation_settings)
    """Registered setting names (quad_ftc_gym.setting_names(); default: the paper's, ideal and digital;
    ``realistic`` on request)."""
    seeds: list[int] = field(default_factory=lambda: [0])
    """One episode per seed (and per fixed initial state, for scenarios with a set of them)."""
    heldout: int = 0
    """For heldout-faults: evaluate schedules 0..heldout-1 (paired across policies); 0: one per seed."""
    out: Path = Path("runs/eval")
    """Parent folder of the run folder."""
    tag: str = ""
    """Suffix of the run folder's name."""
    figures: bool = True
    """Write the PNG figures (needs matplotlib: pip install -e '.[plot]')."""
    jobs: int = 0
    """Worker processes (0: one per core for runs of PARALLEL_FROM jobs or more, else 1)."""
    tasks: list[str] = field(default_factory=list)
    """Benchmark task names or ids (``all``: every task); given, they replace scenarios and settings."""
    engine: str = "local"
    """``local``: worker processes here; ``ray``: shards of episodes as Ray tasks (the ``ray`` extra)."""
    shard: int = SHARD
    """Episodes per Ray task (``--engine ray``)."""
    address: str | None = None
    """A Ray cluster to run on (``auto``: the one on this machine; default: start Ray here)."""


def parse_args(argv: list[str] | None = None) -> EvalConfig:
    d = EvalConfig()
    p = argparse.ArgumentParser(
        prog="python -m eval", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--policies", nargs="+", default=d.policies, metavar="NAME_OR_CHECKPOINT")
    # None: not given (--tasks refuses them, since each task fixes its scenario, setting and episodes)
    p.add_argument("--scenarios", nargs="+", default=None, metavar="NAME", help=f"default: {' '.join(d.scenarios)}")
    p.add_argument("--settings", nargs="+", default=None, choices=setting_names(),
                   help=f"default: {' '.join(d.settings)}")  # fmt: skip
    p.add_argument("--seeds", nargs="+", type=int, default=None, help=f"default: {' '.join(map(str, d.seeds))}")
    p.add_argument("--heldout", type=int, default=None, metavar="N",
                   help="heldout-faults: its held-out schedules 0..N-1, 1 <= N <= 900 (default: one per seed)")  # fmt: skip
    p.add_argument("--out", type=Path, default=d.out)
    p.add_argument("--tag", default=d.tag)
    p.add_argument("--no-figures", action="store_true")
    p.add_argument("--jobs", type=int, default=None,
                   help="worker processes (--engine local; default: one per core for large runs)")  # fmt: skip
    p.add_argument("--tasks", nargs="+", default=[], metavar="TASK",
                   help=f"benchmark tasks instead of scenarios ('all', or of {task_names()})")  # fmt: skip
    p.add_argument("--engine", choices=["local", "ray"], default=d.engine,
                   help="local: worker processes here; ray: episodes in shards as Ray tasks (pip install -e '.[ray]')")  # fmt: skip
    p.add_argument("--shard", type=int, default=None, help=f"episodes per Ray task (--engine ray; default {d.shard})")
    p.add_argument("--address", default=None, help="--engine ray: a Ray cluster's address ('auto': this machine's)")
    a = p.parse_args(argv)
    given = [f"--{name}" for name in ("scenarios", "settings", "seeds", "heldout") if getattr(a, name) is not None]
    if a.tasks and given:
        p.error(f"--tasks fixes each task's scenario, setting and episodes: leave out {', '.join(given)}")
    if a.heldout is not None and not 1 <= a.heldout <= 900:
        p.error(f"--heldout must be in [1, 900] held-out schedules (900-999 are the training validation set; leave it "
                f"out for one schedule per seed), got {a.heldout}")  # fmt: skip
    if a.heldout is not None and a.seeds is not None and set(a.scenarios or d.scenarios) == {"heldout-faults"}:
        p.error("--heldout picks heldout-faults' schedules instead of --seeds: give one of them")
    if a.shard is not None and a.engine != "ray":
        p.error("--shard needs --engine ray (a local run takes whole jobs: --jobs sets its worker processes)")
    if a.jobs is not None and a.engine == "ray":
        p.error(
            "--jobs sets a local run's worker processes; with --engine ray, Ray places the shards: leave out --jobs"
        )
    tasks = task_names() if a.tasks == ["all"] else a.tasks
    cfg = EvalConfig(a.policies, a.scenarios or d.scenarios, a.settings or d.settings, a.seeds or d.seeds,
                     a.heldout or d.heldout, a.out, a.tag, not a.no_figures, d.jobs if a.jobs is None else a.jobs,
                     tasks, a.engine, d.shard if a.shard is None else a.shard, a.address)  # fmt: skip
    validate(cfg, p)
    return cfg


def validate(cfg: EvalConfig, parser: argparse.ArgumentParser | None = None) -> None:
    def fail(msg: str) -> None:
        if parser is not None:
            parser.error(msg)
        raise ValueError(msg)

    for name in cfg.policies:
        if name in CONTROLLERS:
            continue
        if is_external(name):
            try:
                load_external_policy(name)
            except (FileNotFoundError, ValueError, ImportError, TypeError) as e:
                fail(str(e))
            continue
        looks_like_path = os.sep in name or Path(name).exists() or name.endswith(".json")
        if not looks_like_path:
            fail(
                f"unknown policy {name!r}; valid policies: {sorted(CONTROLLERS)}, a checkpoint folder, "
                "a factory import path (module:function) or a stable-baselines3 model file (.zip)"
            )
        try:
            spec = load_policy_spec(name)  # the model loads in the worker that runs it
        except (FileNotFoundError, ValueError) as e:
            fail(f"policy {name!r}: {e}. Fixed controllers: {sorted(CONTROLLERS)}")
        else:
            if not _rl_installed():
                fail(
                    f"policy {name!r} is a checkpoint, and checkpoint policies need the rl extra: pip install -e '.[rl]'"
                )
            if spec.base in CONTROLLERS and spec.base not in cfg.policies:
                cfg.policies.append(spec.base)  # compared pairwise with its base (none: from scratch)
    for name in cfg.scenarios:
        if name not in scenario_names():
            fail(f"unknown scenario {name!r}; valid scenarios: {scenario_names()}")
    for name in cfg.tasks:
        try:
            make_task(name)
        except ValueError as e:
            fail(str(e))
    if cfg.jobs < 0:
        fail(f"--jobs must be >= 0 (0: automatic), got {cfg.jobs}")
    if cfg.shard < 1:
        fail(f"--shard must be >= 1 episode, got {cfg.shard}")
    if cfg.engine == "ray":
        try:
            require_ray()
        except ImportError as e:
            fail(str(e))
    elif cfg.address is not None:
        fail("--address needs --engine ray")
    if not 0 <= cfg.heldout <= 900:
        fail(f"--heldout must be in [0, 900] (schedules 900-999 are the training validation set), got {cfg.heldout}")
    if cfg.heldout and not cfg.tasks and "heldout-faults" not in cfg.scenarios:
        fail(f"--heldout picks heldout-faults' schedules, and --scenarios {' '.join(cfg.scenarios)} has none: "
             "add heldout-faults to --scenarios or leave out --heldout")  # fmt: skip
    if not cfg.seeds:
        fail("--seeds must name at least one seed")
    for option, names in (("--scenarios", cfg.scenarios), ("--settings", cfg.settings),
                          ("--tasks", [make_task(t).id for t in cfg.tasks])):  # fmt: skip
        if len(set(names)) < len(names):
            twice = sorted({n for n in names if names.count(n) > 1})
            fail(f"{option} names {', '.join(twice)} twice (its episodes would be evaluated twice): give each once")
    if len(set(cfg.seeds)) < len(cfg.seeds):
        fail(f"--seeds {' '.join(map(str, cfg.seeds))} repeats a seed (the same episode twice): give each once")
    labels: dict[str, str] = {}
    for name in cfg.policies:
        if (label := policy_label(name)) in labels:
            fail(f"--policies {labels[label]!r} and {name!r} are both {label!r} in the results (the same policy, "
                 "or two of the same name): give each once, or rename one")  # fmt: skip
        labels[label] = name
    if any(c in cfg.tag for c in ("/", os.sep, os.altsep or "/", "\0")):
        fail(
            f"--tag {cfg.tag!r} must be a plain name (the run folder's suffix), without {os.sep!r}: use --out for the folder"
        )
    if (why := _unwritable(cfg.out)) is not None:
        fail(f"--out {cfg.out}: {why}; pass a folder (made if missing) where the run folder can be written")
    if any(s < 0 for s in cfg.seeds):
        fail(f"--seeds must be >= 0, got {min(cfg.seeds)}")
    if "heldout-faults" in cfg.scenarios and cfg.heldout == 0 and cfg.seeds and max(cfg.seeds) >= VALIDATION_START:
        fail(
            f"--seeds pick heldout-faults' schedules (seed k runs schedule k), which must be below {VALIDATION_START} "
            f"(schedules {VALIDATION_START}-999 are the training validation set), got {max(cfg.seeds)}"
        )
    skips = [(job[0], skip_reason(*job[:3])) for job in run_jobs(cfg)]
    if all(reason is not None for _, reason in skips):
        fail("nothing to evaluate: " + "; ".join(f"{p}: {reason}" for p, reason in dict.fromkeys(skips)))


def _unwritable(out: Path) -> str | None:
    """Why no run folder can be made under ``out`` (None: it can, as far as can be told before trying)."""
    existing = next(p for p in [out.absolute(), *out.absolute().parents] if p.exists())
    if not existing.is_dir():
        return f"{existing} is a file, not a folder"
    if not os.access(existing, os.W_OK | os.X_OK):
        return f"{existing} is not writable"
    return None


def run_jobs(cfg: EvalConfig) -> list[tuple[str, ...]]:
    """(policy, scenario, setting[, task]) of every run: each task's, else every scenario x setting."""
    if cfg.tasks:
        chosen = [make_task(t) for t in cfg.tasks]
        return [(p, t.scenario, t.setting, t.id) for t in chosen for p in cfg.policies]
    return [(p, s, st) for s in cfg.scenarios for st in cfg.settings for p in cfg.policies]


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def new_run_folder(out: Path, tag: str) -> tuple[Path, Path]:
    """(temporary folder to fill, final name); the final name never exists yet.

    Making the temporary folder claims the final name: a run takes a name only if it made its
    temporary folder (mkdir fails if another run did) and the final folder is not there, and the
    one rename turns the first into the second. So two runs started in the same second get two
    names, whichever finishes first."""
    stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime())
    name = stamp + (f"-{tag}" if tag else "")
    out.mkdir(parents=True, exist_ok=True)
    remove_abandoned(out)
    final = out / name
    k = 1
    while True:
        tmp = out / f".incomplete-{final.name}"
        try:
            tmp.mkdir()
        except FileExistsError:  # another run's
            pass
        else:
            if not final.exists():
                (tmp / OWNER).write_text(json.dumps(process_token()))
                return tmp, final
            tmp.rmdir()
        final = out / f"{name}-{k}"
        k += 1


#: The file of a run's temporary folder that names the process filling it (``process_token``).
OWNER = "owner.json"


def remove_abandoned(out: Path) -> None:
    """Remove the temporary folders in ``out`` of runs that were killed before they finished
    (``owner.json``: a process of this machine that has ended), saying so. A folder without one
    (an earlier version's, or one kept by a run whose final rename failed: its results are whole)
    or of another machine is left alone, with a note."""
    for tmp in sorted(out.glob(".incomplete-*")):
        try:
            owner = json.loads((tmp / OWNER).read_text())
            gone = process_gone(owner)
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            owner, gone = None, None
        if gone:
            shutil.rmtree(tmp, ignore_errors=True)
            print(f"removed {tmp}: the unfinished folder of a run that was killed (pid {owner['pid']}, "
                  f"started {owner.get('started')})")  # fmt: skip
        elif gone is None and tmp.is_dir():
            who = f"pid {owner.get('pid')} on {owner.get('host')}" if isinstance(owner, dict) else "an unknown process"
            print(f"note: {tmp} is the unfinished folder of a run of {who}, which this run cannot check; it is never "
                  "read as a result: delete it if that run has ended")  # fmt: skip


def main(argv: list[str] | None = None) -> Path:
    cfg = parse_args(argv)
    if cfg.figures:
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            sys.exit("figures need matplotlib: pip install -e '.[plot]' (or pass --no-figures)")
    with sigterm_as_interrupt():  # a kill cleans up like Ctrl-C
        try:
            tmp, final = new_run_folder(cfg.out, cfg.tag)
        except OSError as e:  # what validate cannot foresee: a read-only file system, a full disk, ...
            raise SystemExit(f"python -m eval: error: cannot make a run folder in --out {cfg.out}: {e}") from None
        try:
            jobs = run_jobs(cfg)
            runs: list[Run] = []
            skipped: dict[tuple[str, str, str | None], list[str]] = {}  # (scenario, setting, reason) -> policies
            errors: list[JobError] = []  # jobs that raised (a policy's bug): reported, the others kept
            results = run_all(jobs, cfg.seeds, cfg.heldout, cfg.jobs, cfg.engine, cfg.shard, cfg.address, errors)
            raised = {e.job for e in errors}
            for j, (job, run) in enumerate(zip(jobs, results)):
                p, s, st = job[:3]
                if j in raised:
                    continue
                if run is None:
                    skipped.setdefault((s, st, skip_reason(p, s, st)), []).append(policy_label(p))
                else:
                    runs.append(run)
            bases = {
                policy_label(p): load_policy_spec(p).base
                for p in cfg.policies
                if p not in CONTROLLERS and not is_external(p) and load_policy_spec(p).base in CONTROLLERS
            }
            rows = [r for run in runs for r in metric_rows(run)]
            command = shlex.join(["python", "-m", "eval", *(sys.argv[1:] if argv is None else argv)])
            (tmp / "config.json").write_text(
                json.dumps({**asdict(cfg), "out": str(cfg.out), "command": command}, indent=1)
            )
            if errors:
                (tmp / "errors.txt").write_text("\n".join(f"{_job_name(e)}\n{e.trace}" for e in errors))
            write_csv(tmp / "results.csv", rows)
            (tmp / "results.json").write_text(json.dumps(rows, indent=1))
            table = table_i(rows)
            extended = table_i_extended(rows)
            if extended:
                table += "\n## Table I, extended: what the inputs cost\n\n" + extended
            (tmp / "table.md").write_text(table)
            mc = monte_carlo(rows)
            if mc:
                (tmp / "montecarlo.md").write_text(mc)
            pairs = residual_vs_base(rows, bases)
            if pairs:
                (tmp / "residual_vs_base.md").write_text(pairs)
            scored = ""
            if cfg.tasks:
                kinds = {policy_label(p): policy_kind(p) for p in cfg.policies}
                record = scores_record(rows, command, run=final.name, kinds=kinds)
                (tmp / "scores.json").write_text(json.dumps(record, indent=1))
                scored = "## Benchmark scores (0 and 1: each task's reference policies; docs/benchmark.md)\n\n"
                scored += scores_table(record)
                (tmp / "scores.md").write_text(scored)
            if cfg.figures:
                from eval.figures import write_figures

                write_figures(runs, tmp)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        (tmp / OWNER).unlink()  # finished: never removed as a killed run's, even if the rename fails
        tmp.rename(final)  # outside the clean-up: should it fail, the finished results stay in tmp
    print(table)
    if mc:
        print(mc)
    if pairs:
        print(pairs)
    if scored:
        print(scored)
    for (s, st, reason), labels in skipped.items():
        print(f"skipped on {s} ({st}): {', '.join(labels)}: {reason}")
    failures: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for r in rows:
        if r["failed"] and r["channel"] == "z":
            failures.setdefault((r["policy"], r["scenario"], r["setting"]), []).append(r)
    for (policy, scenario, setting), failed in failures.items():
        if len(failed) <= 3:
            for r in failed:
                print(f"FAILED: {policy} on {scenario} ({setting}) episode {r['episode']}: {r['reason']}")
        else:
            reasons = ", ".join(f"{n} {why}" for why, n in Counter(r["reason"] for r in failed).most_common())
            print(f"FAILED: {policy} on {scenario} ({setting}): {len(failed)} episodes ({reasons})")
    print(f"wrote {final} ({sum(run.wall for run in runs):.1f} s of simulation)")
    broken = sorted(
        {f"{r['policy']} on {r['scenario']} ({r['setting']})" for r in rows if METRICS_ERROR in r["reason"]}
    )
    for err in errors:
        print(f"ERROR: {_job_name(err)} raised {err.error}", file=sys.stderr)
    problems: list[str] = []  # both kinds are reported, and either one fails the command
    if errors:
        problems.append(
            f"error: {len(errors)} of {len(jobs)} runs raised (see above; tracebacks in {final / 'errors.txt'}): "
            f"they have no rows, every other run's are in {final / 'results.csv'}"
        )
    if broken:
        problems.append(
            f"error: the metrics of some episodes of {', '.join(broken)} raised (a bug: please report it); their "
            f"rows in {final / 'results.csv'} are failed ones with the reason {METRICS_ERROR}: <the error>, and "
            "every other row is complete"
        )
    if problems:
        raise SystemExit("\n".join(problems))
    return final


def _job_name(e: JobError) -> str:
    return f"{policy_label(e.policy)} on {e.task or e.scenario} ({e.setting})"


if __name__ == "__main__":
    main()

"""PPO and SAC from scratch on the learning task, QuadAttitudeFaultLearn-v0 (docs/from-scratch.md).

    python -m train.experiment --interface ctbr --algos ppo --seeds 0 1 2 3 4 --out runs/learn
    python -m train.experiment --interface ctbr --algos sac --seeds 0 1 2 3 4 --out runs/learn
    python -m eval.studies.learning --training runs/learn --write-docs

Evaluates the ``best`` checkpoint of every finished run on the learning task in the
``--training`` folders (runs with an ``interface`` in their config) on the benchmark tasks of
its training setting (``heldout-faults-<setting>-v1``, ``paper-tracking-<setting>-v1``), and
writes, into docs/from-scratch.md:

- ``learn_runs``: per run, its training (agent steps, wall time, agent steps/s, the checkpoint
  picked by validation on schedules 900-907) and its test scores and failures;
- ``learn_summary``: per algorithm, interface, training episodes and setting, the median seed's
  score and failures (the acceptance's statistic), the mean over seeds with its 95 % percentile
  bootstrap interval (10,000 resamples of the seeds; with 5 seeds a coarse one), the standard
  deviation;
- ``learn_pilots`` (with ``--pilots``): the validation score of single-seed pilot runs at common
  step counts of their algorithm, beside each recipe's seed 0: what each option changed, on
  validation schedules only;
- the figure ``docs/figures/learning_curves.png``: validation score (mean ITAE / PID's, lower is
  better) and failed validation episodes against agent steps and against wall time, the median
  over seeds as a line and their range as a band.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np

from eval.studies import DOCS, write_blocks
from eval.studies.from_scratch import measure as measure_runs

__all__ = ["main", "measure", "tables", "curves_figure", "mean_ci", "pilots_table"]

FIGURE = DOCS / "figures" / "learning_curves.png"


def _learning_runs(training: Path) -> list[Path]:
    out = []
    for s in sorted(training.glob("*/summary.json")):
        cfg = json.loads((s.parent / "config.json").read_text())["config"]
        if cfg.get("interface") and (s.parent / "best" / "checkpoint.json").is_file():
            out.append(s.parent)
    return out


#: A run's test scores, kept beside it (``<run>/learning_eval.json``) under the digest of what
#: they depend on, so that a study over a growing folder evaluates each checkpoint once.
CACHE = "learning_eval.json"


def _digest(run: Path, tasks: tuple[str, ...]) -> str:
    """What a run's test scores depend on: its best checkpoint's files, the tasks (with their
    digests) and the package version."""
    from quad_ftc_gym import __version__
    from quad_ftc_gym.benchmark import make_task

    h = hashlib.sha256()
    for f in sorted((run / "best").iterdir()):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    h.update(json.dumps([[t, make_task(t).digest()] for t in tasks] + [__version__]).encode())
    return h.hexdigest()


def hyperparams_change(run: Path) -> str:
    """What a run's hyperparameters change of its algorithm's learning-task file
    (``agents/hyperparams/learn/<algo>.yml``, as it is now): ``""`` for none, else the changed
    entries, ``"n_steps 8"``: a recipe is told apart by it (a sweep's overrides, a variant's file)."""
    from agents.hyperparams import load_hyperparams
    from train.sweep import hyperparams_file

    cfg = json.loads((run / "config.json").read_text())["config"]
    mine = load_hyperparams(cfg["algo"], run / "hyperparams.yml")
    default = load_hyperparams(cfg["algo"], hyperparams_file(cfg["algo"], "none", cfg["interface"]))
    keys = sorted((set(mine) | set(default)) - {"n_timesteps"})
    return ", ".join(f"{k} {mine.get(k, 'unset')}" for k in keys if mine.get(k) != default.get(k))


def measure(training: Path | list[Path], jobs: int = 0) -> list[dict[str, Any]]:
    """Per finished run on the learning task (in ``training``, a folder or several): its training
    record and its test scores (from the run's ``learning_eval.json`` when its digest still
    matches, evaluated and written otherwise)."""
    folders = [training] if isinstance(training, Path) else list(training)
    runs = [run for folder in folders for run in _learning_runs(folder)]
    if not runs:
        raise SystemExit(
            f"no finished runs on the learning task in {', '.join(map(str, folders))} "
            "(python -m train.experiment --interface ...)"
        )
    records = []
    for setting in sorted({json.loads((r / "config.json").read_text())["config"]["setting"] for r in runs}):
        mine = [r for r in runs if json.loads((r / "config.json").read_text())["config"]["setting"] == setting]
        tasks = (f"heldout-faults-{setting}", f"paper-tracking-{setting}")
        digests = {r: _digest(r, tasks) for r in mine}
        cached = {}
        for r in mine:
            kept = json.loads((r / CACHE).read_text()) if (r / CACHE).is_file() else {}
            if kept.get("digest") == digests[r]:
                cached[r] = kept["record"]
        todo = [r for r in mine if r not in cached]
        fresh = dict(zip(todo, measure_runs(folders[0], jobs, runs=todo, task_names=tasks))) if todo else {}
        for run in todo:
            (run / CACHE).write_text(json.dumps({"digest": digests[run], "record": fresh[run]}, indent=1))
        for run in mine:
            rec = dict(cached.get(run) or fresh[run])
            cfg = json.loads((run / "config.json").read_text())["config"]
            rec.update(interface=cfg["interface"], episodes=cfg["episodes"], setting=setting, tasks=list(tasks),
                       seed=cfg["seed"], path=str(run), run=f"{run.parent.name}/{run.name}",
                       change=hyperparams_change(run),
                       itae_ratio=json.loads((run / "best" / "checkpoint.json").read_text())["validation"]["itae_ratio"])  # fmt: skip
            rec["curve"] = _curve(run)
            records.append(rec)
    return records


def _curve(run: Path) -> dict[str, list[float]]:
    with (run / "evaluations.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    keys = ("step", "wall_time", "score", "failures")
    return {key: [float(r[key]) for r in rows] for key in keys if not rows or key in rows[0]}


def channels_table(records: list[dict[str, Any]]) -> str:
    """Per recipe, the median over seeds of each channel's validation ITAE / PID's at the step
    each run's ``best`` was picked (``itae_ratio``, which ``python -m train`` records in the
    checkpoint; ``evaluations.csv``'s ``itae_*`` are the ITAE itself): which channel holds a
    recipe back."""
    lines = [
        "| algorithm | interface | setting | seeds | altitude | roll | pitch | yaw |",
        "|---|---|---|--:|--:|--:|--:|--:|",
    ]
    for (algo, iface, _, setting), rs in sorted(_by_recipe(records).items()):
        ratios = np.array([r["itae_ratio"] for r in rs])
        cells = [f"{v:.2f}" for v in np.median(ratios, axis=0)]
        lines.append(f"| {algo} | {iface} | {setting} | {len(rs)} | {' | '.join(cells)} |")
    return "\n".join(lines)


def mean_ci(values: Any, level: float = 0.95, resamples: int = 10_000, seed: int = 0) -> tuple[float, float]:
    """The percentile bootstrap interval of the mean of ``values`` (seeds resampled with
    replacement); a single value gives (value, value)."""
    v = np.asarray(values, dtype=float)
    means = v[np.random.default_rng(seed).integers(0, len(v), (resamples, len(v)))].mean(axis=1)
    lo, hi = np.quantile(means, [(1 - level) / 2, (1 + level) / 2])
    return float(lo), float(hi)


#: The step counts at which the pilots table reads each algorithm's validation score.
PILOT_STEPS = {
    "ppo": (4_000_000, 8_000_000, 12_000_000, 24_000_000, 36_000_000),
    "sac": (500_000, 1_000_000, 1_500_000, 3_000_000, 6_000_000, 10_000_000),
}


def _at(curve: dict[str, list[float]], step: int) -> str:
    """The validation score and failures of the last validation at or before ``step`` (within 1 %)."""
    k = [i for i, s in enumerate(curve["step"]) if s <= step * 1.01]
    if not k or curve["step"][k[-1]] < step * 0.9:
        return ""
    return f"{curve['score'][k[-1]]:.2f} ({int(curve['failures'][k[-1]])})"


def pilots_table(runs: list[Path]) -> str:
    """Validation score (and failed episodes of 8) of each run at its algorithm's ``PILOT_STEPS``:
    one table per algorithm, in ``PILOT_STEPS``' order."""
    rows: dict[str, list[str]] = {algo: [] for algo in PILOT_STEPS}
    for run in runs:
        cfg = json.loads((run / "config.json").read_text())["config"]
        algo = cfg.get("algo", "ppo")
        curve = _curve(run)
        cells = [_at(curve, s) for s in PILOT_STEPS[algo]]
        if not any(cells):  # stopped before its first common step
            continue
        hp = Path(cfg.get("hyperparams") or "learn").stem  # the learning task's file unless a variant's
        rows[algo].append(
            f"| `{run.parent.name}/{run.name}` | {cfg.get('setting', 'digital')} | {cfg['interface']} | {cfg['episodes']} | {hp} | "
            f"{cfg['seed']} | {' | '.join(cells)} |"
        )
    tables = []
    for algo, lines in rows.items():
        if lines:
            steps = PILOT_STEPS[algo]
            head = " | ".join(f"{s / 1e6:g}M" for s in steps)
            tables.append(
                f"| {algo.upper()} run | setting | interface | episodes | hyperparameters | seed | {head} |\n"
                + "|---|---|---|---|---|--:|"
                + "--:|" * len(steps)
                + "\n"
                + "\n".join(lines)
            )
    return "\n\n".join(tables)


def _f(v: float) -> str:
    """A score to 3 decimals, without a minus on a rounded zero."""
    return f"{round(v, 3) + 0.0:.3f}"


#: Fixed controllers scored beside the agents on the same tasks (PID is the score's 0).
REFERENCES = ("pid", "indi", "nsmpdc", "npftc")


def reference_scores(tasks: list[str], jobs: int = 0) -> dict[str, dict[str, float]]:
    """Score of each of ``REFERENCES`` on each task (``<scenario>-<setting>``), by task then policy."""
    from eval.runs import metric_rows, run_all
    from eval.scores import score_rows
    from quad_ftc_gym.benchmark import make_task

    pairs = [(t, p) for t in tasks for p in REFERENCES]
    todo = [(p, make_task(t).scenario, make_task(t).setting, make_task(t).id) for t, p in pairs]
    out: dict[str, dict[str, float]] = {t: {} for t in tasks}
    for (task, policy), run in zip(pairs, run_all(todo, [0], 0, jobs)):
        assert run is not None
        (scored,) = score_rows(metric_rows(run))
        out[task][policy] = float(scored["score"])
    return out


def _algorithm(r: dict[str, Any]) -> str:
    """A run's algorithm with what its hyperparameters change of the learning task's file:
    ``SAC``, ``SAC (n_steps 8)``."""
    return r["algo"].upper() + (f" ({r['change']})" if r.get("change") else "")


def _recipe(r: dict[str, Any]) -> tuple[str, str, str, str]:
    """A run's recipe: algorithm (with its hyperparameters' changes), interface, training
    episodes and setting."""
    return _algorithm(r), r["interface"], r["episodes"], r["setting"]


def _by_recipe(records: list[dict[str, Any]]) -> dict[tuple[str, str, str, str], list[dict[str, Any]]]:
    """Runs grouped by recipe: the seeds of a recipe."""
    groups: dict[tuple[str, str, str, str], list[dict[str, Any]]] = {}
    for r in records:
        groups.setdefault(_recipe(r), []).append(r)
    return groups


def _median_seed(rs: list[dict[str, Any]], task: str) -> int:
    """The index in ``rs`` of the median seed on ``task``: with an even count, the lower median
    (the worse of the middle two)."""
    order = np.argsort([r[task]["score"] for r in rs], kind="stable")
    return int(order[(len(rs) - 1) // 2])


def _best_index(r: dict[str, Any]) -> int:
    """The validation row of ``r``'s curve at which its ``best`` was picked (-1: not in the curve)."""
    steps = r["curve"]["step"]
    return steps.index(float(r["best_step"])) if float(r["best_step"]) in steps else -1


def verdict(records: list[dict[str, Any]], refs: dict[str, dict[str, float]]) -> str:
    """Where each algorithm's median seed lands on each task, against the fixed controllers."""
    groups = _by_recipe(records)
    lines = []
    for (algo, iface, episodes, _), rs in sorted(groups.items()):
        for task in rs[0]["tasks"]:
            med = rs[_median_seed(rs, task)][task]["score"]
            failed = sum(r[task]["failures"] for r in rs)
            episodes_all = sum(r[task]["episodes"] for r in rs)
            beats = [p.upper() for p, v in sorted(refs.get(task, {}).items(), key=lambda kv: kv[1]) if med > v]
            below = [f"{p.upper()} ({_f(v)})" for p, v in sorted(refs.get(task, {}).items(), key=lambda kv: kv[1])
                     if med <= v]  # fmt: skip
            lines.append(
                f"- {algo} {iface} ({episodes}, {len(rs)} seed{'s' if len(rs) > 1 else ''}) on `{task}-v1`: "
                f"the {'median ' if len(rs) > 1 else ''}seed scores "
                f"{med:.3f} with {failed} of {episodes_all} episodes failed over all seeds; "
                + (f"above {', '.join(beats)}" if beats else "above none of the fixed controllers")
                + (f"; below {', '.join(below)}." if below else ".")
            )
    return "\n".join(lines)


def tables(records: list[dict[str, Any]]) -> dict[str, str]:
    lines = [
        "| run | setting | agent steps | wall time | agent steps/s | best at | validation: failed, score | "
        "held-out: score | failed | paper-tracking: score | failed |",
        "|---|---|--:|--:|--:|--:|---|--:|--:|--:|--:|",
    ]
    for r in records:
        h, p = (r[t] for t in r["tasks"])
        val = r["curve"]
        k = _best_index(r)
        lines.append(
            f"| `{r['run']}` | {r['setting']} | {r['timesteps']:,} | {r['wall_time_s'] / 60:.1f} min | "
            f"{r['steps_per_s']:,.0f} | {r['best_step']:,} | {int(val['failures'][k])}/8, {val['score'][k]:.2f} | "
            f"{h['score']:.3f} | {h['failures']}/{h['episodes']} | {p['score']:.3f} | {p['failures']}/{p['episodes']} |"
        )
    groups = _by_recipe(records)
    summary = [
        "| algorithm | interface | episodes | setting | seeds | task | median seed: score, failed | "
        "mean score [95 % CI] | sd | failed episodes (all seeds) | wall time per run |",
        "|---|---|---|---|--:|---|---|--:|--:|--:|--:|",
    ]
    for (algo, iface, episodes, setting), rs in sorted(groups.items()):
        for task in rs[0]["tasks"]:
            s = np.array([r[task]["score"] for r in rs])
            f = np.array([r[task]["failures"] for r in rs])
            med = _median_seed(rs, task)
            total = sum(r[task]["episodes"] for r in rs)
            lo, hi = mean_ci(s)
            ci = f" [{lo:.3f}, {hi:.3f}]" if len(rs) > 1 else ""
            sd = f"{s.std(ddof=1):.3f}" if len(rs) > 1 else ""
            summary.append(
                f"| {algo} | {iface} | {episodes} | {setting} | {len(rs)} | {task}-v1 | "
                f"{s[med]:.3f}, {f[med]}/{rs[med][task]['episodes']} | {s.mean():.3f}{ci} | {sd} | "
                f"{f.sum()}/{total} | "
                f"{np.mean([r['wall_time_s'] for r in rs]) / 60:.1f} min |"
            )
    return {
        "learn_runs": "\n".join(lines),
        "learn_summary": "\n".join(summary),
        "learn_channels": channels_table(records),
    }


def curves_figure(records: list[dict[str, Any]], path: Path = FIGURE) -> Path:
    """Validation score and failures against agent steps and wall time; median and range over seeds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups: dict[str, list[dict[str, Any]]] = {}
    for r in records:
        groups.setdefault(f"{_algorithm(r)} {r['interface']} ({r['setting']})", []).append(r)
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharey="row")
    for label, rs in sorted(groups.items()):
        n = min(len(r["curve"]["step"]) for r in rs)
        for col, x_key, scale in ((0, "step", 1e6), (1, "wall_time", 60.0)):
            x = np.median([r["curve"][x_key][:n] for r in rs], axis=0) / scale
            for row, y_key in ((0, "score"), (1, "failures")):
                y = np.array([r["curve"][y_key][:n] for r in rs])
                (line,) = axes[row, col].plot(
                    x, np.median(y, axis=0), label=f"{label}, {len(rs)} seed{'s' if len(rs) > 1 else ''}"
                )
                axes[row, col].fill_between(x, y.min(axis=0), y.max(axis=0), color=line.get_color(), alpha=0.2)
    for col, xlabel in ((0, "agent steps [millions]"), (1, "wall time [min]")):
        axes[1, col].set_xlabel(xlabel)
        axes[0, col].set_yscale("log")
    axes[0, 0].set_ylabel("validation score (ITAE / PID's, mean over channels)")
    axes[1, 0].set_ylabel("failed validation episodes (of 8)")
    axes[0, 0].axhline(1.0, color="k", lw=0.8, ls="--")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("From scratch on QuadAttitudeFaultLearn-v0: median over seeds, band = min to max")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> dict[str, str]:
    p = argparse.ArgumentParser(prog="python -m eval.studies.learning", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("--training", type=Path, nargs="+", default=[Path("runs/learn")],
                   help="folders of the training runs (a sweep's folder too)")  # fmt: skip
    p.add_argument("--jobs", type=int, default=0)
    p.add_argument("--write-docs", action="store_true", help="write the tables and the figure into docs/")
    p.add_argument("--save", type=Path, default=None, help="also write the measured records as JSON")
    p.add_argument("--pilots", type=Path, default=None,
                   help="a folder of single-seed pilot runs: their validation scores beside --training's seed 0")  # fmt: skip
    a = p.parse_args(argv)
    records = measure(a.training, a.jobs)
    if a.save is not None:
        a.save.write_text(json.dumps(records, indent=1))
    blocks = tables(records)
    tasks = sorted({t for r in records for t in r["tasks"]})
    refs = reference_scores(tasks, a.jobs)
    blocks["learn_references"] = "\n".join(
        ["| task | " + " | ".join(p.upper() for p in REFERENCES) + " |", "|---|" + "--:|" * len(REFERENCES)]
        + [f"| {t}-v1 | " + " | ".join(_f(refs[t][p]) for p in REFERENCES) + " |" for t in tasks]
    )
    blocks["learn_verdict"] = verdict(records, refs)
    if a.pilots is not None:
        # each pilot changes one thing of a recipe: every recipe's seed 0 is the reference row
        seed0 = sorted(Path(r["path"]) for r in records if r.get("seed") == 0)
        pilots = sorted(s.parent for s in a.pilots.glob("*/evaluations.csv") if (s.parent / "config.json").is_file())
        blocks["learn_pilots"] = pilots_table(seed0 + pilots)
    for block in blocks.values():
        print(block, end="\n\n")
    if a.write_docs:
        write_blocks(DOCS / "from-scratch.md", "learning", blocks)
        print(f"wrote {curves_figure(records)}")
    return blocks


if __name__ == "__main__":
    main()

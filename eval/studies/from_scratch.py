"""What PPO and SAC learn without a base controller (docs/from-scratch.md).

    python -m train.experiment --bases none --out runs/scratch               # 2 algorithms x 3 seeds
    python -m train.experiment --algos sac --bases none --seeds 0 --budget 5 --out runs/scratch
    python -m eval.studies.from_scratch --training runs/scratch --write-docs

Evaluates the ``best`` checkpoint of every finished run in ``--training`` on the digital benchmark
tasks (``quad_ftc_gym.benchmark``) and tabulates, per run, its training (steps, wall time, the
validation it was picked by) and its test episodes (score, failures, time flown, how they ended);
then per algorithm, hyperparameters and budget, the mean and spread over seeds.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from agents.hyperparams import load_hyperparams
from eval.runs import metric_rows, run_all
from eval.scores import score_rows
from eval.studies import DOCS, write_blocks
from quad_ftc_gym.benchmark import make_task

__all__ = ["main", "measure", "tables"]

TASKS = ("heldout-faults-digital", "paper-tracking-digital")


def _runs(training: Path) -> list[Path]:
    return [
        s.parent for s in sorted(training.glob("*/summary.json")) if (s.parent / "best" / "checkpoint.json").is_file()
    ]


def _hyperparams_label(path: str | None) -> str:
    """``scratch`` for agents/hyperparams/scratch/<algo>.yml, a variant's file name otherwise."""
    return "scratch" if path is None or Path(path).parent.name == "scratch" else Path(path).stem


def measure(
    training: Path, jobs: int = 0, runs: list[Path] | None = None, task_names: tuple[str, ...] = TASKS
) -> list[dict[str, Any]]:
    """Per finished run (of ``training``, or ``runs``): its training record and its scores and
    flights on ``tasks`` (keyed by task name)."""
    runs = _runs(training) if runs is None else runs
    if not runs:
        raise SystemExit(f"no finished runs with a best checkpoint in {training} (python -m train.experiment ...)")
    tasks = [make_task(t) for t in task_names]
    todo = [(str(run / "best"), t.scenario, t.setting, t.id) for run in runs for t in tasks]
    results = run_all(todo, [0], 0, jobs)
    out = []
    for k, run in enumerate(runs):
        cfg = json.loads((run / "config.json").read_text())
        summary = json.loads((run / "summary.json").read_text())
        val = json.loads((run / "best" / "checkpoint.json").read_text()).get("validation", {})
        rec: dict[str, Any] = {
            "run": run.name,
            "algo": cfg["config"]["algo"],
            "hyperparams": _hyperparams_label(cfg["config"]["hyperparams"]),
            "timesteps": summary["timesteps"],
            "wall_time_s": summary["wall_time_s"],
            "steps_per_s": summary["agent_steps_per_s"],
            "best_step": summary["best_step"],
            "val_failures": val.get("failures"),
            "val_survival": val.get("survival"),
        }
        for j, task in enumerate(tasks):
            result = results[k * len(tasks) + j]
            assert result is not None
            rows = metric_rows(result)
            (scored,) = score_rows(rows)
            z = [r for r in rows if r["channel"] == "z"]
            rec[task.name] = {
                "score": scored["score"],
                "score_std": scored["score_std"],
                "failures": scored["failures"],
                "episodes": scored["episodes"],
                "flight": float(np.mean([r["end_time"] for r in z])),
                "reasons": dict(Counter(r["reason"] or "flown" for r in z)),
            }
        out.append(rec)
    return out


def _budget(rec: dict[str, Any], nominal: dict[str, float]) -> str:
    return f"{rec['timesteps'] / nominal[rec['algo']]:.0f}x"


def _spread(a: np.ndarray) -> str:
    """`` ± std`` over seeds (nothing for one seed)."""
    return f" ± {a.std(ddof=1):.2f}" if a.size > 1 else ""


def tables(records: list[dict[str, Any]]) -> dict[str, str]:
    """The ``runs`` and ``summary`` blocks of docs/from-scratch.md."""
    from train.experiment import hyperparams_file

    nominal = {a: float(load_hyperparams(a, hyperparams_file(a, "none"))["n_timesteps"]) for a in ("ppo", "sac")}
    held, paper = TASKS
    lines = [
        "| run | hyperparameters | agent steps | wall time | steps/s | best at | validation: failed, mean flight | "
        "held-out: score | failed | mean flight | how they ended | paper-tracking: score, flight |",
        "|---|---|--:|--:|--:|--:|---|--:|--:|--:|---|---|",
    ]
    for r in records:
        h, p = r[held], r[paper]
        ends = ", ".join(f"{n} {why}" for why, n in sorted(h["reasons"].items(), key=lambda kv: -kv[1]))
        lines.append(
            f"| `{r['run']}` | {r['hyperparams']} | {r['timesteps']:,} | {r['wall_time_s'] / 60:.1f} min | "
            f"{r['steps_per_s']:,.0f} | {r['best_step']:,} | {r['val_failures']}/8, {r['val_survival']:.1f} s | "
            f"{h['score']:.2f} | {h['failures']}/{h['episodes']} | {h['flight']:.1f} s | {ends} | "
            f"{p['score']:.2f}, {p['flight']:.1f} s |"
        )
    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for r in records:
        groups.setdefault((r["algo"], r["hyperparams"], _budget(r, nominal)), []).append(r)
    summary = [
        "| algorithm | hyperparameters | budget | seeds | held-out score | held-out failed | held-out mean flight | "
        "wall time per run |",
        "|---|---|--:|--:|--:|--:|--:|--:|",
    ]
    for (algo, hp, budget), rs in sorted(groups.items()):
        s = np.array([r[held]["score"] for r in rs])
        f = np.array([r[held]["flight"] for r in rs])
        fails = np.array([r[held]["failures"] for r in rs])
        summary.append(
            f"| {algo.upper()} | {hp} | {budget} | {len(rs)} | {s.mean():.2f}{_spread(s)} | {fails.mean():.0f} of 100 | "
            f"{f.mean():.1f}{_spread(f)} s | {np.mean([r['wall_time_s'] for r in rs]) / 60:.0f} min |"
        )
    return {"runs": "\n".join(lines), "summary": "\n".join(summary)}


def main(argv: list[str] | None = None) -> dict[str, str]:
    p = argparse.ArgumentParser(prog="python -m eval.studies.from_scratch", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("--training", type=Path, default=Path("runs/scratch"), help="folder of the training runs")
    p.add_argument("--jobs", type=int, default=0)
    p.add_argument("--write-docs", action="store_true", help="write the tables into docs/from-scratch.md")
    p.add_argument("--save", type=Path, default=None, help="also write the measured records as JSON")
    a = p.parse_args(argv)
    records = measure(a.training, a.jobs)
    if a.save is not None:
        a.save.write_text(json.dumps(records, indent=1))
    blocks = tables(records)
    for block in blocks.values():
        print(block, end="\n\n")
    if a.write_docs:
        write_blocks(DOCS / "from-scratch.md", "from_scratch", blocks)
    return blocks


if __name__ == "__main__":
    main()

"""Benchmark scores of evaluation rows, the ``scores.json`` result file, and the task references.

    python -m eval --tasks all --policies npftc pid my_pkg.my_module:make_policy   # writes scores.json
    python -m eval.scores --write-references   # re-measure the references (then bump the task versions)

``scores.json`` (schema in docs/benchmark.md) holds, per policy and task, the score
(``quad_ftc_gym.benchmark``), its standard deviation over episodes, the failures, the secondary
columns and every episode's score, with the tasks' definitions, the command and the package version.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

import quad_ftc_gym
from quad_ftc_gym.benchmark import (
    REFERENCES,
    REFERENCES_FILE,
    TASKS,
    Task,
    episode_scores,
    geometric_mean,
    make_task,
    task_score,
)
from quad_ftc_gym.channels import CHANNELS

__all__ = [
    "SCORES_FORMAT",
    "SCORES_VERSION",
    "fmt_score",
    "measure_references",
    "score_rows",
    "scores_record",
    "scores_table",
]

SCORES_FORMAT = "quad-ftc-gym scores"
SCORES_VERSION = 1


def _mean(rows: list[dict[str, Any]], key: str) -> float:
    vals = [float(r[key]) for r in rows if r.get(key) is not None and math.isfinite(float(r[key]))]
    return float(np.mean(vals)) if vals else math.nan


def _episodes(rows: list[dict[str, Any]]) -> tuple[np.ndarray, np.ndarray, list[list[dict[str, Any]]]]:
    """Per-channel ITAE (E, 4), failure flags (E,) and the rows of each episode, in episode order."""
    by_episode: dict[int, dict[str, dict[str, Any]]] = {}
    for r in rows:
        by_episode.setdefault(int(r["episode"]), {})[r["channel"]] = r
    eps = [by_episode[k] for k in sorted(by_episode)]
    missing = [k for k, ep in zip(sorted(by_episode), eps) if set(ep) != set(CHANNELS)]
    if missing:
        raise ValueError(f"episodes {missing} do not have a row for every channel {CHANNELS}")
    itae = np.array([[float(ep[c]["itae"]) for c in CHANNELS] for ep in eps])
    failed = np.array([bool(ep["z"]["failed"]) for ep in eps])
    return itae, failed, [list(ep.values()) for ep in eps]


def score_rows(rows: Sequence[dict[str, Any]], kinds: dict[str, str] | None = None) -> list[dict[str, Any]]:
    """One score row per (policy, task) of evaluation rows (``eval.runs.metric_rows``) that
    belong to a task; rows without a task are ignored. ``kinds``: what each policy (by label)
    is (``eval.runs.policy_kind``)."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        if r.get("task"):
            groups.setdefault((r["policy"], r["task"]), []).append(r)
    out = []
    for (policy, task_id), group in groups.items():
        task = make_task(task_id)
        itae, failed, eps = _episodes(group)
        if itae.shape[0] != len(task.episodes):
            raise ValueError(f"{policy} on {task_id}: {itae.shape[0]} episodes, the task has {len(task.episodes)}")
        flown = [r for ep, f in zip(eps, failed) for r in ep if not f]
        out.append({
            "policy": policy,
            "kind": (kinds or {}).get(policy, ""),
            "task": task.id,
            **task_score(itae, failed, task),
            "itae": geometric_mean(itae, ~failed),
            "control_energy": _mean(flown, "control_energy") * len(CHANNELS) if flown else math.nan,
            "input_tv_rate": _mean(flown, "input_tv_rate"),
            "saturated_fraction": _mean(flown, "saturated_fraction"),
            "episode_scores": [float(s) for s in episode_scores(itae, failed, task)],
        })  # fmt: skip
    return out


def scores_record(
    rows: Sequence[dict[str, Any]], command: str, run: str = "", kinds: dict[str, str] | None = None
) -> dict[str, Any]:
    """The ``scores.json`` of a run: its score rows, the tasks' definitions, how it was made."""
    scored = score_rows(rows, kinds)
    tasks = sorted({r["task"] for r in scored})
    return {
        "format": SCORES_FORMAT,
        "version": SCORES_VERSION,
        "package_version": quad_ftc_gym.__version__,
        "command": command,
        "run": run,
        "created": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "tasks": {t: make_task(t).record() for t in tasks},
        "rows": scored,
    }


def fmt_score(v: float) -> str:
    """Three decimals, without a sign for what rounds to zero."""
    return f"{round(v, 3) + 0.0:.3f}"


def scores_table(record: dict[str, Any]) -> str:
    """A markdown table of a scores record (per task, best score first)."""
    lines = [
        "| task | policy | score | ± (episodes) | failures | ITAE z, phi, theta, psi |",
        "|---|---|--:|--:|--:|---|",
    ]
    for r in sorted(record["rows"], key=lambda r: (r["task"], -r["score"])):
        itae = ", ".join(f"{v:.3g}" for v in r["itae"])
        lines.append(f"| {r['task']} | {r['policy']} | {fmt_score(r['score'])} | {r['score_std']:.3f} | "
                     f"{r['failures']}/{r['episodes']} | {itae} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def measure_references(tasks: Sequence[Task] | None = None, jobs: int = 0) -> dict[str, dict[str, Any]]:
    """Geometric-mean ITAE per channel over flown episodes, and failures, of each reference
    policy on each task, through the evaluation's own runs."""
    from eval.runs import metric_rows, run_all

    chosen = list(tasks) if tasks is not None else list(TASKS.values())
    todo = [(p, t.scenario, t.setting, t.id) for t in chosen for p in t.reference_policies]
    out: dict[str, dict[str, Any]] = {}
    for (policy, _, _, task_id), run in zip(todo, run_all(todo, [0], 0, jobs)):
        assert run is not None
        itae, failed, _ = _episodes(metric_rows(run))
        out.setdefault(task_id, {})[policy] = {"itae": geometric_mean(itae, ~failed), "failures": int(failed.sum())}
    return out


def write_references(refs: dict[str, dict[str, Any]], path: Path = REFERENCES_FILE) -> None:
    """Write ``task_references.json`` (NaN, the ITAE of a reference that flew nothing, as null)."""

    def clean(o: Any) -> Any:
        if isinstance(o, dict):
            return {k: clean(v) for k, v in o.items()}
        if isinstance(o, list):
            return [clean(v) for v in o]
        return None if isinstance(o, float) and math.isnan(o) else o

    path.write_text(json.dumps(clean(refs), indent=1, sort_keys=True) + "\n")


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m eval.scores", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("--write-references", action="store_true",
                   help=f"evaluate every task's two reference policies on it and write {REFERENCES_FILE.name}")  # fmt: skip
    p.add_argument("--jobs", type=int, default=0, help="worker processes (0: one per core)")
    p.add_argument("--tasks", nargs="+", default=None, help="only these tasks (the others keep their references)")
    a = p.parse_args(argv)
    if not a.write_references:
        p.print_help()
        sys.exit(0)
    chosen = None if a.tasks is None else [make_task(t) for t in a.tasks]
    refs = measure_references(chosen, jobs=a.jobs)
    write_references({**REFERENCES, **refs})
    for task_id, by_policy in refs.items():
        for policy, ref in by_policy.items():
            itae = ", ".join(f"{v:.4g}" for v in ref["itae"])
            print(f"{task_id}: {policy} ITAE ({itae}), {ref['failures']} failed")
    print(f"wrote {REFERENCES_FILE}; a task whose references changed needs a version bump (docs/benchmark.md)")


if __name__ == "__main__":
    main()

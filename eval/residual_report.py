"""The residual-agent section of docs/results.md, from evaluation runs and the training runs' folders.

- :func:`seed_table`: per algorithm x base controller, the change of held-out ITAE and control
  energy against the base on the same episodes, mean +- std over training seeds, and whether the
  goal (ITAE -20 % or better with at most +10 % energy) is met on every channel;
- :func:`training_curves`: validation score against agent steps for every run (PNG);
- :func:`throughput_table`: training wall-clock and steps/s of every run.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from quad_ftc_gym.channels import CHANNELS

GOAL_ITAE = -20.0  # per cent
GOAL_ENERGY = 10.0  # per cent


def checkpoint_specs(eval_run: Path) -> dict[str, dict[str, Any]]:
    """Table label -> the checkpoint's spec, for every checkpoint policy of an evaluation run."""
    from eval.runs import policy_label

    cfg = json.loads((eval_run / "config.json").read_text())
    specs = {}
    for pol in cfg["policies"]:
        meta = Path(pol) / "checkpoint.json"
        if meta.is_file():
            spec = json.loads(meta.read_text())["spec"]
            run_cfg = Path(pol).parent / "config.json"
            seed = json.loads(run_cfg.read_text())["config"]["seed"] if run_cfg.is_file() else None
            specs[policy_label(pol)] = {**spec, "seed": seed}
    return specs


def _rows(eval_run: Path) -> list[dict[str, Any]]:
    return json.loads((eval_run / "results.json").read_text())


def changes(
    rows: list[dict[str, Any]], agent: str, base: str, scenario: str, setting: str = "digital"
) -> dict[str, Any]:
    """Per channel: ITAE and energy change [%] of ``agent`` over ``base``
    (:func:`eval.evaluate.paired_channel`) and the failure counts."""
    from eval.tables import paired_channel

    pcs = [paired_channel(rows, agent, base, scenario, setting, ch) for ch in CHANNELS]
    if any(pc is None for pc in pcs):
        raise ValueError(f"{agent} and {base} share no {scenario} ({setting}) episodes")
    z = pcs[0]
    assert z is not None
    return {
        "itae": [pc.itae_change() for pc in pcs if pc is not None],
        "energy": [pc.energy_change() for pc in pcs if pc is not None],
        "failed": z.failed,
        "base_failed": z.base_failed,
        "episodes": z.episodes,
    }


def seed_table(eval_runs: Sequence[Path], scenario: str = "heldout-faults") -> str:
    """Mean +- std over seeds of every algorithm x base: ITAE and energy changes per channel. Each
    agent is paired with its base within its own evaluation run."""
    found: list[tuple[tuple[str, str, str], dict[str, Any]]] = []
    where: dict[tuple[str, str, str], str] = {}
    for eval_run in eval_runs:
        rows = _rows(eval_run)
        for label, spec in checkpoint_specs(eval_run).items():
            if any(r["policy"] == label and r["scenario"] == scenario for r in rows):
                key = (spec["algo"], spec["base"], str(spec["seed"]))
                if key in where:  # one seed counted twice would shrink the spread
                    raise ValueError(f"{spec['algo']} on {spec['base']}, seed {spec['seed']}, is evaluated twice on "
                                     f"{scenario}: {where[key]} and {eval_run} ({label}); pass each agent once")  # fmt: skip
                where[key] = f"{eval_run} ({label})"
                found.append((key, changes(rows, label, spec["base"], scenario)))
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for (algo, base, _), change in sorted(found, key=lambda kv: kv[0]):
        groups.setdefault((algo, base), []).append(change)
    if not groups:
        return ""
    head = ("| agent | seeds | episodes | " + " | ".join(f"ITAE {c} [%]" for c in CHANNELS) + " | "
            + " | ".join(f"energy {c} [%]" for c in CHANNELS) + " | failed (agent / base) | goal met |")  # fmt: skip
    lines = [head, "|---|--:|--:|" + "--:|" * 8 + "--:|---|"]
    for (algo, base), res in groups.items():
        if len({r["episodes"] for r in res}) > 1:
            raise ValueError(f"{algo} on {base}: its seeds were evaluated on different numbers of {scenario} "
                             f"episodes ({sorted({r['episodes'] for r in res})}); pool runs of the same episodes")  # fmt: skip
        it = np.array([r["itae"] for r in res])
        en = np.array([r["energy"] for r in res])
        cells = [f"{m:+.1f} +- {s:.1f}" for m, s in zip(it.mean(0), it.std(0))]
        cells += [f"{m:+.1f} +- {s:.1f}" for m, s in zip(en.mean(0), en.std(0))]
        met = [bool(np.all(i <= GOAL_ITAE) and np.all(e <= GOAL_ENERGY)) for i, e in zip(it, en)]
        fails = f"{sum(r['failed'] for r in res)} / {sum(r['base_failed'] for r in res)}"
        lines.append(f"| {algo}+{base} | {len(res)} | {res[0]['episodes']} | " + " | ".join(cells)
                     + f" | {fails} | {sum(met)} of {len(res)} seeds |")  # fmt: skip
    return "\n".join(lines) + (
        f"\n\nChanges against the bare base controller on the same episodes (paired), mean +- std over training "
        f"seeds; negative ITAE is better. Goal: every channel's ITAE {GOAL_ITAE:+.0f} % or better with energy at "
        f"most {GOAL_ENERGY:+.0f} %.\n"
    )


def _runs(training: Sequence[Path]) -> list[Path]:
    """The finished runs (``summary.json``) of the folders: a run still training is left out."""
    runs = sorted((p.parent for folder in training for p in folder.glob("*/summary.json")), key=lambda r: r.name)
    names = [r.name for r in runs]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ValueError(f"runs named {twice} are in more than one training folder ({[str(t) for t in training]}); "
                         "pass each experiment once")  # fmt: skip
    return runs


def training_curves(training: Sequence[Path], path: Path) -> Path:
    """Validation score (mean ITAE ratio to the base) against agent steps: one panel per agent, a row
    per algorithm and a column per base controller."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = _runs(training)
    cfgs = {r: json.loads((r / "config.json").read_text())["config"] for r in runs}
    algos = sorted({c["algo"] for c in cfgs.values()})
    bases = sorted({c["base"] for c in cfgs.values()})
    fig, axes = plt.subplots(len(algos), len(bases), figsize=(3.6 * len(bases), 3.0 * len(algos) + 0.6),
                             squeeze=False, sharey=True)  # fmt: skip
    lowest = 1.0
    for ax, (algo, base) in zip(axes.flat, [(a, b) for a in algos for b in bases]):
        plotted = False
        for run in runs:
            c = cfgs[run]
            if (c["algo"], c["base"]) != (algo, base):
                continue
            plotted = True
            with (run / "evaluations.csv").open() as f:
                ev = list(csv.DictReader(f))
            steps = [int(e["step"]) for e in ev]
            scores = [float(e["score"]) for e in ev]
            lowest = min(lowest, *scores)
            ax.plot(steps, scores, marker=".", lw=1.0, label=f"seed {c['seed']}")
            best = [(s, float(e["score"])) for s, e in zip(steps, ev) if e["best"] == "True"]
            if best:
                ax.plot(*best[-1], marker="*", ms=11, color=ax.lines[-1].get_color())
        ax.axhline(1.0, color="k", lw=0.8, ls="--")
        ax.axhline(0.8, color="tab:green", lw=0.8, ls=":")
        ax.set_title(f"residual {algo.upper()} on {base.upper()}", fontsize=10)
        if not plotted:  # this algorithm was not trained on this base
            ax.text(0.5, 0.5, "not trained", transform=ax.transAxes, ha="center", va="center", color="0.5")
        ax.set_xlabel("agent steps")
        ax.ticklabel_format(axis="x", style="sci", scilimits=(0, 0))
        ax.grid(alpha=0.3)
        if plotted:
            ax.legend(fontsize=8)
    axes[0][0].set_ylim(min(0.5, lowest - 0.05), 1.5)  # shared; higher scores are cut at 1.5
    for row in axes:
        row[0].set_ylabel("validation ITAE / base ITAE\n(mean of channels)")
    fig.suptitle(
        "Training curves: dashed = base controller, dotted = goal (-20 %), star = best checkpoint", fontsize=10
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def throughput_table(training: Sequence[Path]) -> str:
    lines = ["| run | agent steps | wall time [s] | agent steps/s | control steps/s | best at step | best score |",
             "|---|--:|--:|--:|--:|--:|--:|"]  # fmt: skip
    per_algo: dict[str, list[float]] = {}
    for run in _runs(training):
        s_file = run / "summary.json"
        if not s_file.is_file():
            continue
        s = json.loads(s_file.read_text())
        algo = json.loads((run / "config.json").read_text())["config"]["algo"]
        per_algo.setdefault(algo, []).append(s["agent_steps_per_s"])
        lines.append(f"| {run.name} | {s['timesteps']} | {s['wall_time_s']:.0f} | {s['agent_steps_per_s']:.0f} "
                     f"| {s['control_steps_per_s']:.0f} | {s['best_step']} | {s['best_score']:.3f} |")  # fmt: skip
    mean = "; ".join(f"{a.upper()} {np.mean(v):.0f} agent steps/s on average" for a, v in sorted(per_algo.items()))
    return "\n".join(lines) + f"\n\n{mean} (validation excluded; two runs shared the 2 cores).\n"


def variants_table(variants: Path, reference: Path) -> str:
    """Hyperparameter variants (runs in ``variants``) against the default run ``reference``: best
    validation score within each variant's steps, and the default's best over the same steps."""
    lines = ["| run | hyperparameters | agent steps | best validation score | default's best over the same steps |",
             "|---|---|--:|--:|--:|"]  # fmt: skip
    with (reference / "evaluations.csv").open() as f:
        ref = [(int(r["step"]), float(r["score"]), r["qualifies"] == "True") for r in csv.DictReader(f)]
    for run in _runs([variants]):
        cfg = json.loads((run / "config.json").read_text())["config"]
        with (run / "evaluations.csv").open() as f:
            ev = [(int(r["step"]), float(r["score"]), r["qualifies"] == "True") for r in csv.DictReader(f)]
        last = ev[-1][0]
        best = min(s for _, s, ok in ev if ok)
        ref_best = min(s for st, s, ok in ref if ok and st <= last)
        lines.append(
            f"| {run.name} | `{cfg['hyperparams']}` | {last} | {best:.3f} | {ref_best:.3f} ({reference.name}) |"
        )
    return (
        "\n".join(lines) + "\n\nScores: mean over channels of validation ITAE / base ITAE (1 = the base controller).\n"
    )

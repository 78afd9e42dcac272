"""The first residual experiment rerun as a Ray Tune sweep, against the loop that first ran it
(docs/scale-out.md), and the speedup of two trials at a time over one.

    python -m train.sweep agents/sweeps/first-round.yml                  # the sweep
    python benchmarks/bench_sweep.py --out runs/benchmarks/sweep.json    # one vs two trials at a time
    python -m eval.studies.sweep_rerun --sweep runs/sweeps/first-round --bench runs/benchmarks/sweep.json --write-docs

The loop's runs are those of ``python -m train.experiment`` on 2026-12-13, as docs/results.md
recorded them then (its "Training throughput" table, generated from the runs by
``eval.results_doc``), kept in docs/sources/first-round-loop.md: the runs themselves are not in
the repository. Per algorithm x base: the best validation score of
each seed's run (mean ITAE over channels / the base's, schedules 900-907; lower is better), and
whether the sweep's mean lies within two seed standard deviations of the loop's.
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path
from typing import Any

import numpy as np

from eval.studies import DOCS, write_blocks

__all__ = ["loop_runs", "main", "sweep_runs", "tables"]

ROW = re.compile(r"^\| (ppo|sac)-([\w-]+?)-seed(\d+) \| (\d+) \| (\d+) \| (\d+) \| (\d+) \| (\d+) \| ([\d.]+) \|$")


def loop_runs(results_md: Path) -> list[dict[str, Any]]:
    """The loop's runs from a training throughput table (``eval.results_doc``'s layout)."""
    rows = []
    for line in results_md.read_text().splitlines():
        if m := ROW.match(line):
            algo, base, seed, steps, wall, fps, _, _, score = m.groups()
            rows.append({"algo": algo, "base": base, "seed": int(seed), "steps": int(steps), "wall_s": float(wall),
                         "agent_steps_per_s": float(fps), "best_score": float(score)})  # fmt: skip
    if not rows:
        raise ValueError(f"{results_md} has no training throughput table rows")
    return rows


def sweep_runs(sweep: Path) -> list[dict[str, Any]]:
    """The sweep's finished runs (``summary.json``), with their configs."""
    rows = []
    for summary in sorted(sweep.glob("*/summary.json")):
        cfg = json.loads((summary.parent / "config.json").read_text())["config"]
        s = json.loads(summary.read_text())
        rows.append({"algo": cfg["algo"], "base": cfg["base"], "seed": cfg["seed"], "steps": s["timesteps"],
                     "wall_s": s["wall_time_s"], "agent_steps_per_s": s["agent_steps_per_s"],
                     "best_score": s["best_score"]})  # fmt: skip
    if not rows:
        raise ValueError(f"{sweep} has no finished runs (summary.json); run python -m train.sweep first")
    return rows


def _stats(values: list[float]) -> tuple[float, float]:
    a = np.asarray(values, dtype=float)
    return float(a.mean()), float(a.std(ddof=1)) if a.size > 1 else 0.0


def tables(loop: list[dict[str, Any]], sweep: list[dict[str, Any]], sweep_wall: float,
           bench: dict[str, Any] | None) -> dict[str, str]:  # fmt: skip
    out = ["| agent | loop: best validation score per seed | mean ± sd | sweep: per seed | mean ± sd | within 2 sd |",
           "|---|---|--:|---|--:|---|"]  # fmt: skip
    groups = sorted({(r["algo"], r["base"]) for r in loop} | {(r["algo"], r["base"]) for r in sweep})
    for algo, base in groups:
        old = [r["best_score"] for r in sorted(loop, key=lambda r: r["seed"]) if (r["algo"], r["base"]) == (algo, base)]
        new = [
            r["best_score"] for r in sorted(sweep, key=lambda r: r["seed"]) if (r["algo"], r["base"]) == (algo, base)
        ]
        if not old or not new:
            continue
        (mo, so), (mn, sn) = _stats(old), _stats(new)
        within = abs(mn - mo) <= 2 * max(so, sn)
        out.append(f"| {algo}-{base} | {', '.join(f'{v:.3f}' for v in old)} | {mo:.3f} ± {so:.3f} | "
                   f"{', '.join(f'{v:.3f}' for v in new)} | {mn:.3f} ± {sn:.3f} | {'yes' if within else '**no**'} |")  # fmt: skip
    wall = ["| | the loop (2026-12-13, Intel, `train.experiment`) | the sweep (AMD EPYC, Ray Tune) |",
            "|---|--:|--:|",
            f"| runs | {len(loop)} | {len(sweep)} |",
            f"| wall time, whole experiment | ~{sum(r['wall_s'] for r in loop) / 2 / 60:.0f} min (run times / 2) | "
            f"{sweep_wall / 60:.0f} min |"]  # fmt: skip
    for algo in ("ppo", "sac"):
        o = [r["agent_steps_per_s"] for r in loop if r["algo"] == algo]
        n = [r["agent_steps_per_s"] for r in sweep if r["algo"] == algo]
        if o and n:
            wall.append(
                f"| {algo.upper()} agent steps/s per run (validation excluded) | {np.mean(o):,.0f} | {np.mean(n):,.0f} |"
            )
    blocks = {"rerun": "\n".join(out), "wall": "\n".join(wall)}
    if bench is not None:
        one = bench["rows"][0]["wall_s"]
        lines = ["| engine | trials x agent steps | cores | wall time [s] | speedup over one at a time | agent steps/s per trial |",
                 "|---|---|--:|--:|--:|---|"]  # fmt: skip
        for r in bench["rows"]:
            rates = ", ".join(f"{x:,.0f}" for x in r["agent_steps_per_s"])
            lines.append(f"| {r['engine']} | 2 x {bench['steps']:,} | {bench['cores']} | {r['wall_s']:.0f} | "
                         f"{one / r['wall_s']:.2f}x | {rates} |")  # fmt: skip
        blocks["speedup"] = "\n".join(lines)
    return blocks


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sweep", type=Path, default=Path("runs/sweeps/first-round"))
    p.add_argument("--loop", type=Path, default=DOCS / "sources" / "first-round-loop.md", help="the loop's runs table")
    p.add_argument("--bench", type=Path, default=None, help="benchmarks/bench_sweep.py's --out file")
    p.add_argument("--write-docs", action="store_true")
    a = p.parse_args(argv)
    wall = json.loads((a.sweep / "sweep.json").read_text())["wall_time_s"]
    bench = json.loads(a.bench.read_text()) if a.bench else None
    blocks = tables(loop_runs(a.loop), sweep_runs(a.sweep), wall, bench)
    for text in blocks.values():
        print(text + "\n")
    if a.write_docs:
        write_blocks(DOCS / "scale-out.md", "sweep_rerun", blocks)


if __name__ == "__main__":
    main()

"""Speed of training sweeps: the same trials one at a time and two at a time on Ray Tune, and two
at a time as local processes (``--engine local``, the mechanism of ``python -m train.experiment``).

Two residual SAC trials on NPFTC (seeds 0 and 1, ``--steps`` agent steps each, validation every
10,000 steps on 8 schedules, as in the experiments). Wall time is the sweep's, from the first
trial's start to the last one's end (Ray's own start-up excluded); speedup = one at a time / two at a time.
Run it on an otherwise idle machine.

    python benchmarks/bench_sweep.py [--steps 30000] [--out runs/benchmarks/sweep.json]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from train.sweep import SweepSpec, run_local, run_sweep


def spec(steps: int) -> SweepSpec:
    return SweepSpec("bench", {"seed": [0, 1]}, train={"algo": "sac", "base": "npftc", "timesteps": steps})


def trial_rates(folder: Path) -> list[float]:
    return [json.loads(p.read_text())["agent_steps_per_s"] for p in sorted(folder.glob("*/summary.json"))]


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=30_000)
    p.add_argument("--out", type=Path, default=None)
    a = p.parse_args(argv)
    from quad_ftc_gym._ray import init_ray

    init_ray(num_cpus=os.cpu_count())
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for label, concurrent in (("Ray Tune, 1 trial at a time", 1), ("Ray Tune, 2 trials at a time", 2)):
            folder = Path(run_sweep(spec(a.steps), f"{tmp}/ray{concurrent}", max_concurrent=concurrent, verbose=0))
            wall = json.loads((folder / "sweep.json").read_text())["wall_time_s"]
            rows.append({"engine": label, "wall_s": wall, "agent_steps_per_s": trial_rates(folder)})
        t0 = time.perf_counter()
        folder = run_local(spec(a.steps), f"{tmp}/local", jobs=2)
        rows.append({"engine": "local processes, 2 at a time", "wall_s": round(time.perf_counter() - t0, 1),
                     "agent_steps_per_s": trial_rates(folder)})  # fmt: skip
    one = rows[0]["wall_s"]
    print(f"2 residual SAC trials on NPFTC, {a.steps} agent steps each, {os.cpu_count()} cores\n")
    print("| engine | wall time [s] | speedup over 1 at a time | agent steps/s per trial (validation excluded) |")
    print("|---|--:|--:|---|")
    for r in rows:
        rates = ", ".join(f"{x:,.0f}" for x in r["agent_steps_per_s"])
        print(f"| {r['engine']} | {r['wall_s']:.0f} | {one / r['wall_s']:.2f}x | {rates} |")
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(json.dumps({"steps": a.steps, "cores": os.cpu_count(), "rows": rows}, indent=1))


if __name__ == "__main__":
    main()

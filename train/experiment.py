"""The residual-agent experiment of docs/results.md: every algorithm x base controller x seed.

    python -m train.experiment                     # 2 algorithms x 2 bases x 3 seeds, 2 runs at a time
    python -m train.experiment --algos sac --bases npftc --seeds 0

Runs ``python -m train`` for each combination into ``<out>/<algo>-<base>-seed<seed>`` (total steps
from the hyperparameter files), ``--jobs`` at a time, one torch thread each; a finished run
(with ``summary.json``) is skipped, an unfinished one is resumed. Each run's output goes to
``<out>/<algo>-<base>-seed<seed>.log``. Then evaluate the best checkpoints:

    python -m eval --policies <out>/*/best --scenarios paper-tracking heldout-faults \\
        --settings digital --heldout 100 --tag residual

and ship, for every algorithm x base, the best checkpoint by *validation* score (schedules
900-907, never the test schedules) into ``checkpoints/<algo>-<base>/``:

    python -m train.experiment --ship
"""

from __future__ import annotations

import argparse
import itertools
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

EVAL_FREQ = {"ppo": 50_000, "sac": 10_000}


def command(algo: str, base: str, seed: int, out: Path) -> list[str]:
    run = out / f"{algo}-{base}-seed{seed}"
    if (run / "checkpoints" / "latest" / "checkpoint.json").is_file():
        return [sys.executable, "-m", "train", "--resume", str(run), "--no-progress"]
    if run.exists():  # crashed before its first checkpoint: keep it aside, start again
        run.rename(run.with_name(f"{run.name}.failed-{time.strftime('%Y%m%d-%H%M%S', time.gmtime())}"))
    return [sys.executable, "-m", "train", "--algo", algo, "--base", base, "--seed", str(seed),
            "--eval-freq", str(EVAL_FREQ[algo]), "--out", str(out), "--name", run.name, "--no-progress"]  # fmt: skip


SHIP_DIR = Path(__file__).resolve().parents[1] / "checkpoints"


def ship(out: Path, dest: Path = SHIP_DIR) -> list[Path]:
    """Copy the best run's ``best`` checkpoint of every algorithm x base (lowest validation score)
    to ``dest/<algo>-<base>`` and list their provenance in ``dest/README.md``."""
    groups: dict[tuple[str, str], list[tuple[float, Path]]] = {}
    for summary in sorted(out.glob("*/summary.json")):
        run = summary.parent
        cfg = json.loads((run / "config.json").read_text())["config"]
        score = json.loads(summary.read_text())["best_score"]
        if score is None or not (run / "best" / "checkpoint.json").is_file():
            print(f"skipping {run}: no best checkpoint (no validation qualified)")
            continue
        groups.setdefault((cfg["algo"], cfg["base"]), []).append((score, run))
    if not groups:
        raise SystemExit(f"no finished runs (summary.json) in {out}")
    rows, shipped = [], []
    for (algo, base), runs in sorted(groups.items()):
        score, run = min(runs)
        target = dest / f"{algo}-{base}"
        shutil.rmtree(target, ignore_errors=True)
        shutil.copytree(run / "best", target)  # best/ never holds a replay buffer
        steps = json.loads((run / "best" / "checkpoint.json").read_text())["num_timesteps"]
        rows.append(f"| `{target.name}` | `{run.name}` | {steps} | {score:.3f} | {len(runs)} |")
        shipped.append(target)
    (dest / "README.md").write_text(
        "# Shipped residual agents\n\n"
        "Written by `python -m train.experiment --ship` from the runs of `python -m train.experiment` "
        f"(`{out}`): for every algorithm x base, the run whose `best` checkpoint has the lowest validation score "
        "(mean ITAE / base ITAE over channels on held-out schedules 900-907; never the test schedules 0-99). "
        "`python -m eval` evaluates them beside their base controllers. To retrain them, run the two commands "
        "again (about 35 minutes on 2 cores).\n\n"
        "| checkpoint | from run | agent steps | validation score | seeds |\n|---|---|--:|--:|--:|\n"
        + "\n".join(rows)
        + "\n"
    )
    return shipped


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algos", nargs="+", default=["ppo", "sac"], choices=["ppo", "sac"])
    p.add_argument("--bases", nargs="+", default=["nsmpdc", "npftc"])
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--out", type=Path, default=Path("runs/experiment"))
    p.add_argument("--ship", action="store_true", help="only copy the best checkpoints to checkpoints/")
    a = p.parse_args(argv)
    if a.ship:
        for target in ship(a.out):
            print(f"shipped {target}")
        return
    a.out.mkdir(parents=True, exist_ok=True)
    todo = [c for c in itertools.product(a.algos, a.bases, a.seeds)
            if not (a.out / f"{c[0]}-{c[1]}-seed{c[2]}" / "summary.json").is_file()]  # fmt: skip
    running: list[tuple[tuple[str, str, int], subprocess.Popen, float]] = []
    failed = []
    t0 = time.perf_counter()
    while todo or running:
        while todo and len(running) < a.jobs:
            algo, base, seed = todo.pop(0)
            log = (a.out / f"{algo}-{base}-seed{seed}.log").open("a")
            proc = subprocess.Popen(command(algo, base, seed, a.out), stdout=log, stderr=subprocess.STDOUT)
            running.append(((algo, base, seed), proc, time.perf_counter()))
            print(f"started {algo}-{base}-seed{seed}", flush=True)
        time.sleep(2.0)
        for item in list(running):
            combo, proc, start = item
            if proc.poll() is not None:
                running.remove(item)
                status = "done" if proc.returncode == 0 else f"FAILED (exit {proc.returncode})"
                if proc.returncode != 0:
                    failed.append(combo)
                print(f"{status}: {'-'.join(map(str, combo))} in {time.perf_counter() - start:.0f} s", flush=True)
    print(f"experiment finished in {time.perf_counter() - t0:.0f} s; runs in {a.out}")
    if failed:
        sys.exit(f"failed runs (see their .log files): {failed}")


if __name__ == "__main__":
    main()

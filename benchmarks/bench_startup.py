"""Start-up time: the first ``gym.make`` + step and the first ``simulate`` of a new process.

Each case runs in a fresh interpreter, timed from before ``python`` starts to the end of the
case, so the import of the package (numpy, numba, gymnasium) is included:

- **cold**: an empty kernel cache (a new ``XDG_CACHE_HOME``), what a new user's first call costs:
  every kernel the case needs is compiled and saved;
- **warm**: the same case again on the cache the cold run left: every kernel is loaded.

Cases: ``env`` = ``gym.make("QuadAttitudeFault-v0")``, ``reset``, one ``step``; ``simulate`` =
``rollout.simulate(NPFTC, paper-tracking digital, 0.5 s)``, one episode; ``simulate-64`` = the same
with 64 episodes (the parallel kernel). Median of ``--repeats`` runs for warm, each cold run on
its own new cache.

    python benchmarks/bench_startup.py [--repeats 3] [--out runs/benchmarks/startup.json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CASES = {
    "env": (
        "import numpy as np, gymnasium as gym, quad_ftc_gym\n"
        "env = gym.make('QuadAttitudeFault-v0')\n"
        "env.reset(seed=0)\n"
        "env.step(np.zeros(4, np.float32))\n"
    ),
    "simulate": (
        "from quad_ftc_gym import rollout\n"
        "from quad_ftc_gym.controllers import NPFTC\n"
        "from quad_ftc_gym.scenarios import make_scenario\n"
        "s = make_scenario('paper-tracking', 'digital').replace(horizon=0.5)\n"
        "rollout.simulate(NPFTC(s.nominal, s.control_dt), s)\n"
    ),
    "simulate-64": (
        "from quad_ftc_gym import rollout\n"
        "from quad_ftc_gym.controllers import NPFTC\n"
        "from quad_ftc_gym.scenarios import make_scenario\n"
        "s = make_scenario('paper-tracking', 'digital').replace(horizon=0.5)\n"
        "rollout.simulate(NPFTC(s.nominal, s.control_dt), s, seeds=list(range(64)))\n"
    ),
}


def timed(code: str, cache_home: Path) -> float:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_CACHE", "QUAD_FTC_GYM_CACHE"))}
    env["XDG_CACHE_HOME"] = str(cache_home)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], env=env, check=True)
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, code in CASES.items():
            cold, warm = [], []
            for r in range(args.repeats):
                home = Path(tmp) / f"{name}-{r}"
                cold.append(timed(code, home))
                warm.append(timed(code, home))
            rows.append({"case": name, "cold_s": statistics.median(cold), "warm_s": statistics.median(warm)})
    print("| case | cold start [s] | warm start [s] |\n|---|--:|--:|")
    for row in rows:
        print(f"| {row['case']} | {row['cold_s']:.2f} | {row['warm_s']:.2f} |")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()

"""Which of the realistic setting's effects breaks which controller (docs/realistic.md).

    python -m eval.studies.realistic                 # about 3 minutes (kernels compiled)
    python -m eval.studies.realistic --write-docs    # and write docs/realistic.md's tables

Every fixed controller with its default gains flies ``paper-tracking`` and the held-out schedules
0-19 in the digital setting with one effect of the realistic setting switched on at a time, then
with all of them (the realistic setting), and with the rotor time constant at 12.5 ms instead of
50 ms (the Gazebo x500's spin-up value; docs/actuators.md). The table gives the failed episodes
and the ITAE means over the episodes that did not fail, per channel, and the first failure's
reason.
"""

from __future__ import annotations

import argparse
import time
from collections import Counter
from typing import Any

import numpy as np

from eval.studies import DOCS, write_blocks
from quad_ftc_gym.actuators import RotorDynamics
from quad_ftc_gym.controllers import CONTROLLERS
from quad_ftc_gym.metrics import trajectory_metrics
from quad_ftc_gym.rollout import simulate
from quad_ftc_gym.scenarios import make_scenario
from quad_ftc_gym.sensors import SensorModel

__all__ = ["VARIANTS", "main", "measure", "table"]

POLICIES = ("npftc", "npftc-implicit", "nsmpdc", "indi", "pid")

#: (label, changes to the digital setting).
VARIANTS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("digital", {}),
    ("+ delay 1 ms", {"delay": 1}),
    ("+ sensors", {"sensor": SensorModel()}),
    ("+ rotors 12.5 ms", {"rotor": RotorDynamics(0.0125)}),
    ("+ rotors 50 ms", {"rotor": RotorDynamics(0.05)}),
    ("realistic, rotors 12.5 ms", {"delay": 1, "sensor": SensorModel(), "rotor": RotorDynamics(0.0125)}),
    ("realistic", {"delay": 1, "sensor": SensorModel(), "rotor": RotorDynamics(0.05)}),
)


def measure(n_heldout: int = 20) -> dict[str, dict[str, dict[str, Any]]]:
    """``{variant: {policy: {"failed": int, "episodes": int, "itae": per-channel mean (4,) over
    the flown episodes, "reasons": Counter}}}`` over paper-tracking and held-out schedules
    ``0..n_heldout-1``."""
    idx = list(range(n_heldout))
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for label, changes in VARIANTS:
        out[label] = {}
        for name in POLICIES:
            itae: list[np.ndarray] = []
            reasons: Counter[str] = Counter()
            n = 0
            for scen, seeds, opts in (
                (make_scenario("paper-tracking").replace(**changes), [0], [{}]),
                (make_scenario("heldout-faults").replace(**changes), idx, [{"fault_index": k} for k in idx]),
            ):
                tr = simulate(CONTROLLERS[name].for_scenario(scen), scen, seeds=seeds, options=opts)
                ok = np.array([not r for r in tr.reason])
                itae.append(trajectory_metrics(tr, ["itae"])["itae"][ok])
                reasons.update(r for r in tr.reason if r)
                n += len(tr.reason)
            flown = np.concatenate(itae)
            out[label][name] = {
                "failed": sum(reasons.values()),
                "episodes": n,
                "itae": flown.mean(axis=0) if len(flown) else np.full(4, np.nan),
                "reasons": reasons,
            }
    return out


def table(results: dict[str, dict[str, dict[str, Any]]]) -> str:
    lines = [
        "| setting | controller | failed | how | ITAE z | ITAE phi | ITAE theta | ITAE psi |",
        "|---|---|--:|---|--:|--:|--:|--:|",
    ]
    for label, by_policy in results.items():
        for name, m in by_policy.items():
            how = ", ".join(f"{r} {k}" for r, k in m["reasons"].most_common()) or "-"
            cells = " | ".join("-" if not np.isfinite(v) else f"{v:.3f}" for v in m["itae"])
            lines.append(f"| {label} | {name} | {m['failed']} of {m['episodes']} | {how} | {cells} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict[str, str]:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--heldout", type=int, default=20, help="held-out schedules 0..N-1 (default 20)")
    p.add_argument("--write-docs", action="store_true", help="write the table into docs/realistic.md")
    a = p.parse_args(argv)
    if a.heldout < 1:
        p.error(f"--heldout {a.heldout}: need at least one schedule")
    if a.write_docs and a.heldout != 20:
        p.error("--write-docs writes the documented 20 schedules: drop --heldout")
    t0 = time.perf_counter()
    blocks = {"effects": table(measure(a.heldout))}
    print(blocks["effects"], end="\n\n")
    print(f"{time.perf_counter() - t0:.0f} s")
    if a.write_docs:
        write_blocks(DOCS / "realistic.md", "realistic", blocks)
    return blocks


if __name__ == "__main__":
    main()

"""Which of the realistic setting's effects breaks which controller (docs/realistic.md).

    python -m eval.studies.realistic                 # about 4 minutes (kernels compiled)
    python -m eval.studies.realistic --write-docs    # and write docs/realistic.md's tables

Every fixed controller with its default gains flies ``paper-tracking`` and the held-out schedules
0-19 in the digital setting with one effect of the realistic setting switched on at a time, then
with all of them (the realistic setting), and with the rotor time constant at 12.5 ms instead of
50 ms (the Gazebo x500's spin-up value; docs/actuators.md). The table gives the failed episodes
and the ITAE means over the episodes that did not fail, per channel, and the first failure's
reason. Then the predefined-time laws retuned for the rotors: the search for slower sliding
surfaces on paper-tracking, and the chosen gains on the same episodes as above.
"""

from __future__ import annotations

import argparse
import itertools
import math
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from eval.studies import DOCS, write_blocks
from quad_ftc_gym.actuators import RotorDynamics
from quad_ftc_gym.controllers import CONTROLLERS, NPFTC, ImplicitNPFTC, ImplicitNPFTCGains, NPFTCGains
from quad_ftc_gym.metrics import trajectory_metrics
from quad_ftc_gym.rollout import simulate
from quad_ftc_gym.scenarios import make_scenario
from quad_ftc_gym.sensors import SensorModel

__all__ = ["RETUNED", "SEARCH", "VARIANTS", "main", "measure", "measure_retuned", "search", "table"]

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


def _score(make: Callable[[Any], Any], changes: dict[str, Any], idx: list[int]) -> dict[str, Any]:
    """Failures, reasons and the ITAE means over the flown episodes of the controller ``make(scen)``
    on paper-tracking and the held-out schedules ``idx``, in the digital setting with ``changes``."""
    itae: list[np.ndarray] = []
    reasons: Counter[str] = Counter()
    n = 0
    for scen, seeds, opts in (
        (make_scenario("paper-tracking").replace(**changes), [0], [{}]),
        (make_scenario("heldout-faults").replace(**changes), idx, [{"fault_index": k} for k in idx]),
    ):
        tr = simulate(make(scen), scen, seeds=seeds, options=opts)
        ok = np.array([not r for r in tr.reason])
        itae.append(trajectory_metrics(tr, ["itae"])["itae"][ok])
        reasons.update(r for r in tr.reason if r)
        n += len(tr.reason)
    flown = np.concatenate(itae)
    return {
        "failed": sum(reasons.values()),
        "episodes": n,
        "itae": flown.mean(axis=0) if len(flown) else np.full(4, np.nan),
        "reasons": reasons,
    }


def measure(n_heldout: int = 20) -> dict[str, dict[str, dict[str, Any]]]:
    """``{variant: {policy: {"failed": int, "episodes": int, "itae": per-channel mean (4,) over
    the flown episodes, "reasons": Counter}}}`` over paper-tracking and held-out schedules
    ``0..n_heldout-1``."""
    idx = list(range(n_heldout))
    return {
        label: {name: _score(CONTROLLERS[name].for_scenario, changes, idx) for name in POLICIES}
        for label, changes in VARIANTS
    }


#: The sliding surface's linear gains (g1, g2) of the predefined-time laws, lowered from the paper's
#: (80, 30): chosen on paper-tracking seeds 0-2 of the realistic setting from a small grid
#: (docs/realistic.md, "Retuned"), then measured here on the held-out schedules.
RETUNED_G = (5.0, 2.0)


def _retuned(cls: Any, gains: Any) -> Callable[[Any], Any]:
    return lambda scen: cls.for_scenario(scen, gains=replace(gains, g1=RETUNED_G[0], g2=RETUNED_G[1]))


RETUNED: tuple[tuple[str, Callable[[Any], Any]], ...] = (
    ("npftc, g = (5, 2)", _retuned(NPFTC, NPFTCGains())),
    ("npftc-implicit, g = (5, 2)", _retuned(ImplicitNPFTC, ImplicitNPFTCGains())),
)


#: The search behind RETUNED_G: (g1, g2), both predefined times Tc [s], the adaptive gains' scale.
SEARCH = (((80.0, 30.0), (20.0, 8.0), (5.0, 2.0)), (2.0, 6.0), (1.0, 0.2))


def search() -> str:
    """The grid :data:`SEARCH` on ``paper-tracking`` seeds 0-2 of the realistic setting, per law:
    episodes flown and, where all three flew, their ITAE means."""
    scen = make_scenario("paper-tracking", "realistic")
    lines = [
        "| law | (g1, g2) | Tc [s] | upsilon x | flown of 3 | ITAE z | ITAE phi | ITAE theta | ITAE psi |",
        "|---|---|--:|--:|--:|--:|--:|--:|--:|",
    ]
    for name, cls, base in (("npftc-implicit", ImplicitNPFTC, ImplicitNPFTCGains()), ("npftc", NPFTC, NPFTCGains())):
        for (g1, g2), tc, ups in itertools.product(*SEARCH):
            gains = replace(
                base, g1=g1, g2=g2, Tc1=tc, Tc2=tc, upsilon1=base.upsilon1 * ups, upsilon2=base.upsilon2 * ups
            )
            tr = simulate(cls.for_scenario(scen, gains=gains), scen, seeds=[0, 1, 2])
            flown = sum(1 for r in tr.reason if not r)
            itae = trajectory_metrics(tr, ["itae"])["itae"].mean(axis=0) if flown == 3 else [math.nan] * 4
            cells = " | ".join("-" if not math.isfinite(v) else f"{v:.2f}" for v in itae)
            lines.append(f"| {name} | ({g1:g}, {g2:g}) | {tc:g} | {ups:g} | {flown} | {cells} |")
    return "\n".join(lines)


def measure_retuned(n_heldout: int = 20) -> dict[str, dict[str, dict[str, Any]]]:
    """:func:`measure`'s numbers for the :data:`RETUNED` laws, in the digital and the realistic setting."""
    idx = list(range(n_heldout))
    settings = [(label, changes) for label, changes in VARIANTS if label in ("digital", "realistic")]
    return {label: {name: _score(make, changes, idx) for name, make in RETUNED} for label, changes in settings}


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
    blocks = {"effects": table(measure(a.heldout)), "search": search(), "retuned": table(measure_retuned(a.heldout))}
    for block in blocks.values():
        print(block, end="\n\n")
    print(f"{time.perf_counter() - t0:.0f} s")
    if a.write_docs:
        write_blocks(DOCS / "realistic.md", "realistic", blocks)
    return blocks


if __name__ == "__main__":
    main()

"""The fixed controllers on the evaluation's episodes: the implicit NPFTC against the targets of
a non-chattering NPFTC (``TARGETS``: ITAE at most 10 % above the paper's NPFTC's; input variation and
energy within 1.5x NSMPDC's; a rotor at its limit in at most 2 % of steps), and where INDI and
PID stand (docs/controllers.md).

    python -m eval.studies.controllers                 # about 1.5 minutes (kernels compiled)
    python -m eval.studies.controllers --write-docs    # and write docs/controllers.md's tables

Digital setting, ``paper-tracking`` and the held-out schedules 0-99 (those of ``python -m eval
--scenarios heldout-faults --heldout 100``), every controller with its default gains on the same
episodes. For the implicit NPFTC (the paper's NPFTC gains and the disturbance prediction) each
target is a ratio of per-channel means over the episodes that did not fail, against the paper's
NPFTC or NSMPDC; a row is met when every channel meets it. They are the targets the implicit
NPFTC was built to meet, unchanged.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from eval.studies import DOCS, write_blocks
from quad_ftc_gym.controllers import CONTROLLERS
from quad_ftc_gym.metrics import trajectory_metrics
from quad_ftc_gym.rollout import simulate
from quad_ftc_gym.scenarios import make_scenario

__all__ = ["TARGETS", "main", "measure", "table"]

METRICS = ("itae", "input_tv_rate", "control_energy", "saturated_fraction")
POLICIES = ("npftc-implicit", "npftc", "nsmpdc", "indi", "pid")
#: First second of an episode: the start-up transient the "after" columns leave out [s].
START = 1.0

#: (label, metric, reference policy or None for an absolute bound, bound).
TARGETS: tuple[tuple[str, str, str | None, float], ...] = (
    ("ITAE / NPFTC's", "itae", "npftc", 1.1),
    ("input TV per second / NSMPDC's", "input_tv_rate", "nsmpdc", 1.5),
    ("control energy / NSMPDC's", "control_energy", "nsmpdc", 1.5),
    ("steps with a rotor at its limit", "saturated_fraction", None, 0.02),
)


def _episodes(n_heldout: int) -> dict[str, tuple[Any, list[int], list[dict[str, Any]]]]:
    idx = list(range(n_heldout))
    return {
        "paper-tracking": (make_scenario("paper-tracking"), [0], [{}]),
        f"{n_heldout} held-out": (make_scenario("heldout-faults"), idx, [{"fault_index": k} for k in idx]),
    }


def measure(n_heldout: int = 100) -> dict[str, dict[str, dict[str, Any]]]:
    """``{episodes: {policy: {metric: per-channel mean (4,), "failed": int}}}``; besides the
    metrics, ``tv_after`` and ``saturated_after``: input TV per second and the saturated share
    after the first ``START`` seconds."""
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for label, (scen, seeds, opts) in _episodes(n_heldout).items():
        out[label] = {}
        for name in POLICIES:
            tr = simulate(CONTROLLERS[name](scen.nominal, scen.control_dt), scen, seeds=seeds, options=opts)
            ok = np.array([not r for r in tr.reason])
            m = trajectory_metrics(tr, METRICS)
            late = tr.t > START
            du = np.abs(np.diff(tr.u_applied[ok], axis=1))[:, late[1:]]
            out[label][name] = {k: m[k][ok].mean(axis=0) for k in METRICS} | {
                "failed": int((~ok).sum()),
                "tv_after": (du.sum(axis=1) / (tr.t[-1] - START)).mean(axis=0),
                "saturated_after": float(tr.saturated[ok][:, late].mean()),
            }
    return out


def table(results: dict[str, dict[str, dict[str, Any]]]) -> str:
    lines = [
        "| target | episodes | z | phi | theta | psi | met |",
        "|---|---|--:|--:|--:|--:|---|",
    ]
    for episodes, by_policy in results.items():
        mine = by_policy["npftc-implicit"]
        lines.append(f"| no failed episode | {episodes} | {mine['failed']} failed | | | | "
                     f"{'yes' if mine['failed'] == 0 else '**no**'} |")  # fmt: skip
    for label, metric, ref, bound in TARGETS:
        for episodes, by_policy in results.items():
            value = by_policy["npftc-implicit"][metric]
            if ref is None:
                cells = [f"{100 * v:.1f} %" for v in value]
                shown = f"{label} <= {100 * bound:g} %"
            else:
                value = value / by_policy[ref][metric]
                cells = [f"{v:.2f}" for v in value]
                shown = f"{label} <= {bound:g}"
            met = "yes" if np.all(value <= bound) else "**no**"
            lines.append(f"| {shown} | {episodes} | {' | '.join(cells)} | {met} |")
    return "\n".join(lines)


def _join(v: np.ndarray, spec: str) -> str:
    return ", ".join(format(x, spec) for x in v)


def values(results: dict[str, dict[str, dict[str, Any]]]) -> str:
    """The per-channel means behind the implicit NPFTC's ratios: it and its two references."""
    lines = [
        "| episodes | controller | ITAE (z, phi, theta, psi) | input TV/s | control energy | saturated | failed |",
        "|---|---|---|---|---|--:|--:|",
    ]
    for episodes, by_policy in results.items():
        for name in ("npftc-implicit", "npftc", "nsmpdc"):
            m = by_policy[name]
            lines.append(
                f"| {episodes} | {name} | {_join(m['itae'], '.3f')} | {_join(m['input_tv_rate'], ',.1f')} | "
                f"{_join(m['control_energy'], ',.0f')} | {100 * m['saturated_fraction'].mean():.1f} % | {m['failed']} |"
            )
    return "\n".join(lines)


def compare(results: dict[str, dict[str, dict[str, Any]]]) -> str:
    """Every controller side by side: ITAE on both sets of episodes, input cost on paper-tracking."""
    tracking, heldout = results
    lines = [
        f"| controller | ITAE {tracking} (z, phi, theta, psi) | ITAE {heldout}, mean | input TV/s ({tracking}) "
        f"| saturated ({tracking}) | failed of {heldout} |",
        "|---|---|---|---|--:|--:|",
    ]
    for name in POLICIES:
        a, b = results[tracking][name], results[heldout][name]
        lines.append(
            f"| {name} | {_join(a['itae'], '.3f')} | {_join(b['itae'], '.3f')} | {_join(a['input_tv_rate'], ',.0f')} "
            f"| {100 * a['saturated_fraction'].mean():.1f} % "
            f"| {b['failed']} |"
        )
    return "\n".join(lines)


def start_up(results: dict[str, dict[str, dict[str, Any]]]) -> str:
    """Input TV per second and saturated steps after the first second against the whole episode,
    for the implicit NPFTC and NSMPDC: how much of the chatter measures the start-up transient is."""
    lines = [
        "| episodes | controller | input TV/s, whole episode (z, phi, theta, psi) | after the first second | "
        "saturated, whole | after the first second |",
        "|---|---|---|---|--:|--:|",
    ]
    for label, by_policy in results.items():
        for name in ("npftc-implicit", "nsmpdc"):
            m = by_policy[name]
            lines.append(
                f"| {label} | {name} | {_join(m['input_tv_rate'], '.1f')} | "
                f"{_join(m['tv_after'], '.1f')} | {100 * m['saturated_fraction'].mean():.1f} % | "
                f"{100 * m['saturated_after']:.1f} % |"
            )
    return "\n".join(lines)


#: Control periods of the consistency block [s]; the physics runs at the ideal setting's 10 us.
PERIODS = (1e-5, 1e-4, 1e-3, 2e-3)


def consistency() -> str:
    """ITAE on ``paper-tracking`` with ideal actuators, at each control period, with and without
    the disturbance prediction, beside the paper's NPFTC in the ideal setting (10 us, within
    0.001 % of continuous time: docs/integration.md)."""
    from quad_ftc_gym.controllers import ImplicitNPFTC, ImplicitNPFTCGains

    ideal = make_scenario("paper-tracking", "ideal")
    lines = ["| controller | control period | ITAE z | phi | theta | psi |", "|---|--:|--:|--:|--:|--:|"]

    def row(label: str, period: float, ctrl: Any, scen: Any) -> None:
        tr = simulate(ctrl, scen, record_every=max(1, round(1e-4 / period)))
        cells = " | ".join(f"{v:.4f}" for v in trajectory_metrics(tr, ["itae"])["itae"][0])
        lines.append(f"| {label} | {1e3 * period:g} ms | {cells} |")

    row("NPFTC (continuous time)", ideal.control_dt, CONTROLLERS["npftc"](ideal.nominal, ideal.control_dt), ideal)
    for predict in (True, False):
        for period in PERIODS:
            scen = ideal.replace(control_dt=period, n_substeps=round(period / ideal.control_dt))
            label = "implicit NPFTC" + ("" if predict else ", no prediction")
            row(label, period, ImplicitNPFTC(scen.nominal, period, gains=ImplicitNPFTCGains(predict=predict)), scen)
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict[str, str]:
    """Print the study's tables; return its doc blocks (``--write-docs`` writes them)."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--heldout", type=int, default=100, help="held-out schedules (from 0)")
    p.add_argument("--quick", action="store_true", help="leave out the consistency block (10 us runs, ~1 minute)")
    p.add_argument("--write-docs", action="store_true", help="write docs/controllers.md's tables")
    a = p.parse_args(argv)
    if a.heldout < 1:
        p.error(f"--heldout {a.heldout}: need at least one schedule")
    if a.write_docs and (a.heldout != 100 or a.quick):
        p.error("--write-docs writes the documented 100 schedules and every block: drop --heldout and --quick")
    t0 = time.perf_counter()
    results = measure(a.heldout)
    blocks = {
        "implicit-targets": table(results),
        "implicit-values": values(results),
        "implicit-start": start_up(results),
        "compare": compare(results),
    }
    if not a.quick:
        blocks["implicit-consistency"] = consistency()
    for text in blocks.values():
        print(text, end="\n\n")
    print(f"{time.perf_counter() - t0:.0f} s")
    if a.write_docs:
        write_blocks(DOCS / "controllers.md", "controllers", blocks)
    return blocks


if __name__ == "__main__":
    main()

"""The tables of an evaluation run, from its rows (``eval.runs.metric_rows``): Table I beside the
paper's numbers, the Monte Carlo summary, and every residual agent against its base (paired)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from eval.paper import PAPER_TABLE_I
from quad_ftc_gym.channels import CHANNELS
from quad_ftc_gym.metrics import HF_CUTOFF
from quad_ftc_gym.settings import setting_names

__all__ = ["CHATTER_NOTE", "Paired", "monte_carlo", "paired_channel", "residual_vs_base", "table_i", "table_i_extended"]


def _setting_order(name: str) -> tuple[int, str]:
    """Registered settings in registry order, any other name after them."""
    names = setting_names()
    return (names.index(name), "") if name in names else (len(names), name)


#: What the chatter columns measure (tables and docs quote it).
CHATTER_NOTE = (
    "Input TV/s: total variation of the applied input per second [N/s, N m/s]; HF share: share of its "
    f"power above {HF_CUTOFF:g} Hz; saturated: steps with a rotor at its limit (all on the recorded grid: "
    "every step in the digital setting, every 0.1 ms in the ideal one).\n"
)


def _g(v: float) -> str:
    return "-" if not np.isfinite(v) else f"{v:,.0f}" if abs(v) >= 100 else f"{v:.3g}"


def _pct(v: float) -> str:
    return "-" if not np.isfinite(v) else f"{100 * v:.1f} %"


def _failed(sel: list[dict[str, Any]]) -> str | None:
    """How the episodes of ``sel`` failed, for a table cell ("ground at 0.84 s", "2 of 3 failed");
    None if none did. A failed episode's metrics stop at its end and must not read as a result."""
    bad = [r for r in sel if r.get("failed")]
    if not bad:
        return None
    if len(sel) == 1:
        return f"failed: {bad[0]['reason']} at {bad[0]['end_time']:.2f} s"
    return f"{len(bad)} of {len(sel)} failed"


def table_i_extended(rows: list[dict[str, Any]]) -> str:
    """paper-tracking per setting, channel and policy: ITAE beside what it costs in input (energy,
    total variation per second, power above HF_CUTOFF, rotor saturation)."""
    pick = [r for r in rows if r["scenario"] == "paper-tracking"]
    if not pick:
        return ""
    lines = [
        "| setting | state | scheme | ITAE | energy | input TV/s | HF share | saturated |",
        "|---|---|---|--:|--:|--:|--:|--:|",
    ]
    for s in sorted({r["setting"] for r in pick}, key=_setting_order):
        for ch in ("phi", "theta", "psi", "z"):
            for pol in dict.fromkeys(r["policy"] for r in pick):
                sel = [r for r in pick if (r["setting"], r["channel"], r["policy"]) == (s, ch, pol)]
                if not sel:
                    continue

                def mean(key: str, sel: list[dict[str, Any]] = sel) -> float:
                    return float(np.mean([r[key] for r in sel]))

                if (why := _failed(sel)) is not None:
                    lines.append(f"| {s} | {ch} | {pol} | {why} | - | - | - | - |")
                    continue
                lines.append(
                    f"| {s} | {ch} | {pol} | {mean('itae'):.5f} | {_g(mean('control_energy'))} "
                    f"| {_g(mean('input_tv_rate'))} | {mean('input_hf_share'):.3f} | {_pct(mean('saturated_fraction'))} |"
                )
    return "\n".join(lines) + "\n\n" + CHATTER_NOTE


def table_i(rows: list[dict[str, Any]]) -> str:
    """Table I's layout for paper-tracking: ours per setting beside the paper's numbers."""
    pick = [r for r in rows if r["scenario"] == "paper-tracking"]
    if not pick:
        return "(paper-tracking not evaluated)\n"
    settings = sorted({r["setting"] for r in pick}, key=_setting_order)
    policies = list(dict.fromkeys(r["policy"] for r in pick))
    head = (
        "| state | scheme | " + " | ".join(f"T {s} [s] | ITAE {s}" for s in settings) + " | T paper [s] | ITAE paper |"
    )
    lines = [head, "|---|---|" + "---|---|" * len(settings) + "---|---|"]
    for ch in ("phi", "theta", "psi", "z"):
        for pol in policies:
            cells = []
            for s in settings:
                sel = [r for r in pick if r["channel"] == ch and r["policy"] == pol and r["setting"] == s]
                if not sel:
                    cells.append("- | -")
                    continue
                if (why := _failed(sel)) is not None:
                    cells.append(f"{why} | -")
                    continue
                conv = np.mean([r["convergence_time"] for r in sel])
                it = np.mean([r["itae"] for r in sel])
                cells.append(f"{conv:.4f} | {it:.5f}")
            paper = PAPER_TABLE_I.get((ch, pol))
            ref = f"{paper[0]:.4f} | {paper[1]:.5f}" if paper else "- | -"
            lines.append(f"| {ch} | {pol} | " + " | ".join(cells) + f" | {ref} |")
    note = ("\nConvergence time: first time after which abs(e) <= 0.01 holds until the first fault onset; "
            "ITAE: integral of t abs(e) over the 35 s episode (trapezoid rule). The paper's z rows repeat "
            "its psi convergence times (NOTES section 3).\n")  # fmt: skip
    return "\n".join(lines) + "\n" + note


def monte_carlo(rows: list[dict[str, Any]]) -> str:
    """Mean +- std and worst case over the episodes of every policy x scenario x setting with more
    than one episode. Episodes are paired: every policy ran the same seeds and schedules."""
    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["scenario"], r["setting"], r["policy"]), []).append(r)
    lines: list[str] = []
    for (scen, setting, pol), rs in groups.items():
        n = len({r["episode"] for r in rs})
        if n < 2:
            continue
        if not lines:
            lines = ["| scenario | setting | policy | channel | episodes | failed | ITAE mean +- std | ITAE worst "
                     "| T conv mean +- std [s] | max abs(e) in faults, worst | recovery worst [s] | energy mean "
                     "| input TV/s mean | HF share mean | saturated mean |",
                     "|---|---|---|---|--:|--:|---|--:|---|--:|--:|--:|--:|--:|--:|"]  # fmt: skip
        for ch in CHANNELS:
            sel = [r for r in rs if r["channel"] == ch]
            ok = [r for r in sel if not r["failed"]]

            def stat(key: str, pool: list[dict[str, Any]] = ok) -> np.ndarray:
                return np.array([r[key] for r in pool], dtype=float)

            if not ok:  # every episode failed: nothing to average (and no warning about it)
                lines.append(f"| {scen} | {setting} | {pol} | {ch} | {n} | {n - len(ok)} | all failed | - | - | - "
                             "| - | - | - | - | - |")  # fmt: skip
                continue
            it, conv, in_faults = stat("itae"), stat("convergence_time"), stat("max_abs_in_faults")
            faulty = np.isfinite(in_faults)  # the episodes with samples inside a fault window
            worst_fault = f"{in_faults[faulty].max():.4f}" if faulty.any() else "no fault"
            rec = stat("recovery_time")[faulty]
            if not faulty.any():
                worst_rec = "no fault"
            else:
                worst_rec = "not recovered" if np.isnan(rec).any() else f"{rec.max():.3f}"
            converged = conv[np.isfinite(conv)]
            t_conv = (
                f"{converged.mean():.3f} +- {converged.std():.3f}"
                + ("" if converged.size == conv.size else f" ({converged.size} of {conv.size})")
                if converged.size
                else "not converged"
            )
            energy = stat("control_energy")
            # no inputs recorded (the continuous-time yardstick integrates the law inside the ODE)
            energy_cell = f"{energy.mean():.1f}" if np.isfinite(energy).all() else "- (yardstick)"
            lines.append(
                f"| {scen} | {setting} | {pol} | {ch} | {n} | {n - len(ok)} | {it.mean():.4f} +- {it.std():.4f} | {it.max():.4f} "
                f"| {t_conv} | {worst_fault} | {worst_rec} | {energy_cell} "
                f"| {_g(stat('input_tv_rate').mean())} | {stat('input_hf_share').mean():.3f} | {_pct(stat('saturated_fraction').mean())} |"
            )  # fmt: skip
    if not lines:
        return ""
    return (
        "\n".join(lines) + "\n\nFailed episodes are left out of the statistics and counted in 'failed'. " + CHATTER_NOTE
    )


@dataclass
class Paired:
    """An agent against its base on the same episodes of one scenario, setting and channel."""

    episodes: int
    failed: int
    base_failed: int
    itae: np.ndarray  # (K,) agent, on the K episodes neither failed
    base_itae: np.ndarray
    energy: np.ndarray
    base_energy: np.ndarray

    def itae_change(self) -> float:
        """Mean ITAE of the agent over the base's, minus 1, in per cent."""
        return 100 * (self.itae.mean() / self.base_itae.mean() - 1) if self.itae.size else math.nan

    def energy_change(self) -> float:
        return 100 * (self.energy.mean() / self.base_energy.mean() - 1) if self.energy.size else math.nan


def paired_channel(
    rows: list[dict[str, Any]], agent: str, base: str, scenario: str, setting: str, channel: str
) -> Paired | None:
    """``agent`` against ``base`` on the episodes both ran (None if there are none); episodes
    where either failed are counted and left out of the arrays."""
    theirs = {r["episode"]: r for r in rows
              if (r["policy"], r["scenario"], r["setting"], r["channel"]) == (base, scenario, setting, channel)}  # fmt: skip
    pairs = [(r, theirs[r["episode"]]) for r in rows
             if (r["policy"], r["scenario"], r["setting"], r["channel"]) == (agent, scenario, setting, channel)
             and r["episode"] in theirs]  # fmt: skip
    if not pairs:
        return None
    ok = [(a, b) for a, b in pairs if not a["failed"] and not b["failed"]]

    def col(key: str, side: int) -> np.ndarray:
        return np.array([pair[side][key] for pair in ok], dtype=float)

    return Paired(len(pairs), sum(a["failed"] for a, _ in pairs), sum(b["failed"] for _, b in pairs),
                  col("itae", 0), col("itae", 1), col("control_energy", 0), col("control_energy", 1))  # fmt: skip


def residual_vs_base(rows: list[dict[str, Any]], bases: dict[str, str]) -> str:
    """Every residual agent against its base controller on the same episodes (paired): mean ITAE
    and control energy of both, the change, and on how many episodes the agent's ITAE is lower.
    Episodes where either failed are left out of the means and counted."""
    lines = ["| scenario | setting | agent | base | channel | episodes | failed agent / base | ITAE agent | ITAE base "
             "| ITAE change | agent better | energy change |",
             "|---|---|---|---|---|--:|--:|--:|--:|--:|--:|--:|"]  # fmt: skip
    for agent, base in bases.items():
        for scen, setting in sorted({(r["scenario"], r["setting"]) for r in rows if r["policy"] == agent}):
            for ch in CHANNELS:
                pc = paired_channel(rows, agent, base, scen, setting, ch)
                if pc is None:
                    continue
                if pc.itae.size:
                    cells = (f"{pc.itae.mean():.4f} | {pc.base_itae.mean():.4f} | {pc.itae_change():+.1f} % "
                             f"| {int((pc.itae < pc.base_itae).sum())}/{pc.itae.size} | {pc.energy_change():+.1f} %")  # fmt: skip
                else:
                    cells = "- | - | - | - | -"
                lines.append(f"| {scen} | {setting} | {agent} | {base} | {ch} | {pc.episodes} "
                             f"| {pc.failed} / {pc.base_failed} | {cells} |")  # fmt: skip
    if len(lines) == 2:
        return ""
    return "\n".join(lines) + (
        "\n\nITAE change: mean ITAE of the agent over the base's, minus 1, on the episodes neither failed; "
        "'agent better': episodes with lower ITAE; energy: integral of u^2 of that channel.\n"
    )

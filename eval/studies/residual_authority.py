"""How much a residual *can* do: a hand-made PD residual on the validation schedules.

The residual agents' authority ``beta`` and decision period bound what any agent can achieve.
This study replaces the agent with a fixed extra feedback ``a = clip(-k (e + 0.2 e_dot), -1, 1)``
(per channel, in residual units) and reports the ITAE and control energy of base + residual over
base alone on held-out schedules 900-903 (the first of the training command's validation schedules), for a
grid of authorities, gains and decision periods. The numbers in docs/residual.md come from

    python -m eval.studies.residual_authority
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np

from eval.studies import DOCS, write_blocks
from quad_ftc_gym import dynamics as D
from quad_ftc_gym.channels import CHANNELS
from quad_ftc_gym.controllers import CONTROLLERS
from quad_ftc_gym.residual import VALIDATION_START, ResidualPolicy, validation_metrics
from quad_ftc_gym.scenarios import make_scenario


def pd_residual(gain: float):
    def fn(agent_obs: np.ndarray) -> np.ndarray:
        e = agent_obs[:, D.O_E : D.O_E + 4].astype(np.float64)
        edot = agent_obs[:, D.O_E + 4 : D.O_E + 8].astype(np.float64)
        return np.clip(-gain * (e + 0.2 * edot), -1.0, 1.0)

    return fn


def main(argv: list[str] | None = None) -> str:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--bases", nargs="+", default=["nsmpdc", "npftc"])
    p.add_argument("--betas", nargs="+", type=float, default=[0.05, 0.2])
    p.add_argument("--gains", nargs="+", type=float, default=[20.0, 50.0, 100.0])
    p.add_argument("--periods", nargs="+", type=int, default=[1, 10, 20])
    p.add_argument("--episodes", type=int, default=4)
    p.add_argument("--write-docs", action="store_true", help="write the table into docs/residual.md")
    a = p.parse_args(argv)
    scen = make_scenario("heldout-faults").replace(n_substeps=1)
    idx = list(range(VALIDATION_START, VALIDATION_START + a.episodes))
    lines = [
        "| base | beta | gain k | period | " + " | ".join(f"ITAE {c}" for c in CHANNELS) + " | "
        + " | ".join(f"energy {c}" for c in CHANNELS) + " | failed |",
        "|---|--:|--:|--:|" + "--:|" * 9,
    ]  # fmt: skip
    for base in a.bases:
        ctrl = CONTROLLERS[base]
        zero = ResidualPolicy(lambda o: np.zeros((o.shape[0], 4)), ctrl(scen.nominal, scen.control_dt))
        ref = validation_metrics(zero, scen, idx)
        for beta, gain, period in itertools.product(a.betas, a.gains, a.periods):
            pol = ResidualPolicy(pd_residual(gain), ctrl(scen.nominal, scen.control_dt), (beta,) * 4, period)
            m = validation_metrics(pol, scen, idx)
            it = " | ".join(f"{v:.2f}" for v in m["itae"] / ref["itae"])
            en = " | ".join(f"{v:.3f}" for v in m["energy"] / ref["energy"])
            lines.append(f"| {base} | {beta} | {gain:g} | {period} | {it} | {en} | {m['failures']} |")
    table = "\n".join(lines) + "\n\nRatios to the base controller alone on the same schedules (1 = no change).\n"
    print(table)
    if a.write_docs:
        write_blocks(DOCS / "residual.md", "residual_authority", {"ratios": table})
    return table


if __name__ == "__main__":
    main()

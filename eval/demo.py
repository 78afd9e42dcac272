"""Demo episode: the paper's tracking scenario under NPFTC, stepped through the Gymnasium API.

The smallest end-to-end example of the package: one episode of ``paper-tracking`` (Section IV
faults, disturbances, model uncertainty) with the paper's controller as a fixed policy, stepped
through ``gym.make``, and Table I's metrics for it. ``python -m eval`` is the full evaluation.

    python -m eval.demo [--scenario paper-tracking] [--setting digital] [--seed 0]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

import quad_ftc_gym
from quad_ftc_gym import dynamics as D
from quad_ftc_gym.channels import CHANNELS, UNITS
from quad_ftc_gym.controllers import NPFTC
from quad_ftc_gym.metrics import EpisodeSamples, episode_metrics
from quad_ftc_gym.settings import setting_names


@dataclass
class DemoConfig:
    scenario: str = "paper-tracking"
    """A registered scenario name (see quad_ftc_gym.scenario_names())."""
    setting: str = "digital"
    """A registered setting (quad_ftc_gym.setting_names()); 'ideal' runs 10 us steps: 3.5 M, slow here."""
    seed: int = 0
    """Seed of the episode."""


def run(cfg: DemoConfig) -> dict[str, Any]:
    env = gym.make("QuadAttitudeFault-v0", scenario=cfg.scenario, setting=cfg.setting)
    base = env.unwrapped
    assert isinstance(base, quad_ftc_gym.QuadAttitudeFaultEnv)
    policy = NPFTC.for_env(env)
    obs, info = env.reset(seed=cfg.seed)
    policy.reset(1)
    n = base.active_scenario.max_steps
    t = np.zeros(n + 1)
    err = np.zeros((n + 1, 4))
    err[0] = obs[D.OBS["e"].slice]
    saturated = 0
    steps = 0
    t0 = time.perf_counter()
    with tqdm(total=n, desc=base.active_scenario.id, unit="step", mininterval=0.5, leave=False) as bar:
        terminated = truncated = False
        while not (terminated or truncated):
            obs, _, terminated, truncated, info = env.step(policy.act(obs))
            steps += 1
            t[steps], err[steps] = info["t"], obs[D.OBS["e"].slice]
            saturated += info["saturated"]
            bar.update()
    t, err = t[: steps + 1], err[: steps + 1].T
    windows = [(a, b) for _, a, b in base.fault_schedule.windows]
    m = episode_metrics(EpisodeSamples(t, err, np.full_like(err, np.nan), windows), ("convergence_time", "itae"))
    return {
        "scenario": base.active_scenario.id,
        "setting": cfg.setting,
        "faults": [f"{tgt} [{a:g}, {b:g}) s" for tgt, a, b in base.fault_schedule.windows] or ["none"],
        "sim_time": steps * base.dt,
        "steps": steps,
        "end": info["termination_reason"] or "time limit",
        "conv": m["convergence_time"],
        "itae": m["itae"],
        "peak_after_2s": np.abs(err[:, t >= 2.0]).max(axis=1),
        "saturated_fraction": saturated / max(steps, 1),
        "wall": time.perf_counter() - t0,
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default=DemoConfig.scenario, choices=quad_ftc_gym.scenario_names())
    parser.add_argument("--setting", default=DemoConfig.setting, choices=setting_names())
    parser.add_argument("--seed", type=int, default=DemoConfig.seed)
    args = parser.parse_args(argv)
    out = run(DemoConfig(args.scenario, args.setting, args.seed))
    print(f"NPFTC on {out['scenario']} ({out['setting']}); faults: {', '.join(out['faults'])}")
    print(
        f"simulated {out['sim_time']:.2f} s in {out['steps']} env steps, {out['wall']:.2f} s wall; ended by: {out['end']}\n"
    )
    print("| channel | convergence time [s] (abs(e) <= 0.01) | ITAE | max abs(e) after 2 s |")
    print("|---|---|---|---|")
    for k, name in enumerate(CHANNELS):
        print(
            f"| {name} [{UNITS[name]}] | {out['conv'][k]:.4f} | {out['itae'][k]:.5f} | {out['peak_after_2s'][k]:.4f} |"
        )
    print(f"\nrotor saturation: {100 * out['saturated_fraction']:.1f} % of steps")
    print("(python -m eval runs NSMPDC, PID and the residual agents beside it and prints the paper's Table I)")


if __name__ == "__main__":
    main()

"""Demo episode: the paper's tracking scenario under a simple PD law, with a printed summary.

Until the evaluation command lands (issue 4) this is the README's main job. The PD law here is a
*demo* (computed torque with hand-set gains and no fault handling), not one of the shipped
controllers; it only shows what the env exposes.

    python -m eval.demo [--scenario paper-tracking] [--setting digital] [--seed 0]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

import quad_ftc_gym
from quad_ftc_gym.channels import CHANNELS


@dataclass
class DemoConfig:
    scenario: str = "paper-tracking"
    """A registered scenario name (see quad_ftc_gym.scenario_names())."""
    setting: str = "digital"
    """'digital' (1 kHz control, rotor limits) or 'ideal'."""
    seed: int = 0
    """Seed of the episode."""


@dataclass(frozen=True)
class DemoPD:
    """Computed-torque PD on the nominal model: u_i = b_i^-1 (rddot_i - kp_i e_i - kd_i edot_i) + hover.

    Gains (natural frequency ``wn`` [rad/s], damping 1) and the nominal airframe are fixed at
    construction; it reads only the observation.
    """

    nominal: quad_ftc_gym.QuadParams
    action_map: quad_ftc_gym.ActionMap
    wn: tuple[float, float, float, float] = (4.0, 8.0, 8.0, 6.0)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        p = self.nominal
        e, ed, rdd = obs[20:24].astype(float), obs[24:28].astype(float), obs[16:20].astype(float)
        wn = np.asarray(self.wn)
        acc = rdd - wn**2 * e - 2.0 * wn * ed
        tilt = max(0.2, float(np.cos(obs[1]) * np.cos(obs[2])))
        u = np.array(
            [
                (acc[0] + p.g + p.kt * obs[4] / p.m) * p.m / tilt,
                acc[1] * p.Ix,
                acc[2] * p.Iy,
                acc[3] * p.Iz,
            ]
        )
        return self.action_map.to_action(u)


def run(cfg: DemoConfig) -> dict[str, object]:
    env = gym.make("QuadAttitudeFault-v0", scenario=cfg.scenario, setting=cfg.setting)
    base = env.unwrapped
    assert isinstance(base, quad_ftc_gym.QuadAttitudeFaultEnv)
    policy = DemoPD(base.scenario.nominal, base.action_map)
    obs, info = env.reset(seed=cfg.seed)
    dt = base.dt
    iae = np.zeros(4)
    peak = np.zeros(4)
    saturated = 0
    steps = 0
    t0 = time.perf_counter()
    terminated = truncated = False
    while not (terminated or truncated):
        obs, _, terminated, truncated, info = env.step(policy(obs))
        err = np.abs(obs[20:24])
        iae += err * dt
        peak = np.maximum(peak, err)
        saturated += info["saturated"]
        steps += 1
    wall = time.perf_counter() - t0
    return {
        "scenario": base.active_scenario.id,
        "setting": cfg.setting,
        "faults": [f"{tgt} [{a:g}, {b:g}) s" for tgt, a, b in base.fault_schedule.windows] or ["none"],
        "sim_time": steps * dt,
        "steps": steps,
        "end": info["termination_reason"] or "time limit",
        "iae": iae,
        "peak": peak,
        "saturated_fraction": saturated / max(steps, 1),
        "wall": wall,
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default=DemoConfig.scenario, choices=quad_ftc_gym.scenario_names())
    parser.add_argument("--setting", default=DemoConfig.setting, choices=["digital", "ideal"])
    parser.add_argument("--seed", type=int, default=DemoConfig.seed)
    args = parser.parse_args(argv)
    out = run(DemoConfig(args.scenario, args.setting, args.seed))
    print(f"scenario {out['scenario']} ({out['setting']}), faults: {', '.join(out['faults'])}")  # type: ignore[arg-type]
    print(
        f"simulated {out['sim_time']:.2f} s in {out['steps']} steps, {out['wall']:.2f} s wall; ended by: {out['end']}"
    )
    print("demo PD law (not a shipped controller)")
    print("| channel | IAE | max abs(e) |")
    print("|---|---|---|")
    for k, name in enumerate(CHANNELS):
        print(f"| {name} | {out['iae'][k]:.4f} | {out['peak'][k]:.4f} |")  # type: ignore[index]
    print(f"rotor saturation: {100 * out['saturated_fraction']:.1f} % of steps")  # type: ignore[operator]


if __name__ == "__main__":
    main()

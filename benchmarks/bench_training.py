"""Speed of training: the batched agent-level envs alone, and PPO / SAC learning on them.

Measures (a) ``ResidualVectorEnv.step`` with zero residuals (agent steps/s and control steps/s)
for each base controller at 8, 16 and 64 envs; (b) the learning task's ``LearnVectorEnv.step``
(``QuadAttitudeFaultLearn-v0``, CTBR, exploring 5 s episodes) with zero actions at 16, 64, 256 and
1024 envs; and (c) ``model.learn`` of residual PPO and SAC with the shipped hyperparameters and of
PPO and SAC from scratch on the learning task with theirs (``agents/hyperparams/learn``), in
agent steps/s including rollouts and gradient updates, one torch thread, on ``random-faults`` in
the training setting (digital, 1 RK4 substep, agent period 10). Best of ``--repeats``; compile
time and SAC's warm-up are excluded.

    python benchmarks/bench_training.py [--repeats 2] [--only scratch] [--out runs/benchmarks/training.json]

``--only scratch``: the learning task alone ((b) and (c) from scratch), with PPO and SAC at 16
envs beside their files' numbers of envs (PPO with the same rollout, SAC with the same updates
per transition): what the batch buys, side by side in one run; and PPO at its file's envs with two
torch threads (``python -m train --threads 2``): what one run alone on both cores gets, where two
runs at a time get one each.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from agents.hyperparams import load_hyperparams
from agents.residual import ResidualSpec, build_agent, make_train_env
from quad_ftc_gym.controllers import CONTROLLERS
from quad_ftc_gym.envs.learn import LearnVectorEnv
from quad_ftc_gym.interface import make_interface
from quad_ftc_gym.residual import ResidualVectorEnv
from train.train import LEARN_HYPERPARAMS


def stepping_rate(venv: Any, calls: int, repeats: int) -> float:
    """Agent steps/s of a batched agent-level env stepped with zero actions (best of ``repeats``)."""
    action = np.zeros((venv.num_envs, 4), dtype=np.float32)
    venv.reset(seed=0)
    venv.step(action)
    best = 0.0
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            venv.step(action)
        best = max(best, calls * venv.num_envs / (time.perf_counter() - t0))
    return best


def env_rate(base: str, n_envs: int, calls: int, repeats: int) -> float:
    spec = ResidualSpec("ppo", base)
    venv = ResidualVectorEnv(n_envs, base, scenario=spec.train_scenario(), agent_period=spec.agent_period)
    return stepping_rate(venv, calls, repeats)


def learning_env_rate(n_envs: int, calls: int, repeats: int) -> float:
    """Agent steps/s of the learning task's batch with zero actions (CTBR, training episodes)."""
    venv = LearnVectorEnv(n_envs, "random-faults", interface="ctbr", episodes="explore", n_substeps=1)
    return stepping_rate(venv, calls, repeats)


def learn_rate(
    algo: str,
    base: str,
    steps: int,
    repeats: int,
    interface: str | None = None,
    n_envs: int | None = None,
    threads: int = 1,
) -> float:
    """Agent steps/s of ``model.learn`` (best of ``repeats``), with the file's number of envs or
    ``n_envs``, on ``threads`` torch threads."""
    hp = load_hyperparams(algo, None if interface is None else LEARN_HYPERPARAMS / f"{algo}.yml")
    if n_envs is not None:  # PPO keeps its rollout's size: n_steps grows as the envs shrink
        if algo == "ppo":
            hp["n_steps"] = int(hp["n_steps"]) * int(hp["n_envs"]) // n_envs
        else:  # and SAC its updates per transition
            hp["gradient_steps"] = max(1, int(hp["gradient_steps"]) * n_envs // int(hp["n_envs"]))
        hp["n_envs"] = n_envs
    spec = ResidualSpec(algo, base, interface=None if interface is None else make_interface(interface))
    torch.set_num_threads(threads)
    best = 0.0
    for _ in range(repeats):
        env = make_train_env(spec, int(hp["n_envs"]), hp["normalize"])
        model = build_agent(algo, env, hp, seed=0)
        model.learn(int(hp.get("learning_starts", 0)) + 1000)  # warm-up and first updates, not timed
        t0 = time.perf_counter()
        model.learn(steps, reset_num_timesteps=False)
        best = max(best, steps / (time.perf_counter() - t0))
    torch.set_num_threads(1)
    return best


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--only", choices=("scratch",), default=None, help="only the learning task from scratch")
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    rows: dict[str, dict[str, float]] = {"env": {}, "learn": {}}
    print("| base | residual env, 8 envs | 16 envs | 64 envs |\n|---|--:|--:|--:|")
    for base in sorted(CONTROLLERS) if a.only is None else ():
        rates = [env_rate(base, n, 300 if n < 64 else 100, a.repeats) for n in (8, 16, 64)]
        rows["env"].update({f"{base}/{n}": r for n, r in zip((8, 16, 64), rates)})
        print(f"| {base} | " + " | ".join(f"{r:,.0f} ({10 * r:,.0f})" for r in rates) + " |")
    print("\nagent steps/s (control steps/s); zero residuals, agent period 10\n")
    sizes = (16, 64, 256, 1024)
    rates = [learning_env_rate(n, max(20, 20_000 // n), a.repeats) for n in sizes]
    rows["learning_env"] = {str(n): r for n, r in zip(sizes, rates)}
    print("| learning task (CTBR) | " + " | ".join(f"{n} envs" for n in sizes) + " |\n|---|" + "--:|" * len(sizes))
    print("| agent steps/s (control steps/s) | " + " | ".join(f"{r:,.0f} ({10 * r:,.0f})" for r in rates) + " |")
    print(
        "\n| algorithm | task | envs | torch threads | agent steps/s while learning | control steps/s |\n"
        "|---|---|--:|--:|--:|--:|"
    )
    cases: list[tuple[str, str, str | None, int, int | None, int]] = [
        (algo, base, None, steps, None, 1)
        for algo, steps in (("ppo", 32_768), ("sac", 4_000))
        for base in ("nsmpdc", "npftc")
        if a.only is None
    ]
    cases += [("ppo", "none", "ctbr", 6 * 32_768, None, 1), ("sac", "none", "ctbr", 8_000, None, 1)]
    if a.only == "scratch":  # the same files at 16 envs: what the batch buys; two threads: one run alone
        cases += [("ppo", "none", "ctbr", 32_768, 16, 1), ("sac", "none", "ctbr", 4_000, 16, 1)]
        cases += [("ppo", "none", "ctbr", 6 * 32_768, None, 2)]
    for algo, base, interface, steps, n_envs, threads in cases:
        r = learn_rate(algo, base, steps, a.repeats, interface, n_envs, threads)
        task = f"residual on {base}" if interface is None else f"from scratch, {interface}"
        hp = load_hyperparams(algo, None if interface is None else LEARN_HYPERPARAMS / f"{algo}.yml")
        envs = hp["n_envs"] if n_envs is None else n_envs
        key = f"{algo}/{base if interface is None else interface}/{envs}"
        rows["learn"][key if threads == 1 else f"{key}/threads{threads}"] = r
        print(f"| {algo} | {task} | {envs} | {threads} | {r:,.0f} | {10 * r:,.0f} |")
    if a.out is not None:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()

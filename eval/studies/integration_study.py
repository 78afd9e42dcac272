"""Step-size study behind the ideal and digital settings (docs/integration.md).

*Ideal setting* (no actuator limits, control at every physics step): NPFTC on ``paper-tracking``
(faults, disturbances, uncertainty, 35 s) and on the largest initial errors of
``paper-regulation`` (8 s), with steps from 2e-4 s down to 2.5e-6 s. For each step: Table I's
metrics (convergence time into abs(e) <= 0.01 before the first fault, ITAE) per channel and their
largest relative change against the next finer step. All runs sample the errors every 0.1 ms,
so they are compared on one grid.

*Digital setting* (1 kHz control, rotor limits): (a) the closed loop with 1-50 RK4 substeps per
control period; (b) the command sequence of the finest closed-loop run replayed open loop with
each substep count, against the finest replay: the integrator's own error, free of the closed
loop's sensitivity.

    python -m eval.studies.integration_study [--horizon 35] [--out runs/integration_study.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from eval.studies import DOCS, write_blocks
from quad_ftc_gym import dynamics as D
from quad_ftc_gym.actuators import RotorDynamics
from quad_ftc_gym.batch import SimBatch
from quad_ftc_gym.channels import CHANNELS
from quad_ftc_gym.continuous import simulate_continuous
from quad_ftc_gym.controllers import NPFTC, NSMPDC
from quad_ftc_gym.metrics import EpisodeSamples, episode_metrics, trajectory_metrics
from quad_ftc_gym.rollout import Trajectory, simulate
from quad_ftc_gym.scenarios import Scenario, make_scenario

SAMPLE = 1e-4  # [s] common sampling grid of the errors
TABLE_METRICS = ("convergence_time", "itae")  # of metrics.EPISODE_METRICS
IDEAL_STEPS = (2e-4, 1e-4, 5e-5, 2e-5, 1e-5, 5e-6, 2.5e-6)
DIGITAL_SUBSTEPS = (1, 2, 5, 10, 20, 50)
#: Regulation from the largest errors needs finer steps still (docs/integration.md).
REGULATION_FINER = (1.25e-6, 6.25e-7)
REGULATION_INDEX = 4  # (z, phi, theta, psi)(0) = (2.5, -1, -1, -1): the largest errors of Fig. 2


@dataclass
class Row:
    step: float
    ok: bool
    end: str
    conv: list[float]
    itae: list[float]
    max_rate: float
    wall: float


def closed_loop(scen: Scenario, options: dict | None = None) -> tuple[Row, Trajectory]:
    record_every = max(1, round(SAMPLE / scen.control_dt))
    ctrl = NPFTC(scen.nominal, scen.control_dt)
    t0 = time.perf_counter()
    tr = simulate(ctrl, scen, seeds=0, options=options, record_every=record_every)
    wall = time.perf_counter() - t0
    ok = tr.reason[0] == ""
    nan = [float("nan")] * 4
    m = trajectory_metrics(tr, TABLE_METRICS)
    row = Row(
        step=scen.physics_dt,
        ok=ok,
        end=tr.reason[0] or f"ran {tr.end_step[0] * scen.control_dt:.4f} s",
        conv=m["convergence_time"][0].tolist() if ok else nan,
        itae=m["itae"][0].tolist() if ok else nan,
        max_rate=float(np.abs(tr.state[0, :, 4:8]).max()),
        wall=wall,
    )
    return row, tr


def continuous(scen: Scenario, options: dict | None = None) -> Row:
    """The same episode in continuous time (law inside the ODE, LSODA): the yardstick."""
    t0 = time.perf_counter()
    tr = simulate_continuous(NPFTC(scen.nominal, scen.control_dt), scen, options=options, sample=SAMPLE)
    windows = [(on, off) for _, on, off in make_scenario(scen).faults.sample(np.random.default_rng(0)).windows]
    m = episode_metrics(EpisodeSamples(tr.t, tr.error.T, np.full_like(tr.error.T, np.nan), windows), TABLE_METRICS)
    return Row(
        step=0.0,
        ok=True,
        end="time limit",
        conv=m["convergence_time"].tolist(),
        itae=m["itae"].tolist(),
        max_rate=float(np.abs(tr.x[:, 4:]).max()),
        wall=time.perf_counter() - t0,
    )


def change(a: Row, b: Row) -> str:
    if not (a.ok and b.ok):
        return "-"
    x, y = np.array(a.conv + a.itae), np.array(b.conv + b.itae)
    both = np.isfinite(x) & np.isfinite(y) & (y != 0)
    return f"{100 * np.max(np.abs(x - y)[both] / np.abs(y[both])):.3f} %"


def table(rows: list[Row], label: str, reference: Row | None = None) -> str:
    head = " | ".join(f"T {c} [s]" for c in CHANNELS) + " | " + " | ".join(f"ITAE {c}" for c in CHANNELS)
    extra = " max change vs continuous |" if reference is not None else ""
    lines = [
        f"| {label} | {head} | max change vs next finer |{extra} max rate | wall [s] |",
        "|---" * (12 + bool(extra)) + "|",
    ]
    for k, r in enumerate(rows):
        note = change(r, rows[k + 1]) if k + 1 < len(rows) else "(finest)"
        if not r.ok:
            note = f"failed: {r.end}"
        vs_ref = f" {change(r, reference)} |" if reference is not None else ""
        vals = " | ".join(f"{v:.4f}" for v in r.conv) + " | " + " | ".join(f"{v:.5f}" for v in r.itae)
        lines.append(f"| {r.step:.2e} | {vals} | {note} |{vs_ref} {r.max_rate:.1f} | {r.wall:.1f} |")
    if reference is not None:
        r = reference
        vals = " | ".join(f"{v:.4f}" for v in r.conv) + " | " + " | ".join(f"{v:.5f}" for v in r.itae)
        lines.append(f"| continuous (LSODA) | {vals} | - | - | {r.max_rate:.1f} | {r.wall:.1f} |")
    return "\n".join(lines)


def replay(scen: Scenario, actions: np.ndarray) -> np.ndarray:
    """States (steps + 1, 12) of ``scen`` under a fixed action sequence (open loop): the airframe's
    8, then the 4 rotor speeds (plant states with ``RotorDynamics``; unused, zero, without)."""
    sim = SimBatch(1, scen)
    sim.reset_one(0, np.random.default_rng(0))
    xs = np.empty((actions.shape[0] + 1, 12))
    xs[0] = np.concatenate([sim.x[0], sim.rotor[0]])
    for k, a in enumerate(actions):
        sim.step(a[None])
        xs[k + 1, :8] = sim.x[0]
        xs[k + 1, 8:] = sim.rotor[0]
    return xs


def commands(tr: Trajectory, scen: Scenario) -> np.ndarray:
    """The actions (steps, 4) a closed loop commanded, from its recorded ``u_cmd``."""
    u_cmd = tr.info[0, 1:, D.I_UCMD : D.I_UCMD + 4]
    amap = NPFTC(scen.nominal, scen.control_dt).action_map
    return (u_cmd - np.asarray(amap.center)) / np.asarray(amap.half)


def replay_table(scen: Scenario, actions: np.ndarray, substeps: list[int], rotors: bool) -> tuple[str, list[dict]]:
    """Max abs error of each substep count's replay against the finest's."""
    ref = replay(scen.replace(n_substeps=substeps[-1]), actions)
    head = "| substeps | substep [s] | max abs error vs finest: z [m] | phi | theta | psi [rad] | rates [m/s, rad/s] |"
    lines = [
        head + (" rotor speeds [rad/s] |" if rotors else ""),
        "|---|---|---|---|---|---|---|" + ("---|" if rotors else ""),
    ]
    rows = []
    for n in substeps[:-1]:
        err = np.abs(replay(scen.replace(n_substeps=n), actions) - ref).max(axis=0)
        rows.append({"substeps": n, "max_error": err.tolist()})
        cells = " | ".join(f"{v:.2e}" for v in err[:4]) + f" | {err[4:8].max():.2e}"
        lines.append(f"| {n} | {scen.control_dt / n:.1e} | {cells} |" + (f" {err[8:].max():.2e} |" if rotors else ""))
    return "\n".join(lines), rows


def main(argv: list[str] | None = None) -> dict[str, str]:
    """Print the study's tables; return them by doc block (``--write-docs`` writes them into
    docs/integration.md)."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--horizon", type=float, default=35.0, help="simulated time of paper-tracking [s]")
    parser.add_argument("--regulation-horizon", type=float, default=None, help="of paper-regulation [s] (default 8)")
    parser.add_argument("--ideal-steps", type=float, nargs="+", default=list(IDEAL_STEPS), help="ideal steps [s]")
    parser.add_argument("--substeps", type=int, nargs="+", default=list(DIGITAL_SUBSTEPS), help="digital substeps")
    parser.add_argument("--out", type=Path, default=None, help="write all rows as JSON here")
    parser.add_argument("--write-docs", action="store_true", help="write the tables into docs/integration.md")
    args = parser.parse_args(argv)
    if args.write_docs and (args.horizon, args.ideal_steps, args.substeps) != (
        35.0,
        list(IDEAL_STEPS),
        list(DIGITAL_SUBSTEPS),
    ):
        parser.error("--write-docs writes the documented grid only: drop --horizon, --ideal-steps and --substeps")
    out: dict[str, list[dict]] = {}
    blocks: dict[str, str] = {}

    tracking = make_scenario("paper-tracking").replace(horizon=args.horizon)
    regulation = make_scenario("paper-regulation")
    if args.regulation_horizon is not None:
        regulation = regulation.replace(horizon=args.regulation_horizon)
    default_grid = args.ideal_steps == list(IDEAL_STEPS)
    for block, name, base, opts, steps in (
        ("ideal tracking", "ideal / paper-tracking", tracking, None, args.ideal_steps),
        (
            "ideal regulation",
            f"ideal / paper-regulation, initial state {REGULATION_INDEX}",
            regulation,
            {"initial_index": REGULATION_INDEX},
            (*IDEAL_STEPS, *REGULATION_FINER) if default_grid else args.ideal_steps,
        ),
    ):
        ideal = base.with_setting("ideal")
        rows = [closed_loop(ideal.replace(control_dt=h), opts)[0] for h in steps]
        ref = continuous(ideal, opts)
        print(f"\n{name}: NPFTC, step = control = physics step [s]\n")
        blocks[block] = table(rows, "step [s]", ref)
        print(blocks[block])
        out[name] = [dataclasses.asdict(r) for r in [*rows, ref]]

    substeps = args.substeps
    runs = [closed_loop(tracking.replace(n_substeps=n)) for n in substeps]
    rows = [r for r, _ in runs]
    trajs = [t for _, t in runs]
    print("\ndigital / paper-tracking: NPFTC closed loop, 1 kHz control, step = physics substep [s]\n")
    blocks["digital closed loop"] = table(rows, "substep [s]")
    print(blocks["digital closed loop"])
    out["digital / closed loop"] = [dataclasses.asdict(r) for r in rows]

    finest = trajs[-1]
    print("\ndigital / paper-tracking: the finest run's commands replayed open loop\n")
    blocks["digital replay"], out["digital / open-loop replay"] = replay_table(
        tracking, commands(finest, tracking), substeps, rotors=False
    )
    print(blocks["digital replay"])

    # The same with the rotor speeds as plant states (50 ms rotors). NPFTC does not fly on them
    # (docs/realistic.md), so the commands are NSMPDC's, from its closed loop at the finest substep.
    lagging = tracking.replace(rotor=RotorDynamics(), n_substeps=substeps[-1])
    tr = simulate(NSMPDC(lagging.nominal, lagging.control_dt), lagging, seeds=0)
    if tr.reason[0]:
        raise RuntimeError(f"NSMPDC failed on 50 ms rotors ({tr.reason[0]}): nothing to replay")
    print("\ndigital + 50 ms rotors / paper-tracking: NSMPDC's commands replayed open loop\n")
    blocks["rotor replay"], out["rotors / open-loop replay"] = replay_table(
        lagging, commands(tr, lagging), substeps, rotors=True
    )
    print(blocks["rotor replay"])
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(out, indent=1))
        print(f"\nwrote {args.out}")
    if args.write_docs:
        write_blocks(DOCS / "integration.md", "integration_study", blocks)
    return blocks


if __name__ == "__main__":
    main()

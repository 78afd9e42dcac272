"""Actuator authority over the paper's disturbances and faults: the numbers in docs/actuators.md.

For every instant of the paper-tracking scenario (Section IV disturbances and fault schedule), it
computes the virtual inputs that exactly cancel the disturbance at level hover on the nominal
airframe, ``u = (m (g - d1), -Ix d2, -Iy d3, -Iz d4)``, divides out the active faults
(``u_cmd = (u - xi) / sigma``, eq. (4)), maps them to rotor thrusts through the inverse mixer and
reports the extreme thrusts each rotor must produce, against the rotor limits of each actuator
model.

    python -m eval.studies.actuator_authority
"""

from __future__ import annotations

import argparse

import numpy as np

from eval.studies import DOCS, write_blocks
from quad_ftc_gym import dynamics as D
from quad_ftc_gym.actuators import DEFAULT_MAX_ROTOR_SPEED
from quad_ftc_gym.disturbances import Disturbance
from quad_ftc_gym.faults import FaultSchedule
from quad_ftc_gym.params import QuadParams


def required_thrusts(params: QuadParams, schedule: FaultSchedule, t: np.ndarray) -> np.ndarray:
    """Rotor thrusts (len(t), 4) [N] that cancel the paper's disturbance at hover under ``schedule``."""
    p = params.pack()
    d = Disturbance.paper()(t)
    thrust = np.empty((t.size, 4))
    for k, tk in enumerate(t):
        u = np.array(
            [params.m * (params.g - d[0, k]), -params.Ix * d[1, k], -params.Iy * d[2, k], -params.Iz * d[3, k]]
        )
        st = schedule.state(float(tk))
        u_cmd = (u - st["xi"]) / st["sigma"]
        thrust[k] = params.bT * D.inverse_mixer(u_cmd, p)
    return thrust


def main(argv: list[str] | None = None) -> dict[str, str]:
    """Print the study; return its doc blocks (``--write-docs`` writes them into docs/actuators.md)."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--omega-max", type=float, default=DEFAULT_MAX_ROTOR_SPEED, help="rotor speed limit [rad/s]")
    parser.add_argument("--write-docs", action="store_true", help="write the table into docs/actuators.md")
    args = parser.parse_args(argv)
    params = QuadParams()
    t = np.arange(0.0, 35.0, 1e-3)
    t_max = params.bT * args.omega_max**2
    print(f"airframe: m={params.m} kg, l={params.l} m, I=({params.Ix}, {params.Iy}, {params.Iz}) kg m^2, "
          f"cD/bT={params.yaw_arm:g} m; hover {params.hover_rotor_speed:.0f} rad/s, {params.hover_thrust / 4:.2f} N per rotor")  # fmt: skip
    print(f"rotor limit {args.omega_max:.0f} rad/s -> |thrust| <= {t_max:.2f} N per rotor\n")
    table = [
        "| case | min rotor thrust [N] | max rotor thrust [N] | conventional rotors (T >= 0) | reversible, margin T_max / max abs(T) |",
        "|---|---|---|---|---|",
    ]
    for label, sched in (
        ("disturbance only", FaultSchedule.none()),
        ("disturbance + paper faults", FaultSchedule.paper()),
    ):
        thr = required_thrusts(params, sched, t)
        lo, hi = thr.min(), thr.max()
        conv = (
            "feasible" if lo >= 0 and hi <= t_max else "infeasible (needs negative thrust)" if lo < 0 else "infeasible"
        )
        table.append(f"| {label} | {lo:.2f} | {hi:.2f} | {conv} | {t_max / np.abs(thr).max():.2f} |")
    print("\n".join(table))
    print("\nyaw arm cD/bT needed for the yaw disturbance alone at hover with conventional rotors: "
          f"{params.Iz * 3.2 / params.hover_thrust:.2f} m (real propellers: 0.01-0.05 m)")  # fmt: skip
    blocks = {"rotor thrusts": "\n".join(table)}
    if args.write_docs:
        write_blocks(DOCS / "actuators.md", "actuator_authority", blocks)
    return blocks


if __name__ == "__main__":
    main()

"""Continuous-time reference of a closed loop: the controller inside the ODE, a stiff adaptive solver.

The ideal setting of the env holds each command over one step (zero-order hold). From large
initial errors the predefined-time laws ask for ~1e8 rad/s^2 at zero rate and relax within
micro-seconds, so a held command overshoots and no practical fixed step stands for continuous time
there (docs/integration.md). This module integrates ``qddot = f + b u(x, t) + d`` with the law
evaluated at every solver stage (and its adaptive laws as ODE states) by SciPy's LSODA, restarted
at every fault-window edge. It uses the same physics (``dynamics``) and the same compiled law as
the env and the fixed-step rollout; it is the yardstick those are checked against.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from quad_ftc_gym import dynamics as D
from quad_ftc_gym._cache import compiled_for, kernel
from quad_ftc_gym.batch import SimBatch
from quad_ftc_gym.scenarios import Scenario, make_scenario

__all__ = ["ContinuousTrajectory", "simulate_continuous"]

#: The adaptive laws' derivatives are read off one Euler step of this length [s] of the compiled
#: law: short enough that a projection bound only acts when the state is on it, long enough that
#: the difference keeps ~1e-9 relative precision.
PROBE = 1e-3


@dataclass
class ContinuousTrajectory:
    """States ``x`` (R, 8) and errors ``error`` (R, 4) on the grid ``t`` (R,)."""

    t: np.ndarray
    x: np.ndarray
    error: np.ndarray
    nfev: int


# The right-hand side's physics, compiled (the law is the controller's own kernel): few calls per
# evaluation, the same arithmetic as the env's (``dynamics``' scalar core).
@kernel()
def _ode_observe(t, y, ref_off, ref_sin, ref_step, obs):
    """The observation ``obs[0]`` (float64) of the true state ``y[:8]`` at ``t`` (Omega_t aside)."""
    for k in range(4):
        r, rd, rdd = D._signal3(ref_off, ref_sin, ref_step, 0, k, t)
        obs[0, D.O_Q + k] = y[k]
        obs[0, D.O_QD + k] = y[4 + k]
        obs[0, D.O_R + k] = r
        obs[0, D.O_RD + k] = rd
        obs[0, D.O_RDD + k] = rdd
        obs[0, D.O_E + k] = y[k] - r
        obs[0, D.O_ED + k] = y[4 + k] - rd
    obs[0, D.O_T] = t


@kernel()
def _ode_omega(u, p):
    """The law's virtual inputs ``u[0]`` as signed squared rotor speeds ``w`` (4-tuple) and Omega_t."""
    w = D._unmix(u[0, 0], u[0, 1], u[0, 2], u[0, 3], D._ptuple(p))
    return w, D._speeds(w)[1]


@kernel()
def _ode_derivative(t, y, w, omega_t, law_next, events, dist_off, dist_sin, p, probe):
    """``dy/dt``: the rates, eq. (1)'s accelerations under the faulty inputs of ``w`` and the
    disturbance at ``t``, and the law states' rates read off the probe step that took them from
    ``y[8:]`` to ``law_next``."""
    pt = D._ptuple(p)
    uf, _, _, _ = D._inputs(w, events, 0, t, t, pt)
    d = D._disturbance(dist_off, dist_sin, 0, t)
    acc = D._accel(y[1], y[2], y[4], y[5], y[6], y[7], uf, d, omega_t, pt)
    dy = np.empty(y.size)
    for k in range(4):
        dy[k] = y[4 + k]
        dy[4 + k] = acc[k]
    for k in range(law_next.size):
        dy[8 + k] = (law_next[k] - y[8 + k]) / probe
    return dy


def simulate_continuous(
    controller: Any,
    scenario: str | Scenario,
    *,
    seed: int = 0,
    options: Mapping[str, Any] | None = None,
    sample: float = 1e-4,
    rtol: float = 1e-8,
    horizon: float | None = None,
) -> ContinuousTrajectory:
    """Integrate ``scenario`` (ideal actuators) under ``controller``'s law in continuous time.

    ``controller`` must have a compiled ``law`` (e.g. NPFTC). The episode's draws (faults,
    disturbance, initial state) are those the env makes for ``seed`` and ``options``. Errors are
    returned on a grid of ``sample`` seconds.
    """
    from scipy.integrate import solve_ivp

    scen = make_scenario(scenario)
    if scen.actuator.limited:
        raise ValueError("simulate_continuous models ideal actuators; pass scenario.with_setting('ideal')")
    if controller.law is None:
        raise TypeError(f"{type(controller).__name__} has no compiled law to put inside the ODE")
    sim = SimBatch(1, scen)
    sim.reset_one(0, np.random.default_rng(seed), options)
    p = sim.plant[0]
    ref = (sim.ref_off, sim.ref_sin, sim.ref_step)  # the batch's arrays of one env (leading axis 1)
    exo = (sim.events, sim.dist_off, sim.dist_sin)
    controller.reset(1)
    params, state0 = controller.law_args()
    n_law = sum(arr.size for arr in state0)
    # The law's state lives in one buffer, as views shaped like its arrays: each call starts from the
    # ODE state's values and the law updates the views in place (Python glue was 90 % of each call).
    buf = np.empty(n_law)
    cuts = np.cumsum([0] + [arr.size for arr in state0])
    views = [buf[lo:hi].reshape(arr.shape) for lo, hi, arr in zip(cuts, cuts[1:], state0)]
    obs = np.zeros((1, D.OBS_DIM))
    u = np.zeros((1, 4))
    s = np.zeros((1, 4))
    law_args = (obs, *params, *views, PROBE, controller.adapt, u, s)
    # The law and the inverse mixer always get these same arrays: call their compiled functions
    # past the dispatcher, which types every argument (about half of a right-hand side's time in
    # these two calls). The calls that take the solver's y keep it.
    law = compiled_for(controller.law, *law_args) if hasattr(controller.law, "compile") else controller.law
    omega = compiled_for(_ode_omega, u, p)

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        _ode_observe(t, y, *ref, obs)
        omega_t = 0.0
        for _ in range(2):  # Omega_t of the command itself (it only enters through I_r, tiny)
            obs[0, D.O_OMEGA_T] = omega_t
            buf[:] = y[8:]
            law(*law_args)
            w, omega_t = omega(u, p)
        return _ode_derivative(t, y, w, omega_t, buf, *exo, p, PROBE)

    episode = sim.scenarios[0]  # reset options may have switched the scenario
    if episode.actuator.limited:
        raise ValueError("simulate_continuous models ideal actuators; the episode's scenario has limited ones")
    if episode.setting.delay:  # the scenario's own, or one from the reset options
        raise ValueError(
            f"simulate_continuous has no command delay (the law acts inside the ODE), but the episode has "
            f"delay={episode.setting.delay}; use rollout.simulate for delayed commands"
        )
    t_end = episode.horizon if horizon is None else horizon
    edges = sorted({0.0, t_end, *(e for ev in sim.schedules[0].events for e in (ev.t_on, ev.t_off) if 0 < e < t_end)})
    grid = np.arange(0.0, t_end + 0.5 * sample, sample)
    y = np.concatenate([sim.x[0], *(arr.ravel() for arr in state0)])
    xs = np.empty((grid.size, 8))
    nfev = 0
    for lo, hi in itertools.pairwise(edges):
        inside = (grid >= lo) & ((grid < hi) | (hi == edges[-1]))
        t_eval = grid[inside]
        if t_eval.size == 0 or t_eval[-1] < hi:
            t_eval = np.append(t_eval, hi)  # always end on the edge: the next piece starts there
        sol = solve_ivp(rhs, (lo, hi), y, method="LSODA", t_eval=t_eval, rtol=rtol, atol=rtol * 1e-3)
        if sol.status != 0:
            raise RuntimeError(f"continuous simulation failed on [{lo}, {hi}] s: {sol.message}")
        xs[inside] = sol.y[:8, : inside.sum()].T
        y = sol.y[:, -1]
        nfev += sol.nfev
    r_val = np.stack([D.eval_signal(ref[0][0], ref[1][0], ref[2][0], t)[:, 0] for t in grid])
    return ContinuousTrajectory(grid, xs, xs[:, :4] - r_val, nfev)

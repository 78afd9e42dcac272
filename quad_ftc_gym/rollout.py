"""Closed-loop episodes of a fixed controller, compiled end to end when the controller allows it.

:func:`simulate` runs a batch of episodes of one scenario under one controller and records the
observations and ``info`` rows on a grid. A controller with a compiled law (``Controller.law``,
e.g. :class:`~quad_ftc_gym.controllers.NPFTC`) runs inside one numba loop together with the env
kernel: no Python per step, which is what makes the ideal setting (10 us steps, millions per
episode) and Monte Carlo sweeps affordable. Any other policy runs through the same env kernel with
a Python loop. Both paths give the same numbers (tests/test_rollout.py).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from tqdm.auto import tqdm

from quad_ftc_gym import dynamics as D
from quad_ftc_gym._borrow import borrowed
from quad_ftc_gym._cache import kernel, specialize
from quad_ftc_gym._checks import is_whole
from quad_ftc_gym.batch import SimBatch
from quad_ftc_gym.controllers import COMPILED_LAWS, compiled_law_name
from quad_ftc_gym.scenarios import Scenario, make_scenario

__all__ = ["Trajectory", "closed_loop", "simulate"]


@dataclass
class Trajectory:
    """Recorded episodes on times ``t`` (R,): what the policy saw, ``obs`` (N, R, 30) float32, and
    what was true, ``state`` (N, R, 8) and ``tracking`` (N, R, 8: e, edot) in float64, apart, so
    that every metric reads the true state even where the observation is a measurement
    (``error`` is the true tracking error). ``info`` (N, R, 31); ``info[:, 0]`` (the reset row) is zero. ``end_step`` (N,) is the number of control steps each
    episode ran (up to its own scenario's horizon; ``scenarios`` lists each episode's, ``scenario``
    is the batch's base), ``reason`` (N,) its termination reason ("" for the time limit). Samples
    after an episode's end repeat its last observation.
    """

    t: np.ndarray
    obs: np.ndarray
    state: np.ndarray
    tracking: np.ndarray
    info: np.ndarray
    end_step: np.ndarray
    reason: list[str]
    scenario: Scenario
    schedules: list[Any]
    dt: float
    scenarios: list[Scenario]

    @property
    def error(self) -> np.ndarray:
        """True tracking errors e = q - r (N, R, 4), float64 (not the observation's)."""
        return self.tracking[:, :, :4]

    def _per_step(self, columns: slice | int) -> np.ndarray:
        """A copy of the info ``columns`` whose reset row, which has no step, holds the first step's."""
        out = self.info[:, :, columns].copy()
        if out.shape[1] > 1:
            out[:, 0] = out[:, 1]
        return out

    @property
    def saturated(self) -> np.ndarray:
        """Rotor-limit flags (N, R) of each sample's step (the reset row holds the first step's)."""
        return self._per_step(D.I_SAT)

    @property
    def u_applied(self) -> np.ndarray:
        """Applied inputs (N, R, 4), a copy; the reset row, which has none, holds the first step's
        (so ``metrics.control_energy`` integrates over the whole grid)."""
        return self._per_step(slice(D.I_UAPP, D.I_UAPP + 4))


_LAW: Any = None  # the compiled law: bound in each copy of the loop (closed_loop)
_ADVANCE: Any = None  # dynamics.advance or advance_parallel: bound likewise


class Recording(NamedTuple):
    """What the compiled loop records on its grid (row 0: the reset)."""

    obs: np.ndarray  # (N, R, 30) float32 observations
    x: np.ndarray  # (N, R, 8) true states
    e: np.ndarray  # (N, R, 8) true (e, edot)
    info: np.ndarray  # (N, R, 31) info rows
    end_step: np.ndarray  # (N,) int64 control steps each episode ran
    end_reason: np.ndarray  # (N,) int8 its termination reason


class LawCall(NamedTuple):
    """The law and the action map between it and the env, apart from the law's own bundles."""

    adapt: bool
    center: np.ndarray  # (4,) action-map centre
    half: np.ndarray  # (4,) action-map half range
    u: np.ndarray  # (N, 4) the law's virtual inputs
    s: np.ndarray  # (N, 4) its sliding variables


@kernel(inline="always")
def _record(r, out, st, rec):
    """Row ``r`` of the recording: the observation, the true state and the true (e, edot)."""
    for i in range(st.x.shape[0]):
        for j in range(out.obs.shape[1]):
            rec.obs[i, r, j] = out.obs[i, j]
        for j in range(8):
            rec.x[i, r, j] = st.x[i, j]
            rec.e[i, r, j] = st.ebuf[i, j]


def _closed_loop(n_steps, rec_every, dt, nsub, ep, st, out, actions, active, call, law_params, law_state, rec):
    """Template of the compiled loop: law ``_LAW``, env kernel, recording, for ``n_steps``.

    Called once per ``simulate`` with bundles (``dynamics.Episode``, ``SimState``, ``StepOut``,
    :class:`LawCall`, the law's own params and state, :class:`Recording`): a named tuple costs
    about 2 us to pass in, once per run, against a flat list of 38 same-typed arrays.
    """
    # The law and the env kernel take the arrays without reference counts (quad_ftc_gym._borrow):
    # counting them cost each control period a few hundred ns.
    ep, st, out, actions, active, call, law_params, law_state = borrowed(
        (ep, st, out, actions, active, call, law_params, law_state)
    )
    n = st.x.shape[0]
    _record(0, out, st, rec)
    r = 1
    for k in range(n_steps):
        _LAW(out.obs, law_params, law_state, dt, call.adapt, call.u, call.s)
        for i in range(n):
            for ch in range(4):
                actions[i, ch] = (call.u[i, ch] - call.center[ch]) / call.half[ch]
        if _ADVANCE(ep, st, out, actions, active, dt, nsub) < 0:
            # A command that is not finite (the law blew up) stepped nothing: its episode ends
            # here, with the reason, after k steps; the others take this period's step.
            for i in range(n):
                if active[i] and out.reason[i] == D.R_BAD_ACTION:
                    active[i] = False
                    rec.end_step[i] = k
                    rec.end_reason[i] = D.R_BAD_ACTION
            _ADVANCE(ep, st, out, actions, active, dt, nsub)
        for i in range(n):
            if active[i] and (out.terminated[i] or out.truncated[i]):  # as the kernel decided
                active[i] = False
                rec.end_step[i] = k + 1
                rec.end_reason[i] = out.reason[i]
        if (k + 1) % rec_every == 0:
            _record(r, out, st, rec)
            for i in range(n):
                for j in range(rec.info.shape[2]):  # the info columns (not a measuring batch's truth)
                    rec.info[i, r, j] = out.info[i, j]
            r += 1
        if not active.any():
            for rr in range(r, rec.obs.shape[1]):
                _record(rr, out, st, rec)
            break


@functools.cache
def closed_loop(name: str, parallel: bool = False) -> Any:
    """The compiled closed loop of the law ``COMPILED_LAWS[name]`` with the serial env kernel, or
    the parallel one: one kernel (and one set of cache files) per law and kernel, so the loop
    calls its law directly, no law number exists, and a loop links only the env kernel it runs."""
    if name not in COMPILED_LAWS:
        raise ValueError(f"unknown compiled law {name!r}; the compiled laws are {sorted(COMPILED_LAWS)}")
    step = D.advance_parallel if parallel else D.advance
    copy = f"_closed_loop_{name}_parallel" if parallel else f"_closed_loop_{name}"
    return kernel()(specialize(_closed_loop, copy, _LAW=COMPILED_LAWS[name], _ADVANCE=step))


def simulate(
    controller: Any,
    scenario: str | Scenario,
    *,
    seeds: Sequence[int] | int = 0,
    options: Mapping[str, Any] | Sequence[Mapping[str, Any]] | None = None,
    record_every: int = 1,
    setting: str | None = None,
    progress: bool = False,
    policy: Callable[[np.ndarray], np.ndarray] | None = None,
) -> Trajectory:
    """Run one episode per seed of ``scenario`` under ``controller`` and record it.

    Parameters
    ----------
    controller
        A :class:`~quad_ftc_gym.controllers.Controller`. The shipped controllers' compiled laws run
        inside the compiled loop; any other controller's ``act`` is called every step.
    scenario
        A scenario or its name (``setting`` switches it to "digital" or "ideal").
    seeds
        One seed per episode (or one int for a single episode).
    options
        Reset options for every episode, or one mapping per episode.
    record_every
        Record every this many control steps (plus the initial observation).
    progress
        Show a progress bar (Python path only; the compiled path runs in one call).

    An episode whose command is not finite (a law or policy that blew up) ends before that step,
    with reason ``"non_finite_action"``; the batch's other episodes go on as they would alone.
    """
    scen = make_scenario(scenario, setting)
    seed_list = [seeds] if isinstance(seeds, (int, np.integer)) else list(seeds)
    n = len(seed_list)
    opts_list = (
        [dict(options or {})] * n if options is None or isinstance(options, Mapping) else [dict(o) for o in options]
    )
    if n == 0 or not all(is_whole(sd, 0) for sd in seed_list):
        raise ValueError(f"seeds must be one or more whole numbers >= 0 (one per episode), got {seeds!r}")
    if len(opts_list) != n:
        raise ValueError(f"got {len(opts_list)} option sets for {n} seeds")
    if not is_whole(record_every):
        raise ValueError(f"record_every must be a whole number >= 1 (control steps), got {record_every!r}")
    sim = SimBatch(n, scen)  # multi-core kernel from 64 episodes
    for i, (sd, op) in enumerate(zip(seed_list, opts_list)):
        sim.reset_one(i, np.random.default_rng(sd), op)
    n_steps = int(sim.max_steps.max())
    n_rec = n_steps // record_every + 1
    rec_obs = np.zeros((n, n_rec, D.OBS_DIM), dtype=np.float32)
    rec_x = np.zeros((n, n_rec, 8))
    rec_e = np.zeros((n, n_rec, 8))  # e, edot: ebuf's first 8 columns
    rec_info = np.zeros((n, n_rec, D.INFO_DIM))
    end_step = np.full(n, n_steps, dtype=np.int64)
    end_reason = np.zeros(n, dtype=np.int8)
    controller.reset(n)
    law = compiled_law_name(controller) if policy is None else None
    if law is not None:
        call = LawCall(
            adapt=bool(controller.adapt), center=np.asarray(controller.action_map.center, dtype=np.float64),
            half=np.asarray(controller.action_map.half, dtype=np.float64), u=np.zeros((n, 4)), s=np.zeros((n, 4)),
        )  # fmt: skip
        rec = Recording(obs=rec_obs, x=rec_x, e=rec_e, info=rec_info, end_step=end_step, end_reason=end_reason)
        law_params, law_state = controller.law_args()
        closed_loop(law, sim.parallel)(
            n_steps, record_every, sim.dt, sim.nsub, sim.episode(), sim.sim_state(), sim.step_out(),
            sim.actions, sim.active, call, law_params, law_state, rec,
        )  # fmt: skip
    else:
        act = policy if policy is not None else controller.act

        def record(rows: slice) -> None:
            rec_obs[:, rows] = sim.obs[:, None]
            rec_x[:, rows] = sim.x[:, None]
            rec_e[:, rows] = sim.ebuf[:, None, :8]

        record(slice(0, 1))
        r = 1
        for k in tqdm(range(n_steps), disable=not progress, desc=f"{scen.id}", unit="step", mininterval=0.5):
            a = act(sim.obs.view())  # a view: a policy cannot change the flags or shape of the batch's own
            single = n == 1 and np.ndim(a) == 1  # a policy of one env's (4,)
            if not sim.step(a, refuse=False, single=single):
                # As in the compiled loop: the kernel refused a command that is not finite and stepped
                # nothing; those episodes end here, after k steps, and the others take this step.
                bad = sim.active & (sim.reason == D.R_BAD_ACTION)
                end_step[bad] = k
                end_reason[bad] = D.R_BAD_ACTION
                sim.active[bad] = False
                sim.step(a, single=single)
            ended = sim.active & (sim.terminated | sim.truncated)  # as the kernel decided
            if ended.any():
                end_step[ended] = k + 1
                end_reason[ended] = sim.reason[ended]
                sim.active[ended] = False
            if (k + 1) % record_every == 0:
                record(slice(r, r + 1))
                rec_info[:, r] = sim.info[:, : D.INFO_DIM]
                r += 1
            if not sim.active.any():
                record(slice(r, None))
                break
    t = np.arange(n_rec) * record_every * sim.dt
    return Trajectory(
        t, rec_obs, rec_x, rec_e, rec_info, end_step, [D.REASONS[int(c)] for c in end_reason], scen, list(sim.schedules), sim.dt,
        list(sim.scenarios),
    )  # fmt: skip

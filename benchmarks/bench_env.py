"""Speed of ``QuadAttitudeFault-v0``: single env, native vector env, the bare physics kernel and
the residual env beside what it is made of.

Prints a Markdown table (with the issue's targets and a pass/fail column) and writes the numbers,
the config and the machine to JSON. Run by hand, never from the test suite::

    .venv/bin/python benchmarks/bench_env.py            # ~3 min on a quiet machine, at most ~5 min
    .venv/bin/python benchmarks/bench_env.py --quick    # a smoke run: ~15 s, and ~30 s of residual cases
    .venv/bin/python benchmarks/bench_env.py --out runs/benchmarks/mine.json
    .venv/bin/python benchmarks/bench_env.py --only residual   # ~30 s: the groups named (see --help)

What is timed (every loop warms up first, so numba compilation is never timed; each number is the
best of ``--repeats`` repeats of about ``--repeat-time`` seconds, and the cases take turns, repeat
r of every case before repeat r + 1, so that differences between cases are fair):

* ``env``: one env through ``gym.make`` (with the wrappers it adds), constant zero float32
  actions, ``reset()`` whenever an episode ends. Pendulum-v1 and CartPole-v1 go through the same
  loop as a yardstick (CartPole's zero action, "push left", ends an episode every ~10 steps).
* ``vector``: ``gym.make_vec(..., num_envs=N)`` (Gymnasium's next-step autoreset), zero actions,
  in calibrated repeats like every other case (``gym.make_vec``), and at the target size with one
  substep also over whole episodes (``gym.make_vec, whole episodes``): each repeat is
  ``--episode-cycles`` full zero-action cycles (2191 steps + the call that resets every sub-env:
  4384 calls), so the reset waves count at their real frequency. The issue's vector target is
  judged on the whole-episode case; the short repeats of the other at 4096 envs fall between waves.
* ``kernel``: ``dynamics.step_batch`` / ``step_batch_parallel`` called directly on a
  :class:`~quad_ftc_gym.batch.SimBatch`'s arrays; the state is restored every
  ``RESTART_EVERY`` calls so it never leaves the flight envelope (zero actions hit the ground at
  step 2191). ``simbatch`` is the same through ``SimBatch.step``.
* ``dispatch``: the kernel with every env inactive: the cost of calling it at all.
* ``reset``: ``reset(seed=...)`` of the vector env (one ``SimBatch.reset_one`` per sub-env).
* ``residual``: the training setting (``random-faults``, digital, one substep) at ``--residual-envs``
  envs, side by side: (a) the vector env in same-step mode, which the residual env wraps, zero
  actions; (b) ``ResidualVectorEnv`` with zero residuals on each base of ``--residual-bases``, its
  compiled agent step and its Python loop (``compiled=False``); (c) ``rollout``'s compiled closed
  loop of the same base on a ``SimBatch`` (the ceiling: the law and the env kernel, nothing else;
  the batch and the law's state are put back every ``RESTART_EVERY`` periods). A residual call is
  an agent step of ``agent_period`` control periods; every rate is in control steps (env-steps/s).

The machine is shared, so each repeat also measures the cores other processes kept busy
(``/proc/stat``, column "other load"); a disturbed repeat is redone while
``--max-retry-time`` lasts (once the machine is quiet again), and the run warns about any
that remain.

Rates: ``env-steps/s = N * calls/s``; ``RK4 substeps/s = env-steps/s * n_substeps``. A call that
resets sub-envs steps none of them but counts as a call of every sub-env (as in Gymnasium).
docs/benchmarks.md has the numbers of one run and where the time goes.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as dt
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numba
import numpy as np

import quad_ftc_gym
from quad_ftc_gym import dynamics as D
from quad_ftc_gym import rollout
from quad_ftc_gym.batch import PARALLEL_THRESHOLD, SimBatch
from quad_ftc_gym.controllers import BASES, COMPILED_LAWS, CompiledController, compiled_law_name
from quad_ftc_gym.envs import QuadAttitudeFaultVectorEnv
from quad_ftc_gym.envs.learn import LearnVectorEnv
from quad_ftc_gym.residual import DEFAULT_AGENT_PERIOD, ResidualVectorEnv
from quad_ftc_gym.scenarios import DIGITAL_SUBSTEPS

ENV_ID = "QuadAttitudeFault-v0"
REPO = Path(__file__).resolve().parents[1]
#: Kernel loops put the initial state back after this many calls (zero actions crash at step 2191).
RESTART_EVERY = 500

#: Cores kept busy by other processes during a repeat above which the repeat is redone (or warned about).
NOISY_LOAD = 0.25
#: Shortest repeat [s] whose load is estimated (/proc/stat counts 10 ms ticks).
MIN_LOAD_WINDOW = 0.15
#: How often to look whether the machine is quiet again before redoing a disturbed repeat [s].
QUIET_POLL = 0.5
#: Disturbed repeats redone per case, at most (then the case keeps what it got and is flagged).
MAX_REDO = 10
#: A loop that makes ``calls`` calls and returns (elapsed seconds, episodes ended or None if not counted).
Runner = Callable[[int], tuple[float, int | None]]


@dataclass(frozen=True)
class Config:
    """What to run and for how long."""

    scenario: str = "paper-tracking"
    """Scenario of every QuadAttitudeFault case (the default setting: 10 RK4 substeps, 1 kHz)."""
    substeps: tuple[int, ...] = (10, 1)
    """Physics substeps per env step to benchmark (10 is the default setting)."""
    vec_sizes: tuple[int, ...] = (1, 64, 1024, 4096)
    """Numbers of envs of the vector-env cases."""
    kernel_sizes: tuple[int, ...] = (1, 64, 4096)
    """Batch sizes of the bare-kernel cases (serial and parallel kernel each)."""
    overhead_substeps: tuple[int, ...] = (1, 10, 100)
    """Substeps of the N=1 serial-kernel cases that separate per-call from per-substep cost."""
    yardsticks: tuple[str, ...] = ("Pendulum-v1", "CartPole-v1")
    """Gymnasium envs timed with the same single-env loop."""
    repeats: int = 5
    """Timed repeats per case; the best is reported (the median goes to the JSON too)."""
    repeat_time: float = 0.3
    """Target duration of one timed repeat [s]; the number of calls is calibrated to it."""
    seed: int = 0
    """Seed of every reset."""
    max_retry_time: float = 90.0
    """Seconds the run may spend redoing repeats other processes disturbed (0: never redo)."""
    target_single: float = 50_000.0
    """Speed target: single env steps/s with 10 RK4 substeps per step."""
    target_vector: float = 5_000_000.0
    """Speed target: vector env env-steps/s at 4096 envs with one substep."""
    target_vector_envs: int = 4096
    """Number of envs of the vector target."""
    target_realistic_single: float = 80_000.0
    """Speed target: realistic single env steps/s with 10 RK4 substeps per step."""
    target_realistic_vector: float = 4_000_000.0
    """Speed target: realistic vector env env-steps/s at 4096 envs with one substep (whole episodes)."""
    episode_cycles: int = 2
    """Zero-action episode cycles (episode + the resetting call) per repeat of the whole-episode case."""
    residual_scenario: str = "random-faults"
    """Scenario of the residual cases (training's: digital setting, one substep)."""
    residual_envs: int = 1024
    """Number of envs of the residual cases."""
    residual_bases: tuple[str, ...] = ("none", "pid", "npftc", "indi")
    """Base controllers of the residual cases (``none``: no closed loop to compare with)."""
    agent_period: int = DEFAULT_AGENT_PERIOD
    """Control periods per agent step of the residual env."""
    only: tuple[str, ...] | None = None
    """Groups of cases to run (keys of ``GROUPS``); None: all."""
    out: str | None = None
    """JSON output path; default ``runs/benchmarks/<timestamp>.json`` in the repository."""

    @classmethod
    def quick(cls, **changes: Any) -> Config:
        """A short smoke run: two repeats of 0.05 s (whole-episode case: one cycle), nothing redone."""
        quick = cls(repeats=2, repeat_time=0.05, max_retry_time=0.0, episode_cycles=1)
        return dataclasses.replace(quick, **changes)


@dataclass
class Result:
    """Timing of one case."""

    group: str
    case: str
    n_envs: int
    n_substeps: int | None
    calls: int
    """Calls per timed repeat."""
    periods: int = 1
    """Control periods per call (an agent step of the residual env: its agent period)."""
    times: list[float] = field(default_factory=list)
    """Seconds of each timed repeat."""
    episode_ends: int | None = None
    """Episodes ended (and reset) in the best repeat; vector cases: sub-env autoresets done in it;
    kernel cases: envs out of the envelope; None: not counted."""
    target: float | None = None
    """Required env-steps/s, if the issue sets one for this case."""
    other_load: list[float | None] = field(default_factory=list)
    """Cores kept busy by other processes during each kept repeat (0 on a quiet machine)."""
    redone: int = 0
    """Repeats thrown away and redone because other processes disturbed them."""
    case_load: float | None = None
    """Cores kept busy by other processes over all timed repeats of the run."""

    @property
    def calls_per_s(self) -> float:
        return self.calls / min(self.times)

    @property
    def env_steps_per_s(self) -> float:
        return self.calls_per_s * self.n_envs * self.periods

    @property
    def substeps_per_s(self) -> float | None:
        return None if self.n_substeps is None else self.env_steps_per_s * self.n_substeps

    @property
    def us_per_call(self) -> float:
        return 1e6 / self.calls_per_s

    @property
    def max_other_load(self) -> float | None:
        """The worst kept repeat, or the whole run when the repeats are too short to tell."""
        loads = [v for v in self.other_load if v is not None]
        return max(loads) if loads else self.case_load

    @property
    def passed(self) -> bool | None:
        return None if self.target is None else self.env_steps_per_s >= self.target

    def to_dict(self) -> dict[str, Any]:
        return {
            **dataclasses.asdict(self),
            "median_time": statistics.median(self.times),
            "calls_per_s": self.calls_per_s,
            "env_steps_per_s": self.env_steps_per_s,
            "rk4_substeps_per_s": self.substeps_per_s,
            "us_per_call": self.us_per_call,
            "passed": self.passed,
        }


# ---------------------------------------------------------------------------------------------
# Timing
# ---------------------------------------------------------------------------------------------
def cpu_seconds() -> tuple[float, float] | None:
    """(busy CPU seconds of the whole machine, CPU seconds of this process), or None off Linux.

    Busy is user + nice + system + irq + softirq + steal of ``/proc/stat``, in clock ticks (10 ms).
    """
    try:
        with open("/proc/stat") as fh:
            f = [int(v) for v in fh.readline().split()[1:9]]
    except OSError:
        return None
    t = os.times()
    return (f[0] + f[1] + f[2] + f[5] + f[6] + f[7]) / os.sysconf("SC_CLK_TCK"), t.user + t.system


def timed(run: Runner, calls: int) -> tuple[float, int | None, float | None]:
    """``run(calls)`` and the cores other processes kept busy meanwhile (the measurement's noise).

    The load is None off Linux and for runs shorter than ``MIN_LOAD_WINDOW`` (too few clock ticks).
    """
    before = cpu_seconds()
    elapsed, ends = run(calls)
    after = cpu_seconds()
    if before is None or after is None or elapsed < MIN_LOAD_WINDOW:
        return elapsed, ends, None
    other = (after[0] - before[0]) - (after[1] - before[1])
    return elapsed, ends, max(0.0, other / elapsed)


@dataclass
class RetryBudget:
    """Seconds the whole run may still spend redoing repeats that other processes disturbed."""

    seconds: float
    used: float = 0.0

    @property
    def left(self) -> float:
        return self.seconds - self.used


def wait_for_quiet(budget: RetryBudget) -> None:
    """Sleep until other processes use at most ``NOISY_LOAD`` cores (or the budget is spent)."""
    while budget.left > 0:
        before = cpu_seconds()
        time.sleep(QUIET_POLL)
        after = cpu_seconds()
        budget.used += QUIET_POLL
        if before is None or after is None:
            return
        if (after[0] - before[0]) - (after[1] - before[1]) <= NOISY_LOAD * QUIET_POLL:
            return


@dataclass
class Case:
    """One timed loop and how the table names it."""

    group: str
    case: str
    n_envs: int
    n_substeps: int | None
    run: Runner
    target: float | None = None
    calls: int | None = None
    """Fixed calls per repeat (the runner is warm already); None: calibrated to ``--repeat-time``."""
    periods: int = 1
    """Control periods per call."""


def calibrate(run: Runner, repeat_time: float) -> int:
    """Warm ``run`` up (numba compiles or loads its cache here, untimed); calls that last ``repeat_time``."""
    run(2)
    calls = 4
    while True:
        elapsed, _ = run(calls)
        if elapsed >= repeat_time / 5:
            break
        calls *= 4
    return max(1, round(calls * repeat_time / elapsed))


def measure(cases: list[Case], cfg: Config, budget: RetryBudget) -> list[Result]:
    """Calibrate every case, then time them in turns: repeat r of every case before repeat r + 1.

    Taking turns means that a slow spell of the machine hits all cases alike, so differences
    between cases (the layer costs) are not skewed by when each case ran. A repeat during which
    other processes kept more than ``NOISY_LOAD`` cores busy is redone (at most ``MAX_REDO``
    times per case) once the machine is quiet again, while ``budget`` lasts.
    """
    results = []
    for i, c in enumerate(cases):
        calls = c.calls if c.calls is not None else calibrate(c.run, cfg.repeat_time)
        results.append(Result(c.group, c.case, c.n_envs, c.n_substeps, calls, c.periods, target=c.target))
        print(f"  calibrated {i + 1:2d}/{len(cases)}: {c.group} {c.case} N={c.n_envs} substeps={c.n_substeps}")
    ends: list[list[int | None]] = [[] for _ in cases]
    before, t0 = cpu_seconds(), time.perf_counter()
    for rep in range(cfg.repeats):
        for c, res, n_ends in zip(cases, results, ends):
            while True:
                elapsed, n_end, busy = timed(c.run, res.calls)
                if busy is not None and busy > NOISY_LOAD and res.redone < MAX_REDO and budget.left > 0:
                    res.redone += 1
                    budget.used += elapsed
                    wait_for_quiet(budget)
                    continue
                res.times.append(elapsed)
                res.other_load.append(busy)
                n_ends.append(n_end)
                break
        print(f"  repeat {rep + 1}/{cfg.repeats} done")
    after, wall = cpu_seconds(), time.perf_counter() - t0
    load = None
    if before is not None and after is not None:
        load = max(0.0, ((after[0] - before[0]) - (after[1] - before[1])) / wall)
    for res, n_ends in zip(results, ends):
        res.episode_ends = n_ends[res.times.index(min(res.times))]
        res.case_load = load
    return results


def zero_action(space: gym.Space) -> Any:
    """A constant action: zeros of the Box's dtype, or 0 of a Discrete space."""
    if isinstance(space, gym.spaces.Discrete):
        return int(space.start)
    assert isinstance(space, gym.spaces.Box), f"no zero action for {space}"
    return np.zeros(space.shape, dtype=space.dtype)


def single_env_runner(env: gym.Env, seed: int) -> Runner:
    """Step ``env`` with a constant zero action, resetting when an episode ends."""
    action = zero_action(env.action_space)
    env.reset(seed=seed)

    def run(calls: int) -> tuple[float, int | None]:
        ends = 0
        t0 = time.perf_counter()
        for _ in range(calls):
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()
                ends += 1
        return time.perf_counter() - t0, ends

    return run


def zero_action_cycle(cfg: Config, n_substeps: int, setting: str = "digital") -> int:
    """Calls of one zero-action episode cycle of the vector env: the episode's steps + the resetting call."""
    envs = gym.make_vec(ENV_ID, num_envs=1, scenario=scenario(cfg, n_substeps, setting))
    actions = np.zeros(envs.action_space.shape, dtype=np.float32)
    envs.reset(seed=cfg.seed)
    steps = 1
    while True:
        _, _, terminated, truncated, _ = envs.step(actions)
        if terminated[0] or truncated[0]:
            envs.close()
            return steps + 1
        steps += 1


def vector_env_runner(envs: gym.vector.VectorEnv, seed: int, cycle: int) -> Runner:
    """Step a vector env with zero actions; it resets ended sub-envs itself (next-step autoreset).

    Counts the sub-envs that reset, once per block of at most ``cycle`` calls (so nothing per
    call): a sub-env reset in a block iff its step counter is not ``calls`` higher at the block's
    end, which is exact while no episode is shorter than ``cycle - 1`` steps (zero actions:
    every episode lasts ``cycle - 1``).
    """
    actions = np.zeros(envs.action_space.shape, dtype=np.float32)
    envs.reset(seed=seed)
    steps = envs.unwrapped._sim.steps  # SimBatch's counters, updated in place

    def run(calls: int) -> tuple[float, int | None]:
        done, ends = 0, 0
        t0 = time.perf_counter()
        while done < calls:
            block = min(cycle, calls - done)
            before = steps + block
            for _ in range(block):
                envs.step(actions)
            ends += int(np.count_nonzero(steps != before))
            done += block
        return time.perf_counter() - t0, ends

    return run


def scenario(cfg: Config, n_substeps: int, setting: str = "digital") -> quad_ftc_gym.Scenario:
    """The benchmark scenario in ``setting`` with ``n_substeps`` physics substeps per env step."""
    return quad_ftc_gym.make_scenario(cfg.scenario, setting).replace(n_substeps=n_substeps)


def make_sim(cfg: Config, n_envs: int, n_substeps: int, parallel: bool | None, setting: str = "digital") -> SimBatch:
    """A batch of ``n_envs`` episodes of the scenario with ``n_substeps``, every episode reset.

    ``parallel=None`` lets ``SimBatch`` choose the kernel, as the envs do.
    """
    sim = SimBatch(n_envs, scenario(cfg, n_substeps, setting), parallel=parallel)
    rng = np.random.default_rng(cfg.seed)
    for i in range(n_envs):
        sim.reset_one(i, rng)
    return sim


def restarting_runner(sim: SimBatch, call: Callable[[], object]) -> Runner:
    """Time ``call()`` repeatedly, restoring ``sim``'s state every RESTART_EVERY calls (so the
    episodes never end by falling); counts the terminations seen before each restore."""
    x0, steps0 = sim.x.copy(), sim.steps.copy()

    def run(calls: int) -> tuple[float, int | None]:
        done, ends = 0, 0
        t0 = time.perf_counter()
        while done < calls:
            block = min(RESTART_EVERY, calls - done)
            for _ in range(block):
                call()
            ends += int(np.count_nonzero(sim.reason))
            sim.x[:] = x0
            sim.steps[:] = steps0
            done += block
        return time.perf_counter() - t0, ends

    return run


def kernel_runner(sim: SimBatch, parallel: bool, active: bool = True) -> Runner:
    """Call the compiled step kernel directly on ``sim``'s arrays (no Python around it).

    ``active=False`` marks every env inactive: the kernel only dispatches and loops, which
    isolates the cost of calling it (argument unboxing; thread start and join when parallel).
    """
    kernel = D.step_batch_parallel if parallel else D.step_batch
    mask = sim.active if active else np.zeros(sim.n, dtype=np.bool_)
    args = (*sim.sim_state(), sim.actions, mask, *sim.episode(), sim.dt, sim.nsub, *sim.step_out())

    return restarting_runner(sim, lambda: kernel(*args))


def simbatch_runner(sim: SimBatch) -> Runner:
    """``SimBatch.step`` with zero float32 actions (the layer both envs call)."""
    actions = np.zeros((sim.n, 4), dtype=np.float32)

    return restarting_runner(sim, lambda: sim.step(actions))


def vector_reset_runner(envs: gym.vector.VectorEnv, seed: int) -> Runner:
    """``reset(seed=...)`` of every sub-env."""

    def run(calls: int) -> tuple[float, int | None]:
        t0 = time.perf_counter()
        for _ in range(calls):
            envs.reset(seed=seed)
        return time.perf_counter() - t0, None

    return run


# ---------------------------------------------------------------------------------------------
# The floor: what the kernel's calls into libm (and its Gaussian draws) cost on their own
# ---------------------------------------------------------------------------------------------
def _floor_env(i, steps, x, sens, rng, cfg, dist_off, dist_sin, ref_off, ref_sin, ref_step, dt, cycle, measured, out):  # fmt: skip
    """The calls into libm that one env step with one RK4 substep makes, with the same arguments,
    and nothing else: the disturbance at the substep's midpoint and end (its start is cached from
    the step before), ``cos(phi) cos(theta)`` at each of the four RK4 stages, the reference and its
    derivatives at the step's end; with ``measured``, also the measurement (its Gaussian draws).
    The package's own inlined functions make the calls. The env's step counter wraps at ``cycle``,
    so its time runs over the benchmark's zero-action episode as in the whole-episode case."""
    t1 = (steps[i] + 1) * dt
    dm = D._disturbance(dist_off, dist_sin, i, steps[i] * dt + 0.5 * dt)
    d1 = D._disturbance(dist_off, dist_sin, i, t1)
    acc = dm[0] + dm[1] + dm[2] + dm[3] + d1[0] + d1[1] + d1[2] + d1[3]
    for s in range(4):  # four stage angles (distinct, as the stages' are; s = 0 is the state's own)
        acc += math.cos(x[i, 1] + s * 1e-6) * math.cos(x[i, 2] - s * 1e-6)
    for ch in range(4):
        r, rd, rdd = D._signal3(ref_off, ref_sin, ref_step, i, ch, t1)
        acc += r + rd + rdd
    if measured:
        e = D._measure(x, i, steps[i] + 1, sens, rng, cfg)
        acc += e[0] + e[1] + e[2] + e[3] + e[4] + e[5] + e[6] + e[7]
    out[i] = acc
    steps[i] = (steps[i] + 1) % cycle


_floor_one = numba.njit(inline="always")(_floor_env)


def _floor(steps, x, sens, rng, cfg, dist_off, dist_sin, ref_off, ref_sin, ref_step, dt, cycle, measured, out):  # fmt: skip
    for i in numba.prange(x.shape[0]):
        _floor_one(i, steps, x, sens, rng, cfg, dist_off, dist_sin, ref_off, ref_sin, ref_step, dt, cycle, measured, out)  # fmt: skip


floor_serial = numba.njit(_floor)
floor_parallel = numba.njit(parallel=True)(_floor)


def floor_runner(sim: SimBatch, parallel: bool, cycle: int) -> Runner:
    """The libm floor of ``sim``'s kernel (:func:`_floor_env`) on copies of its arrays, the envs'
    step counters spread evenly over one zero-action episode cycle, so that every call costs the
    episode's average."""
    steps = (np.arange(sim.n, dtype=np.int64) * cycle) // sim.n
    ep = sim.episode()
    measured = bool(np.any(ep.cfg[:, D.C_SENSE] != 0.0))
    args = (
        steps, sim.x.copy(), sim.sens.copy(), sim.rng.copy(), ep.cfg, ep.dist_off, ep.dist_sin, ep.ref_off, ep.ref_sin,
        ep.ref_step, sim.dt, cycle, measured, np.zeros(sim.n),
    )  # fmt: skip
    fn = floor_parallel if parallel else floor_serial
    fn(*args)  # compile

    def run(calls: int) -> tuple[float, int | None]:
        t0 = time.perf_counter()
        for _ in range(calls):
            fn(*args)
        return time.perf_counter() - t0, None

    return run


def floor_cases(cfg: Config) -> list[Case]:
    """The floor of the kernels at the vector targets' size with one substep: digital (serial and
    parallel) and realistic (parallel). No kernel with these libm calls and draws can be faster."""
    n = cfg.target_vector_envs
    out = []
    for setting, parallel in (("digital", False), ("digital", True), ("realistic", True)):
        sim = make_sim(cfg, n, 1, parallel, setting)
        name = f"libm calls of {'step_batch_parallel' if parallel else 'step_batch'}, {setting}"
        out.append(Case("floor", name, n, 1, floor_runner(sim, parallel, zero_action_cycle(cfg, 1, setting))))
    return out


# ---------------------------------------------------------------------------------------------
# The residual env beside what it is made of
# ---------------------------------------------------------------------------------------------
def residual_scenario(cfg: Config) -> quad_ftc_gym.Scenario:
    """The residual cases' scenario: training's (digital setting, one substep)."""
    return quad_ftc_gym.make_scenario(cfg.residual_scenario, "digital").replace(n_substeps=1)


def same_step_runner(envs: gym.vector.VectorEnv, seed: int) -> Runner:
    """Step a same-step vector env (the residual env too) with zero actions, ended sub-envs
    restarting within the step; counts the episodes that ended."""
    actions = np.zeros(envs.action_space.shape, dtype=np.float32)
    envs.reset(seed=seed)

    def run(calls: int) -> tuple[float, int | None]:
        ends = 0
        t0 = time.perf_counter()
        for _ in range(calls):
            _, _, terminated, truncated, _ = envs.step(actions)
            ends += int(np.count_nonzero(terminated | truncated))
        return time.perf_counter() - t0, ends

    return run


def closed_loop_runner(cfg: Config, base: str) -> Runner:
    """``rollout``'s compiled closed loop of ``base`` on a reset ``SimBatch``, one call of ``calls``
    control periods per block of at most ``RESTART_EVERY``, recording nothing but the first row;
    the batch's states, step counters, active flags and the law's state are put back after each
    block (as :func:`restarting_runner`), so every block starts from the same episodes. Counts
    the episodes that ended (they stop for the rest of their block)."""
    scen, n = residual_scenario(cfg), cfg.residual_envs
    sim = SimBatch(n, scen)
    rng = np.random.default_rng(cfg.seed)
    for i in range(n):
        sim.reset_one(i, rng)
    ctrl = BASES[base].for_scenario(scen)
    ctrl.reset(n)
    law = compiled_law_name(ctrl)
    assert law is not None and isinstance(ctrl, CompiledController), f"{base} has no compiled law"
    loop = rollout.closed_loop(law, sim.parallel)
    call = rollout.LawCall(
        adapt=bool(ctrl.adapt), center=np.asarray(ctrl.action_map.center, dtype=np.float64),
        half=np.asarray(ctrl.action_map.half, dtype=np.float64), u=np.zeros((n, 4)), s=np.zeros((n, 4)),
    )  # fmt: skip
    rec = rollout.Recording(
        obs=np.zeros((n, 1, D.OBS_DIM), dtype=np.float32), x=np.zeros((n, 1, 8)), e=np.zeros((n, 1, 8)),
        info=np.zeros((n, 1, D.INFO_DIM)), end_step=np.zeros(n, dtype=np.int64), end_reason=np.zeros(n, dtype=np.int8),
    )  # fmt: skip
    params, state = ctrl.law_args()
    ep, st, out = sim.episode(), sim.sim_state(), sim.step_out()
    kept = [(arr, arr.copy()) for arr in (sim.x, sim.steps, sim.active, *state)]

    def run(calls: int) -> tuple[float, int | None]:
        done, ends = 0, 0
        t0 = time.perf_counter()
        while done < calls:
            block = min(RESTART_EVERY, calls - done)
            loop(block, block + 1, sim.dt, sim.nsub, ep, st, out, sim.actions, sim.active, call, params, state, rec)
            ends += int(np.count_nonzero(~sim.active))
            for arr, saved in kept:
                np.copyto(arr, saved)
            done += block
        return time.perf_counter() - t0, ends

    return run


# ---------------------------------------------------------------------------------------------
# The cases
# ---------------------------------------------------------------------------------------------
def single_cases(cfg: Config) -> list[Case]:
    """``gym.make`` env (and its unwrapped env) per substep setting, then the Gymnasium yardsticks."""
    out = []
    for nsub in cfg.substeps:
        env = gym.make(ENV_ID, scenario=scenario(cfg, nsub))
        target = cfg.target_single if nsub == DIGITAL_SUBSTEPS else None
        out.append(Case("env", f"gym.make({ENV_ID})", 1, nsub, single_env_runner(env, cfg.seed), target))
        # The same env without gym.make's wrappers (OrderEnforcing, PassiveEnvChecker).
        out.append(Case("env", "env.unwrapped", 1, nsub, single_env_runner(env.unwrapped, cfg.seed)))
    for env_id in cfg.yardsticks:
        out.append(Case("env", f"gym.make({env_id})", 1, None, single_env_runner(gym.make(env_id), cfg.seed)))
    return out


def vector_cases(cfg: Config) -> list[Case]:
    """``gym.make_vec`` per substep setting and size, the target size over whole episodes, and a
    full reset of the largest."""
    out = []
    cycles = {nsub: zero_action_cycle(cfg, nsub) for nsub in cfg.substeps}
    for nsub in cfg.substeps:
        for n in cfg.vec_sizes:
            envs = gym.make_vec(ENV_ID, num_envs=n, scenario=scenario(cfg, nsub))
            out.append(Case("vector", "gym.make_vec", n, nsub, vector_env_runner(envs, cfg.seed, cycles[nsub])))
    # The target case: whole zero-action cycles per repeat, so its reset waves are timed at their real rate.
    n, cycle = cfg.target_vector_envs, zero_action_cycle(cfg, 1)
    envs = gym.make_vec(ENV_ID, num_envs=n, scenario=scenario(cfg, 1))
    run = vector_env_runner(envs, cfg.seed, cycle)
    run(cycle)  # warm up over one whole cycle, untimed
    name = "gym.make_vec, whole episodes"
    out.append(Case("vector", name, n, 1, run, cfg.target_vector, calls=cfg.episode_cycles * cycle))
    n = max(cfg.vec_sizes)
    envs = gym.make_vec(ENV_ID, num_envs=n, scenario=scenario(cfg, cfg.substeps[0]))
    out.append(Case("reset", "vector reset(seed=...)", n, None, vector_reset_runner(envs, cfg.seed)))
    return out


def realistic_cases(cfg: Config) -> list[Case]:
    """The realistic setting (rotor states, sensor noise, delay): the single env with 10 substeps,
    the vector env over whole episodes at the target size with one substep, and their kernels."""
    out = []
    env = gym.make(ENV_ID, scenario=scenario(cfg, DIGITAL_SUBSTEPS, "realistic"))
    name = f"gym.make({ENV_ID}), realistic"
    out.append(
        Case("realistic", name, 1, DIGITAL_SUBSTEPS, single_env_runner(env, cfg.seed), cfg.target_realistic_single)
    )
    n, cycle = cfg.target_vector_envs, zero_action_cycle(cfg, 1, "realistic")
    envs = gym.make_vec(ENV_ID, num_envs=n, scenario=scenario(cfg, 1, "realistic"))
    run = vector_env_runner(envs, cfg.seed, cycle)
    run(cycle)  # warm up over one whole cycle, untimed
    name = "gym.make_vec, whole episodes, realistic"
    out.append(Case("realistic", name, n, 1, run, cfg.target_realistic_vector, calls=cfg.episode_cycles * cycle))
    for n, nsub, parallel in ((1, DIGITAL_SUBSTEPS, False), (cfg.target_vector_envs, 1, True)):
        sim = make_sim(cfg, n, nsub, parallel, "realistic")
        name = f"{'step_batch_parallel' if parallel else 'step_batch'}, realistic"
        out.append(Case("realistic", name, n, nsub, kernel_runner(sim, parallel)))
    return out


def kernel_cases(cfg: Config) -> list[Case]:
    """Bare kernels (serial, parallel), ``SimBatch.step``, the substep sweep and the dispatch cost."""
    out = []
    for nsub in cfg.substeps:
        for n in cfg.kernel_sizes:
            for parallel in (False, True):
                name = "step_batch_parallel" if parallel else "step_batch"
                out.append(Case("kernel", name, n, nsub, kernel_runner(make_sim(cfg, n, nsub, parallel), parallel)))
            if n in (1, max(cfg.kernel_sizes)):
                out.append(Case("simbatch", "SimBatch.step", n, nsub, simbatch_runner(make_sim(cfg, n, nsub, None))))
    for nsub in cfg.overhead_substeps:
        if nsub not in cfg.substeps:
            out.append(Case("kernel", "step_batch", 1, nsub, kernel_runner(make_sim(cfg, 1, nsub, False), False)))
    for n in (1, max(cfg.kernel_sizes)):
        for parallel in (False, True):
            name = f"{'step_batch_parallel' if parallel else 'step_batch'} (all inactive)"
            sim = make_sim(cfg, n, cfg.substeps[0], parallel)
            out.append(Case("dispatch", name, n, cfg.substeps[0], kernel_runner(sim, parallel, active=False)))
    return out


def residual_cases(cfg: Config) -> list[Case]:
    """At ``residual_envs`` envs in the training setting, side by side: the same-step vector env,
    then per base the residual env (its compiled agent step, then its Python loop) and the
    compiled closed loop of the same base."""
    scen, n, period = residual_scenario(cfg), cfg.residual_envs, cfg.agent_period
    envs = QuadAttitudeFaultVectorEnv(n, scen, autoreset_mode="same_step")
    out = [Case("residual", "vector env, same-step", n, 1, same_step_runner(envs, cfg.seed))]
    for base in cfg.residual_bases:
        for compiled in (True, False):
            env = ResidualVectorEnv(n, base, scenario=scen, agent_period=period, compiled=compiled)
            name = f"ResidualVectorEnv {base}, {'compiled' if compiled else 'Python loop'}"
            out.append(Case("residual", name, n, 1, same_step_runner(env, cfg.seed), periods=period))
        if base in COMPILED_LAWS:
            out.append(Case("residual", f"closed loop {base}", n, 1, closed_loop_runner(cfg, base)))
    # From scratch on the learning task: its compiled agent step, on the benchmark's episodes (as
    # the vector env's) and on the training episodes (5 s windows, exploring starts: many resets)
    for episodes in ("benchmark", "explore"):
        env = LearnVectorEnv(n, scen, interface="ctbr", episodes=episodes, agent_period=period)
        out.append(
            Case("residual", f"LearnVectorEnv ctbr, {episodes}", n, 1, same_step_runner(env, cfg.seed), periods=period)
        )
    return out


# ---------------------------------------------------------------------------------------------
# Analysis and output
# ---------------------------------------------------------------------------------------------
def overhead_fit(results: list[Result], nsubs: tuple[int, ...]) -> dict[str, float]:
    """Least-squares ``t_call = a + b * n_substeps`` of the N=1 serial kernel [us]."""
    pts = {
        r.n_substeps: r.us_per_call
        for r in results
        if r.group == "kernel" and r.case == "step_batch" and r.n_envs == 1 and r.n_substeps in nsubs
    }
    n = np.array(sorted(pts), dtype=float)
    t = np.array([pts[k] for k in sorted(pts)])
    b, a = np.polyfit(n, t, 1)
    return {
        "per_call_us": float(a),
        "per_substep_us": float(b),
        **{f"us_per_call_at_{int(k)}": float(v) for k, v in zip(n, t)},
    }


def find(results: list[Result], group: str, case: str, n_envs: int, nsub: int | None) -> Result | None:
    for r in results:
        if r.group == group and r.case == case and r.n_envs == n_envs and r.n_substeps == nsub:
            return r
    return None


def layer_breakdown(results: list[Result], n_envs: int, nsub: int, top: tuple[str, str]) -> list[tuple[str, float]]:
    """us per call of each layer, from the bare kernel up to the env."""
    kern = "step_batch_parallel" if n_envs >= PARALLEL_THRESHOLD else "step_batch"
    layers = [
        ("kernel", kern),
        ("simbatch", "SimBatch.step"),
        *([("env", "env.unwrapped")] if top[0] == "env" else []),
        top,
    ]
    out = []
    for group, case in layers:
        r = find(results, group, case, n_envs, nsub)
        if r is not None:
            out.append((f"{group}: {r.case}", r.us_per_call))
    return out


def fmt_rate(v: float | None) -> str:
    return "" if v is None else f"{v:,.0f}"


def markdown_table(results: list[Result]) -> str:
    """One row per case. ``dispatch`` and ``reset`` rows step nothing: only their us/call counts."""
    head = (
        "| group | case | N | substeps | env-steps/s | RK4 substeps/s | us/call | ends | other load | target | pass |"
    )
    rows = [head, "|---|---|--:|--:|--:|--:|--:|--:|--:|--:|:-:|"]
    for r in results:
        steps = r.group not in ("dispatch", "reset")
        verdict = "" if r.passed is None else ("PASS" if r.passed else "FAIL")
        rows.append(
            f"| {r.group} | {r.case} | {r.n_envs} | {r.n_substeps if r.n_substeps is not None else '-'} "
            f"| {fmt_rate(r.env_steps_per_s) if steps else ''} | {fmt_rate(r.substeps_per_s) if steps else ''} "
            f"| {r.us_per_call:,.2f} | {'' if r.episode_ends is None else r.episode_ends} "
            f"| {'' if r.max_other_load is None else f'{r.max_other_load:.2f}'}{f' ({r.redone} redone)' if r.redone else ''} "
            f"| {'>= ' + fmt_rate(r.target) if r.target else ''} | {verdict} |"
        )
    return "\n".join(rows)


def analysis_tables(results: list[Result], fit: dict[str, float], cfg: Config) -> str:
    """Per-call vs per-substep cost, the cost each layer adds, and the cost of a reset."""
    lines = [
        "| cost of one call | N | substeps | us/call |",
        "|---|--:|--:|--:|",
        *(
            f"| step_batch | 1 | {k.rsplit('_', 1)[1]} | {v:.3f} |"
            for k, v in fit.items()
            if k.startswith("us_per_call_at")
        ),
        f"| fit t = a + b n_substeps: a, fixed per call | 1 | - | {fit['per_call_us']:.3f} |",
        f"| fit t = a + b n_substeps: b, per RK4 substep | 1 | - | {fit['per_substep_us']:.4f} |",
        *(
            f"| {r.case} | {r.n_envs} | {r.n_substeps} | {r.us_per_call:.3f} |"
            for r in results
            if r.group == "dispatch"
        ),
        "",
        "| layer (cumulative) | N | substeps | us/call | added by the layer |",
        "|---|--:|--:|--:|--:|",
    ]
    big = max(cfg.vec_sizes)
    cases = [(1, nsub, ("env", f"gym.make({ENV_ID})")) for nsub in cfg.substeps]
    cases += [(n, nsub, ("vector", "gym.make_vec")) for n in (1, big) for nsub in cfg.substeps]
    for n, nsub, top in cases:
        prev = 0.0
        for name, us in layer_breakdown(results, n, nsub, top):
            lines.append(f"| {name} | {n} | {nsub} | {us:,.2f} | {us - prev:+,.2f} |")
            prev = us
    for r in results:
        if r.group == "reset":
            lines += ["", f"Vector reset: {r.us_per_call / r.n_envs:,.1f} us per sub-env (N={r.n_envs})."]
    for r in results:
        short = find(results, "vector", "gym.make_vec", r.n_envs, r.n_substeps)
        if r.case != "gym.make_vec, whole episodes" or short is None or not r.episode_ends:
            continue
        waves = r.episode_ends / r.n_envs
        extra = r.us_per_call - short.us_per_call
        lines += [
            "",
            f"Vector env N={r.n_envs}, {r.n_substeps} substep(s): whole episodes {r.us_per_call:,.2f} us/call "
            f"({fmt_rate(r.env_steps_per_s)} env-steps/s) vs short repeats {short.us_per_call:,.2f} us/call "
            f"({fmt_rate(short.env_steps_per_s)} env-steps/s, {short.episode_ends} resets in the best repeat); "
            f"{r.episode_ends} sub-env resets in {r.calls} calls ({waves:g} waves of N): {extra:+,.2f} us per call, "
            f"{extra * r.calls / waves / 1000:,.1f} ms per wave, {extra * r.calls / r.episode_ends:,.1f} us per reset.",
        ]
    return "\n".join(lines)


def residual_table(results: list[Result], cfg: Config) -> str:
    """Per base: the residual env's control steps/s (compiled agent step, Python loop) against the
    vector env it wraps (a) and the compiled closed loop of the same base (c)."""
    n = cfg.residual_envs
    plain = find(results, "residual", "vector env, same-step", n, 1)
    if plain is None:
        return ""
    lines = [
        f"Residual env, {cfg.residual_scenario}, digital, 1 substep, N={n}, agent period {cfg.agent_period}: "
        "control steps/s (env-steps/s)",
        "",
        "| base | (b) compiled | Python loop | (c) closed loop | (b) / (a) vector env | (b) / (c) | compiled / Python |",
        "|---|--:|--:|--:|--:|--:|--:|",
    ]
    for base in cfg.residual_bases:
        fast = find(results, "residual", f"ResidualVectorEnv {base}, compiled", n, 1)
        slow = find(results, "residual", f"ResidualVectorEnv {base}, Python loop", n, 1)
        loop = find(results, "residual", f"closed loop {base}", n, 1)
        if fast is None or slow is None:
            continue
        b = fast.env_steps_per_s
        c = None if loop is None else loop.env_steps_per_s
        lines.append(
            f"| {base} | {fmt_rate(b)} | {fmt_rate(slow.env_steps_per_s)} | {fmt_rate(c) or '-'} "
            f"| {b / plain.env_steps_per_s:.2f} | {'-' if c is None else f'{b / c:.2f}'} "
            f"| {b / slow.env_steps_per_s:.2f} |"
        )
    for episodes in ("benchmark", "explore"):
        learn = find(results, "residual", f"LearnVectorEnv ctbr, {episodes}", n, 1)
        if learn is not None:
            b = learn.env_steps_per_s
            lines.append(f"| from scratch, QuadAttitudeFaultLearn-v0 ctbr, {episodes} episodes | {fmt_rate(b)} | - | - "
                         f"| {b / plain.env_steps_per_s:.2f} | - | - |")  # fmt: skip
    lines.append(f"\n(a) the same-step vector env, zero actions: {fmt_rate(plain.env_steps_per_s)} env-steps/s.")
    return "\n".join(lines)


def machine_info() -> dict[str, Any]:
    cpu = platform.processor()
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = next((ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name")), cpu)
    except OSError:
        pass
    try:
        layer = numba.threading_layer()
    except ValueError:
        layer = "not initialised"
    try:
        commit = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True, check=False).stdout.strip()  # fmt: skip
        dirty = subprocess.run(["git", "-C", str(REPO), "status", "--porcelain", "quad_ftc_gym"], capture_output=True,
                               text=True, check=False).stdout.strip()  # fmt: skip
    except OSError:
        commit, dirty = "", ""
    return {
        "nproc": os.cpu_count(),
        "affinity": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "cpu": cpu,
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "numba": numba.__version__,
        "gymnasium": gym.__version__,
        "quad_ftc_gym": quad_ftc_gym.__version__,
        "numba_threads": numba.get_num_threads(),
        "numba_threading_layer": layer,
        "git_commit": commit,
        "package_path": str(Path(quad_ftc_gym.__file__).parent),
        "package_modified": bool(dirty),
        "loadavg_after": os.getloadavg() if hasattr(os, "getloadavg") else None,
    }


def machine_line(m: dict[str, Any]) -> str:
    return (
        f"{m['cpu']}, nproc {m['nproc']}, python {m['python']}, numpy {m['numpy']}, numba {m['numba']} "
        f"({m['numba_threads']} threads, {m['numba_threading_layer']} layer), gymnasium {m['gymnasium']}, "
        f"quad_ftc_gym {m['quad_ftc_gym']} @ {m['git_commit']}{' (modified)' if m['package_modified'] else ''}, "
        f"load average before/after {m['loadavg_before'][0]:.2f}/{m['loadavg_after'][0]:.2f}"
    )


#: The builders of the cases, by the ``--only`` name of their groups (``vector`` also times the
#: vector reset, ``kernel`` also ``SimBatch.step`` and the dispatch cost).
GROUPS: dict[str, Callable[[Config], list[Case]]] = {
    "env": single_cases,
    "vector": vector_cases,
    "realistic": realistic_cases,
    "kernel": kernel_cases,
    "floor": floor_cases,
    "residual": residual_cases,
}


def parse_args(argv: list[str] | None = None) -> Config:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="short smoke run (2 repeats of 0.05 s)")
    p.add_argument("--repeats", type=int, help="timed repeats per case (best is reported)")
    p.add_argument("--repeat-time", type=float, help="seconds per timed repeat")
    p.add_argument("--max-retry-time", type=float, help="seconds the run may spend redoing disturbed repeats")
    p.add_argument("--episode-cycles", type=int, help="zero-action episode cycles per whole-episode repeat")
    p.add_argument("--residual-envs", type=int, help="number of envs of the residual cases")
    p.add_argument("--residual-bases", nargs="+", choices=sorted(BASES), help="base controllers of the residual cases")
    p.add_argument("--only", nargs="+", choices=list(GROUPS), help="run only these groups of cases")
    p.add_argument("--out", help="JSON path (default runs/benchmarks/<timestamp>.json)")
    a = p.parse_args(argv)
    cfg = Config.quick() if a.quick else Config()
    names = ("repeats", "repeat_time", "max_retry_time", "episode_cycles", "residual_envs", "out")
    changes: dict[str, Any] = {k: getattr(a, k) for k in names if getattr(a, k) is not None}
    for name in ("residual_bases", "only"):
        if getattr(a, name) is not None:
            changes[name] = tuple(getattr(a, name))
    return dataclasses.replace(cfg, **changes)


def main(argv: list[str] | None = None) -> None:
    cfg = parse_args(argv)
    load_before = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    start = time.perf_counter()
    print(f"bench_env: {cfg}")
    budget = RetryBudget(cfg.max_retry_time)
    cases = [case for name, build in GROUPS.items() if cfg.only is None or name in cfg.only for case in build(cfg)]
    results = measure(cases, cfg, budget)
    fit = overhead_fit(results, cfg.overhead_substeps) if cfg.only is None or "kernel" in cfg.only else {}
    machine = {**machine_info(), "loadavg_before": load_before}
    wall = time.perf_counter() - start

    print()
    print(f"Machine: {machine_line(machine)}")
    print(
        f"Best of {cfg.repeats} repeats of ~{cfg.repeat_time} s per case; total {wall:.0f} s, of which "
        f"{budget.used:.0f} s redoing {sum(r.redone for r in results)} repeats disturbed by other processes."
    )
    print()
    print(markdown_table(results))
    if fit:
        print()
        print(analysis_tables(results, fit, cfg))
    residual = residual_table(results, cfg)
    if residual:
        print()
        print(residual)
    noisy = [r for r in results if (r.max_other_load or 0.0) > NOISY_LOAD]
    if noisy:
        worst = max(r.max_other_load or 0.0 for r in noisy)
        print(f"\nWARNING: other processes kept up to {worst:.2f} cores busy during {len(noisy)} of {len(results)} "
              "cases ('other load' column); those numbers are low. Rerun on a quiet machine.")  # fmt: skip

    out = Path(cfg.out) if cfg.out else REPO / "runs" / "benchmarks" / f"{dt.datetime.now():%Y%m%d-%H%M%S}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    record = {
        "command": " ".join([os.path.relpath(sys.executable, REPO), *sys.argv]),
        "config": dataclasses.asdict(cfg),
        "machine": machine,
        "wall_time_s": wall,
        "results": [r.to_dict() for r in results],
        "overhead_fit": fit,
        "retry_seconds": budget.used,
    }
    out.write_text(json.dumps(record, indent=2))
    print(f"\nwrote {out}")


if __name__ == "__main__":
    main()

"""``QuadAttitudeFaultLearn-v0``: the learning task, one compiled agent step over the whole batch.

The same vehicle, faults, disturbances and settings as ``QuadAttitudeFault-v0``, behind a task
built for learning from scratch (:mod:`quad_ftc_gym.interface`: action modes, observation,
bounded reward) and trained on episodes built for learning (:class:`~quad_ftc_gym.interface.Episodes`:
short windows, exploring starts, a curriculum). v0 is unchanged: every result published with it
means what it said.

An agent step holds the agent's action for ``agent_period`` control periods (10 ms at the
digital setting's 1 kHz). The whole step, for every sub-env, is one call of a compiled kernel:
the action map (and the CTBR rate loop) at every control period, the env kernel, the reward,
the end of an episode inside the step, the next agent observation. Only resets run in Python.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from quad_ftc_gym import dynamics as D
from quad_ftc_gym._cache import kernel, specialize
from quad_ftc_gym._checks import bool_mask, is_whole, real_array
from quad_ftc_gym.batch import SimBatch
from quad_ftc_gym.disturbances import Disturbance
from quad_ftc_gym.envs.vector import sub_env_seeds
from quad_ftc_gym.faults import FaultSchedule
from quad_ftc_gym.interface import (
    L_FAILURE,
    STATE_DIM,
    Episodes,
    Interface,
    _cost,
    _env_action,
    _features,
    _integrate,
    _push,
    _wrap,
    features,
    integrate,
    make_episodes,
    make_interface,
)
from quad_ftc_gym.scenarios import Scenario, make_scenario

__all__ = ["LearnEnv", "LearnVectorEnv", "DEFAULT_AGENT_PERIOD"]

DEFAULT_AGENT_PERIOD = 10
#: Termination reasons of the learning envs: the env's, and a training episode's tracking error
#: beyond ``Episodes.error_limit`` (the vehicle left the box around its reference).
REASONS = (*D.REASONS, "error_limit")
R_ERROR_LIMIT = len(D.REASONS)


def _agent_step(
    steps, x, ebuf, abuf, rotor, sens, rng, actions, active, plant, cfg, events, dist_off, dist_sin, ref_off, ref_sin,
    ref_step, max_steps, dt, nsub, obs, rew, info, reason, env_terminated, env_truncated, saturated, act, hist, integ, lp,
    period, box, agent_obs, reward, terminated, truncated, ended_by,
):  # fmt: skip
    """One agent step of every env: ``period`` control periods with ``act`` (N, 4) held (mapped
    by ``lp``), each period one call of the env kernel ``_STEP`` (serial or parallel) over the
    envs still flying (``active``), the reward summed, an env whose episode ends stopped there
    (the env's reasons, or a true tracking error beyond ``box`` (4,): ``R_ERROR_LIMIT`` in
    ``ended_by``); then the action history and the agent observations. Returns the number of
    envs whose episode ended.

    The env kernel is the package's one parallel kernel (``tests/test_cache.py`` says why there
    is one); what this loop adds per env and period (the action map, the reward) is a few
    hundred floating-point operations, run serially between its calls."""
    n = x.shape[0]
    for i in range(n):
        active[i] = True
        reward[i] = 0.0
        terminated[i] = False
        truncated[i] = False
    for _ in range(period):
        for i in range(n):
            if active[i]:
                a0, a1, a2, a3 = act[i, 0], act[i, 1], act[i, 2], act[i, 3]
                actions[i, 0], actions[i, 1], actions[i, 2], actions[i, 3] = _env_action(lp, a0, a1, a2, a3, obs, i)
        _STEP(steps, x, ebuf, abuf, rotor, sens, rng, actions, active, plant, cfg, events, dist_off, dist_sin, ref_off,
              ref_sin, ref_step, max_steps, dt, nsub, obs, rew, info, reason, env_terminated, env_truncated, saturated)  # fmt: skip
        live = 0
        for i in range(n):
            if not active[i]:
                continue
            code = reason[i]
            if code == D.R_NONE:
                for k in range(4):
                    if not abs(ebuf[i, k] if k == 0 else _wrap(ebuf[i, k])) <= box[k]:
                        code = R_ERROR_LIMIT
            if code != D.R_NONE:
                reward[i] -= lp[L_FAILURE]
                terminated[i] = True
                ended_by[i] = code
                active[i] = False
                continue
            a0, a1, a2, a3 = act[i, 0], act[i, 1], act[i, 2], act[i, 3]
            effort = 0.25 * (a0 * a0 + a1 * a1 + a2 * a2 + a3 * a3)
            d0, d1, d2, d3 = a0 - hist[i, 0, 0], a1 - hist[i, 0, 1], a2 - hist[i, 0, 2], a3 - hist[i, 0, 3]
            smooth = (d0 * d0 + d1 * d1 + d2 * d2 + d3 * d3) / 16.0
            reward[i] += dt * (1.0 - _cost(ebuf, i, lp, effort, smooth))
            _integrate(obs, i, integ, lp)
            if steps[i] >= max_steps[i]:
                truncated[i] = True
                active[i] = False
            else:
                live += 1
        if live == 0:
            break
    ended = 0
    for i in range(n):
        _push(hist, i, act[i, 0], act[i, 1], act[i, 2], act[i, 3])
        _features(obs, i, hist, integ, lp, info, agent_obs)
        if terminated[i] or truncated[i]:
            ended += 1
    return ended


_STEP: Any = None  # the env kernel, serial or parallel: bound in each copy of _agent_step
#: The agent step with the serial env kernel (small batches) and with the parallel one.
agent_step = kernel()(specialize(_agent_step, "agent_step", _STEP=D.step_batch))
agent_step_parallel = kernel()(specialize(_agent_step, "agent_step_parallel", _STEP=D.step_batch_parallel))


class LearnVectorEnv(VectorEnv):
    """``num_envs`` learning envs in one batch, same-step autoreset (see the module docstring).

    Parameters
    ----------
    num_envs : int
    scenario : str or Scenario
        Training scenario (default ``random-faults``); evaluation uses the benchmark's tasks.
    setting : str, optional
        ``digital`` (default), ``ideal`` or ``realistic``.
    interface : str, Interface or dict
        Action mode, observation and reward (``quad_ftc_gym.interface.INTERFACES``; default
        ``"ctbr"``).
    episodes : str, Episodes or dict
        How episodes start and end (``quad_ftc_gym.interface.EPISODES``; default ``"benchmark"``,
        the scenario's own; ``"explore"`` for training).
    agent_period : int
        Control periods per agent step.
    n_substeps : int, optional
        RK4 substeps per control period (default: the setting's; training uses 1).
    parallel : bool, optional
        Multi-core kernel (default: 64 envs or more).

    ``reset(seed=s)`` seeds sub-env ``i`` with ``s + i`` (a list: one seed per sub-env).
    ``info`` holds ``t`` and ``termination_reason`` per sub-env; an ended sub-env's last
    observation and info are in ``info["final_obs"]`` and ``info["final_info"]``.

    >>> import gymnasium as gym, quad_ftc_gym
    >>> envs = gym.make_vec("QuadAttitudeFaultLearn-v0", num_envs=8, episodes="explore")
    >>> obs, info = envs.reset(seed=0)
    """

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 1,
        scenario: str | Scenario = "random-faults",
        setting: str | None = None,
        interface: str | Interface | Mapping[str, Any] = "ctbr",
        episodes: str | Episodes | Mapping[str, Any] = "benchmark",
        agent_period: int = DEFAULT_AGENT_PERIOD,
        n_substeps: int | None = None,
        parallel: bool | None = None,
    ) -> None:
        if not is_whole(num_envs):
            raise ValueError(f"num_envs must be a whole number >= 1, got {num_envs!r}")
        if not is_whole(agent_period):
            raise ValueError(f"agent_period must be a whole number >= 1 of control periods, got {agent_period!r}")
        scen = make_scenario(scenario, setting)
        if n_substeps is not None:
            if not is_whole(n_substeps):
                raise ValueError(f"n_substeps must be a whole number >= 1, got {n_substeps!r}")
            scen = scen.replace(n_substeps=int(n_substeps))
        self.num_envs = int(num_envs)
        self.autoreset_mode = AutoresetMode.SAME_STEP
        self.agent_period = int(agent_period)
        self.scenario = scen
        self.interface = make_interface(interface)
        self.episodes = make_episodes(episodes)
        self._window = None if self.episodes.window is None else max(1, round(self.episodes.window / scen.control_dt))
        if self._window is not None and self._window >= scen.max_steps:
            self._window = None  # the whole horizon
        self._sim = SimBatch(self.num_envs, scen, parallel)
        self._kernel = agent_step_parallel if self._sim.parallel else agent_step
        self._lp = self.interface.pack(scen.nominal, scen.control_dt)
        self._hist = np.zeros((self.num_envs, max(1, self.interface.history), 4))
        self._integ = np.zeros((self.num_envs, STATE_DIM))
        self._act = np.zeros((self.num_envs, 4))
        dim = self.interface.obs_dim
        self._obs = np.zeros((self.num_envs, dim), dtype=np.float32)
        self._reward = np.zeros(self.num_envs)
        self._terminated = np.zeros(self.num_envs, dtype=np.bool_)
        self._ended_by = np.zeros(self.num_envs, dtype=np.int64)
        self._active = np.ones(self.num_envs, dtype=np.bool_)
        self._box = np.array(self.episodes.error_limit, dtype=np.float64)
        self._truncated = np.zeros(self.num_envs, dtype=np.bool_)
        self.single_observation_space = spaces.Box(-np.inf, np.inf, shape=(dim,), dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._rngs = [seeding.np_random()[0] for _ in range(self.num_envs)]
        self._reasons = np.array(REASONS, dtype=object)
        self._started = False
        self.agent_steps = 0  # agent steps of the env (all sub-envs), for the curriculum
        self._none_faults, self._none_dist = FaultSchedule.none(), Disturbance.none()

    @property
    def dt(self) -> float:
        """Agent step [s]."""
        return self.agent_period * self.scenario.control_dt

    @property
    def sim(self) -> SimBatch:
        return self._sim

    def fault_share(self) -> float:
        """The share of new episodes with the scenario's faults and disturbance (the curriculum)."""
        ep = self.episodes
        if ep.fault_ramp <= 0:
            return 1.0
        return min(1.0, ep.fault_start + (1.0 - ep.fault_start) * self.agent_steps / ep.fault_ramp)

    def _start(self, i: int, options: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """Start sub-env ``i``'s next episode from its own generator."""
        rng = self._rngs[i]
        ep = self.episodes
        sim = self._sim
        opts = dict(options or {})
        horizon = self.scenario.max_steps
        start = 0
        if ep.random_start:
            room = horizon - (self._window or horizon)
            start = int(rng.integers(0, room + 1)) if room > 0 else 0
        offset = None
        if ep.explores:
            lo = np.array([ep.dz, ep.tilt, ep.tilt, ep.yaw, ep.dvz, ep.rate, ep.rate, ep.rate])
            offset = rng.uniform(-lo, lo)
        elif start > 0:  # a later start without offsets: on the reference there, not at t = 0's state
            offset = np.zeros(8)
        share = self.fault_share()
        if share < 1.0 and rng.random() >= share:
            opts.setdefault("fault_schedule", self._none_faults)
            opts.setdefault("disturbance", self._none_dist)
        z_min = self.scenario.z_floor + ep.floor_margin
        info = sim.reset_one(i, rng, opts, start_step=start, window=self._window, offset=offset, z_min=z_min)
        self._hist[i] = 0.0
        self._integ[i] = 0.0
        j = slice(i, i + 1)
        integrate(sim.obs[j], self._integ[j], self._lp)  # the first observation counts, as in LearnedPolicy
        features(sim.obs[j], self._hist[j], self._integ[j], self._lp, sim.info[j], self._obs[j])
        return info

    def reset(self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None):
        opts = dict(options or {})
        mask = bool_mask(opts.pop("reset_mask", np.ones(self.num_envs, dtype=np.bool_)), self.num_envs, "reset_mask")
        if not self._started and not mask.all():
            raise ValueError("the first reset() must reset every sub-env: leave out reset_mask, or set it all True")
        seeds = sub_env_seeds(seed, self.num_envs)
        infos: dict[str, Any] = {}
        first = not self._started
        for i in np.flatnonzero(mask):
            if seeds[i] is not None or first:
                self._rngs[i] = seeding.np_random(seeds[i])[0]
            self._merge(infos, int(i), self._start(int(i), opts))
        self._started = True
        return self._obs.copy(), infos

    def _merge(self, infos: dict[str, Any], i: int, info: dict[str, Any]) -> None:
        for key in ("t", "scenario"):
            if key not in infos:
                infos[key] = np.zeros(self.num_envs) if key == "t" else np.full(self.num_envs, None, dtype=object)
                infos["_" + key] = np.zeros(self.num_envs, dtype=np.bool_)
            infos[key][i] = info[key]
            infos["_" + key][i] = True

    def step(self, actions: np.ndarray):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        a = real_array(actions, "actions").astype(np.float64, copy=False)
        if a.shape != (self.num_envs, 4):
            raise ValueError(f"actions must have shape ({self.num_envs}, 4), got {a.shape}")
        if not np.all(np.isfinite(a)):
            i = int(np.argwhere(~np.isfinite(a))[0, 0])
            raise ValueError(
                f"action {a[i].tolist()} of env {i} is not finite (check the policy's output for NaN or inf)"
            )
        np.clip(a, -1.0, 1.0, out=self._act)
        s = self._sim
        ended = self._kernel(
            s.steps, s.x, s.ebuf, s.abuf, s.rotor, s.sens, s.rng, s.actions, self._active, s.plant, s.cfg, s.events,
            s.dist_off, s.dist_sin, s.ref_off, s.ref_sin, s.ref_step, s.max_steps, s.dt, s.nsub, s.obs, s.rew, s.info,
            s.reason, s.terminated, s.truncated, s.saturated, self._act, self._hist, self._integ, self._lp, self.agent_period, self._box, self._obs, self._reward,
            self._terminated, self._truncated, self._ended_by,
        )  # fmt: skip
        self.agent_steps += self.num_envs
        terminated, truncated = self._terminated.copy(), self._truncated.copy()
        t = s.info[:, D.I_T_OBS].copy()
        infos: dict[str, Any] = {"t": t, "_t": np.ones(self.num_envs, dtype=np.bool_)}
        if ended:
            done = terminated | truncated
            reasons = self._reasons[np.where(terminated, self._ended_by, 0)]
            infos["final_obs"] = self._obs.copy()
            infos["_final_obs"] = done
            infos["final_info"] = {
                "t": t.copy(),
                "termination_reason": reasons,
                "_t": done,
                "_termination_reason": done,
            }
            infos["_final_info"] = done
            for j in np.flatnonzero(done):
                infos["t"][j] = self._start(int(j))["t"]  # the new episode's start
        return self._obs.copy(), self._reward.copy(), terminated, truncated, infos

    def __repr__(self) -> str:
        return f"LearnVectorEnv({self.scenario.id}, {self.interface.action_mode}, num_envs={self.num_envs})"


class LearnEnv(gym.Env[np.ndarray, np.ndarray]):
    r"""``QuadAttitudeFaultLearn-v0``: the quadrotor of v0 behind a task built for learning from scratch.

    ## Description

    The vehicle, faults, disturbances, uncertainty and settings of ``QuadAttitudeFault-v0``
    (whose docstring describes them); what changes is what the agent commands, sees and is paid
    (:mod:`quad_ftc_gym.interface`, which has the tables) and, for training, how episodes start
    and end (:class:`~quad_ftc_gym.interface.Episodes`). One step holds the agent's action for
    ``agent_period`` control periods (default 10: 100 Hz decisions at the digital 1 kHz).

    ## Action Space

    ``Box(-1, 1, (4,), float32)``; ``a = 0`` is hover in every mode. ``action_mode`` ``"ctbr"``
    (default): collective thrust (hover +- 0.25 of v0's thrust range: -0.75 to 2.75 m g) and roll,
    pitch and yaw rate setpoints (+- 2, 2, 1 rad/s) tracked by an onboard rate loop of bandwidth
    20, 20, 10 rad/s; ``"hover"``: v0's thrust and torques scaled to (0.25, 0.3, 0.3, 0.1) of its
    ranges; ``"raw"``: v0's action.

    ## Observation Space

    ``Box(-inf, inf, (obs_dim,), float32)``, no raw time: altitude error and rate (saturated),
    attitude errors as sin and cos (or wrapped Euler errors), the tilt, rate errors, the
    reference's rates and accelerations, Omega_t, the saturated integrals of the errors, the last
    ``history`` actions (default 2), and optionally privileged entries for a critic;
    ``Interface.obs_layout()`` lists them (28 + 4 k entries with ``sincos``, 23 + 4 k with
    ``euler``; 4 fewer without the integrals, 16 more with the privileged entries).

    ## Rewards

    Per control step ``dt (1 - cost)``, with ``cost`` in [0, 1]: bounded tracking terms on the
    wrapped errors, a rate-error term, effort and smoothness of the agent's action; minus
    ``failure`` (default 1: one second of perfect flight) once when the vehicle is lost. A step
    flown never earns less than 0, so crashing never pays.

    ## Starting State and Episode End

    ``episodes="benchmark"`` (default): v0's, the scenario's own initial state and horizon;
    terminated as v0 (attitude beyond 80 degrees, ground, a rate above the setting's limit, a
    non-finite state), truncated at the horizon. ``episodes="explore"`` (training): 5 s windows
    starting at a random time of the horizon, from the reference plus uniform offsets (+- 30
    degrees of roll, pitch and yaw, +- 1 rad/s, +- 1.5 m, +- 1 m/s, never below 0.5 m above the
    ground), also terminated (``"error_limit"``) where the vehicle leaves a box around its
    reference (2 m of altitude, 1 rad of roll or pitch, 1.5 rad of yaw error), as Learning to
    Fly in Seconds ends an episode 0.6 m from its target; ``"explore-curriculum"``
    also raises the share of episodes with faults and disturbance from 0.2 to 1 over the first
    2M agent steps.

    ## Arguments

    ``gym.make("QuadAttitudeFaultLearn-v0", scenario="random-faults", setting=None, interface="ctbr",
    episodes="benchmark", agent_period=10, n_substeps=None)``; ``gym.make_vec`` takes the same
    and ``num_envs`` (:class:`LearnVectorEnv`). ``reset(seed=s)`` seeds the episode's draws.

    >>> import gymnasium as gym, quad_ftc_gym
    >>> env = gym.make("QuadAttitudeFaultLearn-v0", episodes="explore")
    >>> obs, info = env.reset(seed=0)

    ## Version History

    * v0: the first version. It is a task of its own beside ``QuadAttitudeFault-v0``, not its
      next version: v0 stays the fixed controllers' and the residual agents' interface, with its
      reward unchanged, and Gymnasium would call every ``QuadAttitudeFault-v0`` out of date if
      this were its v1.
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, **kwargs: Any) -> None:
        self.venv = LearnVectorEnv(1, **kwargs)
        self.observation_space = self.venv.single_observation_space
        self.action_space = self.venv.single_action_space
        self._ended = True

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        obs, info = self.venv.reset(seed=None if seed is None else [seed], options=options)
        self._ended = False
        return obs[0], {k: v[0] for k, v in info.items() if not k.startswith("_")}

    def step(self, action: np.ndarray):
        if self._ended:
            raise RuntimeError("call reset() before step() (and after an episode ends)")
        a = real_array(action, "action")
        if a.shape != (4,):
            raise ValueError(f"action must have shape (4,), got {a.shape}")
        obs, reward, terminated, truncated, info = self.venv.step(a[None])
        out: dict[str, Any] = {"t": float(info["t"][0]), "termination_reason": ""}
        if "final_info" in info:  # the vector env started the next episode: report this one's end
            out = {
                "t": float(info["final_info"]["t"][0]),
                "termination_reason": info["final_info"]["termination_reason"][0],
            }
            obs = info["final_obs"]
            self._ended = True
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), out

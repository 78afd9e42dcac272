"""Residual control: an agent learns a correction on top of a fixed controller.

Every control step the base controller computes its action from the observation; the agent's
residual ``a`` (Box(-1, 1, (4,))) is held for ``agent_period`` control steps, and the env receives

    a_env = clip(a_base(obs) + beta * a, -1, 1)      (digital setting; no clip with ideal actuators)

with ``beta`` per channel in the env's normalised action units (default (0.05, 0.2, 0.2, 0.05):
6.9 N of thrust, 3.1 N m of roll and of pitch torque and 7.8 N m of yaw torque on the default
airframe; docs/residual.md says why). A zero residual reproduces the base controller bit for bit. The agent sees the
env's observation followed by the base controller's action for it (34 entries); its reward is the
sum of the env rewards over the period; the episode ends when the env's does.

- :class:`ResidualWrapper`: the single env (``gym.Wrapper``).
- :class:`ResidualVectorEnv`: ``num_envs`` of them in one batch on the native vector env, with
  same-step autoreset; a sub-env whose episode ends inside a period is not stepped for the rest
  of it and restarts at the period's end. Step for step equal to single wrapped envs. An agent
  step is one compiled call (:func:`agent_step`: the base's law and the env kernel, every period).
- :class:`ResidualPolicy`: a trained residual (any ``agent_obs -> residual`` function) and its
  base as one policy for :func:`~quad_ftc_gym.rollout.simulate` and evaluation.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorWrapper
from gymnasium.vector.utils import batch_space

from quad_ftc_gym import dynamics as D
from quad_ftc_gym._borrow import borrowed
from quad_ftc_gym._cache import kernel, specialize
from quad_ftc_gym._checks import is_whole, real_array
from quad_ftc_gym.batch import action_space
from quad_ftc_gym.controllers import BASE_LAWS, BASES, base_law_name
from quad_ftc_gym.controllers.base import CompiledController, Controller, Hover
from quad_ftc_gym.envs.vector import QuadAttitudeFaultVectorEnv
from quad_ftc_gym.scenarios import Scenario

__all__ = [
    "DEFAULT_AGENT_PERIOD",
    "DEFAULT_BETA",
    "ResidualPolicy",
    "ResidualVectorEnv",
    "ResidualWrapper",
    "agent_observation",
    "agent_step",
    "env_action",
    "make_base",
    "make_residual_env",
    "validate_agent_period",
    "validate_beta",
]

DEFAULT_BETA = (0.05, 0.2, 0.2, 0.05)
DEFAULT_AGENT_PERIOD = 10
AGENT_OBS_DIM = D.OBS_DIM + 4


def agent_observation_space() -> spaces.Box:
    """The agent's observation space: the env's observation and the base action, float32."""
    return spaces.Box(-np.inf, np.inf, shape=(AGENT_OBS_DIM,), dtype=np.float32)


def validate_beta(beta: Sequence[float]) -> np.ndarray:
    b = np.asarray(beta, dtype=np.float64)
    if b.shape != (4,) or not np.all(np.isfinite(b)) or np.any(b <= 0) or np.any(b > 2):
        raise ValueError(f"beta = {beta!r} must be 4 numbers in (0, 2] (normalised action units per channel)")
    return b


def validate_agent_period(agent_period: int) -> int:
    if not is_whole(agent_period):
        raise ValueError(f"agent_period must be an integer >= 1 control steps, got {agent_period!r}")
    return int(agent_period)


def make_base(base: str | Controller, env: Any) -> Controller:
    """``base`` itself, or the fixed controller of that name built for ``env``."""
    if isinstance(base, Controller):
        return base
    name = {"baseline": "pid"}.get(base, base)
    if name not in BASES:
        raise ValueError(f"unknown base controller {base!r}; valid: {sorted(BASES)} (or 'baseline' for pid)")
    return BASES[name].for_env(env)


def agent_observation(obs: np.ndarray, base_action: np.ndarray) -> np.ndarray:
    """What the agent sees: env observation(s) followed by the base action(s) for them."""
    return np.concatenate([obs, base_action.astype(np.float32)], axis=-1)


def env_action(base_action: np.ndarray, beta: np.ndarray, residual: np.ndarray, clip: bool) -> np.ndarray:
    """``clip(a_base + beta * a, -1, 1)`` (no clip with ideal actuators): what the env receives."""
    a = base_action + beta * residual
    return np.clip(a, -1.0, 1.0, out=a) if clip else a


def _residual(action: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    a = real_array(action, "residual action").astype(np.float64, copy=False)
    if a.shape != shape:
        raise ValueError(f"residual action must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a))[0].tolist()
        raise ValueError(f"residual action at index {bad} is {a[tuple(bad)]}, not finite (check the agent's output)")
    return np.clip(a, -1.0, 1.0)


class ResidualWrapper(gym.Wrapper):
    """Residual actions on top of ``base`` (see the module docstring).

    Parameters
    ----------
    env : gym.Env
        A ``QuadAttitudeFault-v0`` env (wrappers allowed).
    base : Controller or str
        The fixed controller built for this env (``NPFTC.for_env(env)``), or its name.
    beta : 4 floats in (0, 2]
        Residual scale per channel (z, phi, theta, psi), in normalised action units.
    agent_period : int
        Control steps per agent decision (the residual is held in between).
    """

    def __init__(
        self,
        env: gym.Env,
        base: str | Controller,
        beta: Sequence[float] = DEFAULT_BETA,
        agent_period: int = DEFAULT_AGENT_PERIOD,
    ) -> None:
        super().__init__(env)
        self.beta = validate_beta(beta)
        self.agent_period = validate_agent_period(agent_period)
        self.base = make_base(base, env)
        self.action_space = action_space()
        self.observation_space = agent_observation_space()
        self._obs = np.zeros(D.OBS_DIM, dtype=np.float32)
        self._base_action = np.zeros(4)
        self._clip = bool(env.unwrapped.scenario.actuator.limited)

    def _agent_obs(self) -> np.ndarray:
        return agent_observation(self._obs, self._base_action)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        self._obs, info = self.env.reset(seed=seed, options=options)
        self.base.reset(1)
        self._base_action = self.base.act(self._obs)
        return self._agent_obs(), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        a = _residual(action, (4,))
        total = 0.0
        terminated = truncated = False
        info: dict[str, Any] = {}
        for _ in range(self.agent_period):
            self._obs, reward, terminated, truncated, info = self.env.step(
                env_action(self._base_action, self.beta, a, self._clip)
            )
            total += float(reward)
            self._base_action = self.base.act(self._obs)  # also at the last observation
            if terminated or truncated:
                break
        info["base_action"] = self._base_action.copy()
        return self._agent_obs(), total, terminated, truncated, info


def make_residual_env(
    base: str = "npftc",
    beta: Sequence[float] = DEFAULT_BETA,
    agent_period: int = DEFAULT_AGENT_PERIOD,
    scenario: str | Scenario = "random-faults",
    **env_kwargs: Any,
) -> ResidualWrapper:
    """``QuadAttitudeFaultResidual-v0``: ``QuadAttitudeFault-v0`` (``scenario``, ``env_kwargs``)
    wrapped; trains on ``random-faults`` by default, like the vector version."""
    from quad_ftc_gym.envs import QuadAttitudeFaultEnv

    return ResidualWrapper(QuadAttitudeFaultEnv(scenario=scenario, **env_kwargs), base, beta, agent_period)


_LAW: Any = None  # the base's compiled law: bound in each copy of the agent step (agent_step)
_ADVANCE: Any = None  # dynamics.advance or advance_parallel: bound likewise


class HeldResidual(NamedTuple):
    """What an agent step holds: the residual, how it enters, and the base law's call."""

    residual: np.ndarray  # (N, 4) the agent's residual, in [-1, 1]
    beta: np.ndarray  # (4,) its scale per channel
    clip: bool  # clip the env action to [-1, 1] (digital actuators)
    adapt: bool  # the base law adapts (``Controller.adapt``)
    center: np.ndarray  # (4,) the base's action-map centre
    half: np.ndarray  # (4,) its half range
    u: np.ndarray  # (N, 4) the law's virtual inputs (scratch)
    s: np.ndarray  # (N, 4) its sliding variables


class AgentStepOut(NamedTuple):
    """What an agent step returns, per sub-env."""

    base_action: np.ndarray  # (N, 4) the base action for the current observation (in and out)
    live: np.ndarray  # (N,) bool: in, all True; out, the episodes that did not end
    reward: np.ndarray  # (N,) the sum of the env rewards over the period (from zero)
    terminated: np.ndarray  # (N,) bool, from False
    truncated: np.ndarray  # (N,) bool, from False


def _agent_step(periods, dt, nsub, ep, st, out, actions, held, law_params, law_state, res):
    """Template of the compiled agent step: ``periods`` control periods of law ``_LAW`` and the
    env kernel with the residual held, as :meth:`ResidualVectorEnv.step`'s Python loop does them.

    An episode that ends is stepped no more (``res.live``); its base action stays the one for its
    last observation. The law runs on the whole batch (its rows are independent), so the state
    of an ended episode goes on changing in the rest of the period: the residual env resets it
    at the period's end, as the Python path does with the state it froze. Returns 0, or -1 when
    an env action is not finite (nothing of that period stepped; ``out.reason`` says which).
    """
    ep, st, out, actions, held, law_params, law_state, res = borrowed(
        (ep, st, out, actions, held, law_params, law_state, res)
    )
    n = st.x.shape[0]
    live = res.live
    for _ in range(periods):
        for i in range(n):
            for ch in range(4):
                a = res.base_action[i, ch] + held.beta[ch] * held.residual[i, ch]
                if held.clip:  # np.clip's result, NaN kept (the kernel refuses it)
                    if a > 1.0:
                        a = 1.0
                    elif a < -1.0:
                        a = -1.0
                actions[i, ch] = a
        if _ADVANCE(ep, st, out, actions, live, dt, nsub) < 0:
            return -1
        # Also at the last observation of episodes that just ended (their base action is kept).
        _LAW(out.obs, law_params, law_state, dt, held.adapt, held.u, held.s)
        any_live = False
        for i in range(n):
            if live[i]:
                res.reward[i] += out.rew[i, 3]
                for ch in range(4):
                    res.base_action[i, ch] = (held.u[i, ch] - held.center[ch]) / held.half[ch]
                if out.terminated[i] or out.truncated[i]:  # as the kernel decided
                    res.terminated[i] = out.terminated[i]
                    res.truncated[i] = out.truncated[i]
                    live[i] = False
                else:
                    any_live = True
        if not any_live:
            break
    return 0


@functools.cache
def agent_step(name: str, parallel: bool = False) -> Any:
    """The compiled agent step of the base law ``BASE_LAWS[name]`` with the serial env kernel, or
    the parallel one: one kernel (and one set of cache files) per law and kernel, as
    ``rollout.closed_loop``."""
    if name not in BASE_LAWS:
        raise ValueError(f"unknown base law {name!r}; the base laws are {sorted(BASE_LAWS)}")
    step = D.advance_parallel if parallel else D.advance
    copy = f"_agent_step_{name.replace('-', '_')}" + ("_parallel" if parallel else "")
    return kernel()(specialize(_agent_step, copy, _LAW=BASE_LAWS[name], _ADVANCE=step))


class ResidualVectorEnv(VectorWrapper):
    """``num_envs`` residual envs in one batch (same-step autoreset; see the module docstring).

    A Gymnasium ``VectorWrapper`` over a :class:`~quad_ftc_gym.envs.QuadAttitudeFaultVectorEnv`
    that it builds, which it steps through that env's batch interface (``advance``, ``restart``
    and the read-only ``observations``, ``rewards``, ``times``, ``reasons``): agent steps of
    ``agent_period`` control steps end at different control steps in different sub-envs.

    Seeding and reset options are those of
    :class:`~quad_ftc_gym.envs.QuadAttitudeFaultVectorEnv`: ``reset(seed=s)`` seeds sub-env ``i``
    with ``s + i``, so sub-env ``i`` equals ``ResidualWrapper`` reset with seed ``s + i``.
    ``info`` carries ``termination_reason``, ``t`` and ``base_action`` per sub-env; an ended
    sub-env's last agent observation and info are in ``info["final_obs"]`` and ``info["final_info"]``.

    An agent step runs as one compiled call (:func:`agent_step`: the base's compiled law, the env
    kernel, the reward sum and the stop of each sub-env whose episode ends) when the base has a
    compiled law (``controllers.BASE_LAWS``: every shipped base, ``"none"`` too); any other
    base, or ``compiled=False``, steps the periods through Python, with the same numbers
    (``tests/test_residual.py``).
    """

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 1,
        base: str | Controller = "npftc",
        scenario: str | Scenario = "random-faults",
        setting: str | None = None,
        beta: Sequence[float] = DEFAULT_BETA,
        agent_period: int = DEFAULT_AGENT_PERIOD,
        parallel: bool | None = None,
        compiled: bool = True,
    ) -> None:
        self.beta = validate_beta(beta)
        self.agent_period = validate_agent_period(agent_period)
        self.venv = QuadAttitudeFaultVectorEnv(
            num_envs, scenario, setting, autoreset_mode=AutoresetMode.SAME_STEP, parallel=parallel
        )
        super().__init__(self.venv)
        self.metadata = {**self.venv.metadata, "autoreset_mode": AutoresetMode.SAME_STEP}
        self.scenario = self.venv.scenario
        self.autoreset_mode = AutoresetMode.SAME_STEP
        self.base = make_base(base, self.venv)
        self.single_action_space = action_space()
        self.single_observation_space = agent_observation_space()
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._clip = bool(self.scenario.actuator.limited)
        self._base_action = np.zeros((self.num_envs, 4))
        self._reasons = np.array(D.REASONS, dtype=object)
        #: The ``BASE_LAWS`` name of the base's law, whose compiled agent step ``step`` runs; None:
        #: the Python loop.
        self.law = base_law_name(self.base) if compiled else None
        self._center = np.asarray(self.base.action_map.center, dtype=np.float64)
        self._half = np.asarray(self.base.action_map.half, dtype=np.float64)
        self._u = np.zeros((self.num_envs, 4))  # the law's virtual inputs
        self._s = np.zeros((self.num_envs, 4))  # its sliding variables, for a base that keeps none

    @property
    def dt(self) -> float:
        return self.venv.dt

    def _agent_obs(self) -> np.ndarray:
        return agent_observation(self.venv.observations, self._base_action)

    def reset(self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None):
        _, info = self.venv.reset(seed=seed, options=options)
        mask = np.asarray((options or {}).get("reset_mask", np.ones(self.num_envs, dtype=np.bool_)), dtype=np.bool_)
        self.base.reset(self.num_envs, None if mask.all() else mask)
        self._base_action[mask] = self.base.act_where(self.venv.observations, mask)[mask]
        return self._agent_obs(), info

    def _compiled_periods(self, residual: np.ndarray, out: AgentStepOut) -> None:
        """The agent step's control periods in one compiled call (:func:`agent_step`)."""
        base = self.base
        assert self.law is not None and isinstance(base, (CompiledController, Hover))
        sim = self.venv.sim_to_step()
        # A base reset elsewhere for another batch starts again here, as act_where does: the law
        # must find a row of its arrays for every sub-env.
        if base.n_envs != self.num_envs:
            base.reset(self.num_envs)
        params, state = base.law_args()
        held = HeldResidual(
            residual=residual, beta=self.beta, clip=self._clip, adapt=bool(base.adapt),
            center=self._center, half=self._half, u=self._u, s=base.s if isinstance(base, CompiledController) else self._s,
        )  # fmt: skip
        code = agent_step(self.law, sim.parallel)(
            self.agent_period, sim.dt, sim.nsub, sim.episode(), sim.sim_state(), sim.step_out(), sim.actions, held,
            params, state, out,
        )  # fmt: skip
        if code < 0:
            sim.raise_bad_action(out.live)

    def _python_periods(self, residual: np.ndarray, out: AgentStepOut) -> None:
        """The agent step's control periods, one ``advance`` and one ``act_where`` each."""
        venv, live = self.venv, out.live
        for _ in range(self.agent_period):
            te, tr = venv.advance(env_action(self._base_action, self.beta, residual, self._clip), live)
            out.reward[live] += venv.rewards[live]
            # Also at the last observation of episodes that just ended (they are frozen from now).
            self._base_action[live] = self.base.act_where(venv.observations, live)[live]
            out.terminated[...] |= te
            out.truncated[...] |= tr
            live &= ~(te | tr)
            if not live.any():
                break

    def step(self, actions: np.ndarray):
        a = _residual(actions, (self.num_envs, 4))
        venv = self.venv
        n = self.num_envs
        out = AgentStepOut(
            base_action=self._base_action, live=np.ones(n, dtype=np.bool_), reward=np.zeros(n),
            terminated=np.zeros(n, dtype=np.bool_), truncated=np.zeros(n, dtype=np.bool_),
        )  # fmt: skip
        if self.law is None:
            self._python_periods(a, out)
        else:
            self._compiled_periods(a, out)
        reward, terminated, truncated = out.reward, out.terminated, out.truncated
        info: dict[str, Any] = {
            "t": venv.times.copy(),
            "termination_reason": self._reasons[np.where(terminated, venv.reasons, 0)],
            "_t": np.ones(self.num_envs, dtype=np.bool_),
            "_termination_reason": np.ones(self.num_envs, dtype=np.bool_),
        }
        ended = terminated | truncated
        if ended.any():
            info["final_obs"] = self._agent_obs()
            info["_final_obs"] = ended.copy()
            info["final_info"] = {
                "t": info["t"].copy(),
                "termination_reason": info["termination_reason"].copy(),
                "_t": ended.copy(),
                "_termination_reason": ended.copy(),
            }
            info["_final_info"] = ended.copy()
            info = self.venv.restart(ended, info)
            self.base.reset(self.num_envs, ended)
            self._base_action[ended] = self.base.act_where(venv.observations, ended)[ended]
            info["termination_reason"][ended] = ""  # the new episodes' (restart wrote t = 0)
        info["base_action"] = self._base_action.copy()
        info["_base_action"] = np.ones(self.num_envs, dtype=np.bool_)
        return self._agent_obs(), reward, terminated, truncated, info

    def close(self, **kwargs: Any) -> None:
        self.venv.close()

    def __repr__(self) -> str:
        return f"ResidualVectorEnv({self.scenario.id}, base={self.base.name}, num_envs={self.num_envs})"


class ResidualPolicy:
    """A residual agent on top of its base controller, as one batched policy.

    ``residual_fn`` maps agent observations (N, 34) float32 to residuals (N, 4); it is called at
    the first control step of an episode and every ``agent_period`` steps after, exactly when the
    residual envs ask the agent. ``act(obs)`` then returns the env action, so
    ``simulate(policy, scenario, policy=policy.act)`` runs the pair. All episodes of a batch must
    start together (``reset(n)``), as in :func:`~quad_ftc_gym.rollout.simulate`.
    """

    law = None

    def __init__(
        self,
        residual_fn: Callable[[np.ndarray], np.ndarray],
        base: Controller,
        beta: Sequence[float] = DEFAULT_BETA,
        agent_period: int = DEFAULT_AGENT_PERIOD,
        clip: bool = True,
        name: str = "residual",
    ) -> None:
        self.residual_fn = residual_fn
        self.base = base
        self.beta = validate_beta(beta)
        self.agent_period = validate_agent_period(agent_period)
        self.clip = clip
        self.name = name
        self.action_map = base.action_map
        self._k = 0
        self._residual = np.zeros((0, 4))

    def reset(self, n_envs: int = 1) -> None:
        self.base.reset(n_envs)
        self._k = 0
        self._residual = np.zeros((n_envs, 4))

    def act(self, obs: np.ndarray) -> np.ndarray:
        o = np.asarray(obs, dtype=np.float32)
        if o.ndim != 2 or o.shape[1] != D.OBS_DIM:
            raise ValueError(f"ResidualPolicy.act takes a batch of observations (N, 30), got {o.shape}")
        if self._residual.shape[0] != o.shape[0]:
            self.reset(o.shape[0])
        base_action = self.base.act(o)
        if self._k % self.agent_period == 0:
            self._residual = _residual(self.residual_fn(agent_observation(o, base_action)), (o.shape[0], 4))
        self._k += 1
        return env_action(base_action, self.beta, self._residual, self.clip)


#: Held-out schedules of ``heldout-faults`` used for model selection (training validation):
#: 900-999, so that it never sees evaluation's 0-99.
VALIDATION_START = 900


def validation_metrics(policy: Any, scenario: Any, indices: Sequence[int]) -> dict[str, Any]:
    """ITAE and control energy per channel (means over episodes), failures and the mean time
    flown (``survival`` [s]) of ``policy`` on held-out schedules ``indices`` (seed k and schedule
    k for index k), with the metrics of ``python -m eval`` (``metrics.EPISODE_METRICS``)."""
    from quad_ftc_gym.metrics import trajectory_metrics
    from quad_ftc_gym.rollout import simulate

    idx = list(indices)
    tr = simulate(policy, scenario, seeds=idx, options=[{"fault_index": k} for k in idx], policy=policy.act)
    m = trajectory_metrics(tr, ("itae", "control_energy"))
    return {
        "itae": m["itae"].mean(axis=0),
        "energy": m["control_energy"].mean(axis=0),
        "failures": sum(bool(r) for r in tr.reason),
        "survival": float(np.mean(tr.end_step) * tr.dt),
    }

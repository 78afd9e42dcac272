"""Residual control: an agent learns a correction on top of a fixed controller.

:class:`ResidualWrapper` wraps ``QuadAttitudeFault-v0``. Every control step the base controller
computes its action from the observation; the agent's residual ``a`` (Box(-1, 1, (4,))) is held
for ``agent_period`` control steps, and the env receives

    a_env = clip(a_base(obs) + beta * a, -1, 1)      (digital setting; no clip with ideal actuators)

with ``beta`` per channel in the env's normalised action units (default 0.05 of the full range:
about 6.9 N of thrust, 0.78 N m of roll and pitch torque and 7.8 N m of yaw torque on the
default airframe). A zero residual reproduces the base controller bit for bit. The agent sees the
env's observation followed by the base controller's action (34 entries); its reward is the sum of
the env rewards over the period; the episode ends when the env's does.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from quad_ftc_gym.controllers.base import Controller
from quad_ftc_gym.dynamics import OBS_DIM

__all__ = ["ResidualWrapper"]

DEFAULT_BETA = (0.05, 0.05, 0.05, 0.05)


class ResidualWrapper(gym.Wrapper):
    """Residual actions on top of ``base`` (see the module docstring).

    Parameters
    ----------
    env : gym.Env
        A ``QuadAttitudeFault-v0`` env (wrappers allowed).
    base : Controller
        The fixed controller, built for this env (``NPFTC.for_env(env)``).
    beta : 4 floats in (0, 2]
        Residual scale per channel (z, phi, theta, psi), in normalised action units.
    agent_period : int
        Control steps per agent decision (the residual is held in between).
    """

    def __init__(
        self, env: gym.Env, base: Controller, beta: tuple[float, ...] = DEFAULT_BETA, agent_period: int = 1
    ) -> None:
        super().__init__(env)
        b = np.asarray(beta, dtype=np.float64)
        if b.shape != (4,) or not np.all(np.isfinite(b)) or np.any(b <= 0) or np.any(b > 2):
            raise ValueError(f"beta = {beta!r} must be 4 numbers in (0, 2] (normalised action units per channel)")
        if not (isinstance(agent_period, int) and agent_period >= 1):
            raise ValueError(f"agent_period must be an integer >= 1 control steps, got {agent_period!r}")
        self.base = base
        self.beta = b
        self.agent_period = agent_period
        self.action_space = spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(OBS_DIM + 4,), dtype=np.float32)
        self._obs = np.zeros(OBS_DIM, dtype=np.float32)
        self._clip = bool(env.unwrapped.scenario.actuator.limited)

    def _agent_obs(self) -> np.ndarray:
        return np.concatenate([self._obs, self._base_action.astype(np.float32)])

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        self._obs, info = self.env.reset(seed=seed, options=options)
        self.base.reset(1)
        self._base_action = self.base.act(self._obs)
        return self._agent_obs(), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (4,):
            raise ValueError(f"residual action must have shape (4,), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"residual action {a.tolist()} is not finite (check the agent's output for NaN or inf)")
        a = np.clip(a, -1.0, 1.0)
        total = 0.0
        terminated = truncated = False
        info: dict[str, Any] = {}
        for _ in range(self.agent_period):
            env_action = self._base_action + self.beta * a
            if self._clip:
                env_action = np.clip(env_action, -1.0, 1.0)
            self._obs, reward, terminated, truncated, info = self.env.step(env_action)
            total += float(reward)
            if terminated or truncated:
                break
            self._base_action = self.base.act(self._obs)
        info["base_action"] = self._base_action.copy()
        return self._agent_obs(), total, terminated, truncated, info

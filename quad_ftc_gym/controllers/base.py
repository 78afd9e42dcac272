"""One interface for everything that acts: fixed controllers here, trained agents in ``agents/``.

A controller is built from the *nominal* airframe and the env's control period and action map; it
never reads the env. ``act(obs)`` takes one observation (30,) or a batch (N, 30) and returns
float64 actions in the env's action space ((4,) or (N, 4)); ``reset(n_envs)`` starts episodes.
``predict`` has stable-baselines3's signature, so SB3's ``evaluate_policy`` and our evaluation run
controllers and agents alike.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np
from typing_extensions import Self

from quad_ftc_gym.actuators import ActionMap
from quad_ftc_gym.dynamics import OBS_DIM
from quad_ftc_gym.params import QuadParams

__all__ = ["CompiledController", "Controller"]


class Controller(ABC):
    """Base class of the fixed controllers (a policy with internal state per episode)."""

    name: str = "controller"
    #: A compiled batch law ``law(obs, p_nom, gains, centers, state_a, state_b, dt, adapt, u, s)``
    #: that ``rollout.simulate`` runs inside its compiled loop; None: Python path only.
    law: Any = None
    adapt: bool = True

    def __init__(self, nominal: QuadParams, dt: float, action_map: ActionMap | None = None) -> None:
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"control period dt must be > 0 s, got {dt!r}")
        self.nominal = nominal
        self.dt = float(dt)
        self.action_map = action_map if action_map is not None else ActionMap.for_airframe(nominal)
        self._center = np.asarray(self.action_map.center)
        self._half = np.asarray(self.action_map.half)
        self.n_envs = 0

    @classmethod
    def for_env(cls, env: Any, **kwargs: Any) -> Self:
        """Build for a (single or vector) env: its nominal airframe, control period, action map."""
        base = env.unwrapped
        return cls(base.scenario.nominal, base.dt, ActionMap.for_airframe(base.scenario.nominal), **kwargs)

    def reset(self, n_envs: int = 1, mask: np.ndarray | None = None) -> None:
        """Start new episodes: all ``n_envs`` of them, or those where ``mask`` is True."""
        if mask is None or self.n_envs != n_envs:
            self.n_envs = n_envs
            self._reset_state(np.ones(n_envs, dtype=np.bool_), fresh=True)
        else:
            self._reset_state(np.asarray(mask, dtype=np.bool_), fresh=False)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Actions for observations (30,) -> (4,) or (N, 30) -> (N, 4)."""
        o = np.asarray(obs)
        single = o.ndim == 1
        o2 = o.reshape(1, -1) if single else o
        if o2.ndim != 2 or o2.shape[1] != OBS_DIM:
            raise ValueError(f"observation must have shape (30,) or (N, 30), got {o.shape}")
        if self.n_envs != o2.shape[0]:
            self.reset(o2.shape[0])
        u = self.command(o2)
        a = (u - self._center) / self._half
        return a[0] if single else a

    def act_where(self, obs: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """Actions (N, 4) for a batch (N, 30) where ``mask`` is True, advancing only those
        episodes' internal state; rows elsewhere are zero. (Batched residual envs restart some
        episodes mid-batch and need the base command of the new ones alone.)"""
        m = np.asarray(mask, dtype=np.bool_)
        if m.all():
            return self.act(obs)
        raise NotImplementedError(
            f"{type(self).__name__} cannot act on part of a batch; derive from CompiledController"
        )

    def predict(
        self,
        observation: np.ndarray,
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """stable-baselines3's ``predict``: episode starts reset the controller's state there."""
        o = np.asarray(observation)
        n = 1 if o.ndim == 1 else o.shape[0]
        if episode_start is not None and np.any(episode_start):
            self.reset(n, np.atleast_1d(np.asarray(episode_start, dtype=np.bool_)))
        return self.act(o).astype(np.float32 if o.dtype == np.float32 else np.float64), state

    def law_args(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(nominal params, gains, centers, state_a, state_b) for ``law``, in the order of its
        parameters after ``obs``, after ``reset``."""
        raise NotImplementedError(f"{type(self).__name__} has no compiled law")

    @abstractmethod
    def command(self, obs: np.ndarray) -> np.ndarray:
        """Virtual inputs (N, 4) [N, N m] for observations (N, 30); advances internal state."""

    @abstractmethod
    def _reset_state(self, mask: np.ndarray, fresh: bool) -> None:
        """Reset internal state where ``mask``; ``fresh``: (re)allocate for ``self.n_envs``."""


class CompiledController(Controller):
    """A controller whose law is a compiled batch function with the common signature
    ``law(obs, p_nom, gains, centers, state_a, state_b, dt, adapt, u_out, s_out)``.

    Per-episode state lives in ``state_a`` (N, 4, width) and ``state_b`` (N, 4), reset to the
    values of :meth:`_initial_state`; ``s`` (N, 4) holds the law's last sliding variables (or
    errors). ``rollout.simulate`` runs the shipped laws inside its compiled loop with exactly
    these arrays, so both paths share one state. A compiled controller is listed in
    ``quad_ftc_gym.controllers.CONTROLLERS``; ``rollout.simulate`` refuses one that is not.
    """

    def __init__(
        self, nominal: QuadParams, dt: float, action_map: ActionMap | None, gains: Any, adapt: bool = True
    ) -> None:
        super().__init__(nominal, dt, action_map)
        self.gains = gains
        self.adapt = adapt
        self._g = gains.pack()
        self._p = nominal.pack()
        self._centers = self._law_centers()
        self.state_a = np.zeros((0, 4, self._state_width()))
        self.state_b = np.zeros((0, 4))
        self.s = np.zeros((0, 4))

    def _law_centers(self) -> np.ndarray:
        return np.zeros(1)

    def _state_width(self) -> int:
        return 1

    def _initial_state(self) -> tuple[float, float]:
        return 0.0, 0.0

    def _reset_state(self, mask: np.ndarray, fresh: bool) -> None:
        if fresh:
            self.state_a = np.zeros((self.n_envs, 4, self._state_width()))
            self.state_b = np.zeros((self.n_envs, 4))
            self.s = np.zeros((self.n_envs, 4))
        a0, b0 = self._initial_state()
        self.state_a[mask] = a0
        self.state_b[mask] = b0
        self.s[mask] = 0.0

    def law_args(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return self._p, self._g, self._centers, self.state_a, self.state_b

    def command(self, obs: np.ndarray) -> np.ndarray:
        u = np.empty((obs.shape[0], 4))
        self.law(obs, self._p, self._g, self._centers, self.state_a, self.state_b, self.dt, self.adapt, u, self.s)
        return u

    def act_where(self, obs: np.ndarray, mask: np.ndarray) -> np.ndarray:
        o = np.asarray(obs)
        m = np.asarray(mask, dtype=np.bool_)
        if o.ndim != 2 or o.shape[1] != OBS_DIM or m.shape != (o.shape[0],):
            raise ValueError(f"act_where needs observations (N, 30) and a mask (N,), got {o.shape} and {m.shape}")
        if self.n_envs != o.shape[0]:
            self.reset(o.shape[0])
        if m.all():
            return self.act(o)
        idx = np.flatnonzero(m)
        a, b, s = self.state_a[idx], self.state_b[idx], self.s[idx]  # copies; the law runs on them
        u = np.empty((idx.size, 4))
        self.law(o[idx], self._p, self._g, self._centers, a, b, self.dt, self.adapt, u, s)
        self.state_a[idx], self.state_b[idx], self.s[idx] = a, b, s
        out = np.zeros((o.shape[0], 4))
        out[idx] = (u - self._center) / self._half
        return out

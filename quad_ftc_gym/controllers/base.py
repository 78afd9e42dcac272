"""One interface for everything that acts: fixed controllers here, trained agents in ``agents/``.

A controller is built from the *nominal* airframe and the env's control period and action map; it
never reads the env. ``act(obs)`` takes one observation (30,) or a batch (N, 30) and returns
float64 actions in the env's action space ((4,) or (N, 4)); ``reset(n_envs)`` starts episodes.
``predict`` has stable-baselines3's signature, so SB3's ``evaluate_policy`` and our evaluation run
controllers and agents alike.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
from typing_extensions import Self

from quad_ftc_gym._cache import kernel
from quad_ftc_gym._checks import bool_mask, real_array
from quad_ftc_gym.actuators import ActionMap
from quad_ftc_gym.dynamics import OBS_DIM
from quad_ftc_gym.params import QuadParams

__all__ = ["CompiledController", "Controller", "Hover", "HoverParams", "NoState", "hover_core"]


#: The range of a law's positive scale gains (gains, predefined times, widths): past it the laws'
#: products and squares overflow or underflow (a width of 1e-300 squares to 0 and divides by it).
GAIN_RANGE = (1e-9, 1e9)


def _in_range(value: object) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, float)) and GAIN_RANGE[0] <= value <= GAIN_RANGE[1]


def check_scale_gain(owner: str, name: str, value: object) -> None:
    """Raise ValueError unless ``value`` is a number in :data:`GAIN_RANGE`."""
    if not _in_range(value):
        raise ValueError(
            f"{owner}.{name} = {value!r} must be a finite number in [{GAIN_RANGE[0]:g}, {GAIN_RANGE[1]:g}]"
        )


def check_channel_gains(owner: str, name: str, values: Sequence[object], unit: str) -> None:
    """Raise ValueError unless ``values`` are 4 numbers (one per channel) in :data:`GAIN_RANGE`."""
    if len(values) != 4 or not all(_in_range(v) for v in values):
        lo, hi = GAIN_RANGE
        raise ValueError(f"{owner}.{name} = {values!r} must be 4 numbers in [{lo:g}, {hi:g}] [{unit}]")


def _observations(obs: Any) -> np.ndarray:
    """``obs`` as the compiled laws read it: a C-contiguous float32 or float64 array (the env's
    observations are float32; integers are taken as float64, so that no law is compiled again for
    them). Complex, bool or object observations raise instead of failing inside numba."""
    o = real_array(obs, "observations")
    if o.dtype.kind != "f" or o.dtype.itemsize < 4:
        o = o.astype(np.float64)
    return o if o.flags.c_contiguous else np.ascontiguousarray(o)


class Controller(ABC):
    """Base class of the fixed controllers (a policy with internal state per episode)."""

    name: str = "controller"
    #: The flat entry of a compiled law (see ``CompiledController``); None: Python path only.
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
    def for_scenario(cls, scenario: Any, **kwargs: Any) -> Self:
        """Build for a scenario's vehicle: its nominal airframe, control period and action map.
        A controller with a model of the vehicle's actuators (INDI) also takes what its setting
        says of them."""
        return cls(scenario.nominal, scenario.control_dt, ActionMap.for_airframe(scenario.nominal), **kwargs)

    @classmethod
    def for_env(cls, env: Any, **kwargs: Any) -> Self:
        """Build for a (single or vector) env: :meth:`for_scenario` of its scenario."""
        return cls.for_scenario(env.unwrapped.scenario, **kwargs)

    def reset(self, n_envs: int = 1, mask: np.ndarray | None = None) -> None:
        """Start new episodes: all ``n_envs`` of them, or those where ``mask`` is True."""
        if mask is None or self.n_envs != n_envs:
            self.n_envs = n_envs
            self._reset_state(np.ones(n_envs, dtype=np.bool_), fresh=True)
        else:
            self._reset_state(bool_mask(mask, n_envs), fresh=False)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Actions for observations (30,) -> (4,) or (N, 30) -> (N, 4)."""
        o = _observations(obs)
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
        m = bool_mask(mask, np.shape(obs)[0] if np.ndim(obs) == 2 else 1)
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

    @abstractmethod
    def command(self, obs: np.ndarray) -> np.ndarray:
        """Virtual inputs (N, 4) [N, N m] for observations (N, 30); advances internal state."""

    @abstractmethod
    def _reset_state(self, mask: np.ndarray, fresh: bool) -> None:
        """Reset internal state where ``mask``; ``fresh``: (re)allocate for ``self.n_envs``."""


class NoState(NamedTuple):
    """The state bundle of a law without per-episode state."""


class CompiledController(Controller):
    """A controller whose law is compiled, in two entries over two bundles of arrays:

    - ``core(obs, params, state, dt, adapt, u_out, s_out)``: the law on its bundles, typed named
      tuples of arrays of the controller's own classes ``Params`` (fixed: nominal airframe,
      packed gains, ...) and ``State`` (per episode, (N, ...) each). ``rollout``'s compiled loops
      call it, one loop per law of the table, so each law keeps whatever state it needs;
    - ``law(obs, *params, *state, dt, adapt, u_out, s_out)``: its flat entry for calls from
      Python, since passing named tuples into numba costs microseconds per call. Its parameters
      are the bundles' fields in order (``tests/test_controllers.py`` checks every law's).

    ``s_out`` (N, 4) receives the law's sliding variables (or errors). ``rollout.simulate`` runs
    the law inside its compiled loop with exactly these arrays, so both paths share one state. A
    compiled controller is listed in ``quad_ftc_gym.controllers.CONTROLLERS``; ``rollout``
    refuses one that is not.
    """

    core: Any = None
    Params: type = NoState
    State: type = NoState

    def __init__(
        self, nominal: QuadParams, dt: float, action_map: ActionMap | None, gains: Any, adapt: bool = True
    ) -> None:
        super().__init__(nominal, dt, action_map)
        self.gains = gains
        self.adapt = adapt
        self.params = self._params()
        self.state = self._new_state(0)
        self.s = np.zeros((0, 4))

    @abstractmethod
    def _params(self) -> tuple[np.ndarray, ...]:
        """The ``Params`` bundle."""

    def _new_state(self, n: int) -> tuple[np.ndarray, ...]:
        """A ``State`` bundle for ``n`` episodes (values set by ``_initial_state``)."""
        return NoState()

    def _initial_state(self, mask: np.ndarray) -> None:
        """Set the state of the episodes where ``mask`` to its initial values (default zero)."""
        for arr in self.state:
            arr[mask] = 0.0

    def _reset_state(self, mask: np.ndarray, fresh: bool) -> None:
        if fresh:
            self.state = self._new_state(self.n_envs)
            self.s = np.zeros((self.n_envs, 4))
        self._initial_state(mask)
        self.s[mask] = 0.0

    def law_args(self) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
        """The (params, state) bundles ``core`` takes, after ``reset``."""
        return self.params, self.state

    def command(self, obs: np.ndarray) -> np.ndarray:
        u = np.empty((obs.shape[0], 4))
        self.law(obs, *self.params, *self.state, self.dt, self.adapt, u, self.s)
        return u

    def act_where(self, obs: np.ndarray, mask: np.ndarray) -> np.ndarray:
        o = _observations(obs)
        if o.ndim != 2 or o.shape[1] != OBS_DIM:
            raise ValueError(f"act_where needs observations (N, 30) and a mask (N,), got observations {o.shape}")
        m = bool_mask(mask, o.shape[0])
        if self.n_envs != o.shape[0]:
            self.reset(o.shape[0])
        if m.all():
            return self.act(o)
        idx = np.flatnonzero(m)
        part = [arr[idx] for arr in self.state]  # copies; the law runs on them
        s = self.s[idx]
        u = np.empty((idx.size, 4))
        self.law(o[idx], *self.params, *part, self.dt, self.adapt, u, s)
        for arr, new in zip(self.state, part):
            arr[idx] = new
        self.s[idx] = s
        out = np.zeros((o.shape[0], 4))
        out[idx] = (u - self._center) / self._half
        return out


class HoverParams(NamedTuple):
    """What :func:`hover_core` reads: the action map's centre (4,) [N, N m]."""

    center: np.ndarray


@kernel(inline="always")
def hover_core(obs, prm, st, dt, adapt, u_out, s_out):
    """:class:`Hover` as a compiled law on bundles (``CompiledController.core``'s signature): the
    centre of the action map, nominal hover, for every observation; ``s_out`` is zero."""
    for i in range(obs.shape[0]):
        for ch in range(4):
            u_out[i, ch] = prm.center[ch]
            s_out[i, ch] = 0.0


class Hover(Controller):
    """No controller: the action 0 always (hover thrust of the nominal airframe, no torques).

    The base of an agent that learns from scratch (``agents.residual`` with ``base="none"`` and
    full authority, ``beta = 1``): the agent's action is then the env's action itself. Not a
    fixed controller of ``CONTROLLERS``: it falls over at once (the initial attitude error and the
    disturbances are never corrected). Its compiled law :func:`hover_core` is for the residual
    env's compiled agent step (``residual.ResidualVectorEnv``), which runs every base's law.
    """

    name = "none"
    core = staticmethod(hover_core)

    def law_args(self) -> tuple[HoverParams, NoState]:
        """The (params, state) bundles ``core`` takes."""
        return HoverParams(np.asarray(self.action_map.center, dtype=np.float64)), NoState()

    def command(self, obs: np.ndarray) -> np.ndarray:
        return np.broadcast_to(self._center, (obs.shape[0], 4)).copy()

    def act_where(self, obs: np.ndarray, mask: np.ndarray) -> np.ndarray:
        return np.zeros((np.asarray(obs).shape[0], 4))

    def _reset_state(self, mask: np.ndarray, fresh: bool) -> None:
        pass

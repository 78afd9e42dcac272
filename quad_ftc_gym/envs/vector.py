"""Native batched vector env of ``QuadAttitudeFault-v0`` on the same compiled physics."""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from quad_ftc_gym import dynamics as D
from quad_ftc_gym._checks import bool_mask, is_whole
from quad_ftc_gym.actuators import RotorDynamics
from quad_ftc_gym.batch import STEP_OUTPUTS, SimBatch, action_space, info_fields, observation_space, with_effects
from quad_ftc_gym.envs.quad_attitude_fault import QuadAttitudeFaultEnv
from quad_ftc_gym.scenarios import Scenario, make_scenario
from quad_ftc_gym.sensors import SensorModel

__all__ = ["QuadAttitudeFaultVectorEnv"]


def _readonly(arr: np.ndarray) -> np.ndarray:
    view = arr.view()
    view.flags.writeable = False
    return view


def _python_int(value: Any) -> Any:
    """A numpy integer seed as the Python int Gymnasium's seeding takes; anything else as it is
    (seeding names what it refuses)."""
    return int(value) if isinstance(value, np.integer) else value


def sub_env_seeds(seed: Any, n: int) -> list[int | None]:
    """One seed per sub-env from a vector env's ``reset(seed=...)``: ``seed + i`` for a whole
    number, the list as given (numpy integers as Python ints), or None for each."""
    if seed is None:
        return [None] * n
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
        return [int(seed) + i for i in range(n)]
    if isinstance(seed, (Sequence, np.ndarray)) and not isinstance(seed, str):
        seeds = [_python_int(s) for s in seed]
        if len(seeds) != n:
            raise ValueError(f"got {len(seeds)} seeds for {n} envs")
        return seeds
    raise TypeError(
        f"seed must be a whole number (sub-env i takes seed + i), one seed or None per sub-env, or None; got {seed!r}"
    )


def _holders(arrays: tuple[np.ndarray, ...]) -> int:
    """The most references any of ``arrays`` has (a view of an array is one more of its base)."""
    return max(sys.getrefcount(a) for a in arrays)


class _OutputPool:
    """The arrays ``step`` returns (``batch.STEP_OUTPUTS``: observations, reward and info rows,
    saturation flags), reused without copying.

    Each step writes into a set of arrays that nothing outside this pool refers to any more
    (``sys.getrefcount``): an observation or info that a caller kept is never written again, and in
    the usual loop, which drops a step's results when the next returns, two or three sets
    circulate. Stepping into them instead of copying the batch's arrays afterwards saves reading
    what the other core's threads wrote (170 us per step at 4096 envs) and the page faults of
    allocating megabytes per step (500 us per realistic step, where the freed arrays went back to
    the system).
    """

    def __init__(self, sim: SimBatch, size: int = 4) -> None:
        self._sim = sim
        self._size = size
        self._sets: list[tuple[np.ndarray, ...]] = []
        self._free = _holders((np.empty(1),))  # an array held by one tuple only

    def take(self) -> tuple[np.ndarray, ...]:
        sim = self._sim
        if self._sets and self._sets[0][2].shape != sim.info.shape:  # the batch grew its info rows
            self._sets.clear()
        for arrays in self._sets:
            if arrays[0] is not sim.obs and _holders(arrays) <= self._free:
                return arrays
        arrays = tuple(np.empty_like(getattr(sim, name)) for name in STEP_OUTPUTS)
        if len(self._sets) < self._size:
            self._sets.append(arrays)
        return arrays


class QuadAttitudeFaultVectorEnv(VectorEnv):
    """``num_envs`` copies of :class:`~quad_ftc_gym.envs.QuadAttitudeFaultEnv` in one batch.

    Every sub-env has its own generator (``reset(seed=s)`` seeds sub-env ``i`` with ``s + i``, or
    with ``seed[i]`` for a list), hence its own fault schedule, disturbance and initial state.
    Step for step identical to the single env with the same seed. Autoreset: ``"next_step"``
    (Gymnasium's default) or ``"same_step"`` (ended episodes restart within the step; their last
    observation and info are in ``info["final_obs"]`` and ``info["final_info"]``).
    ``reset(options=...)`` takes the single env's options for every sub-env, plus ``reset_mask``.
    Batches of 64 or more run on all cores.

    >>> import gymnasium as gym, quad_ftc_gym
    >>> envs = gym.make_vec("QuadAttitudeFault-v0", num_envs=8)
    >>> obs, info = envs.reset(seed=0)
    """

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 1,
        scenario: str | Scenario = "paper-tracking",
        setting: str | None = None,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        parallel: bool | None = None,
        max_episode_steps: int | None = None,
        delay: int | None = None,
        rotor: RotorDynamics | Mapping[str, Any] | bool | None = None,
        sensor: SensorModel | Mapping[str, Any] | bool | None = None,
    ) -> None:
        aliases = {"next_step": AutoresetMode.NEXT_STEP, "same_step": AutoresetMode.SAME_STEP}
        if isinstance(autoreset_mode, AutoresetMode):
            mode = autoreset_mode
        elif autoreset_mode in aliases:
            mode = aliases[autoreset_mode]
        else:
            try:
                mode = AutoresetMode(autoreset_mode)
            except ValueError:
                raise ValueError(
                    f"unknown autoreset_mode {autoreset_mode!r}; valid: 'next_step', 'same_step' or AutoresetMode"
                ) from None
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"autoreset_mode {mode} is not supported; use NEXT_STEP or SAME_STEP")
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.autoreset_mode = mode
        if not is_whole(num_envs):
            raise ValueError(f"num_envs must be a whole number >= 1, got {num_envs!r}")
        self.num_envs = int(num_envs)
        self.scenario = with_effects(make_scenario(scenario, setting), delay=delay, rotor=rotor, sensor=sensor)
        self._sim = SimBatch(self.num_envs, self.scenario, parallel, limit=max_episode_steps)
        self.single_action_space = action_space()
        self.single_observation_space = observation_space()
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._rngs: list[np.random.Generator] = [seeding.np_random()[0] for _ in range(self.num_envs)]
        self._autoreset = np.zeros(self.num_envs, dtype=np.bool_)
        self._all = np.ones(self.num_envs, dtype=np.bool_)
        self._none = np.zeros(self.num_envs, dtype=np.bool_)
        self._none.flags.writeable = False  # shared: no sub-env resets, no episode ended
        self._reason_names = np.array(D.REASONS, dtype=object)
        self._no_reasons = np.full(self.num_envs, "", dtype=object)
        self._no_reasons.flags.writeable = False
        self._started = False
        self._needs_reset = True  # until a reset succeeds: a failed one may have reset only some sub-envs
        self._outputs = _OutputPool(self._sim)
        self._returned = False  # the batch's output arrays are the ones the last step returned

    @property
    def dt(self) -> float:
        return self._sim.dt

    @property
    def sim(self) -> SimBatch:
        """The engine (``quad_ftc_gym.batch.SimBatch``): states, schedules, scenarios per sub-env."""
        return self._sim

    # -- The batch interface for wrappers that step sub-envs unevenly (``residual.ResidualVectorEnv``):
    # ``advance`` and ``restart`` below, and these read-only views of the last step's results,
    # valid until the next call that steps or restarts.
    @property
    def observations(self) -> np.ndarray:
        """Current observations (N, 30), float32."""
        return _readonly(self._sim.obs)

    @property
    def rewards(self) -> np.ndarray:
        """Rewards (N,) of the sub-envs the last ``advance`` stepped."""
        return _readonly(self._sim.rew[:, 3])

    @property
    def times(self) -> np.ndarray:
        """Time (N,) of the current observations [s]."""
        return _readonly(self._sim.info[:, D.I_T_OBS])

    @property
    def reasons(self) -> np.ndarray:
        """Termination reason codes (N,) (index into ``dynamics.REASONS``; 0: none)."""
        return _readonly(self._sim.reason)

    def _detach(self) -> None:
        """Before anything but a step writes the batch's outputs (a reset, the batch interface): if
        they are the arrays the last step returned, continue in copies, so that the caller's stay
        as they were."""
        if self._returned:
            sim = self._sim
            arrays = self._outputs.take()
            for dst, name in zip(arrays, STEP_OUTPUTS):
                np.copyto(dst, getattr(sim, name))
            sim.use_outputs(arrays)
            self._returned = False

    def reset(
        self, *, seed: int | Sequence[int | None] | np.ndarray | None = None, options: dict[str, Any] | None = None
    ):
        self._detach()
        opts = dict(options or {})
        mask = bool_mask(opts.pop("reset_mask", self._all), self.num_envs, "reset_mask")
        if not self._started and not mask.all():
            raise ValueError("the first reset() must reset every sub-env: leave out reset_mask, or set it all True")
        seeds = sub_env_seeds(seed, self.num_envs)
        info: dict[str, Any] = {}
        resets = []
        self._needs_reset = True
        for i in np.flatnonzero(mask):
            if seeds[i] is not None or not self._started:
                self._rngs[i] = seeding.np_random(seeds[i])[0]
            resets.append((int(i), self._sim.reset_one(int(i), self._rngs[i], opts)))
        self._add_reset_infos(info, resets)
        self._started = True
        self._needs_reset = False
        self._autoreset = self._autoreset & ~mask
        return self._sim.obs.copy(), info

    def _add_reset_infos(self, infos: dict[str, Any], resets: list[tuple[int, dict[str, Any]]]) -> None:
        """Merge sub-envs' reset infos in Gymnasium's batched form (value arrays + ``_key`` masks),
        one pass per key: each mask is copied once however many sub-envs reset."""
        if not resets:
            return
        for key, first in resets[0][1].items():
            if key not in infos:
                if isinstance(first, np.ndarray):
                    infos[key] = np.zeros((self.num_envs, *first.shape), dtype=first.dtype)
                elif isinstance(first, float):
                    infos[key] = np.zeros(self.num_envs)
                else:
                    infos[key] = np.full(self.num_envs, None, dtype=object)
                mask = np.zeros(self.num_envs, dtype=np.bool_)
            else:
                mask = infos["_" + key].copy()  # step masks are shared, read-only arrays
            values = infos[key]
            for i, info in resets:
                values[i] = info[key]
                mask[i] = True
            infos["_" + key] = mask

    def _step_infos(self, stepping: np.ndarray, terminated: np.ndarray, any_ended: bool = True) -> dict[str, Any]:
        """Gymnasium's batched info: views of this step's own info and reward rows (``_OutputPool``)."""
        sim = self._sim
        out = info_fields(
            sim.info, sim.rew, sim.saturated, sim.obs if sim.any_sensing else None
        )  # this step's own arrays (_OutputPool)
        if any_ended and terminated.any():
            out["termination_reason"] = self._reason_names[np.where(terminated, self._sim.reason, 0)]
        else:  # the common case: one shared read-only array of "" instead of 4096 new strings
            out["termination_reason"] = self._no_reasons
        mask = stepping.copy()
        mask.flags.writeable = False  # one mask shared by every key
        for key in list(out):
            out["_" + key] = mask
        return out

    def advance(self, actions: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Batch interface: one control period for the sub-envs where ``mask``, no autoreset, no
        info dicts (results in ``observations``, ``rewards``, ``times``, ``reasons``). Returns
        (terminated, truncated) as the kernel decided them, False outside ``mask``."""
        self._check_reset()
        mask = bool_mask(mask, self.num_envs)
        self._detach()
        sim = self._sim
        sim.step(actions, mask)
        return sim.terminated.copy(), sim.truncated.copy()  # the kernel decides; False outside mask

    def sim_to_step(self) -> SimBatch:
        """Batch interface: the engine, for a caller that steps it in its own compiled loop (the
        residual env runs an agent step of several control periods in one call). Raises before
        the first reset, as ``advance`` does, and detaches the arrays the last ``step`` returned,
        so that those stay as they were."""
        self._check_reset()
        self._detach()
        return self._sim

    def restart(self, mask: np.ndarray, infos: dict[str, Any] | None = None) -> dict[str, Any]:
        """Batch interface: start the next episode of every sub-env where ``mask``, each from its own
        generator (as autoreset does); their reset infos are merged, in the batched form, into
        ``infos`` (a new dict if None), which is returned."""
        mask = bool_mask(mask, self.num_envs)
        self._detach()
        return self._restart(mask, infos)

    def _restart(self, mask: np.ndarray, infos: dict[str, Any] | None = None) -> dict[str, Any]:
        out: dict[str, Any] = {} if infos is None else infos
        self._add_reset_infos(out, [(int(i), self._sim.reset_one(int(i), self._rngs[i])) for i in np.flatnonzero(mask)])
        return out

    def _check_reset(self) -> None:
        if self._needs_reset:
            raise RuntimeError(
                "call reset() before step() (and again after a reset that raised: some sub-envs may not have been reset)"
            )

    def step(self, actions: np.ndarray):
        self._check_reset()
        sim = self._sim
        resetting = self._autoreset if self.autoreset_mode == AutoresetMode.NEXT_STEP else self._none
        any_reset = bool(resetting.any())
        stepping = ~resetting if any_reset else self._all
        sim.step(actions, stepping, self._outputs.take())
        self._returned = True
        terminated, truncated = sim.terminated, sim.truncated  # this step's own arrays, as the kernel decided
        reward = sim.rew[:, 3].copy()
        if any_reset:
            reward[resetting] = 0.0
        any_ended = sim.n_ended > 0
        infos = self._step_infos(stepping, terminated, any_ended)
        ended = terminated | truncated if any_ended else self._none
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            if any_reset:
                self._restart(resetting, infos)  # into this step's own arrays
            self._autoreset = ended
        elif any_ended:
            # The returned observation of an ended env starts its next episode: its step info moves
            # to final_info and its top-level entries carry only the reset info (as SyncVectorEnv).
            live = stepping & ~ended
            live.flags.writeable = False
            for key in [k for k in infos if not k.startswith("_")]:
                infos["_" + key] = live
            infos["final_obs"] = sim.obs.copy()
            infos["_final_obs"] = ended.copy()
            # Copies: the resets below write the new episodes' values into `infos`.
            final = {k: np.copy(v) for k, v in infos.items() if not k.startswith("_") and k != "final_obs"}
            final.update({"_" + k: ended.copy() for k in list(final)})
            infos["final_info"] = final
            infos["_final_info"] = ended.copy()
            self._restart(ended, infos)
        return sim.obs, reward, terminated, truncated, infos

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        value = getattr(self, name)
        return (value(*args, **kwargs) if callable(value) else value,) * self.num_envs

    def get_attr(self, name: str) -> tuple[Any, ...]:
        return self.call(name)

    def __repr__(self) -> str:
        return f"QuadAttitudeFaultVectorEnv({self.scenario.id}, num_envs={self.num_envs})"


# The single env's docstring is the spec of both.
QuadAttitudeFaultVectorEnv.__doc__ = (
    (QuadAttitudeFaultVectorEnv.__doc__ or "") + "\n" + (QuadAttitudeFaultEnv.__doc__ or "")
)

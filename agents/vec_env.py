"""stable-baselines3 adapter for the native vector env.

SB3 trains on its own ``VecEnv`` API: same-step reset, ``infos`` as one dict per env, the last
observation of an ended episode in ``info["terminal_observation"]`` and
``info["TimeLimit.truncated"]`` for time-outs. :class:`Sb3VecEnv` gives exactly that on top of
:class:`~quad_ftc_gym.envs.QuadAttitudeFaultVectorEnv` (or :class:`~quad_ftc_gym.residual.ResidualVectorEnv`) in same-step autoreset mode, without
copying the whole Gymnasium info into 4096 dicts every step (``info_keys`` opts keys in).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env import VecEnv

from quad_ftc_gym.envs import QuadAttitudeFaultVectorEnv
from quad_ftc_gym.scenarios import Scenario

__all__ = ["Sb3VecEnv", "make_sb3_vec_env"]


class Sb3VecEnv(VecEnv):
    """A :class:`stable_baselines3.common.vec_env.VecEnv` over the native batched env."""

    def __init__(
        self, venv: QuadAttitudeFaultVectorEnv | Any, info_keys: Iterable[str] = ("termination_reason",)
    ) -> None:
        if venv.autoreset_mode != AutoresetMode.SAME_STEP:
            raise ValueError("Sb3VecEnv needs a vector env built with autoreset_mode='SameStep'")
        self.venv = venv
        self.info_keys = tuple(info_keys)
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions: np.ndarray | None = None
        self._seed: list[int] | None = None
        self._options: dict[str, Any] = {}

    # SB3 VecEnv API -----------------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        obs, _ = self.venv.reset(seed=self._seed, options=self._options or None)
        self._seed = None
        self._options = {}  # as SB3's VecEnv: options apply to the next reset only
        return obs

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seed the next reset. Sub-env seeds are spawned from ``seed`` (``SeedSequence``), so runs
        with seeds s and s + 1 share no sub-env stream (``seed + i`` would share all but one)."""
        if seed is None:
            self._seed = None
            return [None] * self.num_envs
        children = np.random.SeedSequence(seed).spawn(self.num_envs)
        self._seed = [int(c.generate_state(1, np.uint64)[0]) for c in children]
        return list(self._seed)

    def set_options(self, options: list[dict] | dict | None = None) -> None:
        if isinstance(options, list):
            if any(o != options[0] for o in options):
                raise ValueError("Sb3VecEnv takes the same reset options for every env")
            options = options[0] if options else None
        self._options = dict(options or {})

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        obs, reward, terminated, truncated, info = self.venv.step(self._actions)
        self._actions = None
        dones = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for key in self.info_keys:
            values = info.get(key)
            if values is not None:
                for i in range(self.num_envs):
                    infos[i][key] = values[i]
        if dones.any():
            final_obs = info["final_obs"]
            for j in np.flatnonzero(dones):
                infos[j]["terminal_observation"] = final_obs[j]
                infos[j]["TimeLimit.truncated"] = bool(truncated[j] and not terminated[j])
                infos[j]["termination_reason"] = info["final_info"]["termination_reason"][j]
        return obs, reward.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self.venv, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any) -> list[Any]:
        method = getattr(self.venv, method_name)
        return [method(*method_args, **method_kwargs)] * len(self._indices(indices))

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False] * len(self._indices(indices))

    def _indices(self, indices: Any) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return list(indices)


def make_sb3_vec_env(
    num_envs: int, scenario: str | Scenario = "random-faults", setting: str | None = None, **kwargs: Any
) -> Sb3VecEnv:
    """A ready :class:`Sb3VecEnv` of ``num_envs`` sub-envs (multi-core from 64 envs)."""
    venv = QuadAttitudeFaultVectorEnv(
        num_envs, scenario=scenario, setting=setting, autoreset_mode=AutoresetMode.SAME_STEP, **kwargs
    )
    return Sb3VecEnv(venv)

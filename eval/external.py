"""Policies from outside the package: a factory by import path, or a stable-baselines3 model file.

    python -m eval --policies my_pkg.my_module:make_policy --tasks heldout-faults-digital
    python -m eval --policies path/to/model.zip --tasks heldout-faults-digital

A factory is called with no arguments and returns an object with ``act(obs)`` (actions for
observations) or ``predict(obs)`` (stable-baselines3's: ``(actions, state)``). It receives a
batch of observations (N, 30) and returns actions (N, 4) in the env's action space; a policy that
takes one observation (30,) and returns (4,) is called once per episode. A copy of the object
(``copy.deepcopy``) is tried on the first batch to tell which of the two it is, so the policy
itself is called once per step and sees every observation once (an object that cannot be copied
is tried itself, and then sees its first observation more than once). If the object has
``reset(n_envs)``, it is called at the start of the episodes. Its name in the tables is its
``name`` attribute, else the factory's.

A model file is loaded with the stable-baselines3 algorithm that saved it (read from the file)
and run deterministically on the env's observation at every control step. A ``VecNormalize``
statistics file beside it (``vecnormalize.pkl`` or ``<stem>_vecnormalize.pkl``) normalises the
observations as in training. Both kinds run in any setting; neither runs the continuous-time
yardstick (ideal ``paper-regulation``), which takes fixed controllers only.
"""

from __future__ import annotations

import copy
import importlib
import pickle
import re
from pathlib import Path
from typing import Any

import numpy as np

from quad_ftc_gym._checks import real_array
from quad_ftc_gym.dynamics import OBS_DIM

__all__ = ["ExternalPolicy", "is_external", "load_external"]

_FACTORY = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_]\w*$")


def is_factory(name: str) -> bool:
    return bool(_FACTORY.match(name))


def is_model_file(name: str) -> bool:
    return name.endswith(".zip")


def is_external(name: str) -> bool:
    return is_factory(name) or is_model_file(name)


class ExternalPolicy:
    """Any ``act``/``predict`` object as a batched policy for ``rollout.simulate``."""

    law = None

    def __init__(self, obj: Any, name: str, normalize: Any = None) -> None:
        fn = getattr(obj, "act", None) or getattr(obj, "predict", None)
        if not callable(fn):
            raise TypeError(f"policy {name!r}: {type(obj).__name__} has neither act(obs) nor predict(obs)")
        self.obj = obj
        self.name = name
        self._fn = fn
        self._normalize = normalize
        self._batched: bool | None = None

    def reset(self, n_envs: int = 1) -> None:
        reset = getattr(self.obj, "reset", None)
        if callable(reset):
            reset(n_envs)

    def _call(self, obs: np.ndarray) -> np.ndarray:
        out = self._fn(obs)
        if isinstance(out, tuple):  # predict's (actions, state)
            out = out[0]
        return real_array(out, f"the actions policy {self.name!r} returned").astype(np.float64, copy=False)

    def act(self, obs: np.ndarray) -> np.ndarray:
        o = np.asarray(obs, dtype=np.float32)
        if self._normalize is not None:
            o = np.asarray(self._normalize(o), dtype=np.float32)
        if self._batched is None:  # the first call decides: a batch in, a batch out?
            self._batched = self._takes_batches(o)
        if self._batched:
            return self._checked(self._call(o), o)
        return np.stack([self._checked(self._call(row), row) for row in o])

    def _takes_batches(self, o: np.ndarray) -> bool:
        """Whether the policy answers a batch of observations with a row of actions each, asked of
        a copy of it, so that the policy itself sees every observation once (a stateful one would
        otherwise see its first more than once). One that cannot be copied is asked itself.

        Batched: it answers the batch (N, 4). Not batched: it fails on the batch, or answers one
        observation (4,). A batched answer of another width (N, k) is a batched policy's wrong
        shape, which the first step then reports."""
        try:
            probe = ExternalPolicy(copy.deepcopy(self.obj), self.name)
        except Exception:  # cannot be copied: the policy itself sees the first observation twice
            probe = self
        try:
            a = probe._call(o)
        except Exception:  # a policy of one observation, most likely (else the rows fail alike)
            return False
        if a.shape == (o.shape[0], 4):
            return True
        try:
            one = probe._call(o[0])
        except Exception:
            one = None
        if one is not None and one.shape == (4,):
            return False  # a policy of one observation whose answer to a batch only looked like one
        return a.ndim == 2 and a.shape[0] == o.shape[0]

    def _checked(self, a: np.ndarray, o: np.ndarray) -> np.ndarray:
        expected = (*o.shape[:-1], 4)
        if a.shape != expected:
            raise ValueError(
                f"policy {self.name!r} returned actions of shape {a.shape} for observations of shape {o.shape}; "
                f"expected {expected} (actions (N, 4) for a batch (N, {OBS_DIM}), or (4,) for one observation)"
            )
        return a


def _load_factory(name: str) -> ExternalPolicy:
    module_name, attr = name.split(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as e:
        raise ValueError(f"policy {name!r}: cannot import module {module_name!r} ({e}); is it on sys.path?") from None
    factory = getattr(module, attr, None)
    if not callable(factory):
        raise ValueError(f"policy {name!r}: module {module_name!r} has no callable {attr!r}")
    obj = factory()
    return ExternalPolicy(obj, str(getattr(obj, "name", "") or attr))


def _algorithm_of(path: Path) -> Any:
    """The stable-baselines3 algorithm class that saved ``path`` (from its policy class)."""
    import stable_baselines3 as sb3
    from stable_baselines3.common.save_util import load_from_zip_file

    data, _, _ = load_from_zip_file(path, load_data=True, device="cpu")
    module = getattr((data or {}).get("policy_class"), "__module__", "")
    for algo in ("sac", "td3", "ddpg", "dqn"):
        if f"stable_baselines3.{algo}." in module + ".":
            return getattr(sb3, algo.upper())
    return sb3.PPO  # ActorCriticPolicy: PPO and A2C share it, and the policy is all we run


def _vecnormalize_beside(path: Path) -> Path | None:
    for candidate in (path.with_name(f"{path.stem}_vecnormalize.pkl"), path.with_name("vecnormalize.pkl")):
        if candidate.is_file():
            return candidate
    return None


def _load_model_file(name: str) -> ExternalPolicy:
    path = Path(name)
    if not path.is_file():
        raise FileNotFoundError(
            f"no stable-baselines3 model file at {name!r} (a .zip policy is a model saved by SB3's model.save; "
            "a residual agent is its checkpoint folder)"
        )
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        raise ImportError("stable-baselines3 model files need the rl extra: pip install -e '.[rl]'") from None
    try:
        model = _algorithm_of(path).load(path, device="cpu")
    except Exception as e:
        raise ValueError(f"policy {name!r}: stable-baselines3 cannot load it ({e})") from e
    from agents.residual import rowwise_linear_layers

    # Row by row, like a checkpoint: an episode's actions must not depend on how many episodes
    # share the call (the evaluation runs 25 at a time, a Ray shard --shard at a time).
    rowwise_linear_layers(model.policy)
    shape = getattr(model.observation_space, "shape", None)
    if shape != (OBS_DIM,):
        raise ValueError(
            f"policy {name!r} observes {shape}, not the env's ({OBS_DIM},): a residual agent's checkpoint is its "
            "folder (checkpoint.json), not model.zip"
        )
    normalize = None
    stats = _vecnormalize_beside(path)
    if stats is not None:
        with stats.open("rb") as f:
            vecnorm = pickle.load(f)
        vecnorm.training = False
        normalize = vecnorm.normalize_obs
    label = path.parent.name if path.stem == "model" else path.stem

    class Deterministic:
        def predict(self, obs: np.ndarray) -> Any:
            return model.predict(obs, deterministic=True)

    return ExternalPolicy(Deterministic(), label, normalize)


def load_external(name: str) -> ExternalPolicy:
    """The policy behind a factory import path or a model file name (clear errors otherwise)."""
    if is_factory(name):
        return _load_factory(name)
    if is_model_file(name):
        return _load_model_file(name)
    raise ValueError(f"{name!r} is neither a factory import path (module:function) nor a model file (.zip)")

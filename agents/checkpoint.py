"""What a residual checkpoint says about itself, read without loading its model.

``checkpoint.json`` holds the agent's :class:`ResidualSpec` (algorithm, base controller, beta,
agent period, training scenario and setting), its observation normalisation and the sha256 of
each file. :func:`read_checkpoint` checks all of that and the files' hashes; it imports neither
torch nor stable-baselines3, so a process that only needs to know what an agent is (the
evaluation's parent, which plans the jobs) does not pay for them.
:func:`agents.residual.load_checkpoint` reads the same file, then loads the model.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from quad_ftc_gym.controllers import BASES
from quad_ftc_gym.interface import Interface, make_interface
from quad_ftc_gym.residual import (
    AGENT_OBS_DIM,
    DEFAULT_AGENT_PERIOD,
    DEFAULT_BETA,
    validate_agent_period,
    validate_beta,
)
from quad_ftc_gym.scenarios import Scenario, make_scenario

__all__ = [
    "ALGO_NAMES",
    "CHECKPOINT_FORMAT",
    "CHECKPOINT_HINT",
    "CHECKPOINT_VERSION",
    "ResidualSpec",
    "read_checkpoint",
    "sha256",
]

CHECKPOINT_FORMAT = "quad-ftc-gym residual checkpoint"
CHECKPOINT_VERSION = 1
CHECKPOINT_HINT = (
    "a checkpoint is a folder with checkpoint.json and model.zip written by `python -m train` "
    "(for example runs/train/<run>/best, or checkpoints/ in the repository)"
)
#: The algorithms a checkpoint can hold (``agents.residual.ALGOS`` has their classes).
ALGO_NAMES = ("ppo", "sac")


@dataclass(frozen=True)
class ResidualSpec:
    """What a residual agent sits on; everything evaluation needs besides the weights."""

    algo: str
    base: str
    beta: tuple[float, ...] = DEFAULT_BETA
    agent_period: int = DEFAULT_AGENT_PERIOD
    scenario: str = "random-faults"
    setting: str = "digital"
    n_substeps: int = 1
    interface: Interface | None = None
    """From scratch on the learning interface (``quad_ftc_gym.interface``; base "none"), or None:
    the residual task on ``QuadAttitudeFault-v0``'s action box."""

    def __post_init__(self) -> None:
        if self.algo not in ALGO_NAMES:
            raise ValueError(f"unknown algorithm {self.algo!r}; valid: {sorted(ALGO_NAMES)}")
        if self.base not in BASES:
            raise ValueError(f"unknown base controller {self.base!r}; valid: {sorted(BASES)}")
        validate_beta(self.beta)
        object.__setattr__(self, "beta", tuple(float(b) for b in self.beta))
        object.__setattr__(self, "agent_period", validate_agent_period(self.agent_period))
        if self.interface is not None:
            object.__setattr__(self, "interface", make_interface(self.interface))
            if self.base != "none":
                raise ValueError(
                    f"an agent on the learning interface flies from scratch: base must be 'none', got {self.base!r}"
                )

    def train_scenario(self) -> Scenario:
        return make_scenario(self.scenario, self.setting).replace(n_substeps=self.n_substeps)

    @property
    def obs_dim(self) -> int:
        """Length of the agent's observation."""
        return AGENT_OBS_DIM if self.interface is None else self.interface.obs_dim

    @property
    def label(self) -> str:
        if self.interface is not None:
            return f"{self.algo}+{self.interface.action_mode}" + ("-privileged" if self.interface.privileged else "")
        return f"{self.algo}+{self.base}"


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def read_checkpoint(path: str | Path) -> tuple[Path, ResidualSpec, dict[str, Any]]:
    """The folder, spec and ``checkpoint.json`` of the checkpoint at ``path`` (its folder or its
    ``checkpoint.json``), with every file's hash checked; clear errors if missing or corrupt."""
    folder = Path(path)
    if folder.name == "checkpoint.json":
        folder = folder.parent
    if not folder.exists():
        raise FileNotFoundError(f"no checkpoint at {str(path)!r}: {CHECKPOINT_HINT}")
    meta_file = folder / "checkpoint.json"
    if not meta_file.is_file():
        raise FileNotFoundError(f"{str(path)!r} has no checkpoint.json: {CHECKPOINT_HINT}")
    try:
        meta = json.loads(meta_file.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"corrupt checkpoint {folder}: checkpoint.json is not valid JSON ({e}); retrain it") from None
    if not isinstance(meta, dict) or meta.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"{meta_file} is not a {CHECKPOINT_FORMAT!r} file: {CHECKPOINT_HINT}")
    if meta.get("version") != CHECKPOINT_VERSION:
        raise ValueError(f"checkpoint {folder} has version {meta.get('version')!r}; this package reads version 1")
    try:
        spec = ResidualSpec(**{**meta["spec"], "beta": tuple(meta["spec"]["beta"])})
        norm = meta["obs_norm"]
        if not (len(norm["mean"]) == len(norm["var"]) == spec.obs_dim):
            raise ValueError(f"observation statistics of length {len(norm['mean'])}, expected {spec.obs_dim}")
        mean, var = [float(v) for v in norm["mean"]], [float(v) for v in norm["var"]]
        epsilon, clip_obs = float(norm["epsilon"]), float(norm["clip_obs"])
    except (KeyError, TypeError, ValueError) as e:
        raise ValueError(f"corrupt checkpoint {folder}: checkpoint.json is incomplete or invalid ({e})") from None
    # impossible statistics would otherwise fail only in an evaluation worker, as NaN observations
    for name, values, rule, ok in (
        ("mean", mean, "finite", [math.isfinite(v) for v in mean]),
        ("var", var, "finite and >= 0", [math.isfinite(v) and v >= 0 for v in var]),
        ("epsilon", [epsilon], "finite and > 0", [math.isfinite(epsilon) and epsilon > 0]),
        ("clip_obs", [clip_obs], "finite and > 0", [math.isfinite(clip_obs) and clip_obs > 0]),
    ):
        if not all(ok):
            k = ok.index(False)
            raise ValueError(
                f"corrupt checkpoint {folder}: obs_norm.{name} must be {rule} (entry {k} is {values[k]}); "
                "retrain it or restore checkpoint.json"
            )
    if not (folder / "model.zip").is_file():
        raise FileNotFoundError(f"checkpoint {folder} is missing model.zip: {CHECKPOINT_HINT}")
    for name, digest in meta.get("sha256", {}).items():
        file = folder / name
        if name == "replay_buffer.pkl" and not file.exists():
            continue  # optional (resume only)
        if not file.is_file():
            raise FileNotFoundError(f"checkpoint {folder} is missing {name}: {CHECKPOINT_HINT}")
        if sha256(file) != digest:
            raise ValueError(
                f"corrupt checkpoint {folder}: {name} does not match the sha256 recorded in checkpoint.json "
                "(truncated or changed after saving); retrain it or restore the file"
            )
    return folder, spec, meta

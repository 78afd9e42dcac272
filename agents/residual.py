"""Residual PPO and SAC: builders, checkpoints, and trained agents as evaluation policies.

- :func:`make_train_env`: the residual task as an SB3 ``VecEnv`` (native batch, episode
  monitor, observation and reward normalisation).
- :func:`build_agent`: PPO or :class:`ResidualSAC` from Zoo-format hyperparameters, with the
  residual output zeroed (:func:`zero_residual_output`), so a fresh agent *is* its base controller.
- :func:`save_checkpoint` / :func:`load_checkpoint`: a checkpoint is a folder with
  ``checkpoint.json`` (what the agent sits on: base controller, beta, agent period, training
  scenario, the observation normalisation, file hashes), ``model.zip`` (SB3) and
  ``vecnormalize.pkl`` (for resuming). Folders are written under a temporary name and renamed,
  so a crash never leaves a half-written checkpoint under a real name.
- :class:`Checkpoint` ``.policy(scenario)``: the agent and its base as one
  :class:`~quad_ftc_gym.residual.ResidualPolicy` for ``rollout.simulate`` and ``python -m eval``.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.vec_env import VecEnv, VecMonitor, VecNormalize

from agents.checkpoint import CHECKPOINT_FORMAT, CHECKPOINT_VERSION, ResidualSpec, read_checkpoint, sha256
from agents.hyperparams import ZOO_KEYS
from agents.policies import AsymmetricActorCriticPolicy
from agents.vec_env import Sb3VecEnv
from quad_ftc_gym.controllers import BASES
from quad_ftc_gym.envs.learn import LearnVectorEnv
from quad_ftc_gym.interface import Episodes, LearnedPolicy
from quad_ftc_gym.residual import (
    ResidualPolicy,
    ResidualVectorEnv,
)
from quad_ftc_gym.scenarios import Scenario, make_scenario

__all__ = [
    "ALGOS",
    "Checkpoint",
    "ResidualSAC",
    "ResidualSpec",
    "build_agent",
    "deterministic_actions",
    "live_policy",
    "load_checkpoint",
    "make_train_env",
    "residual_policy",
    "save_checkpoint",
    "zero_residual_output",
]


class ResidualSAC(SAC):
    """SAC whose warm-up steps (``learning_starts``) act with the policy, not uniform noise, and
    that can regularise its policy's smoothness (CAPS).

    Uniform actions over Box(-1, 1) would fill the replay buffer with full-scale residuals that
    the zero-initialised policy never takes; acting with the policy fills it with the base
    controller plus the small initial exploration instead.

    ``caps_temporal`` and ``caps_spatial`` (default 0: plain SAC) add Mysore et al.'s CAPS
    penalties ("Regularizing Action Policies for Smooth Control with Reinforcement Learning",
    ICRA 2021) to the actor's loss: ``caps_temporal * |mu(s) - mu(s')|`` over replayed
    transitions ``(s, s')`` and ``caps_spatial * |mu(s) - mu(s + caps_sigma * n)|``, ``n``
    standard normal, with ``mu`` the deterministic policy (the one evaluated) and ``|.|`` the
    Euclidean norm, in normalised observation and action units. SAC's deterministic policy
    follows the critic's action gradient, which nothing makes smooth; on the learning task it
    chatters (docs/from-scratch.md). The penalties are computed on a replay batch of their own at
    each actor update and their gradient is added to the actor loss's before the step.
    """

    def __init__(self, *args: Any, caps_temporal: float = 0.0, caps_spatial: float = 0.0,
                 caps_sigma: float = 0.1, **kwargs: Any) -> None:  # fmt: skip
        for name, v in (("caps_temporal", caps_temporal), ("caps_spatial", caps_spatial), ("caps_sigma", caps_sigma)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a finite number >= 0 (0: off), got {v!r}")
        self.caps_temporal = float(caps_temporal)
        self.caps_spatial = float(caps_spatial)
        self.caps_sigma = float(caps_sigma)
        super().__init__(*args, **kwargs)

    def _sample_action(self, learning_starts: int, action_noise: Any = None, n_envs: int = 1):
        return super()._sample_action(0, action_noise, n_envs)

    def caps_loss(self, batch_size: int) -> torch.Tensor:
        """The CAPS penalties on a replay batch of ``batch_size`` (differentiable in the actor)."""
        data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
        mu = self.actor(data.observations, deterministic=True)
        loss = torch.zeros((), device=mu.device)
        if self.caps_temporal > 0:
            loss = (
                loss
                + self.caps_temporal * (mu - self.actor(data.next_observations, deterministic=True)).norm(dim=1).mean()
            )
        if self.caps_spatial > 0:
            near = data.observations + self.caps_sigma * torch.randn_like(data.observations)
            loss = loss + self.caps_spatial * (mu - self.actor(near, deterministic=True)).norm(dim=1).mean()
        return loss

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        if self.caps_temporal == 0 and self.caps_spatial == 0:
            return super().train(gradient_steps, batch_size)
        optimizer = self.actor.optimizer
        penalties: list[float] = []

        def step(closure: Any = None) -> Any:  # SAC.train has just back-propagated the actor loss
            loss = self.caps_loss(batch_size)
            loss.backward()
            penalties.append(float(loss.item()))
            return optimizer.step(closure)

        self.actor.optimizer = _StepFirst(optimizer, step)
        try:
            super().train(gradient_steps, batch_size)
        finally:
            self.actor.optimizer = optimizer
        self.logger.record("train/caps_loss", float(np.mean(penalties)))


class _StepFirst:
    """``optimizer`` with ``step`` replaced: what ``ResidualSAC.train`` adds to the actor's update."""

    def __init__(self, optimizer: torch.optim.Optimizer, step: Callable[..., Any]) -> None:
        self._optimizer = optimizer
        self.step = step

    def __getattr__(self, name: str) -> Any:
        return getattr(self._optimizer, name)


class AgentPPO(PPO):
    """PPO that also knows ``policy: AsymmetricPolicy`` (``agents.policies``): the learning task's
    asymmetric actor-critic, whose critic alone sees the privileged observation entries."""

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        **PPO.policy_aliases,
        "AsymmetricPolicy": AsymmetricActorCriticPolicy,
    }


ALGOS: dict[str, type[BaseAlgorithm]] = {"ppo": AgentPPO, "sac": ResidualSAC}


def make_train_env(
    spec: ResidualSpec,
    n_envs: int,
    normalize: dict[str, Any] | bool | None = None,
    scenario: Scenario | None = None,
    episodes: Episodes | str = "explore",
) -> VecNormalize:
    """The task of ``spec`` (residual, or the learning interface's on ``episodes``) as a monitored
    SB3 VecEnv of ``n_envs`` sub-envs, wrapped in ``VecNormalize(**normalize)``;
    ``normalize=False`` (Zoo's "no normalisation") keeps the wrapper with both normalisations
    off, so checkpoints have one layout."""
    venv: Any
    if spec.interface is not None:
        venv = LearnVectorEnv(n_envs, scenario or spec.train_scenario(), interface=spec.interface, episodes=episodes,
                              agent_period=spec.agent_period)  # fmt: skip
    else:
        venv = ResidualVectorEnv(
            n_envs,
            spec.base,
            scenario=scenario or spec.train_scenario(),
            beta=spec.beta,
            agent_period=spec.agent_period,
        )
    if normalize is False:
        kwargs: dict[str, Any] = {"norm_obs": False, "norm_reward": False}
    else:
        kwargs = dict(normalize) if isinstance(normalize, dict) else {}
    return VecNormalize(VecMonitor(Sb3VecEnv(venv)), **kwargs)


def zero_residual_output(model: BaseAlgorithm) -> None:
    """Zero the layer that outputs the residual's mean, so the deterministic residual is 0 and
    the agent starts as its base controller; SAC's log-std head starts at ``log_std_init``."""
    with torch.no_grad():
        if isinstance(model, SAC):
            actor = model.actor
            actor.mu.weight.zero_()
            actor.mu.bias.zero_()
            if isinstance(actor.log_std, torch.nn.Linear):
                actor.log_std.weight.zero_()
                actor.log_std.bias.fill_(float(actor.log_std_init))
        elif isinstance(model, PPO):
            model.policy.action_net.weight.zero_()
            model.policy.action_net.bias.zero_()
        else:
            raise TypeError(f"no residual output known for {type(model).__name__}")


def build_agent(
    algo: str,
    env: VecEnv,
    hyperparams: dict[str, Any],
    seed: int | None = None,
    tensorboard_log: str | None = None,
    verbose: int = 0,
    actor_dim: int | None = None,
) -> BaseAlgorithm:
    """A fresh residual agent (``algo`` in ``ALGOS``) on ``env`` with Zoo-format ``hyperparams``
    (``actor_dim``: what an ``AsymmetricPolicy``'s actor sees, ``Interface.actor_dim``)."""
    if algo not in ALGOS:
        raise ValueError(f"unknown algorithm {algo!r}; valid: {sorted(ALGOS)}")
    kwargs = {k: v for k, v in hyperparams.items() if k not in ZOO_KEYS}
    policy = hyperparams.get("policy", "MlpPolicy")
    obs_dim = int(env.observation_space.shape[0]) if env.observation_space.shape else 0
    if actor_dim is not None and actor_dim < obs_dim and policy == "MlpPolicy" and algo == "ppo":
        policy = "AsymmetricPolicy"  # privileged entries: for the critic only, never the actor
    if policy == "AsymmetricPolicy":  # the actor sees all but the privileged entries
        if actor_dim is None:
            raise ValueError("policy AsymmetricPolicy is for the learning task with Interface(privileged=True)")
        kwargs["policy_kwargs"] = {**kwargs.get("policy_kwargs", {}), "actor_dim": actor_dim}
    model = ALGOS[algo](
        policy,
        env,
        seed=seed,
        device="cpu",
        tensorboard_log=tensorboard_log,
        verbose=verbose,
        **kwargs,
    )
    zero_residual_output(model)
    return model


# ------------------------------------------------------------------------------------------------
# Checkpoints
# ------------------------------------------------------------------------------------------------
def _replace_dir(tmp: Path, final: Path) -> None:
    """Move the complete folder ``tmp`` to ``final``, replacing an older one only at the end."""
    old = final.with_name(f".old-{final.name}-{os.getpid()}")
    if final.exists():
        final.rename(old)
    tmp.rename(final)
    shutil.rmtree(old, ignore_errors=True)


def save_checkpoint(
    path: str | Path,
    model: BaseAlgorithm,
    vecnorm: VecNormalize,
    spec: ResidualSpec,
    replay_buffer: bool = False,
    extra: dict[str, Any] | None = None,
) -> Path:
    """Write a checkpoint folder at ``path`` (replacing an older one atomically)."""
    final = Path(path)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = final.with_name(f".incomplete-{final.name}-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    try:
        model.save(tmp / "model.zip")
        vecnorm.save(str(tmp / "vecnormalize.pkl"))
        files = ["model.zip", "vecnormalize.pkl"]
        if replay_buffer and isinstance(model, SAC):
            model.save_replay_buffer(tmp / "replay_buffer.pkl")
            files.append("replay_buffer.pkl")
        # VecNormalize keeps no statistics with norm_obs=False: store the identity map.
        mean = np.asarray(vecnorm.obs_rms.mean) if vecnorm.norm_obs else np.zeros(spec.obs_dim)
        var = np.asarray(vecnorm.obs_rms.var) if vecnorm.norm_obs else np.ones(spec.obs_dim)
        meta = {
            "format": CHECKPOINT_FORMAT,
            "version": CHECKPOINT_VERSION,
            "spec": asdict(spec),
            "setting": spec.train_scenario().setting_record(),
            "num_timesteps": int(model.num_timesteps),
            "obs_norm": {
                "enabled": bool(vecnorm.norm_obs),
                "mean": mean.tolist(),
                "var": var.tolist(),
                "clip_obs": float(vecnorm.clip_obs),
                "epsilon": float(vecnorm.epsilon),
            },
            "sha256": {name: sha256(tmp / name) for name in files},
            **(extra or {}),
        }
        (tmp / "checkpoint.json").write_text(json.dumps(meta, indent=1))
        _replace_dir(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return final


class RowwiseLinear(torch.nn.Module):
    """``nn.Linear`` with the same weights, computed so that a row's result never depends on the
    other rows of the batch: an elementwise product and a sum over the inputs, the same arithmetic
    for every batch size. torch's CPU matrix product is not like that (measured on this package's
    agents: up to 8e-10 between a row computed in a batch of 5 and in a batch of 100; batches
    that are multiples of 8 agree), so an evaluated episode's actions depended on how many
    episodes shared the call, and a run sharded over Ray tasks differed from the same run in one
    process in the tenth digit. About 1 ms more per 100 rows than the matrix product."""

    def __init__(self, linear: torch.nn.Linear) -> None:
        super().__init__()
        self.weight = linear.weight
        self.bias = linear.bias

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = (x.unsqueeze(-2) * self.weight).sum(-1)
        return y if self.bias is None else y + self.bias


def rowwise_linear_layers(module: torch.nn.Module) -> torch.nn.Module:
    """Replace every ``nn.Linear`` inside ``module`` by a ``RowwiseLinear`` (in place; for
    inference: evaluated checkpoints, not models being trained)."""
    for name, child in module.named_children():
        if isinstance(child, torch.nn.Linear):
            setattr(module, name, RowwiseLinear(child))
        else:
            rowwise_linear_layers(child)
    return module


def deterministic_actions(policy: BasePolicy) -> Callable[[np.ndarray], np.ndarray]:
    """``policy.predict(obs, deterministic=True)[0]`` for a batch of observations (N, d), bit for
    bit, without what ``predict`` repeats on every call: the switch to eval mode (a walk over
    every submodule) and the input checks. Those were half of an agent's time per call in an
    evaluation (1.0 of 2.6 s in 3,500 calls of one episode)."""
    space = policy.action_space
    if not isinstance(space, spaces.Box):
        raise TypeError(f"deterministic_actions needs a Box action space, got {space}")
    obs_shape = tuple(policy.observation_space.shape or ())

    def act(obs: np.ndarray) -> np.ndarray:
        obs = np.array(obs)  # a copy, as predict makes: any strides, never read-only
        if obs.ndim != 2 or obs.shape[1:] != obs_shape:
            raise ValueError(f"expected a batch of observations of shape (N, {', '.join(map(str, obs_shape))}), "
                             f"got shape {obs.shape}")  # fmt: skip
        if policy.training:  # someone switched it back; predict would switch it off again
            policy.set_training_mode(False)
        with torch.no_grad():
            out = policy._predict(torch.as_tensor(obs, device=policy.device), deterministic=True)
        a = out.cpu().numpy().reshape((-1, *space.shape))
        return policy.unscale_action(a) if policy.squash_output else np.clip(a, space.low, space.high)

    return act


@dataclass
class Checkpoint:
    """A loaded checkpoint: ``model`` (SB3, on CPU, its linear layers ``RowwiseLinear``: an
    episode's actions do not depend on the episodes evaluated beside it), its ``spec`` and
    observation normalisation."""

    path: Path
    spec: ResidualSpec
    model: BaseAlgorithm
    meta: dict[str, Any] = field(repr=False)

    @property
    def num_timesteps(self) -> int:
        return int(self.meta["num_timesteps"])

    def normalize(self, agent_obs: np.ndarray) -> np.ndarray:
        """VecNormalize's observation map with the saved (frozen) statistics."""
        norm = self.meta["obs_norm"]
        if not norm["enabled"]:
            return np.asarray(agent_obs, dtype=np.float32)
        mean, var = np.asarray(norm["mean"]), np.asarray(norm["var"])
        z = (np.asarray(agent_obs) - mean) / np.sqrt(var + norm["epsilon"])
        return np.clip(z, -norm["clip_obs"], norm["clip_obs"]).astype(np.float32)

    def residual(self, agent_obs: np.ndarray) -> np.ndarray:
        """Deterministic actions (N, 4) for agent observations (N, spec.obs_dim): residuals, or a
        from-scratch agent's on the learning task."""
        act = deterministic_actions(self.model.policy)  # nothing cached: a copy or a new model stays right
        return np.asarray(act(self.normalize(agent_obs)), dtype=np.float64)

    def policy(self, scenario: Scenario | str, name: str | None = None) -> ResidualPolicy | LearnedPolicy:
        """The agent on its base controller, built for ``scenario`` (its nominal model and rate)."""
        return residual_policy(
            self.residual, self.spec, scenario, name or self.spec.label, where=str(self.path), setting=self.setting,
            asymmetric=isinstance(self.model.policy, AsymmetricActorCriticPolicy),
        )  # fmt: skip

    @property
    def setting(self) -> dict[str, Any]:
        """The setting the agent was trained in, as recorded at save time (checkpoints written
        before the record existed: the spec's setting as defined now)."""
        return self.meta.get("setting") or self.spec.train_scenario().setting_record()


def residual_policy(
    residual_fn: Any,
    spec: ResidualSpec,
    scenario: Scenario | str,
    name: str,
    where: str = "the agent",
    setting: dict[str, Any] | None = None,
    asymmetric: bool = False,
) -> ResidualPolicy | LearnedPolicy:
    """``residual_fn`` (agent observations -> residuals) on ``spec``'s base, built for ``scenario``
    (an agent of the learning interface: its :class:`~quad_ftc_gym.interface.LearnedPolicy`).

    ``setting`` is the training setting's record (``Scenario.setting_record``; default: that of
    ``spec.train_scenario()``). A scenario whose record differs in anything is refused."""
    scen = make_scenario(scenario)
    trained = spec.train_scenario().setting_record() if setting is None else setting
    here = scen.setting_record()
    if here != trained:
        differs = ", ".join(
            f"{k}: trained {trained.get(k)!r}, here {here.get(k)!r}"
            for k in dict.fromkeys([*here, *trained])
            if here.get(k) != trained.get(k)
        )
        raise ValueError(
            f"{where} was trained in the {trained.get('setting')!r} setting and runs only there; scenario {scen.id} "
            f"differs ({differs}). Evaluate it in the {trained.get('setting')} setting"
        )
    if spec.interface is not None:
        return LearnedPolicy(residual_fn, spec.interface, spec.agent_period, scen.nominal, scen.control_dt, name=name,
                             actor_masks_privileged=asymmetric)  # fmt: skip
    base = BASES[spec.base].for_scenario(scen)
    return ResidualPolicy(residual_fn, base, spec.beta, spec.agent_period, clip=scen.actuator.limited, name=name)


def live_policy(
    model: BaseAlgorithm, vecnorm: VecNormalize, spec: ResidualSpec, scenario: Scenario | str
) -> ResidualPolicy | LearnedPolicy:
    """The agent being trained (a copy of its current weights, with ``RowwiseLinear`` layers like
    a loaded checkpoint's, and its normalisation statistics) as a policy."""
    with torch.random.fork_rng(devices=[]):  # building initialises weights: leave training's random stream alone
        policy = type(model.policy)(**model.policy._get_constructor_parameters())  # a copy (deepcopy refuses)
    policy.load_state_dict(model.policy.state_dict())
    policy.set_training_mode(False)
    rowwise_linear_layers(policy)
    act = deterministic_actions(policy)

    def residual(agent_obs: np.ndarray) -> np.ndarray:
        return np.asarray(act(vecnorm.normalize_obs(agent_obs)), dtype=np.float64)

    return residual_policy(
        residual, spec, scenario, spec.label, asymmetric=isinstance(policy, AsymmetricActorCriticPolicy)
    )


def load_checkpoint(path: str | Path) -> Checkpoint:
    """Load a checkpoint folder (or its ``checkpoint.json``); clear errors if missing or corrupt."""
    folder, spec, meta = read_checkpoint(path)
    try:
        model = ALGOS[spec.algo].load(folder / "model.zip", device="cpu")
    except Exception as e:
        raise ValueError(f"corrupt checkpoint {folder}: stable-baselines3 cannot load model.zip ({e})") from e
    rowwise_linear_layers(model.policy)
    return Checkpoint(folder, spec, model, meta)

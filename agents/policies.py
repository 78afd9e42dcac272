"""An asymmetric actor-critic for PPO: the critic sees privileged entries the actor cannot.

The learning task's observation may end with privileged entries (``Interface(privileged=True)``:
the fault state, the disturbance, the rotor speeds), which a simulator knows and a vehicle does
not. :class:`AsymmetricActorCriticPolicy` gives them to the value network only: its actor's
features are the observation with those entries zeroed, so the policy that is evaluated, or
flown, never depends on them (Pinto et al. 2018, asymmetric actor-critic; Learning to Fly in
Seconds uses the same split). ``policy_kwargs=dict(actor_dim=...)``: how many leading entries
the actor sees (``Interface.actor_dim``).
"""

from __future__ import annotations

from typing import Any

import torch
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

__all__ = ["ActorFeatures", "AsymmetricActorCriticPolicy"]


class ActorFeatures(BaseFeaturesExtractor):
    """The flat observation with every entry from ``actor_dim`` on set to 0."""

    def __init__(self, observation_space: spaces.Box, actor_dim: int) -> None:
        dim = int(observation_space.shape[0])
        if not 0 < actor_dim <= dim:
            raise ValueError(f"actor_dim must be in [1, {dim}] (the observation's length), got {actor_dim}")
        super().__init__(observation_space, dim)
        mask = torch.zeros(dim)
        mask[:actor_dim] = 1.0
        self.register_buffer("mask", mask)

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return observations.flatten(1) * self.mask


class AsymmetricActorCriticPolicy(ActorCriticPolicy):
    """``ActorCriticPolicy`` whose actor sees the first ``actor_dim`` entries of the observation
    and whose critic sees all of it (separate feature extractors)."""

    def __init__(self, *args: Any, actor_dim: int, **kwargs: Any) -> None:
        self.actor_dim = int(actor_dim)
        self._extractors_made = 0
        kwargs["share_features_extractor"] = False
        super().__init__(*args, **kwargs)

    def make_features_extractor(self) -> BaseFeaturesExtractor:
        # ActorCriticPolicy makes the actor's extractor first (its features_extractor, which is
        # pi_features_extractor), then the critic's.
        self._extractors_made += 1
        if self._extractors_made == 1:
            assert isinstance(self.observation_space, spaces.Box)
            return ActorFeatures(self.observation_space, self.actor_dim)
        return super().make_features_extractor()

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data["actor_dim"] = self.actor_dim
        return data

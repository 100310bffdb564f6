"""The few hooks through which a method plugs into the SAC loop: its reward, its conditioning, its relabelling.

The loop (``train_sac``) owns acting, storage and updates. Per gradient step it samples a raw batch, applies
``relabel`` if given, calls ``reward_model.update(batch, step)`` if the model has one (e.g. a discriminator
step on policy samples), then optimises ``reward_model.reward(batch)``. The environment's reward is never read
unless a reward model sets ``uses_env_reward`` (only ``EnvReward``, for sanity checks of the RL core).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

import numpy as np
import torch

from ifobench.rl.replay import Batch, ReplayBuffer

if TYPE_CHECKING:
    from ifobench.rl.sac import SACAgent


class RewardModel(Protocol):
    """What a method supplies. Optional members, found with ``getattr``:

    - ``update(batch, step) -> dict[str, float]``: train the reward (a discriminator, an energy) on the policy's
      samples; called once per gradient step before ``reward``; returned numbers are logged.
    - ``bind(agent, replay)``: called once before training, for rewards that need the policy (AIRL's
      ``log pi(a|s)``, via ``agent.log_prob``) or the replay (windows of past states).
    - ``uses_env_reward: bool``: store the environment's reward as ``batch["env_reward"]``.
    - ``uses_behaviour_log_prob: bool``: store ``log mu(a|s)`` of the policy that took each action (the actor of
      that step, or the uniform warm-up policy) as ``batch["behaviour_log_prob"]``.
    - ``state() -> (tensors, meta)`` and ``load(tensors, meta)``: what a resumable checkpoint must hold (required
      of a model with ``update``; conditioners and relabellings that keep state offer the same pair).
    """

    def reward(self, batch: Batch) -> torch.Tensor:
        """The reward ``r[B]`` of the batch's transitions (raw ``obs``, ``act``, ``next_obs``, extras)."""
        ...


class Conditioner(Protocol):
    """A per-episode conditioning vector ``z`` (CALM's latent, a commanded goal): actor and critics read
    ``concat(normalised obs, z)`` and the replay stores ``z`` with every transition as ``batch["z"]``."""

    dim: int

    def sample(self, obs: np.ndarray) -> np.ndarray:
        """``z`` for the episode that starts at ``obs``."""
        ...


class Relabel(Protocol):
    """Rewrites a sampled batch before reward and update (GoalGAIL's hindsight goals); may use
    ``replay.future_index`` and ``replay.fields`` to read future states of the same episodes."""

    def __call__(self, batch: Batch, replay: ReplayBuffer) -> Batch: ...


class EnvReward:
    """The environment's own reward times ``scale``, for checking the RL core on Meta-World's dense reward (in
    [0, 10] per step); no method uses it."""

    uses_env_reward = True

    def __init__(self, scale: float = 1.0):
        self.scale = scale

    def reward(self, batch: Batch) -> torch.Tensor:
        return self.scale * batch["env_reward"][:, 0]


def bind(reward_model: RewardModel, agent: SACAgent, replay: ReplayBuffer) -> None:
    """Give the reward model the agent and the replay if it asks for them."""
    hook = getattr(reward_model, "bind", None)
    if hook is not None:
        hook(agent, replay)

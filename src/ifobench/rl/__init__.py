"""The shared RL core: one fast SAC that optimises a method's reward, and the adversarial reward machinery."""

from ifobench.rl.hooks import Conditioner, EnvReward, Relabel, RewardModel
from ifobench.rl.replay import Batch, ReplayBuffer
from ifobench.rl.sac import SACAgent, SACConfig, SACPolicy, train_sac

__all__ = [
    "Batch",
    "Conditioner",
    "EnvReward",
    "Relabel",
    "ReplayBuffer",
    "RewardModel",
    "SACAgent",
    "SACConfig",
    "SACPolicy",
    "train_sac",
]

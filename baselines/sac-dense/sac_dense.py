"""The RL ceiling: the shared SAC core on Meta-World's own dense reward, at the suite's budget.

A ``reference`` submission with the ``dense_reward`` privilege: it alone is given the reward Meta-World designed
for the task (``reward_function_version`` v2, in [0, 10] a step), times ``reward_scale`` = 0.1 so that it lies in
[0, 1] like the imitation rewards (``perf/sac_sanity.py``: 90% on reach-v3 at 60k steps with 0.1, 76% with 1.0).
It uses no demonstrations. Everything else (networks, batch, learning rate, temperature, replay, normalisation,
budget, training goals, evaluation) is what every SAC-based imitation method gets, so a learned row divided by this
one separates what the reward lacks from what the budget allows (Yu et al. 2019 report SAC on Meta-World's dense
reward with the same 256x256 networks, over millions of steps).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym

from ifobench.rl import EnvReward, SACPolicy, train_sac
from ifobench.rl.imitation import HarnessLog, sac_config


@dataclass
class DenseRewardSAC:
    sac: dict[str, Any] = field(default_factory=dict)
    """overrides of ``SACConfig`` fields (``num_threads`` defaults to the harness's torch thread count)"""
    reward_scale: float = 0.1
    """factor on Meta-World's reward"""

    def train(self, demos, make_env: Callable[[], gym.Env], budget: int, seed: int, log: Any) -> SACPolicy:
        config = sac_config(self.sac)
        return train_sac(make_env(), EnvReward(self.reward_scale), budget, seed, config, log=HarnessLog(log),
                         checkpoint=getattr(log, "checkpoints", None))

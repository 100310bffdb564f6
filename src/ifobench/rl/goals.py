"""A training env for the RL core's own checks: a Meta-World task that draws a random goal at every reset."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from ifobench.envs import N_GOALS, MetaWorldTask


class RandomGoalTask(gym.Wrapper):
    """``MetaWorldTask`` whose plain ``reset()`` picks one of its 50 goals from a seeded generator."""

    def __init__(self, task: str, goal_seed: int, seed: int):
        super().__init__(MetaWorldTask(task, goal_seed=goal_seed))
        self.rng = np.random.default_rng(seed)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        return self.env.reset(options={"goal": int(self.rng.integers(N_GOALS)), **(options or {})})

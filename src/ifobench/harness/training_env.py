"""The training environment a method gets: counted, capped, and without Meta-World's reward.

Every ``step`` of every env made by one ``make_env`` counts against one budget; the step that would exceed it
raises :class:`BudgetExceeded`. Rewards are 0.0 and ``info`` is empty, so imitation methods never see
Meta-World's reward or success signal. ``reset()`` draws a training goal (from the demonstrations' goal seed,
never the evaluation seed) with a generator seeded by the run seed.
"""

from __future__ import annotations

from typing import Any, Callable

import gymnasium as gym
import numpy as np

from ifobench.envs import N_GOALS, MetaWorldTask
from ifobench.harness.errors import BudgetExceeded


class StepCounter:
    """Counts training steps against the budget; ``on_step`` (e.g. a progress bar's update) sees each step."""

    def __init__(self, budget: int, on_step: Callable[[int], None] | None = None):
        self.budget = budget
        self.used = 0
        self.on_step = on_step

    def take(self) -> None:
        if self.used >= self.budget:
            raise BudgetExceeded(f"training stepped past its budget of {self.budget} environment steps")
        self.used += 1
        if self.on_step is not None:
            self.on_step(self.used)


class BudgetedEnv(gym.Wrapper):
    """A Meta-World task whose steps are counted and whose reward is hidden."""

    def __init__(self, env: MetaWorldTask, counter: StepCounter, seed: int):
        super().__init__(env)
        self.counter = counter
        self._goals = np.random.default_rng([seed, env.goal_seed])

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        goal = int(self._goals.integers(N_GOALS))
        obs, _ = self.env.reset(options={"goal": goal})
        return obs, {}

    def step(self, action):
        self.counter.take()
        obs, _, terminated, truncated, _ = self.env.step(action)
        return obs, 0.0, terminated, truncated, {}


def training_env_factory(
    task: str, goal_seed: int, budget: int, seed: int, on_step: Callable[[int], None] | None = None
) -> tuple[Callable[[], gym.Env], StepCounter]:
    """``make_env`` for a method, and the counter all its envs share."""
    counter = StepCounter(budget, on_step)
    made = [0]

    def make_env() -> gym.Env:
        made[0] += 1
        return BudgetedEnv(MetaWorldTask(task, goal_seed), counter, seed=seed * 1000 + made[0])

    return make_env, counter

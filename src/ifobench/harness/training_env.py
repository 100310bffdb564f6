"""The training environment a method gets: counted, capped, and without Meta-World's reward.

Every ``step`` of every env made by one ``make_env`` counts against one budget; the step that would exceed it
raises :class:`BudgetExceeded`. Rewards are 0.0 and ``info`` is empty, so imitation methods never see
Meta-World's reward or success signal; only a ``reference`` submission with the ``dense_reward`` privilege (the
RL ceiling) gets Meta-World's reward, and never ``info``. ``reset()`` draws a training goal (from the demonstrations' goal seed,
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

    def __init__(self, env: MetaWorldTask, counter: StepCounter, seed: int, dense_reward: bool = False):
        super().__init__(env)
        self.counter = counter
        self.dense_reward = dense_reward
        self._goals = np.random.default_rng([seed, env.goal_seed])

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        goal = int(self._goals.integers(N_GOALS))
        obs, _ = self.env.reset(options={"goal": goal})
        return obs, {}

    def step(self, action):
        self.counter.take()
        obs, reward, terminated, truncated, _ = self.env.step(action)
        return obs, float(reward) if self.dense_reward else 0.0, terminated, truncated, {}


class TrainingEnvs:
    """``make_env`` for a method, the counter all its envs share, and their state for a resumed cell (steps used,
    each env's goal generator)."""

    def __init__(self, task: str, goal_seed: int, budget: int, seed: int,
                 on_step: Callable[[int], None] | None = None, privileges: tuple[str, ...] = ()):
        self.task, self.goal_seed, self.seed = task, goal_seed, seed
        self.dense_reward = "dense_reward" in privileges
        self.counter = StepCounter(budget, on_step)
        self.envs: list[BudgetedEnv] = []
        self._restore: list[dict[str, Any]] = []

    def make_env(self) -> gym.Env:
        env = BudgetedEnv(MetaWorldTask(self.task, self.goal_seed), self.counter,
                          seed=self.seed * 1000 + len(self.envs) + 1, dense_reward=self.dense_reward)
        if len(self._restore) > len(self.envs):
            env._goals.bit_generator.state = self._restore[len(self.envs)]
        self.envs.append(env)
        return env

    def state(self) -> dict[str, Any]:
        return {"used": self.counter.used, "goal_generators": [e._goals.bit_generator.state for e in self.envs]}

    def load(self, state: dict[str, Any]) -> None:
        """Continue from ``state``: the steps already used, and the goal generators of envs made from now on."""
        self.counter.used = state["used"]
        self._restore = state["goal_generators"]

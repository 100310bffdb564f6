"""Single Meta-World tasks with deterministic goals.

Meta-World 3.x ignores ``reset(seed=...)``: goals come from ``metaworld.MT1(name, seed=S).train_tasks`` (50 per
task), and after ``set_task`` every reset reproduces that goal. The project fixes two disjoint goal seeds once:
demonstrations are drawn from ``DEMO_GOAL_SEED`` (or any seed but the evaluation one) and every method is scored
on the 50 goals of ``EVAL_GOAL_SEED``.
"""

from __future__ import annotations

import functools
import os
import warnings
import zlib
from typing import Any

import gymnasium as gym
import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")
# Meta-World's scripted experts warn whenever a proportional command exceeds [-1, 1], which the env clips by design
warnings.filterwarnings("ignore", message=r"Constant\(s\) may be too high", category=UserWarning)

import metaworld  # noqa: E402
from metaworld.env_dict import ALL_V3_ENVIRONMENTS, MT10_V3  # noqa: E402
from metaworld.policies import ENV_POLICY_MAP  # noqa: E402

OBS_DIM = 39
ACTION_DIM = 4
HORIZON = 500
N_GOALS = 50
FPS = 80
DEMO_GOAL_SEED = 0
EVAL_GOAL_SEED = 2027

TASK_SETS: dict[str, list[str]] = {
    "mt10": list(MT10_V3),
    "mt50": list(ALL_V3_ENVIRONMENTS),
}


def resolve_tasks(spec: str | list[str]) -> list[str]:
    """Task names from ``mt10``, ``mt50``, a comma list, or a list; unknown names raise ``ValueError``."""
    names: list[str] = []
    for part in spec.split(",") if isinstance(spec, str) else spec:
        part = part.strip()
        if not part:
            continue
        if part.lower() in TASK_SETS:
            names.extend(TASK_SETS[part.lower()])
        elif part in ALL_V3_ENVIRONMENTS:
            names.append(part)
        else:
            raise ValueError(f"unknown task '{part}' (use mt10, mt50 or Meta-World v3 names such as reach-v3)")
    if not names:
        raise ValueError("no task given")
    return list(dict.fromkeys(names))


def check_demo_seed(seed: int) -> None:
    """Demonstration goals must never be the evaluation goals."""
    if seed == EVAL_GOAL_SEED:
        raise ValueError(f"seed {seed} is the evaluation goal seed; demonstrations must use another seed")


@functools.cache
def _goal_tasks(task: str, goal_seed: int) -> tuple[Any, ...]:
    return tuple(metaworld.MT1(task, seed=goal_seed).train_tasks)


def scripted_expert(task: str) -> Any:
    """Meta-World's scripted policy for ``task`` (``policy.get_action(obs)``)."""
    return ENV_POLICY_MAP[task]()


class MetaWorldTask(gym.Env):
    """One Meta-World task over the 50 goals of one goal seed.

    ``reset(options={"goal": i})`` puts the task on goal ``i`` and re-seeds the simulator's generator from
    (goal seed, goal index), so an episode depends on nothing but its goal: not on the worker that runs it
    nor on the episodes before it. Observation: the full 39-d vector; horizon 500; ``info["success"]`` is
    Meta-World's success flag, and an episode succeeds if it is true at any step.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": FPS}

    def __init__(self, task: str, goal_seed: int, render_mode: str | None = None, camera_name: str = "corner"):
        resolve_tasks(task)
        self.task = task
        self.goal_seed = goal_seed
        self.goals = _goal_tasks(task, goal_seed)
        kwargs = {"render_mode": render_mode, "camera_name": camera_name} if render_mode else {}
        self._env = ALL_V3_ENVIRONMENTS[task](**kwargs)
        self._env.set_task(self.goals[0])
        self.render_mode = render_mode
        self.observation_space = self._env.sawyer_observation_space
        self.action_space = gym.spaces.Box(-1.0, 1.0, (ACTION_DIM,), dtype=np.float32)
        self.goal_index = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        self.goal_index = int((options or {}).get("goal", self.goal_index)) % N_GOALS
        self._env.set_task(self.goals[self.goal_index])
        self._env.seed(zlib.crc32(f"{self.task}:{self.goal_seed}:{self.goal_index}".encode()))
        obs, info = self._env.reset()
        return obs, info

    def step(self, action):
        return self._env.step(np.asarray(action, dtype=np.float64))

    def render(self):
        return self._env.render()

    def close(self):
        self._env.close()

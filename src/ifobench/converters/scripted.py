"""Demonstrations from Meta-World's scripted experts.

Episode ``e`` of a task runs the expert on goal ``e % 50`` of the demo goal seed for the full 500-step horizon.
Its action noise comes from a generator seeded by (seed, task, e), so an episode is the same whichever worker
process runs it and whatever ran before it: ``--workers 1`` and ``--workers 2`` write byte-identical files.
"""

from __future__ import annotations

import zlib
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ifobench.data.writer import DatasetWriter, Episode, state_features
from ifobench.envs import ACTION_DIM, HORIZON, N_GOALS, OBS_DIM, MetaWorldTask, check_demo_seed, resolve_tasks, scripted_expert
from ifobench.envs.metaworld import FPS


@dataclass(frozen=True)
class ScriptedRecipe:
    """Everything that determines a scripted-expert dataset."""

    tasks: tuple[str, ...]
    episodes: int
    seed: int = 0
    action_noise: float = 0.0
    keep_actions: bool = False
    keep_rewards: bool = False
    only_success: bool = True

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise ValueError(f"--episodes must be at least 1, got {self.episodes}")
        if self.action_noise < 0:
            raise ValueError(f"--action-noise must be >= 0, got {self.action_noise}")
        check_demo_seed(self.seed)
        object.__setattr__(self, "tasks", tuple(resolve_tasks(list(self.tasks))))


@dataclass
class Rollout:
    task: str
    episode: int
    goal: int
    states: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    success: np.ndarray


_ENVS: dict[tuple[str, int], MetaWorldTask] = {}


def rollout(task: str, episode: int, seed: int, action_noise: float) -> Rollout:
    """Run the scripted expert for one episode; returns 500 frames of (s_t, a_t, r_t, success_t)."""
    env = _ENVS.get((task, seed))
    if env is None:
        env = _ENVS[(task, seed)] = MetaWorldTask(task, goal_seed=seed)
    expert = scripted_expert(task)
    rng = np.random.default_rng([seed, zlib.crc32(task.encode()), episode])
    goal = episode % N_GOALS
    obs, _ = env.reset(options={"goal": goal})
    states = np.empty((HORIZON, OBS_DIM), np.float32)
    actions = np.empty((HORIZON, ACTION_DIM), np.float32)
    rewards = np.empty(HORIZON, np.float32)
    success = np.empty(HORIZON, bool)
    for t in range(HORIZON):
        action = expert.get_action(obs)
        if action_noise:
            action = action + rng.normal(0.0, action_noise, ACTION_DIM)
        action = np.clip(action, -1.0, 1.0)
        states[t], actions[t] = obs, action
        obs, rewards[t], _, _, info = env.step(action)
        success[t] = bool(info["success"])
    return Rollout(task, episode, goal, states, actions, rewards, success)


def _rollout_job(job: tuple[str, int, int, float]) -> Rollout:
    return rollout(*job)


def convert_scripted(recipe: ScriptedRecipe, out: str | Path, workers: int = 1, progress: bool = True) -> Path:
    """Roll out the experts of ``recipe`` and write the dataset to ``out`` (atomically)."""
    features = state_features(OBS_DIM, ACTION_DIM if recipe.keep_actions else None, recipe.keep_rewards)
    jobs = [(task, e, recipe.seed, recipe.action_noise) for task in recipe.tasks for e in range(recipe.episodes)]
    kept: dict[str, list[int]] = {t: [] for t in recipe.tasks}
    successes: dict[str, int] = {t: 0 for t in recipe.tasks}
    with DatasetWriter(out, fps=FPS, features=features) as writer:
        pool = ProcessPoolExecutor(workers) if workers > 1 else None
        try:
            results = pool.map(_rollout_job, jobs, chunksize=max(1, len(jobs) // (8 * workers))) if pool else map(_rollout_job, jobs)
            for r in tqdm(results, total=len(jobs), desc="scripted demos", unit="ep", disable=not progress):
                succeeded = bool(r.success.any())
                successes[r.task] += succeeded
                if recipe.only_success and not succeeded:
                    continue
                frames = {"observation.state": r.states, "next.success": r.success}
                if recipe.keep_actions:
                    frames["action"] = r.actions
                if recipe.keep_rewards:
                    frames["next.reward"] = r.rewards
                writer.add_episode(Episode(task=r.task, frames=frames))
                kept[r.task].append(r.goal)
        finally:
            if pool:
                pool.shutdown(cancel_futures=True)
        if not writer.episode_rows:
            raise ValueError("every expert episode failed; nothing to write")
        source = {
            "kind": "metaworld-scripted",
            "recipe": asdict(recipe),
            "horizon": HORIZON,
            "goal_seed": recipe.seed,
            "episode_goals": kept,
            "expert_success_rate": {t: successes[t] / recipe.episodes for t in recipe.tasks},
            "dropped_failures": {t: recipe.episodes - len(kept[t]) for t in recipe.tasks} if recipe.only_success else {},
            "versions": _versions(),
        }
        return writer.finish(source)


def _versions() -> dict[str, str]:
    from importlib.metadata import version

    return {p: version(p) for p in ("metaworld", "mujoco", "lerobot", "numpy")}

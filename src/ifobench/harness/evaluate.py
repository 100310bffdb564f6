"""Evaluation: every held-out goal once, 500 steps, success = ``info["success"]`` at any step.

Episodes run in fixed groups of ``GROUP_SIZE`` goals stepped in lockstep, so the policy sees one batch per step;
the groups are the same whatever the number of worker processes, and the policy runs with one torch thread,
so the same policy and goals give identical numbers with any ``--workers``. Policies reach workers as a
checkpoint directory (safetensors + JSON), never pickled.
"""

from __future__ import annotations

import importlib
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ifobench.envs import HORIZON, MetaWorldTask
from ifobench.harness.submission import checked_actions, import_submission_module

GROUP_SIZE = 10


@dataclass(frozen=True)
class PolicyRef:
    """Where to load a policy from: its class and its checkpoint directory."""

    module: str
    qualname: str
    checkpoint: str
    submission_folder: str | None = None

    @classmethod
    def of(cls, policy, checkpoint: Path, submission_folder: Path | None = None) -> PolicyRef:
        return cls(type(policy).__module__, type(policy).__qualname__, str(checkpoint), str(submission_folder or "") or None)

    def load(self):
        if self.module.startswith("ifobench_submission."):
            module = import_submission_module(Path(self.submission_folder), self.module.split(".", 2)[2])
        else:
            module = importlib.import_module(self.module)
        cls = module
        for part in self.qualname.split("."):
            cls = getattr(cls, part)
        return cls.load(Path(self.checkpoint))


@dataclass(frozen=True)
class EpisodeResult:
    goal: int
    success: bool
    episode_return: float
    first_success_step: int | None


_ENVS: dict[tuple[str, int], list[MetaWorldTask]] = {}


def _envs(task: str, goal_seed: int, n: int) -> list[MetaWorldTask]:
    envs = _ENVS.setdefault((task, goal_seed), [])
    while len(envs) < n:
        envs.append(MetaWorldTask(task, goal_seed))
    return envs[:n]


def run_group(policy, task: str, goal_seed: int, goals: list[int], who: str = "policy") -> list[EpisodeResult]:
    """Run one group of goals in lockstep for the full horizon."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        envs = _envs(task, goal_seed, len(goals))
        obs = np.stack([env.reset(options={"goal": g})[0] for env, g in zip(envs, goals)])
        policy.reset()
        returns = np.zeros(len(goals))
        first = [None] * len(goals)
        for t in range(HORIZON):
            actions = checked_actions(policy.act(obs), len(goals), who)
            for i, env in enumerate(envs):
                obs[i], reward, _, _, info = env.step(actions[i])
                returns[i] += reward
                if first[i] is None and info["success"]:
                    first[i] = t + 1
    finally:
        torch.set_num_threads(threads)
    return [EpisodeResult(g, first[i] is not None, float(returns[i]), first[i]) for i, g in enumerate(goals)]


def _run_group_job(job: tuple[PolicyRef, str, int, list[int], str]) -> list[EpisodeResult]:
    ref, task, goal_seed, goals, who = job
    return run_group(ref.load(), task, goal_seed, goals, who)


def evaluate(
    ref: PolicyRef, task: str, goal_seed: int, goals: list[int], workers: int = 1, who: str = "policy"
) -> list[EpisodeResult]:
    """Evaluate the policy at ``ref`` on ``goals`` of ``goal_seed``; results in goal order."""
    groups = [goals[i : i + GROUP_SIZE] for i in range(0, len(goals), GROUP_SIZE)]
    jobs = [(ref, task, goal_seed, group, who) for group in groups]
    if workers <= 1 or len(groups) == 1:
        policy = ref.load()
        return [r for group in groups for r in run_group(policy, task, goal_seed, group, who)]
    with ProcessPoolExecutor(min(workers, len(groups))) as pool:
        return [r for rs in pool.map(_run_group_job, jobs) for r in rs]


def summarise(episodes: list[EpisodeResult]) -> dict:
    """Success rate, mean return and median steps to first success, with the per-episode outcomes."""
    steps = [e.first_success_step for e in episodes if e.first_success_step is not None]
    return {
        "success_rate": float(np.mean([e.success for e in episodes])),
        "mean_return": float(np.mean([e.episode_return for e in episodes])),
        "median_steps_to_success": float(np.median(steps)) if steps else None,
        "episodes": [asdict(e) for e in episodes],
    }

"""Evaluation: every held-out goal once, 500 steps, success = ``info["success"]`` at any step.

Episodes run in fixed groups of ``GROUP_SIZE`` goals stepped in lockstep, so the policy sees one batch per step;
the groups are the same whatever the number of worker processes, and the policy runs with one torch thread,
so the same policy and goals give identical numbers with any ``--workers``. Policies reach workers as a
checkpoint directory (safetensors + JSON), never pickled. Each episode also records its distance to the scripted
expert's states on the same goal (``harness.distribution``), the expert stepped the same way.
"""

from __future__ import annotations

import importlib
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ifobench.envs import HORIZON, MetaWorldTask, scripted_expert
from ifobench.harness.check import summary_of
from ifobench.harness.distribution import POSITION_SLOTS, positions, w1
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
    expert_w1_m: float
    """W1 from the episode's visited positions to the scripted expert's on the same goal, metres
    (``harness.distribution``)"""


_ENVS: dict[tuple[str, int], list[MetaWorldTask]] = {}
_EXPERT_POSITIONS: dict[tuple[str, int, int], np.ndarray] = {}
"""the scripted expert's positions after every step, by (task, goal seed, goal): it is deterministic"""


def _envs(task: str, goal_seed: int, n: int) -> list[MetaWorldTask]:
    envs = _ENVS.setdefault((task, goal_seed), [])
    while len(envs) < n:
        envs.append(MetaWorldTask(task, goal_seed))
    return envs[:n]


def _lockstep(act, envs: list[MetaWorldTask], goals: list[int], who: str
              ) -> tuple[np.ndarray, list[int | None], np.ndarray]:
    """Step ``envs`` on ``goals`` in lockstep for the full horizon, ``act`` mapping the batch of observations to
    actions: the returns, the first success steps and the positions after every step, ``[goal, step, 6]``."""
    obs = np.stack([env.reset(options={"goal": g})[0] for env, g in zip(envs, goals)])
    returns = np.zeros(len(goals))
    first: list[int | None] = [None] * len(goals)
    visited = np.empty((len(goals), HORIZON, len(POSITION_SLOTS)))
    for t in range(HORIZON):
        actions = checked_actions(act(obs), len(goals), who)
        for i, env in enumerate(envs):
            obs[i], reward, _, _, info = env.step(actions[i])
            returns[i] += reward
            if first[i] is None and info["success"]:
                first[i] = t + 1
        visited[:, t] = positions(obs)
    return returns, first, visited


def expert_positions(task: str, goal_seed: int, goals: list[int]) -> list[np.ndarray]:
    """The scripted expert's positions after every step on each goal, stepped as a policy is (``_lockstep``) once
    per process and goal."""
    missing = [g for g in goals if (task, goal_seed, g) not in _EXPERT_POSITIONS]
    if missing:
        expert = scripted_expert(task)
        _, _, visited = _lockstep(lambda obs: [expert.get_action(o) for o in obs], _envs(task, goal_seed, len(missing)),
                                  missing, "the scripted expert")
        _EXPERT_POSITIONS.update({(task, goal_seed, g): v for g, v in zip(missing, visited)})
    return [_EXPERT_POSITIONS[task, goal_seed, g] for g in goals]


def run_group(policy, task: str, goal_seed: int, goals: list[int], who: str = "policy") -> list[EpisodeResult]:
    """Run one group of goals in lockstep for the full horizon, then measure each episode's distance to the
    expert's (the expert's episodes step the same environments after the policy's)."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        policy.reset()
        returns, first, visited = _lockstep(policy.act, _envs(task, goal_seed, len(goals)), goals, who)
        expert = expert_positions(task, goal_seed, goals)
    finally:
        torch.set_num_threads(threads)
    return [EpisodeResult(g, first[i] is not None, float(returns[i]), first[i], w1(visited[i], expert[i]))
            for i, g in enumerate(goals)]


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
    """The summary numbers (``harness.check.summary_of``) with the per-episode outcomes."""
    records = [asdict(e) for e in episodes]
    return {**summary_of(records), "episodes": records}

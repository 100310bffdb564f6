"""Evaluation speed, measured side by side in one run (issue 3).

(a) harness evaluation steps/s against a bare ``env.step`` loop running the same policy (goal: overhead <= 10%);
(b) ``--workers 2`` against 1 (goal >= 1.7x).
The policy is a 256x256 MLP (the size of every SAC actor here) with fixed random weights.

Run: .venv/bin/python perf/eval_speed.py [--episodes N]
"""

from __future__ import annotations

import argparse
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import torch

warnings.filterwarnings("ignore")

from ifobench.envs import HORIZON, MetaWorldTask  # noqa: E402
from ifobench.harness.evaluate import PolicyRef, evaluate  # noqa: E402
from ifobench.policies import MLPPolicy  # noqa: E402

TASK, GOAL_SEED = "reach-v3", 2027


def bare_loop(policy: MLPPolicy, goals: list[int]) -> None:
    """One env, one episode after another, the policy called on one observation per step."""
    env = MetaWorldTask(TASK, GOAL_SEED)
    for g in goals:
        obs, _ = env.reset(options={"goal": g})
        for _ in range(HORIZON):
            obs, *_ = env.step(np.clip(policy.act(obs[None])[0], -1, 1))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20)
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    policy = MLPPolicy(39, 4, [256, 256]).eval()
    goals = list(range(args.episodes))
    steps = len(goals) * HORIZON
    with tempfile.TemporaryDirectory() as tmp:
        policy.save(Path(tmp))
        ref = PolicyRef.of(policy, Path(tmp))
        evaluate(ref, TASK, GOAL_SEED, goals[:10])  # build the envs and the MT1 goals outside the timings
        bare_loop(policy, goals[:1])
        start = time.perf_counter()
        bare_loop(policy, goals)
        t_bare = time.perf_counter() - start
        start = time.perf_counter()
        evaluate(ref, TASK, GOAL_SEED, goals, workers=1)
        t_one = time.perf_counter() - start
        start = time.perf_counter()
        evaluate(ref, TASK, GOAL_SEED, goals, workers=2)
        t_two = time.perf_counter() - start
    print(f"bare env.step loop, same policy   {steps / t_bare:7.0f} steps/s")
    print(f"harness evaluate --workers 1      {steps / t_one:7.0f} steps/s   overhead {t_one / t_bare - 1:+.1%} (goal <= +10%)")
    print(f"harness evaluate --workers 2      {steps / t_two:7.0f} steps/s   speed-up {t_one / t_two:.2f}x over 1 worker (goal >= 1.7x)")


if __name__ == "__main__":
    main()

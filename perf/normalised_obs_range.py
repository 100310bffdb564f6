"""Where a saved SAC policy's observation normaliser puts the states its own rollouts reach: the dimensions whose
normalised value leaves +-5 stds (the clip bound is 10) on validation goals, with the std the normaliser froze.

Issue 26's mechanism, looked for in committed cells: a dimension that barely moved while the normaliser's statistics
were gathered (push-v3's puck height on RL core 1) is divided by a tiny std, so the first large change puts it at
the clip bound, where the critic was never fitted.

    .venv/bin/python perf/normalised_obs_range.py leaderboard/results/cpu/sac-dense/reach-v3/seed-*.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from ifobench.envs import HORIZON, MetaWorldTask
from ifobench.harness.suite import load_suite
from ifobench.rl.sac import SACPolicy

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", nargs="+", type=Path, help="result JSONs of SAC cells")
    parser.add_argument("--goals", type=int, default=5, help="validation goals 0..N-1")
    parser.add_argument("--suite", default="cpu")
    args = parser.parse_args()
    torch.set_num_threads(1)
    goal_seed = load_suite(args.suite).validation_goal_seed
    print(f"# validation goals 0..{args.goals - 1} of goal seed {goal_seed}; dimension: largest |z| (frozen std)")
    for path in args.results:
        record = json.loads(path.read_text())
        policy = SACPolicy.load(REPO / record["checkpoint"]["path"])
        mean, std = policy.mean.double().numpy(), policy.std.double().numpy()
        envs = [MetaWorldTask(record["task"], goal_seed) for _ in range(args.goals)]
        obs = np.stack([env.reset(options={"goal": g})[0] for g, env in enumerate(envs)])
        largest = np.abs((obs - mean) / std).max(0)
        for _ in range(HORIZON):
            actions = policy.act(obs)
            for i, env in enumerate(envs):
                obs[i] = env.step(actions[i])[0]
            largest = np.maximum(largest, np.abs((obs - mean) / std).max(0))
        wide = {int(d): f"{largest[d]:.1f} ({std[d]:.3g})" for d in np.flatnonzero(largest > 5)}
        print(f"{record['submission']['name']} {record['task']} seed {record['seed']} "
              f"(success {record['evaluation']['success_rate']:.2f}): {wide or 'none beyond 5'}")


if __name__ == "__main__":
    main()

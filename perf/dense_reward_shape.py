"""What Meta-World's dense reward pays along the rollouts of committed policies, beside the scripted expert's, on
validation goals (never the evaluation goals): why ``sac-dense`` can score 0.00 where an imitation method succeeds.

For each policy: success rate, the dense reward's episode return and per-step mean, the share of steps with
``near_object`` (the reward's switch from its reaching to its pressing/placing term), the smallest
``obj_to_target`` reached, and the per-step reward in the last 100 steps (where a policy has settled).

    .venv/bin/python perf/dense_reward_shape.py --task button-press-topdown-v3 --goals 10 \
        leaderboard/results/cpu/sac-dense/button-press-topdown-v3/seed-0.json \
        leaderboard/results/cpu/gaifo/button-press-topdown-v3/seed-2.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from ifobench.envs import HORIZON, MetaWorldTask, scripted_expert
from ifobench.harness.check import policy_class
from ifobench.harness.evaluate import PolicyRef
from ifobench.harness.suite import load_suite

REPO = Path(__file__).resolve().parents[1]


class ScriptedExpert:
    """Meta-World's scripted policy as a batched harness policy."""

    def __init__(self, task: str):
        self.expert = scripted_expert(task)

    def reset(self) -> None:
        pass

    def act(self, obs: np.ndarray) -> np.ndarray:
        return np.stack([self.expert.get_action(o) for o in obs]).astype(np.float32)


def rollouts(policy, task: str, goal_seed: int, goals: int) -> dict[str, float]:
    envs = [MetaWorldTask(task, goal_seed) for _ in range(goals)]
    obs = np.stack([env.reset(options={"goal": g})[0] for g, env in enumerate(envs)])
    policy.reset()
    rewards, near, to_target = (np.zeros((HORIZON, goals)) for _ in range(3))
    success = np.zeros(goals, dtype=bool)
    for t in range(HORIZON):
        actions = policy.act(obs)
        for i, env in enumerate(envs):
            obs[i], rewards[t, i], _, _, info = env.step(actions[i])
            near[t, i], to_target[t, i] = info["near_object"], info["obj_to_target"]
            success[i] |= bool(info["success"])
    return {"success": success.mean(), "return": rewards.sum(0).mean(), "reward/step": rewards.mean(),
            "near_object": near.mean(), "min obj_to_target": to_target.min(0).mean(),
            "reward/step, last 100": rewards[-100:].mean()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", nargs="*", type=Path, help="result JSONs whose saved policies to roll out")
    parser.add_argument("--task", required=True)
    parser.add_argument("--suite", default="cpu")
    parser.add_argument("--goals", type=int, default=10, help="validation goals 0..N-1")
    args = parser.parse_args()
    torch.set_num_threads(1)
    goal_seed = load_suite(args.suite).validation_goal_seed
    policies = {"scripted expert": ScriptedExpert(args.task)}
    for path in args.results:
        record = json.loads(path.read_text())
        if record["task"] != args.task:
            raise SystemExit(f"{path}: a {record['task']} result, not {args.task}")
        module, qualname = policy_class(record, path)
        folder = REPO / "baselines" / record["submission"]["folder"]
        ref = PolicyRef(module, qualname, str(REPO / record["checkpoint"]["path"]), str(folder))
        policies[f"{record['submission']['name']} seed {record['seed']}"] = ref.load()
    print(f"# {args.task}, validation goals 0..{args.goals - 1} of goal seed {goal_seed}, horizon {HORIZON}")
    columns = None
    for name, policy in policies.items():
        row = rollouts(policy, args.task, goal_seed, args.goals)
        if columns is None:
            columns = list(row)
            print(f"{'policy':18s} " + " ".join(f"{c:>22s}" for c in columns))
        print(f"{name:18s} " + " ".join(f"{row[c]:22.3f}" for c in columns))


if __name__ == "__main__":
    main()

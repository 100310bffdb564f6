"""What EBM-IfO's energy reward rewards: its value along an expert trajectory, a random one, and a "hand to the goal,
puck left behind" one, on validation goals (never the evaluation goals).

Pre-trains the reward exactly as ``baselines/ebm-ifo`` does (its ``submission.toml`` energy table) on the suite's
state-only demonstrations of the task (built like the runner builds them), then rolls out on the suite's validation
goals: the scripted expert; uniform random actions; and a "reacher" that moves the hand straight to the goal
position without touching the puck (the risk the issue names: 82-91% of demo frames are the expert holding still
at the goal, so a broad energy may reward "hand near the goal, object anywhere"); and, with ``--results``, the saved
policies of committed cells. Prints the standardised reward (0 = the expert rows' mean energy, units of their std)
every 50 steps, its episode mean, and the hand's distance to the goal position (obs[36:39]) at the end.

    .venv/bin/python perf/energy_reward_shape.py --task push-v3 --goals 3
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
import tomllib
from pathlib import Path

import numpy as np
import torch

from ifobench.data import load_demos
from ifobench.envs import HORIZON, MetaWorldTask, scripted_expert
from ifobench.harness.runner import demo_recipe, ensure_demos
from ifobench.harness.suite import load_suite
from ifobench.rl.energy import EnergyConfig, EnergyReward
from ifobench.rl.imitation import expert_trajectories
from ifobench.rl.sac import SACPolicy

REPO = Path(__file__).resolve().parents[1]
BASELINES = REPO / "baselines"


def rollout(env: MetaWorldTask, goal: int, act) -> np.ndarray:
    obs, _ = env.reset(options={"goal": goal})
    states = [obs]
    for _ in range(HORIZON):
        obs, *_ = env.step(act(obs))
        states.append(obs)
    return np.array(states)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="push-v3")
    parser.add_argument("--suite", default="cpu")
    parser.add_argument("--goals", type=int, default=3, help="validation goals to roll out on")
    parser.add_argument("--steps", type=int, help="pre-training steps (default: the submission's)")
    parser.add_argument("--results", nargs="*", type=Path, default=[],
                        help="result JSONs of SAC cells on the task whose saved policies are rolled out too")
    args = parser.parse_args()
    torch.set_num_threads(1)
    suite = load_suite(args.suite)
    table = tomllib.loads((BASELINES / "ebm-ifo" / "submission.toml").read_text())["hyperparameters"]["energy"]
    config = EnergyConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in table.items()})
    if args.steps:
        config = EnergyConfig(**{**config.__dict__, "steps": args.steps})
    with tempfile.TemporaryDirectory() as cache:
        dataset, _ = ensure_demos(demo_recipe(suite, args.task, with_actions=False), Path(cache))
        demos = load_demos(dataset)
    reward = EnergyReward(config, expert_trajectories(demos, False), 39, 4, seed=0)
    start = time.perf_counter()
    metrics = reward.pretrain()
    print(f"{args.task}: energy pre-trained on {demos.num_episodes} demos, {config.steps} steps in "
          f"{time.perf_counter() - start:.0f} s, DSM loss {metrics['dsm_loss']:.3f}")
    env = MetaWorldTask(args.task, suite.validation_goal_seed)
    expert, rng = scripted_expert(args.task), np.random.default_rng(0)

    def reacher(obs: np.ndarray) -> np.ndarray:
        return np.append(np.clip(10.0 * (obs[36:39] - obs[:3]), -1, 1), -1.0)

    policies = {"expert": expert.get_action, "random": lambda obs: rng.uniform(-1, 1, 4), "reacher": reacher}
    for path in args.results:
        record = json.loads(path.read_text())
        saved = SACPolicy.load(REPO / record["checkpoint"]["path"])
        policies[f"{record['submission']['name']}-s{record['seed']}"] = lambda obs, saved=saved: saved.act(obs[None])[0]
    marks = list(range(0, HORIZON, 50))
    print(f"{'policy':12s} {'goal':>4s} {'mean':>6s} {'hand-goal m':>11s}  reward at steps {marks}")
    for goal in range(args.goals):
        for name, act in policies.items():
            states = rollout(env, goal, act)
            distance = float(np.linalg.norm(states[-1, :3] - states[-1, 36:39]))
            states = torch.as_tensor(states, dtype=torch.float32)
            with torch.no_grad():
                r = reward.reward({"obs": states[:-1], "next_obs": states[1:]}).numpy()
            print(f"{name:12s} {goal:4d} {r.mean():6.2f} {distance:11.3f}  " + " ".join(f"{r[t]:6.2f}" for t in marks))


if __name__ == "__main__":
    main()

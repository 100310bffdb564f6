"""What an energy reward rewards (EBM-IfO's by default, NDI's with ``--submission ndi``): its value along an expert
trajectory, a random one, and a "hand to the goal, puck left behind" one, on validation goals (never the evaluation
goals).

Pre-trains the reward exactly as the submission does (its ``submission.toml`` energy table) on the suite's
demonstrations of the task (built like the runner builds them: state-only, with actions for NDI's E(s, a)), then
rolls out on the suite's validation goals: the scripted expert; uniform random actions; a "reacher" that moves the
hand straight to the goal position without touching the puck, and a "noisy" reacher (Gaussian action noise of std
0.5, as a stochastic policy explores near a good path) (the risk the issue names: 82-91% of demo frames are the
expert holding still at the goal, so a broad energy may reward "hand near the goal, object anywhere"); and, with
``--results``, the saved policies of committed cells. Prints the standardised reward (0 = the expert rows' mean
energy, units of their std) every 50 steps, its episode mean, and the hand's distances to the goal position
(obs[36:39]) and to the object (obs[4:7]: puck, handle or button) at the end.

With ``--probes FILE`` (a probe file of the energy family) it pre-trains each probe's energy instead and prints one
line per probe and goal: the episode means of the expert, random actions and the ``--results`` policies, and the
reward of a slow reacher (hand to goal at a tenth of the reacher's gain) as its hand passes 15, 10, 5, 2 and 0.5 cm
from the goal, with the rank correlation of reward and closeness along that path: whether the reward points
towards the goal at all, before any probe costs an RL run.

    .venv/bin/python perf/energy_reward_shape.py --task push-v3 --goals 3
    .venv/bin/python perf/energy_reward_shape.py --task reach-v3 --probes validation/probes/ebm-ifo.toml
    .venv/bin/python perf/energy_reward_shape.py --submission ndi --task drawer-open-v3 --results ...
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from ifobench.data import load_demos
from ifobench.envs import HORIZON, MetaWorldTask, scripted_expert
from ifobench.harness.probes import load_probes
from ifobench.harness.runner import demo_recipe, ensure_demos
from ifobench.harness.submission import load_submission
from ifobench.harness.suite import load_suite
from ifobench.rl.energy import EnergyConfig, EnergyReward
from ifobench.rl.imitation import expert_trajectories
from ifobench.rl.sac import SACPolicy

REPO = Path(__file__).resolve().parents[1]
BASELINES = REPO / "baselines"
DISTANCES = (0.15, 0.10, 0.05, 0.02, 0.005)
"""hand-goal distances (m) at which the slow reacher's reward is shown"""


def rollout(env: MetaWorldTask, goal: int, act) -> tuple[np.ndarray, np.ndarray]:
    """The states (``HORIZON + 1``) and actions (``HORIZON``) of one episode."""
    obs, _ = env.reset(options={"goal": goal})
    states, actions = [obs], []
    for _ in range(HORIZON):
        actions.append(np.asarray(act(obs), dtype=np.float32))
        obs, *_ = env.step(actions[-1])
        states.append(obs)
    return np.array(states), np.array(actions)


def pretrained(config: EnergyConfig, demos) -> tuple[EnergyReward, str]:
    reward = EnergyReward(config, expert_trajectories(demos, config.features == "sa"), 39, 4, seed=0)
    start = time.perf_counter()
    metrics = reward.pretrain()
    return reward, f"{config.steps} steps in {time.perf_counter() - start:.0f} s, DSM loss {metrics['dsm_loss']:.3f}"


def scored(reward: EnergyReward, episode: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    states, actions = (torch.as_tensor(x, dtype=torch.float32) for x in episode)
    with torch.no_grad():
        return reward.reward({"obs": states[:-1], "act": actions, "next_obs": states[1:]}).numpy()


def reacher_with_gain(gain: float):
    return lambda obs: np.append(np.clip(gain * (obs[36:39] - obs[:3]), -1, 1), -1.0)


def rank_correlation(a: np.ndarray, b: np.ndarray) -> float:
    ranks = lambda x: np.argsort(np.argsort(x)).astype(float)  # noqa: E731  (no ties in float rewards/distances)
    return float(np.corrcoef(ranks(a), ranks(b))[0, 1])


def probe_lines(reward: EnergyReward, env: MetaWorldTask, goals: int, policies: dict) -> list[str]:
    """Per goal: episode means of ``policies``, then the slow reacher's reward at ``DISTANCES`` and the rank
    correlation of its reward with closeness to the goal."""
    lines = []
    for goal in range(goals):
        means = [f"{scored(reward, rollout(env, goal, act)).mean():7.2f}" for act in policies.values()]
        episode = rollout(env, goal, reacher_with_gain(1.0))
        distance = np.linalg.norm(episode[0][1:, :3] - episode[0][1:, 36:39], axis=1)
        r = scored(reward, episode)
        at = [f"{r[np.argmin(np.abs(distance - d))]:6.2f}" if distance.min() <= d <= distance.max() else "     -"
              for d in DISTANCES]
        lines.append(f"{goal:4d} " + " ".join(means) + "   " + " ".join(at) + f"   {rank_correlation(r, -distance):5.2f}")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--submission", default="ebm-ifo", choices=["ebm-ifo", "ndi"], help="whose energy to score")
    parser.add_argument("--task", default="push-v3")
    parser.add_argument("--suite", default="cpu")
    parser.add_argument("--goals", type=int, default=3, help="validation goals to roll out on")
    parser.add_argument("--steps", type=int, help="pre-training steps (default: the submission's)")
    parser.add_argument("--results", nargs="*", type=Path, default=[],
                        help="result JSONs of SAC cells on the task whose saved policies are rolled out too")
    parser.add_argument("--probes", type=Path, help="a probe file: pre-train and score each probe's energy")
    args = parser.parse_args()
    torch.set_num_threads(1)
    suite = load_suite(args.suite)
    with tempfile.TemporaryDirectory() as cache:
        with_actions = args.submission == "ndi"
        dataset, _ = ensure_demos(demo_recipe(suite, args.task, with_actions=with_actions), Path(cache))
        demos = load_demos(dataset, with_actions=with_actions)
    env = MetaWorldTask(args.task, suite.validation_goal_seed)
    expert, rng = scripted_expert(args.task), np.random.default_rng(0)
    reacher = reacher_with_gain(10.0)
    policies = {"expert": expert.get_action, "random": lambda obs: rng.uniform(-1, 1, 4), "reacher": reacher,
                "noisy": lambda obs: np.clip(reacher(obs) + rng.normal(0.0, 0.5, 4), -1, 1)}
    for path in args.results:
        record = json.loads(path.read_text())
        saved = SACPolicy.load(REPO / record["checkpoint"]["path"])
        policies[f"{record['submission']['name']}-s{record['seed']}"] = lambda obs, saved=saved: saved.act(obs[None])[0]

    if args.probes:
        plan = load_probes(args.probes)
        print(f"{'goal':>4s} " + " ".join(f"{name[:7]:>7s}" for name in policies)
              + "   slow reacher's reward at " + " ".join(f"{100 * d:4.1f}cm" for d in DISTANCES) + "   rank corr")
        for probe in plan.probes:
            config = probe.submission.make_method().energy_config
            reward, trained = pretrained(config, demos)
            print(f"# {probe.name}: {trained}")
            print("\n".join(probe_lines(reward, env, args.goals, policies)), flush=True)
        return

    config = load_submission(BASELINES / args.submission).make_method().energy_config
    if args.steps:
        config = dataclasses.replace(config, steps=args.steps)
    reward, trained = pretrained(config, demos)
    print(f"{args.task}: {args.submission}'s energy pre-trained on {demos.num_episodes} demos, {trained}")
    marks = list(range(0, HORIZON, 50))
    print(f"{'policy':12s} {'goal':>4s} {'mean':>6s} {'hand-goal m':>11s} {'hand-object m':>13s}  reward at steps {marks}")
    for goal in range(args.goals):
        for name, act in policies.items():
            episode = rollout(env, goal, act)
            last = episode[0][-1]
            to_goal, to_object = (float(np.linalg.norm(last[:3] - last[i:i + 3])) for i in (36, 4))
            r = scored(reward, episode)
            print(f"{name:12s} {goal:4d} {r.mean():6.2f} {to_goal:11.3f} {to_object:13.3f}  "
                  + " ".join(f"{r[t]:6.2f}" for t in marks))


if __name__ == "__main__":
    main()

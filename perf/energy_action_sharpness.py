"""Why NDI's (s, a) energy reward sits at its clip: how fast it falls as an action moves off the expert's.

Pre-trains the reward exactly as ``baselines/ndi`` does (its ``submission.toml`` energy table) on the suite's demos
with actions (built like the runner builds them), then scores the expert's own (s, a) rows with the action moved:
Gaussian noise of a few sizes on all four action dimensions (clipped to [-1, 1], as SAC's tanh keeps them), and
a shift of 0.1 on one dimension at a time. Prints the expert's action std per dimension (what the energy's input
standardisation divides by, at least ``STD_FLOOR``), the mean standardised reward and the share of rows at the
clip. No environment step; the saved policy of a committed NDI cell, with ``--results``, is scored on the expert's
states too (its deterministic action in place of the expert's).

    .venv/bin/python perf/energy_action_sharpness.py --task reach-v3 --results leaderboard/results/cpu/ndi/reach-v3/seed-0.json

``--action-noise S`` pre-trains with the energy's ``action_noise = S`` instead (dequantised expert actions), to see
whether that keeps the reward off its clip for actions near the expert's.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
from pathlib import Path

import numpy as np
import torch

from ifobench.data import load_demos
from ifobench.harness.runner import demo_recipe, ensure_demos
from ifobench.harness.submission import load_submission
from ifobench.harness.suite import load_suite
from ifobench.rl.energy import EnergyReward
from ifobench.rl.imitation import expert_trajectories
from ifobench.rl.sac import SACPolicy

REPO = Path(__file__).resolve().parents[1]
NOISE = (0.0, 0.01, 0.03, 0.1, 0.3)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="reach-v3")
    parser.add_argument("--suite", default="cpu")
    parser.add_argument("--results", nargs="*", type=Path, default=[], help="result JSONs of NDI cells on the task")
    parser.add_argument("--action-noise", type=float, help="pre-train with this energy.action_noise instead")
    args = parser.parse_args()
    torch.set_num_threads(1)
    suite = load_suite(args.suite)
    config = load_submission(REPO / "baselines" / "ndi").make_method().energy_config
    if args.action_noise is not None:
        config = dataclasses.replace(config, action_noise=args.action_noise)
    with tempfile.TemporaryDirectory() as cache:
        dataset, _ = ensure_demos(demo_recipe(suite, args.task, with_actions=True), Path(cache))
        demos = load_demos(dataset, with_actions=True)
    expert = expert_trajectories(demos, True)
    reward = EnergyReward(config, expert, 39, 4, seed=0)
    metrics = reward.pretrain()
    obs = torch.cat([t["obs"][:-1] for t in expert])  # the states the actions were taken in
    act = torch.cat([t["act"] for t in expert])
    print(f"{args.task}: NDI's energy pre-trained on {demos.num_episodes} demos ({len(obs)} rows), "
          f"DSM loss {metrics['dsm_loss']:.3f}; clip {config.reward_clip}; action_noise {config.action_noise}")
    std = act.std(0)
    print("expert action std per dim: " + " ".join(f"{s:.4f}" for s in std.tolist())
          + f"  (share of rows at exactly +-1: " + " ".join(f"{float((a.abs() == 1).float().mean()):.2f}"
                                                          for a in act.T) + ")")

    def scored(name: str, actions: torch.Tensor) -> None:
        with torch.no_grad():
            r = reward.reward({"obs": obs, "act": actions})
        print(f"{name:28s} reward mean {float(r.mean()):7.2f}  median {float(r.median()):7.2f}  "
              f"at the clip {float((r <= -config.reward_clip).float().mean()):5.1%}")

    generator = torch.Generator().manual_seed(0)
    for sigma in NOISE:
        noisy = (act + sigma * torch.randn(act.shape, generator=generator)).clamp(-1, 1)
        scored(f"all dims + N(0, {sigma}^2)", noisy)
    for dim in range(act.shape[1]):
        shifted = act.clone()
        shifted[:, dim] = (shifted[:, dim] - 0.1 * torch.sign(shifted[:, dim] + 1e-9)).clamp(-1, 1)
        scored(f"dim {dim} moved 0.1 inwards", shifted)
    for path in args.results:
        record = json.loads(path.read_text())
        policy = SACPolicy.load(REPO / record["checkpoint"]["path"])
        scored(f"{record['submission']['name']}-s{record['seed']} policy's action",
               torch.as_tensor(policy.act(obs.numpy().astype(np.float64))))


if __name__ == "__main__":
    main()

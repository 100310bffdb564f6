"""What running the training env in its own process costs: env steps per second in process (Meta-World's
``MetaWorldTask``) and through the harness's proxy (``harness.training_env``), side by side, and the extra time
per step as a share of one SAC update (batch 256, 256x256, one thread), which every SAC-based method pays per step.

    .venv/bin/python perf/env_proxy_cost.py --steps 5000
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from ifobench.envs import MetaWorldTask
from ifobench.harness.training_env import TrainingEnvs
from ifobench.rl import ReplayBuffer, SACConfig
from ifobench.rl.sac import SACAgent


def steps_per_second(env, steps: int, reset) -> float:
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (steps, 4)).astype(np.float32)
    reset(env)
    start = time.perf_counter()
    for t in range(steps):
        *_, truncated, _ = env.step(actions[t])
        if truncated:
            reset(env)
    return steps / (time.perf_counter() - start)


def sac_update_seconds(updates: int) -> float:
    agent = SACAgent(39, 4, SACConfig(num_threads=1), seed=0)
    replay = ReplayBuffer(10_000, 39, 4)
    rng = np.random.default_rng(0)
    for _ in range(5000):
        replay.add(rng.normal(size=39), rng.uniform(-1, 1, 4).astype(np.float32), rng.normal(size=39), False)
    generator = torch.Generator().manual_seed(0)
    batches = [replay.sample(256, generator) for _ in range(updates)]
    start = time.perf_counter()
    for batch in batches:
        agent.update(batch, torch.zeros(256))
    return (time.perf_counter() - start) / updates


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="reach-v3")
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--updates", type=int, default=300)
    args = parser.parse_args()
    torch.set_num_threads(1)
    local = MetaWorldTask(args.task, 0)
    in_process = steps_per_second(local, args.steps, lambda e: e.reset(options={"goal": 0}))
    envs = TrainingEnvs(args.task, 0, budget=10 * args.steps, seed=0)
    try:
        proxied = steps_per_second(envs.make_env(), args.steps, lambda e: e.reset())
    finally:
        envs.close()
    update = sac_update_seconds(args.updates)
    extra = 1.0 / proxied - 1.0 / in_process
    print(f"{args.task}: in process {in_process:,.0f} steps/s, through the proxy {proxied:,.0f} steps/s "
          f"({proxied / in_process:.2f}x); extra {extra * 1e6:.0f} us a step = {extra / update:.1%} of one SAC update "
          f"({update * 1e3:.1f} ms)")


if __name__ == "__main__":
    main()

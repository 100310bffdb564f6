"""Env steps per second of Stable-Baselines3's SAC and ifobench's SAC core at identical settings, side by side.

Settings: reach-v3 with Meta-World's dense reward, random goal per episode, 256x256 MLPs, batch 256, one gradient
step per env step, the given torch thread count, no observation normalisation (SB3 has none). Only the steps after
``learning_starts`` are timed (those are the ones with updates). Runs alternate (SB3, ours, SB3, ours, ...) so that
load from other processes hits both alike. Each pair also prints the arithmetic ceiling: the multiply-adds of one
update divided by the machine's float32 GEMM rate, measured in the same run at 256x256x256 (the update's size) and
at 1024x1024x1024 (large enough to reach the cores' peak); the faster of the two gives the steps/s that no
implementation of these settings can exceed here.

    .venv/bin/python perf/sac_speed.py --steps 3000 --learning-starts 1000 --repeats 1
"""

from __future__ import annotations

import argparse
import time

import torch

from ifobench.rl import EnvReward, SACConfig, train_sac
from ifobench.rl.goals import RandomGoalTask
from sac_sanity import sb3_sac  # perf/ is on sys.path when this script runs


def ours(steps: int, learning_starts: int, threads: int, seed: int) -> float:
    env = RandomGoalTask("reach-v3", goal_seed=0, seed=seed)
    stamps: dict[int, float] = {}
    config = SACConfig(learning_starts=learning_starts, log_every=learning_starts, num_threads=threads, normalize_obs=False)
    train_sac(env, EnvReward(), learning_starts + steps, seed, config, lambda step, m, p: stamps.setdefault(step, time.perf_counter()))
    end = time.perf_counter()
    return steps / (end - stamps[learning_starts])


def sb3(steps: int, learning_starts: int, threads: int, seed: int) -> float:
    from stable_baselines3.common.callbacks import BaseCallback

    class Clock(BaseCallback):
        start = 0.0

        def _on_step(self) -> bool:
            if self.num_timesteps == learning_starts:
                self.start = time.perf_counter()
            return True

    env = RandomGoalTask("reach-v3", goal_seed=0, seed=seed)
    config = SACConfig(learning_starts=learning_starts, buffer_size=learning_starts + steps, num_threads=threads)
    clock = Clock()
    sb3_sac(env, seed, config).learn(learning_starts + steps, callback=clock)
    return steps / (time.perf_counter() - clock.start)


def update_flops(obs_dim: int = 39, act_dim: int = 4, hidden: int = 256, batch: int = 256) -> float:
    """FLOPs of the matrix products in one SAC update (actor on s and s', twin critics forward and backward).

    One forward of an MLP in -> h -> h -> out costs 2 B (in h + h h + h out); a backward costs twice its forward,
    except where only input gradients are needed (the critics in the actor loss: once).
    """
    actor = 2 * batch * (obs_dim * hidden + hidden * hidden + hidden * 2 * act_dim)
    critic = 2 * 2 * batch * ((obs_dim + act_dim) * hidden + hidden * hidden + hidden)
    forwards = 2 * actor + 3 * critic  # actor(s), actor(s'); target critics, critics, critics at pi(s)
    backwards = 2 * critic + critic + 2 * actor  # critic loss; actor loss through the critics; actor
    return forwards + backwards


def gemm_rate(threads: int, size: int = 256, repeats: int = 200) -> float:
    """float32 GFLOP/s of a size x size x size matrix product with ``threads`` torch threads."""
    torch.set_num_threads(threads)
    a, b = torch.randn(size, size), torch.randn(size, size)
    for _ in range(10):
        a @ b
    start = time.perf_counter()
    for _ in range(repeats):
        a @ b
    return 2 * size**3 * repeats / (time.perf_counter() - start) / 1e9


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000, help="timed env steps (each with one gradient step)")
    parser.add_argument("--learning-starts", type=int, default=1000, help="untimed random-action steps first")
    parser.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    parser.add_argument("--repeats", type=int, default=1, help="alternating SB3/ours pairs")
    args = parser.parse_args()
    for r in range(args.repeats):
        a = sb3(args.steps, args.learning_starts, args.threads, r)
        b = ours(args.steps, args.learning_starts, args.threads, r)
        small, large = gemm_rate(args.threads, 256), gemm_rate(args.threads, 1024, repeats=20)
        ceiling = max(small, large) * 1e9 / update_flops()
        print(f"run {r}: SB3 {a:6.1f} steps/s | ifobench {b:6.1f} steps/s | ratio {b / a:4.2f}x | GEMM {small:5.1f} "
              f"(1024: {large:5.1f}) GFLOP/s -> ceiling {ceiling:5.1f} steps/s = {ceiling / a:4.2f}x SB3", flush=True)


if __name__ == "__main__":
    main()

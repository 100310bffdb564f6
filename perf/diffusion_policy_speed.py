"""What the diffusion-policy submission's scaling buys: LeRobot's DiffusionPolicy at the submission's configuration
side by side with the same policy at the paper's low-dim size, in one process, on this machine.

    .venv/bin/python perf/diffusion_policy_speed.py [--train-steps 3] [--chunks 1] [--threads 1]

Configurations (``ifobench.diffusion_policy.DiffusionSettings``; horizon 16, n_obs 2, n_action 8, 100 training
timesteps in all):
- ``submission``: ``baselines/diffusion-policy/submission.toml`` (U-Net 32-64-128, step embedding 32, batch 64,
  DDIM with 10 inference steps);
- ``paper``: Chi et al. 2023's low-dim U-Net (256-512-1024, step embedding 256, batch 256, DDPM's 100 inference steps);
- ``paper-ddim10``: the paper's U-Net sampled as the submission samples, to separate the network's share from the
  sampler's.

Training: Adam steps of ``DiffusionTrainer`` (the submissions' loop) on random windows, after one warm-up step; steps/s
and windows/s. Acting: ``DiffusionHarnessPolicy.act`` in float64 as the evaluation runs it, for one env and for 50
(the evaluation's batch); an env step replans every n_action_steps = 8 calls, so the latency is timed over whole
chunks and given per env step and per action. Ratios are paper over submission.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import time
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch

from ifobench.data.loader import Demos
from ifobench.diffusion_policy import DiffusionHarnessPolicy, DiffusionSettings, DiffusionTrainer

REPO = Path(__file__).resolve().parents[1]
EPISODES, LENGTH, STATE_DIM, ACT_DIM = 4, 500, 39, 4
BATCHED = 50
"""envs acting at once in the harness's evaluation (its 50 goals)"""


@dataclass
class Measured:
    params: int
    train_s: float
    batch: int
    act_s: dict[int, float]
    """seconds per env step, by the number of envs acting"""


def configurations() -> dict[str, tuple[DiffusionSettings, int]]:
    hp = tomllib.loads((REPO / "baselines/diffusion-policy/submission.toml").read_text())["hyperparameters"]
    submission = DiffusionSettings(**hp["diffusion"])
    paper = replace(submission, down_dims=[256, 512, 1024], diffusion_step_embed_dim=256, noise_scheduler_type="DDPM",
                    num_inference_steps=100)
    paper_ddim = replace(paper, noise_scheduler_type="DDIM", num_inference_steps=10)
    return {"submission": (submission, hp["batch_size"]), "paper": (paper, 256), "paper-ddim10": (paper_ddim, 256)}


def random_demos(generator: torch.Generator) -> Demos:
    n = EPISODES * LENGTH
    return Demos(states=torch.rand(n, STATE_DIM, generator=generator),
                 episode_index=torch.arange(EPISODES).repeat_interleave(LENGTH), tasks=["reach-v3"],
                 episode_task=torch.zeros(EPISODES, dtype=torch.int64), fps=80,
                 actions=torch.rand(n, ACT_DIM, generator=generator) * 2 - 1)


def measure(settings: DiffusionSettings, batch: int, train_steps: int, chunks: int, train: bool) -> Measured:
    demos = random_demos(torch.Generator().manual_seed(0))
    box = torch.ones(ACT_DIM)
    trainer = DiffusionTrainer(settings, demos, -box, box, train_steps + 1, batch, seed=0)
    params = sum(p.numel() for p in trainer.policy.parameters())
    train_s = float("nan")
    if train:
        trainer.fit(demos.actions, 1, lambda **_: None)
        start = time.perf_counter()
        trainer.fit(demos.actions, train_steps, lambda **_: None)
        train_s = (time.perf_counter() - start) / train_steps
    policy = trainer.harness_policy()
    act_s = {}
    for envs in (1, BATCHED):
        obs = np.random.default_rng(0).uniform(size=(envs, STATE_DIM)).astype(np.float32)
        policy.reset()
        calls = chunks * settings.n_action_steps
        start = time.perf_counter()
        for _ in range(calls):
            policy.act(obs)
        act_s[envs] = (time.perf_counter() - start) / calls
    return Measured(params, train_s, batch, act_s)


def header(args: argparse.Namespace) -> str:
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=REPO).stdout.strip()
    cpu = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                if line.startswith("model name")), platform.processor())
    load = " ".join(f"{x:.1f}" for x in os.getloadavg())
    return (f"# perf/diffusion_policy_speed.py --train-steps {args.train_steps} --chunks {args.chunks} --threads "
            f"{args.threads}, {time.strftime('%Y-%m-%d')} at commit {commit}, {os.cpu_count()}-core {cpu}, "
            f"load average {load} at the start")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--train-steps", type=int, default=3, help="timed Adam steps per configuration")
    parser.add_argument("--chunks", type=int, default=1, help="timed action chunks (of 8 env steps) per batch size")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (the harness trains with 1)")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    print(header(args), flush=True)
    results = {}
    for name, (settings, batch) in configurations().items():
        m = results[name] = measure(settings, batch, args.train_steps, args.chunks, train=name != "paper-ddim10")
        train = (f"train {m.train_s * 1e3:9.1f} ms/step = {1 / m.train_s:6.2f} steps/s = {m.batch / m.train_s:7.1f} "
                 f"windows/s (batch {m.batch})" if m.train_s == m.train_s else "train (same network as paper)")
        acting = " | ".join(f"{n:>2} env{'s' if n > 1 else ' '} {m.act_s[n] * 1e3:8.2f} ms/step {m.act_s[n] * 1e3 / n:8.3f} "
                            f"ms/action" for n in m.act_s)
        print(f"{name:<13} {m.params / 1e6:6.2f}M params | {train} | act (float64) {acting}", flush=True)
    small = results["submission"]
    for name in ("paper", "paper-ddim10"):
        m = results[name]
        ratios = [f"params {m.params / small.params:.1f}x"]
        if m.train_s == m.train_s:
            ratios += [f"train step {m.train_s / small.train_s:.1f}x",
                       f"per window {m.train_s / m.batch / (small.train_s / small.batch):.1f}x"]
        ratios += [f"act {n} env{'s' if n > 1 else ''} {m.act_s[n] / small.act_s[n]:.1f}x" for n in m.act_s]
        print(f"ratio {name} / submission: " + ", ".join(ratios))


if __name__ == "__main__":
    main()

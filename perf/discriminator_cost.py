"""What a discriminator adds to each SAC step, per adversarial baseline, at two discriminator widths side by side;
what an energy reward adds (EBM-IfO, NDI: one forward pass per step, plus a one-off pre-training); and what
DIFO's diffusion discriminator adds at the released code's size and at the submission's.

For GAIL, GAIfO, AMP and AIRL (their ``submission.toml`` discriminator tables) this times, on one torch thread and
a replay of random 39-d reach-v3-sized transitions: one SAC update (256x256, batch 256), one discriminator step
(expert rows against the policy batch, gradient penalty included) and one reward evaluation, first with 256x256
discriminators and then with the submission's own width. Timings alternate between the two widths so that load
from other processes hits both alike. The last column is the ratio of the whole gradient step (SAC update +
discriminator step + reward), 256x256 over the submission's width.

    .venv/bin/python perf/discriminator_cost.py --repeats 200
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from ifobench.harness.submission import load_submission
from ifobench.rl import SACConfig
from ifobench.rl.diffusion_discriminator import DiffusionDiscriminator
from ifobench.rl.discriminator import AdversarialReward
from ifobench.rl.energy import EnergyReward
from ifobench.rl.replay import ReplayBuffer
from ifobench.rl.sac import SACAgent

BASELINES = Path(__file__).resolve().parents[1] / "baselines"
OBS, ACT, BATCH = 39, 4, 256


def seconds(fn: Callable[[], object], repeats: int) -> float:
    fn()
    start = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - start) / repeats


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=200, help="timed calls per measurement")
    parser.add_argument("--rounds", type=int, default=3, help="alternating rounds per width; the median is shown")
    args = parser.parse_args()
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    generator = torch.Generator().manual_seed(0)
    expert = [{"obs": torch.randn(101, OBS), "act": torch.rand(100, ACT) * 2 - 1} for _ in range(25)]
    agent = SACAgent(OBS, ACT, SACConfig(), seed=0)
    replay = ReplayBuffer(10_000, OBS, ACT, {"behaviour_log_prob": 1})  # AIRL's policy density of the acting policy
    for step in range(5000):
        replay.add(rng.normal(size=OBS), rng.uniform(-1, 1, ACT), rng.normal(size=OBS), False,
                   behaviour_log_prob=float(rng.normal()))
        if step % 500 == 499:
            replay.end_episode()
    batch = replay.sample(BATCH, generator)
    reward = torch.rand(BATCH)
    sac_times = [seconds(lambda: agent.update(batch, reward), args.repeats) for _ in range(args.rounds)]
    sac_ms = 1000 * float(np.median(sac_times))
    print(f"one thread, batch {BATCH}; SAC update {sac_ms:.1f} ms")
    print(f"{'method':8s} {'width':>9s} {'D step ms':>10s} {'reward ms':>10s} {'step ms':>8s}   256x256 / own")
    for method in ("gail", "gaifo", "amp", "airl"):
        own_config = load_submission(BASELINES / method).make_method().discriminator_config
        own = own_config.hidden
        widths: dict[tuple[int, ...], list[tuple[float, float]]] = {(256, 256): [], own: []}
        for _ in range(args.rounds):
            for hidden in widths:
                config = dataclasses.replace(own_config, hidden=hidden)
                model = AdversarialReward(config, expert, OBS, ACT, seed=0)
                model.bind(agent, replay)
                widths[hidden].append((seconds(lambda: model.update(batch, 0), args.repeats),
                                       seconds(lambda: model.reward(batch), args.repeats)))
        steps = {}
        for hidden, times in widths.items():
            update_ms, reward_ms = (1000 * float(np.median(t)) for t in zip(*times))
            steps[hidden] = sac_ms + update_ms + reward_ms
            label = "x".join(map(str, hidden))
            ratio = f"   {steps[(256, 256)] / steps[hidden]:.2f}x" if hidden == own else ""
            print(f"{method:8s} {label:>9s} {update_ms:10.1f} {reward_ms:10.1f} {steps[hidden]:8.1f}{ratio}")
    print(f"{'method':8s} {'width':>9s} {'reward ms':>10s} {'step / SAC update':>18s} {'pre-training s':>15s}")
    for method in ("ebm-ifo", "ndi"):
        config = load_submission(BASELINES / method).make_method().energy_config
        model = EnergyReward(dataclasses.replace(config, steps=20), expert, OBS, ACT, seed=0)
        pretrain_s = model.pretrain()["pretrain_seconds"] / 20 * config.steps
        model.bind(agent, replay)
        reward_ms = 1000 * float(np.median([seconds(lambda: model.reward(batch), args.repeats)
                                            for _ in range(args.rounds)]))
        print(f"{method:8s} {'x'.join(map(str, config.hidden)):>9s} {reward_ms:10.1f} "
              f"{(sac_ms + reward_ms) / sac_ms:17.2f}x {pretrain_s:15.0f}")
    difo_cost(expert, agent, batch, reward, args)


DIFO_SIZES = {
    "released (FetchPush)": {"hidden": (256, 256, 256), "embedding": 256, "update_every": 1},
    "released (door emb)": {"hidden": (256, 256, 256), "embedding": 128, "update_every": 1},
    "half width": {"hidden": (128, 128, 128), "embedding": 128, "update_every": 1},
}


def difo_cost(expert: list[dict[str, torch.Tensor]], agent: SACAgent, batch: dict[str, torch.Tensor],
              sac_reward: torch.Tensor, args: argparse.Namespace) -> None:
    """DIFO's diffusion discriminator at the released code's size and scaled ones, with the submission's own
    settings last: the cost per env step is the SAC update + one D step per ``update_every`` + the reward, each
    timed in the same round as a SAC update so that the ratio holds under changing load."""
    own = load_submission(BASELINES / "difo").make_method().discriminator_config
    sizes = {**DIFO_SIZES, "submission.toml": {"hidden": own.hidden, "embedding": own.embedding,
                                               "update_every": own.update_every}}
    print(f"{'difo':22s} {'params':>9s} {'SAC ms':>7s} {'D step ms':>10s} {'reward ms':>10s} {'per env step ms':>16s} "
          f"{'/ SAC update':>13s}")
    for name, size in sizes.items():
        model = DiffusionDiscriminator(dataclasses.replace(own, **size), expert, OBS, ACT, seed=0)
        times = []
        for _ in range(args.rounds):
            sac_s = seconds(lambda: agent.update(batch, sac_reward), args.repeats)
            update_s = seconds(lambda: model.update(batch, 0), args.repeats)
            with torch.no_grad():  # as the SAC loop computes rewards
                times.append((sac_s, update_s, seconds(lambda: model.reward(batch), args.repeats)))
        sac_ms, update_ms, reward_ms = (1000 * float(np.median(t)) for t in zip(*times))
        step_ms = sac_ms + update_ms / size["update_every"] + reward_ms
        params = sum(p.numel() for p in model.net.parameters())
        print(f"{name:22s} {params:9d} {sac_ms:7.1f} {update_ms:10.1f} {reward_ms:10.1f} {step_ms:16.1f} "
              f"{step_ms / sac_ms:12.2f}x")


if __name__ == "__main__":
    main()

"""What LayerNorm in the critics (RL core 5, ``SACConfig.critic_layer_norm``) adds to one SAC update.

Times ``SACAgent.update`` on fixed random batches of Meta-World's sizes (39-d observations, 4-d actions, batch 256,
256x256 networks), the plain critics and the LayerNorm ones alternating in rounds, so that load from other processes
hits both alike, and prints updates per second of each and their ratio. The update is most of a SAC env step's cost
(``perf/sac_speed.py``), so the ratio bounds what core 5 adds to a cell's wall-clock.

    .venv/bin/python perf/critic_layer_norm_cost.py --updates 300 --rounds 5
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from ifobench.rl import SACConfig
from ifobench.rl.sac import SACAgent

OBS_DIM, ACT_DIM = 39, 4


def updates_per_second(agent: SACAgent, batch: dict[str, torch.Tensor], reward: torch.Tensor, updates: int) -> float:
    start = time.perf_counter()
    for _ in range(updates):
        agent.update(batch, reward)
    return updates / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=300, help="timed updates per round and variant")
    parser.add_argument("--rounds", type=int, default=5, help="alternating rounds")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    generator = torch.Generator().manual_seed(0)
    batch = {
        "obs": torch.randn(256, OBS_DIM, generator=generator),
        "act": torch.rand(256, ACT_DIM, generator=generator) * 2 - 1,
        "next_obs": torch.randn(256, OBS_DIM, generator=generator),
        "terminated": torch.zeros(256),
    }
    reward = torch.rand(256, generator=generator)
    agents = {name: SACAgent(OBS_DIM, ACT_DIM, SACConfig(critic_layer_norm=norm, normalize_obs=False), seed=0)
              for name, norm in (("plain", False), ("layer-norm", True))}
    for agent in agents.values():  # warm-up: allocator and kernel selection
        updates_per_second(agent, batch, reward, 20)
    rates: dict[str, list[float]] = {name: [] for name in agents}
    for _ in range(args.rounds):
        for name, agent in agents.items():
            rates[name].append(updates_per_second(agent, batch, reward, args.updates))
    plain, normed = (statistics.median(rates[name]) for name in agents)
    print(f"torch {torch.__version__}, {args.threads} thread(s), {args.rounds} rounds of {args.updates} updates each")
    print(f"plain critics      {plain:7.1f} updates/s  (rounds: {', '.join(f'{r:.0f}' for r in rates['plain'])})")
    print(f"LayerNorm critics  {normed:7.1f} updates/s  (rounds: {', '.join(f'{r:.0f}' for r in rates['layer-norm'])})")
    print(f"LayerNorm / plain time per update: {plain / normed:.3f}")


if __name__ == "__main__":
    main()

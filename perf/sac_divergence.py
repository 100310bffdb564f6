"""Where a diverging SAC critic goes wrong: read the snapshots of ``perf/sac_sanity.py --keep-snapshots`` and print,
for each saved step, what the critic sees and what it outputs.

    .venv/bin/python perf/sac_sanity.py --task push-v3 --checkpoint cache/push --checkpoint-every 5000 \
        --keep-snapshots --log-every 1000 --steps 60000
    .venv/bin/python perf/sac_divergence.py cache/push-snapshots --reward-scale 0.1

Per snapshot, on the newest ``--recent`` replay rows (what the policy visits now) and on all rows:
- the frozen normaliser: the dimensions whose std is under ``--small-std`` and how often their normalised value
  sits at the clip bound (``CLIP``);
- the critic: mean and max of Q(s, a), the TD target, the soft-return bound (r_max + alpha |A| log 2) / (1 - gamma);
- which input dimensions the critic's output moves with: mean |dQ/dx| on the normalised input, per dimension;
- Q on rows with some clipped dimension against rows with none.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import torch

from ifobench.rl.checkpoint import load_checkpoint
from ifobench.rl.normalizer import CLIP
from ifobench.rl.replay import ReplayBuffer
from ifobench.rl.sac import SACAgent, SACConfig

SLOTS = {
    "hand": range(0, 3), "gripper": range(3, 4), "obj1_pos": range(4, 7), "obj1_quat": range(7, 11),
    "obj2_pos": range(11, 14), "obj2_quat": range(14, 18), "prev_hand": range(18, 21), "prev_gripper": range(21, 22),
    "prev_obj1_pos": range(22, 25), "prev_obj1_quat": range(25, 29), "prev_obj2": range(29, 36), "goal": range(36, 39),
}


def slot(dim: int) -> str:
    return next(f"{name}[{dim - r.start}]" for name, r in SLOTS.items() if dim in r)


def load_agent(directory: Path) -> tuple[SACAgent, ReplayBuffer, dict]:
    tensors, meta = load_checkpoint(directory / "sac")
    fields = dict(meta["config"])
    fields["hidden"] = tuple(fields["hidden"])
    config = SACConfig(**fields)
    obs_dim = tensors["norm.mean"].numel()
    act_dim = tensors["replay.act"].shape[1]
    agent = SACAgent(obs_dim, act_dim, config, seed=0)
    agent.load(tensors, meta)
    extra = {k[len("replay."):]: v.shape[1] for k, v in tensors.items()
             if k.startswith("replay.") and v.dim() == 2 and k not in ("replay.obs", "replay.act", "replay.next_obs")}
    replay = ReplayBuffer(int(tensors["replay.counters"][0]), obs_dim, act_dim, extra)
    replay.load(tensors)
    return agent, replay, meta


def report(directory: Path, recent: int, small_std: float, reward_scale: float) -> None:
    agent, replay, meta = load_agent(directory)
    n = replay.size
    rows = {"recent": torch.arange(max(0, n - recent), n), "all": torch.arange(n)}
    std = agent.norm.frozen_std
    small = (std < small_std).nonzero().flatten().tolist()
    alpha = float(agent.log_alpha.exp())
    gamma = agent.config.gamma
    print(f"\n== step {meta['step']}  replay {n}  alpha {alpha:.3g}")
    print("  small-std dims: " + ", ".join(f"{slot(d)} std={float(std[d]):.1e}" for d in small))
    for name, index in rows.items():
        obs, act, next_obs = (replay.fields[k][index] for k in ("obs", "act", "next_obs"))
        reward = reward_scale * replay.fields["env_reward"][index, 0]
        x = agent.inputs(obs)
        clipped = x.abs() >= CLIP - 1e-6
        any_clipped = clipped.any(1)
        with torch.no_grad():
            q = agent.critic(x, act)
            next_x = agent.inputs(next_obs)
            next_act, next_log_prob = agent.actor.sample(next_x, torch.Generator().manual_seed(0))
            target = reward + gamma * (agent.critic_target(next_x, next_act).min(0).values - alpha * next_log_prob)
        bound = (float(reward.max()) + alpha * agent.act_dim * math.log(2.0)) / (1.0 - gamma)
        print(f"  [{name:6s}] r mean {float(reward.mean()):.4f} max {float(reward.max()):.3f}  "
              f"Q mean {float(q.mean()):.3g} max {float(q.max()):.3g}  target mean {float(target.mean()):.3g}  "
              f"|TD| {float((q.min(0).values - target).abs().mean()):.3g}  soft-return bound {bound:.3g}")
        print(f"           rows with a clipped dim: {float(any_clipped.float().mean()):.1%}"
              + (f"  Q there {float(q[:, any_clipped].mean()):.3g} vs {float(q[:, ~any_clipped].mean()):.3g} elsewhere"
                 if any_clipped.any() and (~any_clipped).any() else ""))
        top = clipped.float().mean(0)
        worst = top.argsort(descending=True)[:6].tolist()
        print("           most clipped: " + ", ".join(f"{slot(d)} {float(top[d]):.1%}" for d in worst if top[d] > 0))
        xg = x.clone().requires_grad_(True)
        agent.critic(xg, act).min(0).values.sum().backward()
        grad = xg.grad.abs().mean(0)
        order = grad.argsort(descending=True)[:6].tolist()
        print("           largest |dQ/dx|: " + ", ".join(f"{slot(d)} {float(grad[d]):.3g}" for d in order))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("snapshots", type=Path, help="the -snapshots directory of a sac_sanity run")
    parser.add_argument("--recent", type=int, default=5000, help="newest replay rows to look at")
    parser.add_argument("--small-std", type=float, default=1e-2, help="report dims whose frozen std is below this")
    parser.add_argument("--reward-scale", type=float, default=0.1)
    args = parser.parse_args()
    torch.set_num_threads(1)
    steps = sorted(args.snapshots.glob("step-*"), key=lambda p: int(p.name.split("-")[1]))
    for directory in steps:
        report(directory, args.recent, args.small_std, args.reward_scale)


if __name__ == "__main__":
    main()

"""Sanity check of the SAC core: Meta-World's dense reward on one task, success on held-out goals every N steps.

The reward is Meta-World's times ``--reward-scale`` (default 0.1, so that it lies in [0, 1] like the imitation
rewards the core optimises in the benchmark). Trains on random goals of goal seed 0 and evaluates the
deterministic policy on the 50 goals of the evaluation seed (2027), or with ``--goals validation`` on those of the
cpu suite's validation seed (1), which is what a run that informs a design choice of the core must use (the
protocol's rule: no choice on evaluation goals); an episode succeeds if ``info["success"]`` is ever true. Goal: at
least 90% within 100k steps on reach-v3. Takes long (run it in the background):

    nohup .venv/bin/python perf/sac_sanity.py --threads 1 --checkpoint cache/sanity >> /tmp/sac_sanity.log 2>&1 &

With ``--checkpoint`` a stopped run continues from its latest save (every 10k steps) when started again (not
bit-exactly: the training-goal generator starts afresh); started on a finished run's save, it scores that run's
final policy (on the goals ``--goals`` names) without training.

``--impl sb3`` trains Stable-Baselines3's SAC instead, at the core's settings (256x256 MLPs, batch 256, lr 3e-4,
gamma 0.99, tau 0.005, 1000 random steps, one gradient step per env step, automatic temperature from 1.0 with
target -|A|, bootstrapping through the 500-step truncation), on the same training goals, reward and evaluation,
so the two learning curves can be put side by side. SB3 has no observation normalisation: compare it with
``--no-normalize`` (no ``--checkpoint`` for SB3).
"""

from __future__ import annotations

import argparse
import json
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from ifobench.envs import EVAL_GOAL_SEED, HORIZON, N_GOALS, MetaWorldTask
from ifobench.harness.health import critic_divergence, critic_overestimation
from ifobench.harness.suite import load_suite
from ifobench.rl import EnvReward, SACConfig, SACPolicy, train_sac
from ifobench.rl.checkpoint import CheckpointDir
from ifobench.rl.goals import RandomGoalTask
from ifobench.rl.normalizer import STD_FLOOR


class ScaledReward(gym.RewardWrapper):
    """Meta-World's reward times ``scale``, for SB3 (the core gets it through ``EnvReward``)."""

    def __init__(self, env: gym.Env, scale: float):
        super().__init__(env)
        self.scale = scale

    def reward(self, reward: float) -> float:
        return self.scale * reward


class SB3Policy:
    """An SB3 model's deterministic action, behind the ``act``/``reset`` interface of ``SACPolicy``."""

    def __init__(self, model: Any):
        self.model = model  # a stable_baselines3.SAC (imported lazily: a dev-only dependency)

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.model.predict(obs, deterministic=True)[0]

    def reset(self) -> None:
        pass


def sb3_sac(env: gym.Env, seed: int, config: SACConfig) -> Any:
    """Stable-Baselines3's SAC (a dev-only dependency) at the core's hyperparameters, with ``config``'s threads."""
    from stable_baselines3 import SAC

    torch.set_num_threads(config.num_threads)
    return SAC("MlpPolicy", env, learning_rate=config.lr, buffer_size=config.buffer_size,
               learning_starts=config.learning_starts, batch_size=config.batch_size, tau=config.tau,
               gamma=config.gamma, train_freq=1, gradient_steps=1, ent_coef=f"auto_{config.init_alpha}",
               target_entropy="auto", policy_kwargs={"net_arch": list(config.hidden)}, device="cpu", seed=seed)


def train_sb3(env: gym.Env, steps: int, seed: int, config: SACConfig,
              log: Callable[[int, dict[str, float], SB3Policy], None]) -> None:
    """Stable-Baselines3's SAC at the core's hyperparameters, calling ``log(step, metrics, policy)`` every
    ``config.log_every`` env steps."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Evaluate(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % config.log_every == 0:
                values = self.model.logger.name_to_value
                log(self.num_timesteps, {k.split("/")[-1]: v for k, v in values.items() if k.startswith("train/")},
                    SB3Policy(self.model))
            return True

    sb3_sac(env, seed, config).learn(steps, callback=Evaluate())


def success_rate(policy: SACPolicy | SB3Policy, env: MetaWorldTask) -> float:
    """Fraction of the 50 evaluation goals on which the policy succeeds within the horizon."""
    successes = 0
    for goal in range(N_GOALS):
        obs, _ = env.reset(options={"goal": goal})
        policy.reset()
        for _ in range(HORIZON):
            obs, _, _, truncated, info = env.step(policy.act(obs[None])[0])
            if info["success"]:
                successes += 1
                break
            if truncated:
                break
    return successes / N_GOALS


def keep_snapshot(directory: Path) -> None:
    """Copy a save about to be swapped in to ``<checkpoint>-snapshots/step-N``."""
    step = json.loads((directory / "sac" / "meta.json").read_text())["step"]
    snapshots = directory.with_name(directory.name.removesuffix(".tmp") + "-snapshots")
    shutil.copytree(directory, snapshots / f"step-{step}", dirs_exist_ok=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="reach-v3")
    parser.add_argument("--steps", type=int, default=100_000, help="env steps of training")
    parser.add_argument("--eval-every", type=int, default=10_000, help="env steps between evaluations")
    parser.add_argument("--log-every", type=int, default=None,
                        help="env steps between printed training metrics (default: --eval-every); evaluates only "
                             "at multiples of --eval-every")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--reward-scale", type=float, default=0.1,
                        help="factor on Meta-World's reward (0.1: [0, 10] per step becomes [0, 1], the range of the "
                             "imitation rewards; measured 90%% at 60k steps against 76%% with 1.0)")
    parser.add_argument("--checkpoint", help="directory for resumable state (resumes from it when present)")
    parser.add_argument("--checkpoint-every", type=int, default=10_000, help="env steps between saves")
    parser.add_argument("--keep-snapshots", action="store_true",
                        help="also copy every save to CHECKPOINT-snapshots/step-N (for perf/sac_divergence.py)")
    parser.add_argument("--impl", choices=("ifobench", "sb3"), default="ifobench", help="whose SAC to train")
    parser.add_argument("--no-normalize", action="store_true", help="no observation normalisation (as SB3)")
    parser.add_argument("--obs-std-floor", type=float, default=STD_FLOOR,
                        help=f"smallest std the normaliser divides by (default {STD_FLOOR}, RL core 4; 1e-2: cores 2-3; 0: core 1)")
    parser.add_argument("--critic-layer-norm", action=argparse.BooleanOptionalAction,
                        default=SACConfig.critic_layer_norm,
                        help="LayerNorm in the critics' hidden layers (RLPD; RL core 5, issue 19; --no-critic-layer-norm is core 4)")
    parser.add_argument("--goals", choices=("evaluation", "validation"), default="evaluation",
                        help="score on the evaluation goals (seed 2027) or the cpu suite's validation goals (for a "
                             "design choice)")
    args = parser.parse_args()
    goal_seed = EVAL_GOAL_SEED if args.goals == "evaluation" else load_suite("cpu").validation_goal_seed
    eval_env = MetaWorldTask(args.task, goal_seed=goal_seed)
    start = time.perf_counter()

    log_every = args.log_every or args.eval_every
    if args.eval_every % log_every:
        parser.error("--eval-every must be a multiple of --log-every")

    logged = []
    records: list[dict[str, float]] = []

    def log(step: int, metrics: dict[str, float], policy: SACPolicy | SB3Policy) -> None:
        logged.append(step)
        records.append({**metrics, "env_steps": step})
        rate = f"{success_rate(policy, eval_env):5.0%}" if step % args.eval_every == 0 else "    -"
        losses = " ".join(f"{k}={v:.3g}" for k, v in metrics.items())
        print(f"step {step:7d}  success {rate}  {time.perf_counter() - start:6.0f}s  {losses}", flush=True)

    config = SACConfig(num_threads=args.threads, log_every=log_every, normalize_obs=not args.no_normalize,
                       obs_std_floor=args.obs_std_floor, checkpoint_every=args.checkpoint_every,
                       critic_layer_norm=args.critic_layer_norm)
    env = RandomGoalTask(args.task, goal_seed=0, seed=args.seed)
    if args.impl == "sb3":
        if args.checkpoint or not args.no_normalize:
            parser.error("--impl sb3 needs --no-normalize and takes no --checkpoint")
        train_sb3(ScaledReward(env, args.reward_scale), args.steps, args.seed, config, log)
    else:
        checkpoint = args.checkpoint and CheckpointDir(args.checkpoint, extra=keep_snapshot if args.keep_snapshots else None)
        policy = train_sac(env, EnvReward(args.reward_scale), args.steps, args.seed, config, log, checkpoint=checkpoint)
        if args.steps not in logged:  # resumed from a save at the end of the budget: score the saved policy
            print(f"step {args.steps:7d}  success {success_rate(policy, eval_env):5.0%}  (the save's policy)", flush=True)
    if records and args.impl == "ifobench":  # the leaderboard's critic check, on the records this process logged
        check = dict(reward_scale=args.reward_scale)
        found = critic_divergence(records, **check) or critic_overestimation(records, **check)
        print(f"critic ({records[0]['env_steps']}-{records[-1]['env_steps']} env steps): {found or 'healthy'}", flush=True)


if __name__ == "__main__":
    main()

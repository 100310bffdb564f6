"""The one SAC core shared by every method (Haarnoja et al. 2018, "Soft Actor-Critic Algorithms and Applications").

Critic:  L_Q = 1/2 sum_i E[(Q_i(s,a) - y)^2],  y = r + gamma (1 - terminated) (min_i Q'_i(s',a') - alpha log pi(a'|s'))
Actor:   L_pi = E[alpha log pi(a~|s) - min_i Q_i(s,a~)],  a~ ~ pi(.|s) reparameterised
Alpha:   L_alpha = -E[log alpha (log pi(a~|s) + H_target)],  H_target = -|A|
Targets: Q' <- (1 - tau) Q' + tau Q  (Polyak)

``r`` is always the method's reward (``RewardModel.reward``) computed on the sampled batch at update time;
bootstrapping stops on ``terminated`` only, never on the 500-step truncation.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from ifobench.rl.checkpoint import (
    CheckpointDir,
    load_checkpoint,
    load_optimizer_state,
    optimizer_state,
    save_checkpoint,
)
from ifobench.rl.hooks import Conditioner, RewardModel, Relabel, bind
from ifobench.rl.networks import Actor, TwinCritic
from ifobench.rl.normalizer import CLIP, STD_FLOOR, RunningNorm
from ifobench.rl.replay import Batch, ReplayBuffer


@dataclass
class SACConfig:
    """Hyperparameters shared by all methods built on the SAC core."""

    hidden: tuple[int, ...] = (256, 256)
    """hidden layer sizes of actor and critics"""
    batch_size: int = 256
    """transitions per gradient step"""
    lr: float = 3e-4
    """Adam learning rate of actor, critics and temperature"""
    gamma: float = 0.99
    """discount factor"""
    tau: float = 0.005
    """Polyak coefficient of the target critics"""
    learning_starts: int = 1000
    """env steps with uniform random actions before the first gradient step"""
    buffer_size: int = 1_000_000
    """replay capacity in transitions (memory is only touched as it fills)"""
    init_alpha: float = 1.0
    """initial entropy temperature"""
    target_entropy: float | None = None
    """entropy target of the temperature loss; None means -|A|"""
    fixed_alpha: float | None = None
    """hold the temperature at this value instead of tuning it (0 removes the entropy terms from the targets and the
    actor loss: the literature review's "does maximum-entropy exploration matter?" ablation); None tunes it"""
    normalize_obs: bool = True
    """normalise observations by running statistics, frozen at each episode end"""
    obs_std_floor: float = STD_FLOOR
    """smallest std an observation dimension is divided by (0: the RL core before issue 26, whose push-v3 critics
    diverged; see ``ifobench.rl.normalizer.STD_FLOOR``)"""
    critic_layer_norm: bool = True
    """LayerNorm after each hidden layer of the critics (RLPD, Ball et al. 2023; RL core 5): bounds how far Q
    extrapolates on inputs the critic was not fitted on (issue 19: with the 1e-3 std floor a 1 cm press of
    button-press-topdown-v3's button sits at the clip bound, where core 4's critic diverged); False is core 4's critic"""
    num_threads: int = 2
    """torch CPU threads"""
    log_every: int = 1000
    """env steps between calls of the ``log`` callback"""
    checkpoint_every: int = 10_000
    """env steps between checkpoints (written at the next episode end)"""

    def __post_init__(self) -> None:
        if self.fixed_alpha is not None and not self.fixed_alpha >= 0:
            raise TypeError(f"fixed_alpha must be >= 0 (or absent to tune the temperature), got {self.fixed_alpha}")


class SACAgent:
    """Actor, twin critics with targets, temperature, their optimisers, the observation normaliser and the RNG."""

    def __init__(self, obs_dim: int, act_dim: int, config: SACConfig, seed: int, cond_dim: int = 0):
        self.config = config
        self.obs_dim, self.act_dim, self.cond_dim = obs_dim, act_dim, cond_dim
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            self.actor = Actor(obs_dim + cond_dim, act_dim, config.hidden)
            self.critic = TwinCritic(obs_dim + cond_dim + act_dim, config.hidden, layer_norm=config.critic_layer_norm)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.log_alpha = torch.full((1,), math.log(config.init_alpha), requires_grad=True)
        self.target_entropy = -float(act_dim) if config.target_entropy is None else config.target_entropy
        adam = dict(lr=config.lr, fused=True)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), **adam)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), **adam)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], **adam)
        self.norm = RunningNorm(obs_dim, std_floor=config.obs_std_floor)
        self.generator = torch.Generator().manual_seed(seed)
        self._critic_params = list(self.critic.parameters())
        self._target_params = list(self.critic_target.parameters())

    def inputs(self, obs: torch.Tensor, z: torch.Tensor | None = None) -> torch.Tensor:
        """Network input ``concat(normalised obs, z)``."""
        x = self.norm.normalize(obs) if self.config.normalize_obs else obs
        return x if z is None else torch.cat([x, z], dim=-1)

    @torch.inference_mode()
    def explore(self, obs: np.ndarray, z: np.ndarray | None = None) -> tuple[np.ndarray, float]:
        """A stochastic action for one observation, and its log-probability."""
        x = torch.as_tensor(obs, dtype=torch.float32)[None]
        x = self.inputs(x, None if z is None else torch.as_tensor(z, dtype=torch.float32)[None])
        action, log_prob = self.actor.sample(x, self.generator)
        return action[0].numpy(), float(log_prob[0])

    def random_action(self) -> tuple[np.ndarray, float]:
        """A uniform action in [-1, 1]^A, and its log-density -A log 2."""
        return (torch.rand(self.act_dim, generator=self.generator) * 2.0 - 1.0).numpy(), -self.act_dim * math.log(2.0)

    def log_prob(self, obs: torch.Tensor, act: torch.Tensor, z: torch.Tensor | None = None) -> torch.Tensor:
        """``log pi(a|s)`` of raw observations and stored actions under the current actor."""
        return self.actor.log_prob(self.inputs(obs, z), act)

    def update(self, batch: Batch, reward: torch.Tensor) -> dict[str, torch.Tensor]:
        """One gradient step on actor, critics and temperature; the order follows Stable-Baselines3's SAC."""
        z = batch.get("z")
        x, next_x = self.inputs(batch["obs"], z), self.inputs(batch["next_obs"], z)
        pi_act, log_prob = self.actor.sample(x, self.generator)

        if self.config.fixed_alpha is None:
            alpha_loss = -(self.log_alpha * (log_prob.detach() + self.target_entropy)).mean()
            alpha = self.log_alpha.detach().exp()
            self.alpha_opt.zero_grad(set_to_none=True)
            alpha_loss.backward()
            self.alpha_opt.step()
        else:
            alpha = torch.full((1,), self.config.fixed_alpha)

        with torch.no_grad():
            next_act, next_log_prob = self.actor.sample(next_x, self.generator)
            next_q = self.critic_target(next_x, next_act).min(0).values - alpha * next_log_prob
            target = reward + self.config.gamma * (1.0 - batch["terminated"]) * next_q
        q = self.critic(x, batch["act"])
        critic_loss = 0.5 * (q - target).square().mean(1).sum()
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()

        self.critic.requires_grad_(False)
        q_pi = self.critic(x, pi_act).min(0).values
        actor_loss = (alpha * log_prob - q_pi).mean()
        self.actor_opt.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_opt.step()
        self.critic.requires_grad_(True)

        with torch.no_grad():
            torch._foreach_lerp_(self._target_params, self._critic_params, self.config.tau)
        return {
            "critic_loss": critic_loss.detach(),
            "actor_loss": actor_loss.detach(),
            "alpha": alpha[0],
            "entropy": -log_prob.detach().mean(),
            "reward": reward.mean(),
            "reward_max": reward.max(),
            "q_mean": q.detach().mean(),
            "q_max": q.detach().max(),
        }

    def policy(self) -> SACPolicy:
        """A deterministic policy sharing this agent's actor and its current frozen normalisation."""
        return SACPolicy(self.actor, self.norm.frozen_mean, self.norm.frozen_std, self.config.normalize_obs, self.cond_dim)

    def state(self) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
        tensors: dict[str, torch.Tensor] = {}
        meta: dict[str, Any] = {}
        for name, module in (("actor", self.actor), ("critic", self.critic), ("critic_target", self.critic_target)):
            tensors.update({f"{name}.{k}": v for k, v in module.state_dict().items()})
        tensors["log_alpha"] = self.log_alpha.detach()
        for name, opt in (("actor_opt", self.actor_opt), ("critic_opt", self.critic_opt), ("alpha_opt", self.alpha_opt)):
            opt_tensors, meta[name] = optimizer_state(name, opt)
            tensors.update(opt_tensors)
        tensors.update({f"norm.{k}": v for k, v in self.norm.state().items()})
        tensors["generator"] = self.generator.get_state()
        return tensors, meta

    def load(self, tensors: dict[str, torch.Tensor], meta: dict[str, Any]) -> None:
        for name, module in (("actor", self.actor), ("critic", self.critic), ("critic_target", self.critic_target)):
            module.load_state_dict({k[len(name) + 1 :]: v for k, v in tensors.items() if k.startswith(name + ".")})
        with torch.no_grad():
            self.log_alpha.copy_(tensors["log_alpha"])
        for name, opt in (("actor_opt", self.actor_opt), ("critic_opt", self.critic_opt), ("alpha_opt", self.alpha_opt)):
            load_optimizer_state(name, opt, tensors, meta[name])
        self.norm.load({k[5:]: v for k, v in tensors.items() if k.startswith("norm.")})
        self.generator.set_state(tensors["generator"])


class SACPolicy:
    """The trained policy: ``act(obs[N, obs_dim]) -> action[N, act_dim]``, deterministic ``tanh(mean)``."""

    def __init__(self, actor: Actor, mean: torch.Tensor, std: torch.Tensor, normalize: bool, cond_dim: int = 0):
        self.actor = actor
        self.mean, self.std, self.normalize, self.cond_dim = mean, std, normalize, cond_dim

    @torch.inference_mode()
    def act(self, obs: np.ndarray, z: np.ndarray | None = None) -> np.ndarray:
        """Actions for a batch of observations (and latents ``z[N, cond_dim]`` when conditioned)."""
        x = torch.as_tensor(obs, dtype=torch.float32)
        if self.normalize:
            x = ((x - self.mean) / self.std).clamp(-CLIP, CLIP)
        if self.cond_dim:
            x = torch.cat([x, torch.as_tensor(z, dtype=torch.float32)], dim=-1)
        return self.actor.mode(x).numpy()

    def reset(self) -> None:
        """Start of an episode; the policy keeps no state between steps."""

    def save(self, directory: str | Path) -> None:
        tensors = {f"actor.{k}": v for k, v in self.actor.state_dict().items()}
        tensors.update({"obs_mean": self.mean, "obs_std": self.std})
        meta = {
            "in_dim": self.actor.net[0].in_features,
            "act_dim": self.actor.act_dim,
            "hidden": [m.out_features for m in self.actor.net[:-1] if isinstance(m, torch.nn.Linear)],
            "normalize": self.normalize,
            "cond_dim": self.cond_dim,
        }
        save_checkpoint(directory, tensors, meta)

    @classmethod
    def load(cls, directory: str | Path) -> SACPolicy:
        tensors, meta = load_checkpoint(directory)
        actor = Actor(meta["in_dim"], meta["act_dim"], tuple(meta["hidden"]))
        actor.load_state_dict({k[6:]: v for k, v in tensors.items() if k.startswith("actor.")})
        return cls(actor, tensors["obs_mean"], tensors["obs_std"], meta["normalize"], meta["cond_dim"])


LogFn = Callable[[int, dict[str, float], SACPolicy], None]


def _stateful_parts(parts: dict[str, Any]) -> dict[str, Any]:
    """The method's parts whose state a checkpoint must hold (``state()`` / ``load(tensors, meta)``); a part that
    learns (has ``update``) but cannot be saved would resume wrong, so it is refused."""
    stateful = {}
    for name, part in parts.items():
        if part is None:
            continue
        if hasattr(part, "state"):
            stateful[name] = part
        elif hasattr(part, "update"):
            raise ValueError(f"{type(part).__name__} learns during training but has no state() to checkpoint")
    return stateful


def _save(directory: Path, agent: SACAgent, replay: ReplayBuffer, parts: dict[str, Any], step: int,
          config: SACConfig) -> None:
    tensors, meta = agent.state()
    tensors.update(replay.state())
    for name, part in parts.items():
        part_tensors, meta[name] = part.state()
        tensors.update({f"{name}/{k}": v for k, v in part_tensors.items()})
    meta.update(step=step, config=dataclasses.asdict(config))
    save_checkpoint(directory / "sac", tensors, meta)


def _load(directory: Path, agent: SACAgent, replay: ReplayBuffer, parts: dict[str, Any]) -> int:
    tensors, meta = load_checkpoint(directory / "sac")
    agent.load(tensors, meta)
    replay.load(tensors)
    for name, part in parts.items():
        part.load({k[len(name) + 1 :]: v for k, v in tensors.items() if k.startswith(name + "/")}, meta[name])
    return meta["step"]


def train_sac(
    env: gym.Env,
    reward_model: RewardModel,
    budget: int,
    seed: int,
    config: SACConfig | None = None,
    log: LogFn | None = None,
    conditioner: Conditioner | None = None,
    relabel: Relabel | None = None,
    checkpoint: CheckpointDir | str | Path | None = None,
) -> SACPolicy:
    """Train SAC on ``reward_model``'s reward for exactly ``budget`` env steps, one gradient step per env step.

    ``env.reset()`` without options picks the training goal; the env's reward is ignored. With ``checkpoint``,
    the agent, replay and every stateful part (reward model, conditioner, relabelling) are saved at episode ends
    every ``config.checkpoint_every`` steps and at the end, and training resumes from the latest save when there
    is one (bit-exactly, given an env whose resets are deterministic; a save taken mid-episode at the end of the
    budget resumes at a fresh episode).
    """
    config = config or SACConfig()
    torch.set_num_threads(config.num_threads)
    obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
    cond_dim = conditioner.dim if conditioner is not None else 0
    agent = SACAgent(obs_dim, act_dim, config, seed, cond_dim)
    uses_env_reward = getattr(reward_model, "uses_env_reward", False)
    uses_behaviour_log_prob = getattr(reward_model, "uses_behaviour_log_prob", False)
    extra = {"z": cond_dim} if cond_dim else {}
    if uses_env_reward:
        extra["env_reward"] = 1
    if uses_behaviour_log_prob:
        extra["behaviour_log_prob"] = 1
    replay = ReplayBuffer(config.buffer_size, obs_dim, act_dim, extra)
    step, last_checkpoint = 0, 0
    if checkpoint is not None and not isinstance(checkpoint, CheckpointDir):
        checkpoint = CheckpointDir(checkpoint)
    parts = _stateful_parts({"reward": reward_model, "conditioner": conditioner, "relabel": relabel})
    latest = checkpoint.latest() if checkpoint is not None else None
    if latest is not None:
        step = last_checkpoint = _load(latest, agent, replay, parts)
        if replay.episode_steps:
            replay.end_episode()
            agent.norm.freeze()
    bind(reward_model, agent, replay)
    update_reward = getattr(reward_model, "update", None)

    metrics: dict[str, torch.Tensor] = {}
    obs, _ = env.reset()
    agent.norm.update(obs)
    z = conditioner.sample(obs) if conditioner is not None else None
    while step < budget:
        action, log_prob = agent.random_action() if step < config.learning_starts else agent.explore(obs, z)
        next_obs, env_reward, terminated, truncated, _ = env.step(action)
        step += 1
        agent.norm.update(next_obs)
        fields: dict[str, Any] = {} if z is None else {"z": z}
        if uses_env_reward:
            fields["env_reward"] = float(env_reward)
        if uses_behaviour_log_prob:
            fields["behaviour_log_prob"] = log_prob
        replay.add(obs, action, next_obs, terminated, **fields)
        obs = next_obs

        if step >= config.learning_starts:
            batch = replay.sample(config.batch_size, agent.generator)
            if relabel is not None:
                batch = relabel(batch, replay)
            if update_reward is not None:
                metrics.update(update_reward(batch, step))
            with torch.no_grad():
                reward = reward_model.reward(batch)
            metrics.update(agent.update(batch, reward))

        episode_over = terminated or truncated
        if episode_over:  # before ``log``: a policy logged at an episode end normalises as the final one would
            replay.end_episode()
            agent.norm.freeze()
        if log is not None and step % config.log_every == 0:
            log(step, {k: float(v) for k, v in metrics.items()}, agent.policy())
        if episode_over:
            if checkpoint is not None and step - last_checkpoint >= config.checkpoint_every:
                checkpoint.save(lambda d: _save(d, agent, replay, parts, step, config))
                last_checkpoint = step
            if step < budget:
                obs, _ = env.reset()
                agent.norm.update(obs)
                z = conditioner.sample(obs) if conditioner is not None else None
    if checkpoint is not None and last_checkpoint < step:
        checkpoint.save(lambda d: _save(d, agent, replay, parts, step, config))
    return agent.policy()

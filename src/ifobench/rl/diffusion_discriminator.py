"""DIFO's discriminator (Huang, Yang, Lai, Wu & Sun 2024, "Diffusion Imitation from Observation", NeurIPS): a
conditional diffusion model of the next state, whose denoising losses under an "expert" and an "agent" label
classify a transition.

Model: ``eps_theta(x_t, t, c, s)`` predicts the noise in ``x_t = sqrt(abar_t) x_0 + sqrt(1 - abar_t) eps`` with
``x_0 = s'`` (min-max normalised), at DDPM step t of T = 1000 (cosine schedule, Nichol & Dhariwal 2021), given the
state s and a label c (1 expert, 0 agent). Per transition and label, the denoising loss

    L_c(s, s') = 1/d |eps_theta(x_t, t, c, s) - eps|^2,    t ~ U{t_lo..t_hi - 1},  eps ~ N(0, I)

(a fresh t and eps for each label), and the discriminator

    D(s, s') = sigmoid(k (L_0(s, s') - L_1(s, s'))),    k = ``logit_scale``:

a transition looks like the expert's when the expert-conditioned model denoises it better than the agent one.
Loss on B expert and B agent transitions: ``mse_weight * 1/(2B) sum_expert L_1 + bce_weight * BCE(D)``, the BCE
the mean over all 2B rows as the released ``calc_loss`` takes it (half of GAIL's sum of the two means), the
first term the diffusion model's own loss on the expert's data (DIFO's weights zero it on agent rows), the
second GAIL's. Reward ``-log(1 - D) = softplus(logit)`` as in GAIL, one noise sample per transition (DIFO's
default), t drawn from the middle of the chain for rewards and from all of it for training.

The network is DIFO's MLP "U-Net": an input layer, down blocks, a bottleneck MLP, up blocks fed the matching
down block's output, an output layer; each block is two linear layers with a FiLM modulation
(``h * scale + shift`` from an MLP of the conditioning) and ReLU; the conditioning is the sum of a sinusoidal
embedding of t, a learned embedding of c and an MLP embedding of s. Inputs are normalised to [-1, 1] by running
per-dimension minima and maxima that start at [0, 1] and only widen, updated from the training batches (expert and
agent, s and s'), as in DIFO's released code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import torch
from torch import nn
from torch.nn import functional as F

from ifobench.rl.checkpoint import load_optimizer_state, optimizer_state
from ifobench.rl.discriminator import Trajectory, gail_reward
from ifobench.rl.replay import Batch


@dataclass
class DIFOConfig:
    """Hyperparameters of DIFO's diffusion discriminator; the defaults are the released code's FetchPush
    settings (its manipulation task trained with SAC) unless a field says otherwise."""

    hidden: tuple[int, ...] = (256, 256, 256)
    """widths of the input layer and the down blocks (the up blocks mirror them)"""
    embedding: int = 256
    """width of the conditioning embedding (FetchPush 256, Adroit door 128)"""
    timesteps: int = 1000
    """DDPM steps T of the cosine noise schedule"""
    reward_t: tuple[int, int] = (250, 750)
    """range [lo, hi) of t for rewards; training draws t from [0, T)"""
    logit_scale: float = 10.0
    """k in D = sigmoid(k (L_agent - L_expert))"""
    bce_weight: float = 0.1
    """weight of the discriminator's BCE term (FetchPush 0.1; door, AntMaze, Walker 0.01)"""
    mse_weight: float = 1.0
    """weight of the diffusion loss on the expert's transitions"""
    lr: float = 1e-4
    """Adam learning rate"""
    batch_size: int = 64
    """expert and agent transitions per discriminator step (the agent's: the first rows of the SAC batch)"""
    update_every: int = 1
    """env steps between discriminator steps (DIFO with SAC: one per SAC gradient step)"""


def cosine_alpha_bar(timesteps: int) -> torch.Tensor:
    """abar_t of the cosine schedule (Nichol & Dhariwal 2021, Eq. 17), through betas clipped at 0.999."""
    f = lambda u: math.cos((u + 0.008) / 1.008 * math.pi / 2) ** 2  # noqa: E731
    betas = torch.tensor([min(1 - f((i + 1) / timesteps) / f(i / timesteps), 0.999) for i in range(timesteps)],
                         dtype=torch.float64)
    return torch.cumprod(1 - betas, 0).float()


def timestep_embedding(t: torch.Tensor, dim: int) -> torch.Tensor:
    """Sinusoidal embedding of the integer step (Vaswani et al. 2017), ``[B, dim]``."""
    half = dim // 2
    frequencies = torch.exp(-math.log(10_000.0) * torch.arange(half, dtype=torch.float32) / half)
    angles = t.float()[:, None] * frequencies[None, :]
    return torch.cat([angles.sin(), angles.cos()], dim=-1)


class FiLMBlock(nn.Module):
    """Linear, ReLU, Linear, ``h * scale + shift`` from the conditioning, ReLU."""

    def __init__(self, d_in: int, d_out: int, embedding: int):
        super().__init__()
        self.first, self.second = nn.Linear(d_in, d_out), nn.Linear(d_out, d_out)
        self.film = nn.Sequential(nn.Linear(embedding, embedding), nn.ReLU(), nn.Linear(embedding, 2 * d_out))

    def forward(self, x: torch.Tensor, condition: torch.Tensor) -> torch.Tensor:
        h = self.second(F.relu(self.first(x)))
        shift, scale = self.film(condition).chunk(2, dim=-1)
        return F.relu(h * scale + shift)


class ConditionalDenoiser(nn.Module):
    """``eps_theta(x_t, t, c, s)`` on normalised s' and s."""

    def __init__(self, dim: int, hidden: tuple[int, ...], embedding: int):
        super().__init__()
        self.embedding = embedding
        self.state = nn.Sequential(nn.Linear(dim, embedding), nn.ReLU(), nn.Linear(embedding, embedding))
        self.label = nn.Embedding(2, embedding)
        self.input = nn.Linear(dim, hidden[0])
        self.down = nn.ModuleList(FiLMBlock(a, b, embedding) for a, b in zip(hidden[:-1], hidden[1:]))
        width = hidden[-1]
        self.middle = nn.Sequential(nn.Linear(width, width // 2), nn.ReLU(), nn.Linear(width // 2, width))
        widths = list(hidden)
        self.up = nn.ModuleList(FiLMBlock(widths[i + 1] + widths[i + 1], widths[i], embedding)
                                for i in reversed(range(len(widths) - 1)))
        self.output = nn.Linear(hidden[0], dim)

    def forward(self, x_t: torch.Tensor, t: torch.Tensor, label: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
        condition = timestep_embedding(t, self.embedding) + self.label(label) + self.state(s)
        h = self.input(x_t)
        skips = []
        for block in self.down:
            h = block(h, condition)
            skips.append(h)
        h = self.middle(h)
        for block in self.up:
            h = block(torch.cat([h, skips.pop()], dim=-1), condition)
        return self.output(h)


class DiffusionDiscriminator:
    """A ``RewardModel`` for the SAC loop: DIFO's discriminator step per ``update_every`` env steps on expert
    transitions against the SAC batch's, and the GAIL reward of its D. Reads (s, s') only (ifo track)."""

    def __init__(self, config: DIFOConfig, expert: list[Trajectory], obs_dim: int, act_dim: int, seed: int = 0):
        del act_dim  # the model reads states only
        self.config = config
        self.expert_s = torch.cat([t["obs"][:-1].float() for t in expert])
        self.expert_next = torch.cat([t["obs"][1:].float() for t in expert])
        self.alpha_bar = cosine_alpha_bar(config.timesteps)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            self.net = ConditionalDenoiser(obs_dim, config.hidden, config.embedding)
        self.low, self.high = torch.zeros(obs_dim), torch.ones(obs_dim)
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=config.lr)
        self.generator = torch.Generator().manual_seed(seed)

    def _normalise(self, x: torch.Tensor) -> torch.Tensor:
        return 2 * (x - self.low) / (self.high - self.low) - 1

    def label_losses(self, s: torch.Tensor, s_next: torch.Tensor,
                     t_range: tuple[int, int]) -> tuple[torch.Tensor, torch.Tensor]:
        """``(L_0(s, s'), L_1(s, s'))`` per transition, a fresh t and eps for each row and label drawn from the
        model's generator; both labels go through the network in one batched pass."""
        n = len(s)
        t = torch.randint(*t_range, (2 * n,), generator=self.generator)
        eps = torch.randn((2 * n, s_next.shape[1]), generator=self.generator)
        abar = self.alpha_bar[t][:, None]
        x_t = abar.sqrt() * self._normalise(s_next).repeat(2, 1) + (1 - abar).sqrt() * eps
        labels = (torch.arange(2 * n) >= n).long()
        losses = (self.net(x_t, t, labels, self._normalise(s).repeat(2, 1)) - eps).square().mean(-1)
        return losses[:n], losses[n:]

    def logit(self, s: torch.Tensor, s_next: torch.Tensor, t_range: tuple[int, int]) -> torch.Tensor:
        """``k (L_0 - L_1)``: positive where the transition looks like the expert's."""
        agent_loss, expert_loss = self.label_losses(s, s_next, t_range)
        return self.config.logit_scale * (agent_loss - expert_loss)

    def update(self, batch: Batch, step: int) -> dict[str, float]:
        """One step of ``mse_weight * diffusion loss on expert rows + bce_weight * BCE``, expert and agent rows
        under both labels in one forward pass."""
        c = self.config
        if step % c.update_every:
            return {}
        rows = torch.randint(len(self.expert_s), (c.batch_size,), generator=self.generator)
        s = torch.cat([self.expert_s[rows], batch["obs"][: c.batch_size]])
        s_next = torch.cat([self.expert_next[rows], batch["next_obs"][: c.batch_size]])
        seen = torch.cat([s, s_next])
        self.low, self.high = torch.minimum(self.low, seen.min(0).values), torch.maximum(self.high, seen.max(0).values)
        loss_0, loss_1 = self.label_losses(s, s_next, (0, c.timesteps))
        logits = c.logit_scale * (loss_0 - loss_1)
        is_expert = torch.arange(len(s)) < c.batch_size
        mse = loss_1[is_expert].sum() / (2 * c.batch_size)
        bce = F.binary_cross_entropy_with_logits(logits, is_expert.float())
        self.optimizer.zero_grad(set_to_none=True)
        (c.mse_weight * mse + c.bce_weight * bce).backward()
        self.optimizer.step()
        return {"disc_loss": float(bce.detach()), "diffusion_loss": float(2 * mse.detach()),
                "expert_accuracy": float((logits[is_expert] > 0).float().mean())}

    def reward(self, batch: Batch) -> torch.Tensor:
        return gail_reward(self.logit(batch["obs"], batch["next_obs"], self.config.reward_t))

    def state(self) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
        """Network, normaliser, optimiser and generator, for a resumable checkpoint."""
        tensors = {f"net.{k}": v for k, v in self.net.state_dict().items()}
        opt_tensors, groups = optimizer_state("opt", self.optimizer)
        tensors.update(opt_tensors, low=self.low, high=self.high, generator=self.generator.get_state())
        return tensors, {"opt": groups}

    def load(self, tensors: dict[str, torch.Tensor], meta: dict[str, Any]) -> None:
        self.net.load_state_dict({k[4:]: v for k, v in tensors.items() if k.startswith("net.")})
        load_optimizer_state("opt", self.optimizer, tensors, meta["opt"])
        self.low, self.high = tensors["low"].clone(), tensors["high"].clone()
        self.generator.set_state(tensors["generator"])

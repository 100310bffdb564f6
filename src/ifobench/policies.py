"""Small policy building blocks shared by submissions: a deterministic MLP policy saved as safetensors + JSON,
behaviour cloning into it (``bc``, and ``bco`` on inferred actions), and ``bco``'s policy saved with its inverse
dynamics model."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import load_file, save_file
from torch import nn

from ifobench.inverse_dynamics import WithInverseDynamics
from ifobench.rl.networks import in_float64, mlp


class MLPPolicy(nn.Module):
    """a = tanh(MLP((s - mean) / std)): deterministic, stateless, batch in, batch out."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: list[int]):
        super().__init__()
        self.config = {"obs_dim": obs_dim, "act_dim": act_dim, "hidden": list(hidden)}
        self.net = mlp(obs_dim, tuple(hidden), act_dim)
        self.register_buffer("obs_mean", torch.zeros(obs_dim))
        self.register_buffer("obs_std", torch.ones(obs_dim))

    def set_normalisation(self, states: torch.Tensor) -> None:
        self.obs_mean.copy_(states.mean(0))
        self.obs_std.copy_(states.std(0).clamp_min(1e-3))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.net((obs - self.obs_mean) / self.obs_std))

    @torch.inference_mode()
    def act(self, obs: np.ndarray) -> np.ndarray:
        """Actions computed in float64 and rounded to float32, independent of the CPU's GEMM kernel (``in_float64``)."""
        return in_float64(self, torch.as_tensor(obs)).float().numpy()

    def reset(self) -> None:
        """Stateless: nothing to reset between episodes."""

    def save(self, directory: Path) -> None:
        save_file({k: v.contiguous() for k, v in self.state_dict().items()}, str(Path(directory) / "policy.safetensors"))
        (Path(directory) / "policy.json").write_text(json.dumps(self.config, indent=2))

    @classmethod
    def load(cls, directory: Path) -> MLPPolicy:
        config = json.loads((Path(directory) / "policy.json").read_text())
        policy = cls(**config)
        policy.load_state_dict(load_file(str(Path(directory) / "policy.safetensors")))
        return policy.eval()


class BCOPolicy(WithInverseDynamics):
    """``bco``'s MLP policy, saved with the inverse dynamics model that labelled its demonstrations."""

    policy_class = MLPPolicy


def behaviour_clone(states: torch.Tensor, actions: torch.Tensor, hidden: list[int], gradient_steps: int,
                    batch_size: int, learning_rate: float, weight_decay: float, seed: int, log=None) -> MLPPolicy:
    """min_theta E_{(s, a)} || pi_theta(s) - a ||^2 by AdamW on uniform minibatches (Pomerleau 1991)."""
    generator = torch.Generator().manual_seed(seed)
    torch.manual_seed(seed)
    policy = MLPPolicy(states.shape[1], actions.shape[1], hidden)
    policy.set_normalisation(states)
    optimiser = torch.optim.AdamW(policy.parameters(), lr=learning_rate, weight_decay=weight_decay)
    for step in range(gradient_steps):
        i = torch.randint(len(states), (batch_size,), generator=generator)
        loss = ((policy(states[i]) - actions[i]) ** 2).mean()
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        if log is not None and (step % 1000 == 0 or step == gradient_steps - 1):
            log(step=step, bc_loss=loss.item())
    return policy.eval()

"""Behaviour cloning (Pomerleau 1991): min_theta E_{(s, a) ~ D} || pi_theta(s) - a ||^2.

Oracle track: it needs the expert's actions, which ``ifo`` submissions never get. It uses no environment steps,
so its budget is unused; it is the reference for "how much is lost without the expert's actions".
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

from ifobench.policies import MLPPolicy


@dataclass
class BehaviourCloning:
    hidden: list[int] = field(default_factory=lambda: [256, 256])
    """hidden layer sizes of the MLP policy"""
    gradient_steps: int = 10_000
    """number of Adam steps"""
    batch_size: int = 256
    """(s, a) pairs per step"""
    learning_rate: float = 1e-3
    """Adam learning rate"""
    weight_decay: float = 1e-4
    """AdamW weight decay"""

    def train(self, demos, make_env, budget: int, seed: int, log) -> MLPPolicy:
        if demos.actions is None:
            raise ValueError("behaviour cloning needs the demonstrations' actions (oracle track)")
        generator = torch.Generator().manual_seed(seed)
        torch.manual_seed(seed)
        policy = MLPPolicy(demos.state_dim, demos.actions.shape[1], self.hidden)
        policy.set_normalisation(demos.states)
        optimiser = torch.optim.AdamW(policy.parameters(), lr=self.learning_rate, weight_decay=self.weight_decay)
        for step in range(self.gradient_steps):
            i = torch.randint(len(demos.states), (self.batch_size,), generator=generator)
            loss = ((policy(demos.states[i]) - demos.actions[i]) ** 2).mean()
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            if step % 1000 == 0 or step == self.gradient_steps - 1:
                log(step=step, bc_loss=loss.item())
        return policy.eval()

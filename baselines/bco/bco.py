"""BCO(alpha): Behavioural Cloning from Observation (Torabi, Warnell & Stone 2018, "Behavioral Cloning from
Observation", IJCAI), imitation from observation without reinforcement learning. The loop (random interaction, the
inverse dynamics model a~ = M(s, s') labelling the demonstrations, then alternating policy rollouts and refits) is
``ifobench.inverse_dynamics.BCOLoop``; what is this method's own is the cloning step: ``bc``'s policy, loss and
optimiser (``ifobench.policies.behaviour_clone``) on the inferred actions, retrained from scratch at each labelling.

Where this differs from the paper: the policy is ``bc``'s deterministic MLP, so its rollouts add Gaussian noise of
std ``explore_noise`` to explore (the paper samples its stochastic policy); the pre-demonstration phase and alpha
are set to spend the suite's budget (20k random steps, then 10k policy steps per iteration: alpha = 0.5, 8
iterations at 100k); the paper's own alpha was chosen per domain.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ifobench.inverse_dynamics import BCOLoop
from ifobench.policies import BCOPolicy, behaviour_clone


@dataclass
class BCO(BCOLoop):
    bc: dict = field(default_factory=dict)
    """the behaviour-cloning policy and optimiser: ``bc``'s hyperparameters (hidden, gradient_steps, batch_size,
    learning_rate, weight_decay)"""

    def train(self, demos, make_env, budget: int, seed: int, log) -> BCOPolicy:
        bc = {"hidden": [256, 256], "gradient_steps": 10_000, "batch_size": 256, "learning_rate": 1e-3,
              "weight_decay": 1e-4, **self.bc}
        demo_s, _ = demos.transitions()
        policy, idm = self.run(demos, make_env, budget, seed, log,
                               clone=lambda labels: behaviour_clone(demo_s, labels, seed=seed, **bc))
        return BCOPolicy(policy, idm)

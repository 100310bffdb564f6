"""GAIL (Ho & Ermon 2016, "Generative Adversarial Imitation Learning"), on the shared SAC core.

Discriminator on state-action pairs, D(s, a) = sigmoid(logit) = probability of "expert" (the paper's objective,
literature review Section 4.1, with the labels swapped so that larger means more expert-like):

    max_D  E_{pi_E}[log D(s, a)] + E_pi[log(1 - D(s, a))]
    reward r(s, a) = -log(1 - D(s, a)) = softplus(logit)

Oracle track: D reads the expert's actions. The paper optimises the policy with TRPO on fresh on-policy
rollouts; here, as for every baseline, the policy is the shared off-policy SAC, and D is trained on replayed
policy samples (as in DAC, Kostrikov et al. 2019), with a gradient penalty (weight 10, on the normalised input) on expert/policy
interpolates that the paper does not have.
"""

from __future__ import annotations

from dataclasses import dataclass

from ifobench.rl.imitation import AdversarialImitation


@dataclass
class GAIL(AdversarialImitation):
    paper = {"loss": "bce", "features": "sa"}
    uses_actions = True

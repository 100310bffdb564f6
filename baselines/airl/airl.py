"""AIRL (Fu, Luo & Levine 2018, "Learning Robust Rewards with Adversarial Inverse Reinforcement Learning"),
on the shared SAC core.

The discriminator has the paper's structured form (literature review Section 4.3), with a state-only reward g
and a shaping potential h:

    f(s, a, s') = g(s) + gamma h(s') - h(s)
    D(s, a, s') = exp(f) / (exp(f) + pi(a|s)),  i.e.  logit D = f(s, a, s') - log pi(a|s)
    max_D  E_{pi_E}[log D] + E_pi[log(1 - D)]
    reward r(s, a, s') = log D - log(1 - D) = f(s, a, s') - log pi(a|s)

``log pi(a|s)`` is the current SAC actor's density of the stored (or, for expert rows, the demonstrated) action,
so AIRL needs the expert's actions: oracle track. The paper optimises the policy with TRPO on fresh on-policy
rollouts; here, as for every baseline, the policy is the shared off-policy SAC and D is trained on replayed policy
transitions (whose log pi is re-evaluated under the current actor), with a gradient penalty the paper does not have.
The -log pi term of the reward is SAC's own entropy bonus once more, so the reward's entropy weight is
1 + alpha.
"""

from __future__ import annotations

from dataclasses import dataclass

from ifobench.rl.imitation import AdversarialImitation


@dataclass
class AIRL(AdversarialImitation):
    paper = {"loss": "airl", "features": "ss"}
    uses_actions = True

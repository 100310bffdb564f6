"""AIRL (Fu, Luo & Levine 2018, "Learning Robust Rewards with Adversarial Inverse Reinforcement Learning"),
on the shared SAC core.

The discriminator has the paper's structured form (literature review Section 4.3), with a state-only reward g
and a shaping potential h:

    f(s, a, s') = g(s) + gamma h(s') - h(s)
    D(s, a, s') = exp(f) / (exp(f) + pi(a|s)),  i.e.  logit D = f(s, a, s') - log pi(a|s)
    max_D  E_{pi_E}[log D] + E_pi[log(1 - D)]
    reward r(s, a, s') = log D - log(1 - D) = f(s, a, s') - log pi(a|s)

For expert rows ``log pi(a|s)`` is the current SAC actor's density of the demonstrated action, so AIRL needs the
expert's actions: oracle track. The paper optimises the policy with TRPO on fresh on-policy rollouts; here, as for
every baseline, the policy is the shared off-policy SAC and D is trained on replayed policy transitions, with a
gradient penalty the paper does not have.

Two changes make AIRL's discriminator and reward fit off-policy SAC (``submission.toml``):

- ``airl_policy_density = "behaviour"``: the policy rows' logit is f - log mu(a|s), with mu the policy that took
  the replayed action (its log-probability stored when it acted; -A log 2 for the uniform warm-up). The paper's
  policy rows are fresh samples of the current pi, so mu = pi there. Evaluating the current actor on actions that
  older policies took instead gives log-densities of -20 (median; 1%: -104) on reach-v3, so D separates on them
  alone.
- ``airl_reward = "f"``: maximising E[sum f - log pi] is entropy-regularised RL on f, and SAC adds -alpha log pi of
  fresh actions itself (as implementations that hand PPO f or g do). The paper's f - log pi of *replayed* actions
  pays +20 to +100 for actions the current actor would no longer take.

With the paper's two choices, reach-v3 seed 0 scored 0.04 (random 0.02): at 10k steps the reward was +85, the
critic loss 2.5e5 and D's loss 97. With both changes, a 20k-step probe of the same cell trained stably (critic loss
about 1, D's loss 0.1-0.7) and tripled the dense-reward return at 20k steps (1,319 against 405).

What still holds AIRL back on reach-v3: D separates on its density term, not on f. Measured on seed 2's training
state at 60k steps (10/50/90% quantiles):

- expert rows: -log pi(a_E|s_E) is 6.0 / 17.8 / 59.7 nats, f only -2.81 / -2.77 / -2.70;
- replayed policy rows: -log mu(a|s) is -6.0 / -2.0 / 0.7, f -3.37 / -3.04 / -2.84.

With f nearly flat, 84% of expert rows still have D > 0.99, D's loss stays at 0.1-0.3, and the policy's reward f
keeps a range of about half a nat a step. The gripper is the largest share: the scripted expert always sends 0.0,
to which the committed final actors of seeds 0 and 1 give a log-density of -10.7 and -9.7 on that dimension alone
(median over the demos; -1.8 to -4.1 on each of x, y and z). GAIL's D(s, a) sees the action and teaches its actor
the gripper: expert actions have a median log pi of +5.7 under GAIL's seed 0 actor. Fewer D steps do not change
it: ``update_every = 4`` on seed 0 for 50k steps gave D's loss a median of 0.154 (every step: 0.157), a reward of
-4.3 a step, and 0.02 success.
"""

from __future__ import annotations

from dataclasses import dataclass

from ifobench.rl.imitation import AdversarialImitation


@dataclass
class AIRL(AdversarialImitation):
    paper = {"loss": "airl", "features": "ss"}
    uses_actions = True

"""DIFO (Huang, Yang, Lai, Wu & Sun 2024, "Diffusion Imitation from Observation", NeurIPS), on the shared SAC.

Adversarial imitation from observation whose discriminator is a conditional diffusion model of s' given s
(``ifobench.rl.diffusion_discriminator`` has the equations): D(s, s') = sigmoid(k (L_agent - L_expert)) from its
denoising losses under an agent and an expert label, trained with BCE plus the diffusion loss on the expert's
transitions, reward -log(1 - D) as in GAIL. Same (s, s') transitions, SAC, budget and replay as GAIfO, so that
``difo`` - ``gaifo`` isolates a diffusion discriminator against an MLP one.

Where this differs from the released code (NTURobotLearningLab/DIFO, its FetchPush SAC settings): SAC takes one
gradient step per env step (the released code takes 8 per 64 steps of 8 environments), with the shared core's
batch and networks (256 x 256, batch 256; theirs 256 x 3) and 1000 random warm-up steps (theirs 100); one
discriminator step per SAC step, as theirs, on 64 expert rows against the first 64 rows of the SAC batch (uniform
over the whole replay, as their 1M-sample generator buffer). No gradient penalty, as theirs. The discriminator is
half the released width (128 x 3, embedding 128): at full width an env step cost 6.8x a SAC update, at half width
3.2x (``perf/results/discriminator_cost.txt``), 2.5x since both labels go through the network in one pass
(``perf/results/difo_one_pass_speed.txt``).
"""

from __future__ import annotations

from dataclasses import dataclass

from ifobench.rl.diffusion_discriminator import DIFOConfig, DiffusionDiscriminator
from ifobench.rl.imitation import AdversarialImitation


@dataclass
class DIFO(AdversarialImitation):
    config_class = DIFOConfig
    reward_class = DiffusionDiscriminator
    uses_actions = False

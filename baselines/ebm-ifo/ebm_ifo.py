"""EBM-IfO: imitation from observation with a fixed energy-based reward on (s, s'), on the shared SAC core.

The proposal of the literature review (Section 4.9 and the recommendations of Chapter 5): learn an energy of the
expert's state transitions by denoising score matching over several noise levels (Song & Ermon 2019), freeze it,
and optimise r(s, s') = -E(s, s'; sigma_min), standardised on the expert's transitions, with maximum-entropy RL.
No discriminator and no min-max game: the reward never changes during RL (``ifobench.rl.energy`` has the
equations and the divergence this optimises). Same (s, s') features, SAC, networks and budget as GAIfO, so that
``ebm-ifo`` - ``gaifo`` isolates energy against adversarial reward.
"""

from __future__ import annotations

from dataclasses import dataclass

from ifobench.rl.imitation import EnergyImitation


@dataclass
class EBMIfO(EnergyImitation):
    paper = {"features": "ss"}
    uses_actions = False

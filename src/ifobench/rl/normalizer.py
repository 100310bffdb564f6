"""Running observation statistics with a frozen copy, so that one update sees one fixed normalisation."""

from __future__ import annotations

import numpy as np
import torch

CLIP = 10.0
"""Normalised observations are clipped to [-CLIP, CLIP]."""
STD_FLOOR = 1e-3
"""Smallest std (in the observation's own units: 1 mm, 0.001 of a quaternion component) an observation dimension
is divided by (RL core 4). Without a floor a dimension that barely moved so far (push-v3's puck height and
quaternion, std 5e-6 to 4e-7 under random actions) is divided by sqrt(eps) = 1e-4: the first touch of the puck
(1 mm) puts it at the clip bound, 10, where the critic has never been fitted, and its Q values there diverged (issue
26, ``perf/results/sac_divergence.txt``). Core 2's floor of 1e-2 stopped that but also cut the input gain of
door-open-v3's door quaternion (std 6e-4 to 3e-3 under random actions) until the door had moved: on the cpu suite's
validation goals 1e-3 scores door seeds 0-2 at 16 / 38 / 74% (mean 42.7%) against 1e-2's 0 / 70 / 0% (23.3%), and
push-v3's critic stays healthy to 100k (``perf/results/sac_sanity-door-open-v3.txt``)."""


class RunningNorm:
    """Welford running mean and variance of observations; ``normalize`` uses the copy taken at the last ``freeze``.

    The loop freezes at episode ends, so acting and every update within an episode use the same statistics.
    The std used is ``max(sqrt(var + eps), std_floor)``; ``std_floor=0`` is the normaliser before issue 26.
    """

    def __init__(self, dim: int, clip: float = CLIP, eps: float = 1e-8, std_floor: float = STD_FLOOR):
        self.clip = clip
        self.eps = eps
        self.std_floor = std_floor
        self.count = 0
        self.mean = np.zeros(dim)
        self.m2 = np.zeros(dim)
        self.frozen_mean = torch.zeros(dim)
        self.frozen_std = torch.ones(dim)

    def update(self, x: np.ndarray) -> None:
        """Add one observation."""
        self.count += 1
        delta = x - self.mean
        self.mean += delta / self.count
        self.m2 += delta * (x - self.mean)

    def freeze(self) -> None:
        """Copy the current statistics into the tensors ``normalize`` uses."""
        if self.count > 1:
            self.frozen_mean = torch.as_tensor(self.mean, dtype=torch.float32)
            std = np.maximum(np.sqrt(self.m2 / self.count + self.eps), self.std_floor)
            self.frozen_std = torch.as_tensor(std, dtype=torch.float32)

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        return ((x - self.frozen_mean) / self.frozen_std).clamp(-self.clip, self.clip)

    def state(self) -> dict[str, torch.Tensor]:
        return {
            "count": torch.tensor([self.count], dtype=torch.int64),
            "mean": torch.from_numpy(self.mean.copy()),
            "m2": torch.from_numpy(self.m2.copy()),
            "frozen_mean": self.frozen_mean.clone(),
            "frozen_std": self.frozen_std.clone(),
        }

    def load(self, state: dict[str, torch.Tensor]) -> None:
        self.count = int(state["count"][0])
        self.mean = state["mean"].numpy().copy()
        self.m2 = state["m2"].numpy().copy()
        self.frozen_mean = state["frozen_mean"].clone()
        self.frozen_std = state["frozen_std"].clone()

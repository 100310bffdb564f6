"""Running observation statistics with a frozen copy, so that one update sees one fixed normalisation."""

from __future__ import annotations

import numpy as np
import torch

CLIP = 10.0
"""Normalised observations are clipped to [-CLIP, CLIP]."""


class RunningNorm:
    """Welford running mean and variance of observations; ``normalize`` uses the copy taken at the last ``freeze``.

    The loop freezes at episode ends, so acting and every update within an episode use the same statistics.
    """

    def __init__(self, dim: int, clip: float = CLIP, eps: float = 1e-8):
        self.clip = clip
        self.eps = eps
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
            self.frozen_std = torch.as_tensor(np.sqrt(self.m2 / self.count + self.eps), dtype=torch.float32)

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

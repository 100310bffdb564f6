"""Uniform random actions: the lower bound."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np


class RandomPolicy:
    """a ~ U[-1, 1]^4; ``reset`` restarts the generator, so every evaluation is reproducible."""

    def __init__(self, seed: int):
        self.seed = seed
        self.reset()

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, (len(obs), 4))

    def reset(self) -> None:
        self.rng = np.random.default_rng(self.seed)

    def save(self, directory: Path) -> None:
        (Path(directory) / "policy.json").write_text(json.dumps({"seed": self.seed}))

    @classmethod
    def load(cls, directory: Path) -> RandomPolicy:
        return cls(**json.loads((Path(directory) / "policy.json").read_text()))


class UniformRandom:
    def train(self, demos, make_env, budget: int, seed: int, log) -> RandomPolicy:
        return RandomPolicy(seed)

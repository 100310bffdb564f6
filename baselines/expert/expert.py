"""The scripted expert as a submission: the upper bound every imitation method is normalised by."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ifobench.envs import scripted_expert


class ExpertPolicy:
    """Meta-World's scripted policy for one task; deterministic and stateless."""

    def __init__(self, task: str):
        self.task = task
        self.expert = scripted_expert(task)

    def act(self, obs: np.ndarray) -> np.ndarray:
        return np.stack([self.expert.get_action(o) for o in obs])

    def reset(self) -> None:
        """Stateless."""

    def save(self, directory: Path) -> None:
        (Path(directory) / "policy.json").write_text(json.dumps({"task": self.task}))

    @classmethod
    def load(cls, directory: Path) -> ExpertPolicy:
        return cls(**json.loads((Path(directory) / "policy.json").read_text()))


class ScriptedExpert:
    """No learning: returns the scripted expert of the demonstrations' task."""

    def train(self, demos, make_env, budget: int, seed: int, log) -> ExpertPolicy:
        return ExpertPolicy(demos.tasks[0])

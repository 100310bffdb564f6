"""Submissions: ``baselines/<name>/submission.toml`` plus code, loaded and checked the same way for everyone.

A submission's entry point is a class ``module:Class`` (module relative to the folder). It is built with the
hyperparameters of the toml and must provide::

    train(demos, make_env, budget, seed, log) -> Policy

A policy provides ``act(obs_batch[N, 39]) -> actions[N, 4]``, ``reset()``, ``save(directory)`` writing only
safetensors and JSON files (no pickle), and a ``load(directory)`` classmethod.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Protocol

import gymnasium as gym
import numpy as np

from ifobench.data.loader import Demos
from ifobench.harness.errors import ProtocolError

TRACKS = ("ifo", "oracle", "reference")
PRIVILEGES = {
    "dense_reward": "Meta-World's dense reward (reward_function_version v2, [0, 10] a step) returned by the training "
                    "env's step()",
}
"""What a ``reference`` submission may be given beyond the protocol (``privileges = [...]`` in its toml); an ``ifo``
or ``oracle`` submission that asks for any is refused, so a ceiling can never enter an imitation track."""
CHECKPOINT_SUFFIXES = (".safetensors", ".json")


class Policy(Protocol):
    def act(self, obs: np.ndarray) -> np.ndarray: ...
    def reset(self) -> None: ...
    def save(self, directory: Path) -> None: ...
    @classmethod
    def load(cls, directory: Path) -> Policy: ...


class Method(Protocol):
    def train(
        self, demos: Demos, make_env: Callable[[], gym.Env], budget: int, seed: int, log: Any
    ) -> Policy: ...


@dataclass(frozen=True)
class Submission:
    """A validated ``submission.toml``."""

    name: str
    track: str
    entry_point: str
    paper: str
    description: str
    folder: Path
    hyperparameters: dict[str, Any] = field(default_factory=dict)
    privileges: tuple[str, ...] = ()

    @property
    def uses_actions(self) -> bool:
        return self.track == "oracle"

    def method_class(self) -> type:
        module_name, _, class_name = self.entry_point.partition(":")
        module = import_submission_module(self.folder, module_name)
        cls = getattr(module, class_name, None)
        if cls is None:
            raise ProtocolError(f"submission '{self.name}': field 'entry_point': {module_name}.py has no class {class_name}")
        if not callable(getattr(cls, "train", None)):
            raise ProtocolError(f"submission '{self.name}': field 'entry_point': {class_name} has no train() method")
        return cls

    def make_method(self) -> Method:
        try:
            return self.method_class()(**self.hyperparameters)
        except TypeError as e:
            raise ProtocolError(f"submission '{self.name}': field 'hyperparameters': {e}") from None

    def as_dict(self) -> dict[str, Any]:
        record = {
            "name": self.name,
            "track": self.track,
            "entry_point": self.entry_point,
            "paper": self.paper,
            "description": self.description,
            "hyperparameters": self.hyperparameters,
            "folder": self.folder.name,
        }
        if self.privileges:  # only then, so that the records (and resumable saves) of other submissions are unchanged
            record["privileges"] = list(self.privileges)
        return record


def import_submission_module(folder: Path, module_name: str):
    """Import ``folder/<module_name>.py`` under a name unique to the submission (idempotent)."""
    file = Path(folder) / f"{module_name.replace('.', '/')}.py"
    key = f"ifobench_submission.{Path(folder).resolve().name}.{module_name}"
    if key in sys.modules and getattr(sys.modules[key], "__file__", None) == str(file):
        return sys.modules[key]
    if not file.is_file():
        raise ProtocolError(f"submission '{Path(folder).name}': field 'entry_point': {file} does not exist")
    spec = importlib.util.spec_from_file_location(key, file)
    module = importlib.util.module_from_spec(spec)
    sys.modules[key] = module
    try:
        spec.loader.exec_module(module)
    except Exception:
        del sys.modules[key]
        raise
    return module


def load_submission(folder: str | Path) -> Submission:
    """Read and validate ``folder/submission.toml``; errors name the submission and the field."""
    folder = Path(folder)
    path = folder / "submission.toml"
    if not path.is_file():
        raise ProtocolError(f"{folder}: no submission.toml (is this a submission folder?)")
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise ProtocolError(f"submission '{folder.name}': {path} is not valid TOML ({e})") from None
    who = f"submission '{raw.get('name', folder.name)}' ({path})"

    def text(key: str, required: bool = True) -> str:
        value = raw.get(key, None if required else "")
        if not isinstance(value, str) or (required and not value.strip()):
            raise ProtocolError(f"{who}: field '{key}' must be a non-empty string")
        return value

    track = text("track")
    if track not in TRACKS:
        raise ProtocolError(f"{who}: field 'track' must be one of {', '.join(TRACKS)}, got '{track}'")
    entry_point = text("entry_point")
    if entry_point.count(":") != 1 or not all(entry_point.split(":")):
        raise ProtocolError(f"{who}: field 'entry_point' must look like 'module:Class', got '{entry_point}'")
    hyperparameters = raw.get("hyperparameters", {})
    if not isinstance(hyperparameters, dict):
        raise ProtocolError(f"{who}: field 'hyperparameters' must be a table")
    unknown = set(raw) - {"name", "track", "entry_point", "paper", "description", "hyperparameters", "privileges"}
    if unknown:
        raise ProtocolError(f"{who}: unknown field(s) {', '.join(sorted(unknown))}")
    privileges = raw.get("privileges", [])
    if not isinstance(privileges, list) or not all(p in PRIVILEGES for p in privileges):
        raise ProtocolError(f"{who}: field 'privileges' must be a list of {', '.join(map(repr, PRIVILEGES))}")
    if privileges and track != "reference":
        raise ProtocolError(f"{who}: field 'privileges': only a reference submission may be privileged, "
                            f"this one is on the '{track}' track")
    submission = Submission(
        name=text("name"),
        track=track,
        entry_point=entry_point,
        paper=text("paper"),
        description=text("description", required=False),
        folder=folder.resolve(),
        hyperparameters=hyperparameters,
        privileges=tuple(privileges),
    )
    submission.method_class()
    return submission


def checked_actions(actions: Any, n: int, who: str) -> np.ndarray:
    """A policy's output, checked: shape [n, 4], finite. Anything else is the submission's error."""
    try:
        actions = np.asarray(actions, dtype=np.float64)
    except (TypeError, ValueError):
        raise ProtocolError(f"{who}: field 'act': returned {type(actions).__name__}, not an array") from None
    if actions.shape != (n, 4):
        raise ProtocolError(f"{who}: field 'act': returned shape {actions.shape}, expected ({n}, 4)")
    if not np.isfinite(actions).all():
        raise ProtocolError(f"{who}: field 'act': returned NaN or infinite actions")
    return np.clip(actions, -1.0, 1.0)

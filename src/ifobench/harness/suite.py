"""Suites: the protocol as data (``benchmark/suites/<name>.toml``), validated on load."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import tomllib
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from ifobench.envs import EVAL_GOAL_SEED, HORIZON, N_GOALS, resolve_tasks
from ifobench.harness.errors import ProtocolError

SUITES_DIR = Path(__file__).resolve().parents[3] / "benchmark" / "suites"


@dataclass(frozen=True)
class DemoRecipe:
    """How the suite's demonstrations are made (per task)."""

    source: str
    episodes: int
    seed: int
    action_noise: float


@dataclass(frozen=True)
class Evaluation:
    """Held-out goals, episodes, horizon and the learning-curve checkpoints."""

    goal_seed: int
    episodes: int
    horizon: int
    checkpoints: int
    checkpoint_episodes: int


@dataclass(frozen=True)
class Suite:
    name: str
    version: int
    description: str
    tasks: tuple[str, ...]
    seeds: tuple[int, ...]
    demos: DemoRecipe
    budget: int
    evaluation: Evaluation
    path: str
    validation_goal_seed: int | None = None
    """goals for design choices (``bench run --goals validation``), disjoint from the demonstrations' and the
    evaluation's; results on them go to their own tree and never enter the leaderboard"""

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d.pop("path")
        if d["validation_goal_seed"] is None:  # suites without one keep the records (and hash) they had
            d.pop("validation_goal_seed")
        return d

    def on_validation_goals(self) -> Suite:
        """This suite scored on its validation goals instead of the evaluation goals."""
        if self.validation_goal_seed is None:
            raise ProtocolError(f"{self.path}: suite '{self.name}' has no [validation] goal_seed")
        return dataclasses.replace(
            self, evaluation=dataclasses.replace(self.evaluation, goal_seed=self.validation_goal_seed)
        )

    @property
    def hash(self) -> str:
        return hashlib.sha256(json.dumps(self.as_dict(), sort_keys=True).encode()).hexdigest()[:16]

    def cell_config(self, task: str) -> dict[str, Any]:
        """What one (task, seed) cell depends on: adding or dropping other tasks leaves it valid."""
        return cell_config(self.as_dict(), task)

    def curve_points(self) -> list[int]:
        """Environment-step counts at which the learning curve is measured (the last one is the budget)."""
        n = self.evaluation.checkpoints
        return [round(self.budget * (i + 1) / n) for i in range(n)]


def cell_config(suite: dict[str, Any], task: str) -> dict[str, Any]:
    """The part of a suite (as recorded in a result's ``config``) that determines the cell of ``task``."""
    return {"task": task, "demos": suite["demos"], "budget": suite["budget"], "evaluation": suite["evaluation"]}


def known_suites() -> list[str]:
    return sorted(p.stem for p in SUITES_DIR.glob("*.toml"))


def load_suite(name_or_path: str | Path) -> Suite:
    """Load a suite by name (``cpu``) or path; any missing or wrong field raises ``ProtocolError``."""
    path = Path(name_or_path)
    if not path.suffix:
        path = SUITES_DIR / f"{name_or_path}.toml"
        if not path.is_file():
            raise ProtocolError(f"unknown suite '{name_or_path}' (known: {', '.join(known_suites())})")
    try:
        raw = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise ProtocolError(f"{path}: cannot read suite ({e})") from None

    def field(table: dict, key: str, kind: type, where: str = "") -> Any:
        name = f"{where}{key}"
        if key not in table:
            raise ProtocolError(f"{path}: missing field '{name}'")
        value = table[key]
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, kind) or isinstance(value, bool) and kind is not bool:
            raise ProtocolError(f"{path}: field '{name}' must be {kind.__name__}, got {value!r}")
        return value

    def table(key: str) -> dict:
        return field(raw, key, dict)

    try:
        tasks = tuple(resolve_tasks([str(t) for t in field(raw, "tasks", list)]))
    except ValueError as e:
        raise ProtocolError(f"{path}: field 'tasks': {e}") from None
    demos_t, train_t, eval_t = table("demos"), table("training"), table("evaluation")
    validation_t = raw.get("validation", {})
    if not isinstance(validation_t, dict):
        raise ProtocolError(f"{path}: field 'validation' must be a table")
    validation_seed = field(validation_t, "goal_seed", int, "validation.") if validation_t else None
    demos = DemoRecipe(
        source=field(demos_t, "source", str, "demos."),
        episodes=field(demos_t, "episodes", int, "demos."),
        seed=field(demos_t, "seed", int, "demos."),
        action_noise=field(demos_t, "action_noise", float, "demos."),
    )
    evaluation = Evaluation(
        goal_seed=field(eval_t, "goal_seed", int, "evaluation."),
        episodes=field(eval_t, "episodes", int, "evaluation."),
        horizon=field(eval_t, "horizon", int, "evaluation."),
        checkpoints=field(eval_t, "checkpoints", int, "evaluation."),
        checkpoint_episodes=field(eval_t, "checkpoint_episodes", int, "evaluation."),
    )
    suite = Suite(
        name=field(raw, "name", str),
        version=field(raw, "version", int),
        description=field(raw, "description", str),
        tasks=tasks,
        seeds=tuple(field(raw, "seeds", list)),
        demos=demos,
        budget=field(train_t, "budget", int, "training."),
        evaluation=evaluation,
        path=str(path),
        validation_goal_seed=validation_seed,
    )
    checks = [
        (demos.source == "scripted", "demos.source", "only 'scripted' demonstrations are built by the runner"),
        (demos.episodes >= 1, "demos.episodes", "must be >= 1"),
        (demos.seed != evaluation.goal_seed, "demos.seed", "must differ from evaluation.goal_seed"),
        (evaluation.goal_seed == EVAL_GOAL_SEED, "evaluation.goal_seed", f"the project's evaluation seed is {EVAL_GOAL_SEED}"),
        (1 <= evaluation.episodes <= N_GOALS, "evaluation.episodes", f"must be 1..{N_GOALS}"),
        (evaluation.horizon == HORIZON, "evaluation.horizon", f"must be {HORIZON}"),
        (evaluation.checkpoints >= 1, "evaluation.checkpoints", "must be >= 1"),
        (1 <= evaluation.checkpoint_episodes <= evaluation.episodes, "evaluation.checkpoint_episodes", "must be 1..episodes"),
        (suite.budget >= 0, "training.budget", "must be >= 0"),
        (validation_seed not in (demos.seed, evaluation.goal_seed), "validation.goal_seed",
         "must differ from demos.seed and evaluation.goal_seed"),
        (all(isinstance(s, int) for s in suite.seeds) and suite.seeds, "seeds", "must be a non-empty list of integers"),
    ]
    for ok, name, problem in checks:
        if not ok:
            raise ProtocolError(f"{path}: field '{name}' {problem}")
    return suite

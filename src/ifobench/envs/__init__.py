"""The Meta-World layer: tasks by name, fixed goals, the 500-step horizon and the success rule."""

from ifobench.envs.metaworld import (
    ACTION_DIM,
    DEMO_GOAL_SEED,
    EVAL_GOAL_SEED,
    HORIZON,
    N_GOALS,
    OBS_DIM,
    MetaWorldTask,
    check_demo_seed,
    resolve_tasks,
    scripted_expert,
)

__all__ = [
    "ACTION_DIM",
    "DEMO_GOAL_SEED",
    "EVAL_GOAL_SEED",
    "HORIZON",
    "N_GOALS",
    "OBS_DIM",
    "MetaWorldTask",
    "check_demo_seed",
    "resolve_tasks",
    "scripted_expert",
]

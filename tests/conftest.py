"""Shared fixtures: small scripted-expert datasets built once per test session."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")
# One intra-op thread per test process: on 2 shared cores a second, contended OpenMP thread made small
# torch updates 20-50x slower (measured here), and test results must not depend on the thread count.
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture(scope="session")
def scripted_dataset(tmp_path_factory) -> Path:
    """reach-v3 and push-v3, 2 episodes each, with actions and rewards kept."""
    from ifobench.converters.scripted import ScriptedRecipe, convert_scripted

    out = tmp_path_factory.mktemp("scripted") / "ds"
    recipe = ScriptedRecipe(tasks=("reach-v3", "push-v3"), episodes=2, keep_actions=True, keep_rewards=True)
    return convert_scripted(recipe, out, progress=False)


@pytest.fixture(scope="session")
def state_only_dataset(tmp_path_factory) -> Path:
    """reach-v3, 3 episodes, states only (the ifo track's view)."""
    from ifobench.converters.scripted import ScriptedRecipe, convert_scripted

    out = tmp_path_factory.mktemp("state_only") / "ds"
    return convert_scripted(ScriptedRecipe(tasks=("reach-v3",), episodes=3), out, progress=False)

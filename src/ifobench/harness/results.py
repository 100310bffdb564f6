"""Result files: one JSON per (suite, submission, task, seed) cell, with everything needed to re-run it."""

from __future__ import annotations

import hashlib
import json
import os
import platform
import subprocess
from importlib.metadata import version
from pathlib import Path
from typing import Any

from ifobench import __version__
from ifobench.harness.health import RL_CORE_VERSION

REPO_ROOT = Path(__file__).resolve().parents[3]
RESULTS_DIR = REPO_ROOT / "leaderboard" / "results"
VALIDATION_DIR = REPO_ROOT / "validation" / "results"
"""results on the suites' validation goals (design choices), kept apart from the leaderboard's"""
SCHEMA = "ifobench-result/1"


def cell_name(task: str, seed: int) -> str:
    return f"{task}/seed-{seed}"


def result_path(results_dir: Path, suite: str, submission: str, task: str, seed: int) -> Path:
    return results_dir / suite / submission / f"{cell_name(task, seed)}.json"


def read_result(path: Path) -> dict[str, Any] | None:
    """A finished result, or None when the file is absent or not a complete result."""
    try:
        record = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    return record if record.get("schema") == SCHEMA and "evaluation" in record else None


def made_with(recorded: dict[str, Any], entry_point: str, hyperparameters: dict[str, Any]) -> bool:
    """Whether a result's ``submission`` record was made with this entry point and these hyperparameters."""
    return recorded["entry_point"] == entry_point and recorded["hyperparameters"] == hyperparameters


def _git(*args: str) -> str | None:
    try:
        return subprocess.run(["git", *args], cwd=REPO_ROOT, capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


def machine_name() -> str:
    """Architecture, CPU model (from ``/proc/cpuinfo`` where there is one) and CPU count, e.g.
    ``x86_64 Intel(R) Xeon(R) Processor, 2 CPUs``: wall-clock times are only comparable on the same machine."""
    try:
        model = next(line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                     if line.startswith("model name"))
    except (OSError, StopIteration):
        model = platform.processor()  # may run `uname -p`, so only where /proc/cpuinfo has no model
    return f"{platform.machine()} {model}".strip() + f", {os.cpu_count()} CPUs"


def run_provenance() -> dict[str, Any]:
    """Code, lock and machine the result was produced with."""
    lock = REPO_ROOT / "requirements.lock"
    return {
        "ifobench_version": __version__,
        "rl_core": RL_CORE_VERSION,
        "git_commit": _git("rev-parse", "HEAD"),
        "git_dirty": bool(_git("status", "--porcelain", "--untracked-files=no", "--", "src", "baselines", "benchmark")),
        "lock_sha256": hashlib.sha256(lock.read_bytes()).hexdigest() if lock.is_file() else None,
        "versions": {p: version(p) for p in ("torch", "mujoco", "metaworld", "lerobot", "numpy")},
        "python": platform.python_version(),
        "machine": machine_name(),
    }

"""Result files: one JSON per (suite, submission, task, seed) cell, with everything needed to re-run it."""

from __future__ import annotations

import hashlib
import json
import os
import platform
import subprocess
from dataclasses import dataclass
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


def _git(root: Path, *args: str) -> str | None:
    try:
        return subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


CODE_DIRS = ("src", "baselines", "benchmark")
"""the folders whose files a cell's numbers depend on"""


def code_sha256(root: Path = REPO_ROOT) -> str:
    """sha256 over the path and bytes of every ``.py`` and ``.toml`` file under ``CODE_DIRS``, in path order."""
    digest = hashlib.sha256()
    for folder in CODE_DIRS:
        for path in sorted((root / folder).rglob("*")):
            if path.suffix in (".py", ".toml") and path.is_file():
                digest.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


@dataclass(frozen=True)
class CodeSnapshot:
    """The commit, dirty flag and code hash of a tree when a process loaded its code. A long-lived ``bench run``
    records these for every cell, not the tree's state at the cell's start (a later commit of a result must not
    relabel code the process loaded earlier), and marks a cell dirty when the tree changed since."""

    root: Path
    git_commit: str | None
    git_dirty: bool
    code_sha256: str

    @classmethod
    def take(cls, root: Path = REPO_ROOT) -> CodeSnapshot:
        dirty = _git(root, "status", "--porcelain", "--untracked-files=no", "--", *CODE_DIRS)
        return cls(root, _git(root, "rev-parse", "HEAD"), bool(dirty), code_sha256(root))

    def provenance(self) -> dict[str, Any]:
        changed = code_sha256(self.root) != self.code_sha256
        return {"git_commit": self.git_commit, "git_dirty": self.git_dirty or changed, "code_sha256": self.code_sha256,
                "code_changed_since_start": changed}


PROCESS_CODE = CodeSnapshot.take()
"""this process's code, taken when the harness was first imported"""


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
    """Code (as this process loaded it: ``PROCESS_CODE``), lock and machine the result was produced with."""
    lock = REPO_ROOT / "requirements.lock"
    return {
        "ifobench_version": __version__,
        "rl_core": RL_CORE_VERSION,
        **PROCESS_CODE.provenance(),
        "lock_sha256": hashlib.sha256(lock.read_bytes()).hexdigest() if lock.is_file() else None,
        "versions": {p: version(p) for p in ("torch", "mujoco", "metaworld", "lerobot", "numpy")},
        "python": platform.python_version(),
        "machine": machine_name(),
    }

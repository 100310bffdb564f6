"""Checks shared by the tests: a sound dataset, a bad input that leaves nothing behind, a CLI run killed midway,
files as readable as the umask allows."""

from __future__ import annotations

import os
import signal
import stat
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

from ifobench.cli import main
from ifobench.data.verify import verify


def open_lerobot(root: Path, **kwargs):
    """Open ``root`` with LeRobot itself, offline."""
    os.environ["HF_HUB_OFFLINE"] = "1"
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset(f"local/{root.name}", root=root, **kwargs)


def wrong_permissions(root: Path) -> dict[str, str]:
    """Paths under ``root`` (and itself) whose mode is not what ``mkdir`` / ``open`` give under the umask: a tree
    built in a ``mkdtemp`` / ``mkstemp`` sibling and renamed is otherwise private to its owner."""
    mask = os.umask(0)
    os.umask(mask)
    modes = {p: stat.S_IMODE(p.stat().st_mode) for p in [root, *root.rglob("*")]}
    return {str(p): oct(m) for p, m in modes.items() if m != (0o777 if p.is_dir() else 0o666) & ~mask}


def assert_sound(root: Path, **kwargs):
    """The dataset passes ``verify`` (and ``ifobench datasets verify``), is as readable as the umask allows, and
    opens with ``LeRobotDataset``."""
    assert verify(root) == []
    assert wrong_permissions(root) == {}
    assert main(["datasets", "verify", str(root)]) == 0
    dataset = open_lerobot(root, **kwargs)
    assert len(dataset) == dataset.meta.total_frames > 0
    return dataset


def assert_refused(argv: list[str], out: Path, capsys, *fragments: str) -> str:
    """The command exits non-zero with one error line naming the problem, no traceback, and leaves no new file or
    folder anywhere under the output's parent."""
    capsys.readouterr()
    before = set(out.parent.rglob("*")) if out.parent.is_dir() else set()
    assert main(argv) != 0
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err, err
    err = err.splitlines()[-1]  # progress bars may come before it
    assert err.startswith("ifobench: error: "), err
    for fragment in fragments:
        assert fragment in err, err
    assert not out.exists()
    after = set(out.parent.rglob("*")) if out.parent.is_dir() else set()
    assert after <= before, sorted(after - before)
    return err


def kill_cli_when(argv: list[str], ready: Callable[[], bool], timeout: float = 240) -> None:
    """Run ``ifobench argv`` in its own process and SIGKILL it as soon as ``ready()``; it must still be running."""
    proc = subprocess.Popen([sys.executable, "-m", "ifobench.cli", *argv], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.time() + timeout
    while time.time() < deadline and not ready() and proc.poll() is None:
        time.sleep(0.02)
    assert proc.poll() is None, proc.stderr.read()
    proc.send_signal(signal.SIGKILL)
    proc.wait()


def tiny_suite(name: str) -> str:
    """A one-task, one-seed suite of 600 training steps and 3 evaluation goals, for running a method's cell fast."""
    return f"""
name = "{name}"
version = 1
description = "test suite"
tasks = ["reach-v3"]
seeds = [0]
demos = {{source = "scripted", episodes = 2, seed = 0, action_noise = 0.0}}
training = {{budget = 600}}
evaluation = {{goal_seed = 2027, episodes = 3, horizon = 500, checkpoints = 1, checkpoint_episodes = 1}}
"""

"""Checks shared by the converter tests: a sound dataset, and a bad input that leaves nothing behind."""

from __future__ import annotations

import os
from pathlib import Path

from ifobench.cli import main
from ifobench.data.verify import verify


def open_lerobot(root: Path, **kwargs):
    """Open ``root`` with LeRobot itself, offline."""
    os.environ["HF_HUB_OFFLINE"] = "1"
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset(f"local/{root.name}", root=root, **kwargs)


def assert_sound(root: Path, **kwargs):
    """The dataset passes ``verify`` (and ``ifobench datasets verify``) and opens with ``LeRobotDataset``."""
    assert verify(root) == []
    assert main(["datasets", "verify", str(root)]) == 0
    dataset = open_lerobot(root, **kwargs)
    assert len(dataset) == dataset.meta.total_frames > 0
    return dataset


def assert_refused(argv: list[str], out: Path, capsys, *fragments: str) -> str:
    """The command exits non-zero with one error line naming the problem, and writes nothing."""
    capsys.readouterr()
    assert main(argv) != 0
    err = capsys.readouterr().err.strip().splitlines()[-1]  # progress bars may come before it
    assert err.startswith("ifobench: error: "), err
    for fragment in fragments:
        assert fragment in err, err
    assert not out.exists()
    assert not [p for p in out.parent.iterdir() if ".partial-" in p.name]
    return err

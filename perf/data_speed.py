"""Dataset speed, measured side by side in one run (issue 2).

(a) scripted conversion frames/s against a bare loop that only steps env + expert (goal: writing costs <= 15%);
(b) our writer against writing the same frames through LeRobotDataset.add_frame / save_episode;
(c) conversion with --workers 2 against 1 (goal >= 1.7x);
(d) (s, s') batch sampling from load_demos against a torch DataLoader over LeRobotDataset (goal >= 100x).

Run: .venv/bin/python perf/data_speed.py [--episodes N]
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import torch

warnings.filterwarnings("ignore")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

from ifobench.converters.scripted import ScriptedRecipe, convert_scripted, rollout  # noqa: E402
from ifobench.data import DatasetWriter, Episode, load_demos, state_features  # noqa: E402

TASKS = ("reach-v3", "drawer-close-v3")


def timed(fn):
    start = time.perf_counter()
    result = fn()
    return result, time.perf_counter() - start


def bare_loop(episodes: int) -> int:
    """Step env + expert only: the floor any converter pays."""
    frames = 0
    for task in TASKS:
        for e in range(episodes):
            frames += len(rollout(task, e, seed=0, action_noise=0.0).states)
    return frames


def lerobot_add_frame(rollouts, root: Path) -> None:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset.create("local/perf", fps=80, features=state_features(39), root=root, use_videos=False)
    for r in rollouts:
        for t in range(len(r.states)):
            ds.add_frame({"observation.state": r.states[t], "next.success": r.success[t : t + 1], "task": r.task})
        ds.save_episode()
    ds.finalize()


def ours(rollouts, root: Path) -> None:
    with DatasetWriter(root, fps=80, features=state_features(39)) as writer:
        for r in rollouts:
            writer.add_episode(Episode(r.task, {"observation.state": r.states, "next.success": r.success}))
        writer.finish({"kind": "perf"})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=10, help="episodes per task")
    args = parser.parse_args()
    torch.set_num_threads(1)
    tmp = Path(tempfile.mkdtemp())
    try:
        # outside the timings: build the envs and import LeRobot's dataset modules (a one-off ~10 s per process)
        rollout(TASKS[0], 0, 0, 0.0), rollout(TASKS[1], 0, 0, 0.0)
        import lerobot.datasets.compute_stats, lerobot.datasets.utils  # noqa: E401, F401
        frames, t_bare = timed(lambda: bare_loop(args.episodes))
        recipe = ScriptedRecipe(tasks=TASKS, episodes=args.episodes)
        _, t_conv1 = timed(lambda: convert_scripted(recipe, tmp / "w1", workers=1, progress=False))
        _, t_conv2 = timed(lambda: convert_scripted(recipe, tmp / "w2", workers=2, progress=False))
        print(f"(a) bare env+expert loop   {frames / t_bare:8.0f} frames/s")
        print(f"    convert --workers 1    {frames / t_conv1:8.0f} frames/s   writing overhead {t_conv1 / t_bare - 1:+.1%} (goal <= +15%)")
        print(f"(c) convert --workers 2    {frames / t_conv2:8.0f} frames/s   speed-up {t_conv1 / t_conv2:.2f}x (goal >= 1.7x)")

        rollouts = [rollout(t, e, 0, 0.0) for t in TASKS for e in range(min(args.episodes, 4))]
        n = sum(len(r.states) for r in rollouts)
        _, t_ours = timed(lambda: ours(rollouts, tmp / "ours"))
        _, t_lr = timed(lambda: lerobot_add_frame(rollouts, tmp / "lerobot"))
        print(f"(b) our writer             {n / t_ours:8.0f} frames/s")
        print(f"    LeRobot add_frame      {n / t_lr:8.0f} frames/s   ours is {t_lr / t_ours:.1f}x faster")

        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        ds = LeRobotDataset("local/w1", root=tmp / "w1")
        loader = torch.utils.data.DataLoader(ds, batch_size=256, shuffle=True, num_workers=0)
        items, start = 0, time.perf_counter()
        for batch in loader:
            items += len(batch["observation.state"])
            if items >= 20_000:
                break
        lr_rate = items / (time.perf_counter() - start)
        demos = load_demos(tmp / "w1")
        g = torch.Generator().manual_seed(0)
        items, start = 0, time.perf_counter()
        while items < 5_000_000:
            s, s_next = demos.sample_transitions(256, generator=g)
            items += len(s)
        ours_rate = items / (time.perf_counter() - start)
        print(f"(d) DataLoader(LeRobotDataset) {lr_rate:10.0f} items/s")
        print(f"    load_demos (s, s') batches {ours_rate:10.0f} items/s   {ours_rate / lr_rate:.0f}x (goal >= 100x)")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()

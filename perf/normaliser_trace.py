"""When does an observation dimension's running std pass the normaliser's floor? (issue 26)

RL cores 2-3 floored the observation normaliser's std at 1e-2 (core 4: 1e-3, ``ifobench.rl.normalizer``). On
door-open-v3 the door's quaternion (obs[7:11], the task's progress variable) has std 6e-4 to 3e-3 under random
actions, so a floor of 1e-2 cuts its input gain until the door has moved enough. This script rebuilds the running
std a training run's normaliser had at every step from the observations in its final save (``perf/sac_sanity.py
--checkpoint DIR``: the replay holds every observation the normaliser saw, each reset's and each step's), checks the
rebuild against the saved normaliser, and prints per slot the std every ``--every`` steps and the first step it
passes ``--floor``.

    .venv/bin/python perf/normaliser_trace.py core1=/work/ckpt/door-core1-s1 core2=/work/ckpt/door-core2-s1
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from safetensors.numpy import load_file


def seen_observations(tensors: dict[str, np.ndarray]) -> np.ndarray:
    """The observations in the order the normaliser saw them: an episode's reset observation, then each next one."""
    size = int(tensors["replay.counters"][1])
    obs, next_obs, t = tensors["replay.obs"][:size], tensors["replay.next_obs"][:size], tensors["replay.t"][:size]
    rows = []
    for i in range(size):
        if t[i] == 0:
            rows.append(obs[i])
        rows.append(next_obs[i])
    return np.asarray(rows, dtype=np.float64)


def running_std(seen: np.ndarray, eps: float = 1e-8) -> np.ndarray:
    """The population std after each observation, ``sqrt(var + eps)`` as the normaliser computes it (before its floor)."""
    n = np.arange(1, len(seen) + 1)[:, None]
    mean = np.cumsum(seen, axis=0) / n
    var = np.maximum(np.cumsum(seen**2, axis=0) / n - mean**2, 0.0)
    return np.sqrt(var + eps)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", help="LABEL=CHECKPOINT_DIR of a perf/sac_sanity.py run")
    parser.add_argument("--slots", type=int, nargs="+", default=[7, 8, 9, 10], help="observation slots (door quaternion)")
    parser.add_argument("--floor", type=float, default=1e-2,
                        help="the std mark to report the first passing step of (default 1e-2: cores 2-3's floor, "
                             "which a door quaternion passes once the door has moved)")
    parser.add_argument("--every", type=int, default=10_000, help="env steps between printed stds")
    args = parser.parse_args()
    for run in args.runs:
        label, path = run.split("=", 1)
        tensors = load_file(str(Path(path) / "sac" / "tensors.safetensors"))
        seen = seen_observations(tensors)
        std = running_std(seen)
        saved = np.sqrt(tensors["norm.m2"] / int(tensors["norm.count"][0]) + 1e-8)
        episodes = int((tensors["replay.t"][: int(tensors["replay.counters"][1])] == 0).sum())
        steps = len(seen) - episodes
        if steps != 500 * episodes:
            raise SystemExit(f"{path}: expected 500-step episodes, found {steps} steps in {episodes} episodes")
        print(f"## {label}: {path}: {steps} env steps, {episodes} episodes; rebuilt std vs saved normaliser: "
              f"max relative difference {np.max(np.abs(std[-1] - saved) / saved):.1e} over all 39 slots")
        marks = list(range(args.every, steps + 1, args.every))
        print("slot  " + " ".join(f"{m / 1000:>7g}k" for m in marks) + "   first step std >= floor")
        for slot in args.slots:
            # row index of env step s: s observations plus the resets of the episodes begun by then (500-step episodes)
            at = [std[min(len(seen) - 1, m + (m - 1) // 500)][slot] for m in marks]
            above = np.nonzero(std[:, slot] >= args.floor)[0]
            first = "never" if not len(above) else f"{above[0] - above[0] // 501}"
            print(f"obs[{slot:2d}] " + " ".join(f"{v:8.1e}" for v in at) + f"   {first}")
        print()


if __name__ == "__main__":
    main()

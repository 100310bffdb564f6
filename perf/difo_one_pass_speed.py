"""How much faster DIFO's discriminator is with both labels in one forward pass than with one pass per label.

The baseline is the discriminator as it was before the change (``--baseline``, default 2ef14d7), read from git
and imported beside the current one; both are built with ``baselines/difo/submission.toml``'s settings and the
same seed, on random 39-d transitions, one torch thread. Each round times one discriminator step and one reward
(on a SAC batch of 256, without gradients as the SAC loop computes it) for both, alternating, so that load from
other processes hits both alike; the median over rounds is shown.

    .venv/bin/python perf/difo_one_pass_speed.py --repeats 100 --rounds 5
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import torch

from ifobench.harness.submission import load_submission
from ifobench.rl.diffusion_discriminator import DiffusionDiscriminator
from discriminator_cost import seconds  # perf/ is on sys.path when this script runs

REPO = Path(__file__).resolve().parents[1]
MODULE = "src/ifobench/rl/diffusion_discriminator.py"


def module_at(revision: str, directory: Path):
    """``MODULE`` as it was at ``revision``, imported under its own name."""
    path = directory / "diffusion_discriminator_baseline.py"
    path.write_text(subprocess.run(["git", "show", f"{revision}:{MODULE}"], cwd=REPO, check=True,
                                   capture_output=True, text=True).stdout)
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[path.stem] = module
    spec.loader.exec_module(module)
    return module


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", default="2ef14d7", help="git revision of the one-pass-per-label discriminator")
    parser.add_argument("--repeats", type=int, default=100, help="timed calls per measurement")
    parser.add_argument("--rounds", type=int, default=5, help="alternating rounds; the median is shown")
    args = parser.parse_args()
    torch.set_num_threads(1)
    config = load_submission(REPO / "baselines" / "difo").make_method().discriminator_config
    expert = [{"obs": torch.randn(101, 39)} for _ in range(25)]
    batch = {"obs": torch.randn(256, 39), "next_obs": torch.randn(256, 39)}
    with tempfile.TemporaryDirectory() as directory:
        old = module_at(args.baseline, Path(directory))
        old_config = old.DIFOConfig(**config.__dict__)
        models = {f"one pass per label ({args.baseline})": old.DiffusionDiscriminator(old_config, expert, 39, 4),
                  "both labels in one pass": DiffusionDiscriminator(config, expert, 39, 4)}
        times: dict[str, list[tuple[float, float]]] = {name: [] for name in models}
        for _ in range(args.rounds):
            for name, model in models.items():
                step_ms = 1000 * seconds(lambda: model.update(batch, 0), args.repeats)
                with torch.no_grad():
                    reward_ms = 1000 * seconds(lambda: model.reward(batch), args.repeats)
                times[name].append((step_ms, reward_ms))
    medians = {name: [statistics.median(column) for column in zip(*rows)] for name, rows in times.items()}
    print(f"difo discriminator {config.hidden} embedding {config.embedding}, D batch {config.batch_size} + "
          f"{config.batch_size}, reward batch 256, one thread, median of {args.rounds} rounds")
    print(f"{'':36s} {'D step ms':>10s} {'reward ms':>10s}")
    for name, (step_ms, reward_ms) in medians.items():
        print(f"{name:36s} {step_ms:10.1f} {reward_ms:10.1f}")
    (old_step, old_reward), (new_step, new_reward) = medians.values()
    print(f"{'speed-up':36s} {old_step / new_step:9.2f}x {old_reward / new_reward:9.2f}x")


if __name__ == "__main__":
    main()

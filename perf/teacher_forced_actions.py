"""How well saved cloning policies fit the demonstrations' own actions, on the demonstrations' own states (teacher
forced: no rollout, no compounding), by phase: before the object first moves, and after.

For each committed result given (``--results``: ``diffusion-policy``, ``bc``, ``bco`` or ``diffusion-policy-ifo``
policies of one task), predicts the action at every frame of the suite's demonstrations of the task, from the expert's
states (Diffusion Policy: the first action it plans from states t-1 and t, ``DiffusionHarnessPolicy.plan``; BC: its
action at s_t), and prints,
per phase, the mean squared error against the expert's action per dimension (x, y, z, gripper), the share of frames
whose x, y and z motion has the expert's sign (where the expert moves more than ``--still`` in that axis), and the
same for the frames of the first ``--early`` steps of each episode. "Moved" is the object (obs[4:7]) 2 cm from
where it started. For a policy saved with the inverse dynamics model that labelled its demonstrations (``bco``,
``diffusion-policy-ifo``), a second line per phase scores those labels the same way (frames with a next frame only):
what the policy was trained to imitate, against what the expert did.

    .venv/bin/python perf/teacher_forced_actions.py --results leaderboard/results/cpu/diffusion-policy/push-v3/seed-0.json \\
        leaderboard/results/cpu/bc/push-v3/seed-0.json
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
import torch

from ifobench.data import load_demos
from ifobench.diffusion_policy import DiffusionHarnessPolicy
from ifobench.harness.errors import ProtocolError
from ifobench.harness.reproduce import saved_policies_of_one_task
from ifobench.harness.runner import demo_recipe, ensure_demos
from ifobench.harness.suite import Suite, load_suite
from ifobench.inverse_dynamics import WithInverseDynamics

OBJECT = slice(4, 7)
MOVED = 0.02
"""object displacement (m) that ends the reach phase"""


def oracle_demos(suite, task: str):
    """The suite's demonstrations of ``task`` with the expert's actions (converted in a temporary cache)."""
    with tempfile.TemporaryDirectory() as cache:
        dataset, _ = ensure_demos(demo_recipe(suite, task, with_actions=True), Path(cache))
        return load_demos(dataset, with_actions=True)


def frames_by_phase(demos, early: int) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """Per frame: its episode's first frame and whether it has a next frame; and the phase masks (before the object
    first moves, after, and the first ``early`` steps of each episode)."""
    states = demos.states.double().numpy()
    episode_start = np.zeros(len(states), dtype=int)
    has_next = np.ones(len(states), dtype=bool)
    moved_once = np.zeros(len(states), dtype=bool)
    for start, length in zip(demos.episode_starts.tolist(), demos.episode_lengths.tolist()):
        frames = slice(start, start + length)
        episode_start[frames] = start
        has_next[start + length - 1] = False
        displaced = np.linalg.norm(states[frames, OBJECT] - states[start, OBJECT], axis=1)
        moved_once[frames] = np.maximum.accumulate(displaced > MOVED)
    t = np.arange(len(states)) - episode_start
    masks = {"before the object moves": ~moved_once, "after": moved_once, f"first {early} steps": t < early}
    return episode_start, has_next, masks


def predicted(policy, states: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
    """The policy's action at every frame from the expert's states (history clamped at each episode's start)."""
    if isinstance(policy, WithInverseDynamics):
        policy = policy.policy
    if isinstance(policy, DiffusionHarnessPolicy):
        n_obs = policy.settings.n_obs_steps
        rows = np.arange(len(states))[:, None] + np.arange(-n_obs + 1, 1)[None, :]
        rows = np.maximum(rows, episode_start[:, None])
        return np.concatenate([policy.plan(states[rows[i : i + 500]])[:, 0] for i in range(0, len(rows), 500)])
    return policy.act(states)


def labels(model, states: np.ndarray, has_next: np.ndarray) -> np.ndarray:
    """The inverse model's labels of the transitions (s_t, s_t+1); NaN where frame t has no next frame."""
    out = np.full((len(states), model.config["act_dim"]), np.nan)
    s = torch.as_tensor(states)
    with torch.no_grad():
        out[has_next] = model.label(s[has_next].float(), s[np.flatnonzero(has_next) + 1].float()).double().numpy()
    return out


def phase_lines(name: str, error: np.ndarray, actions: np.ndarray, moving: np.ndarray, masks: dict) -> list[str]:
    sign_ok = np.sign(error[:, :3] + actions[:, :3]) == np.sign(actions[:, :3])
    lines = []
    for phase, mask in masks.items():
        mask = mask & ~np.isnan(error).any(1)
        mse = (error[mask] ** 2).mean(0)
        signs = " ".join(f"{axis} {100 * sign_ok[mask & moving[:, k], k].mean():5.1f}%" for k, axis in enumerate("xyz"))
        lines.append(f"{name:26s} {phase:24s} {mask.sum():6d}  " + " ".join(f"{m:.4f}" for m in mse)
                     + f"  {mse.mean():.4f}   {signs}")
    return lines


def suite_and_saved_policies(args: argparse.Namespace) -> tuple[Suite, str, list]:
    """The suite ``args.suite``, and the task and saved policies of the results ``args.results`` (one task; else exit
    naming the problem); torch on one thread, as the harness trains."""
    torch.set_num_threads(1)
    try:
        task, loaded = saved_policies_of_one_task(args.results)
    except ProtocolError as error:
        raise SystemExit(f"--results: {error}")
    return load_suite(args.suite), task, loaded


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", nargs="+", type=Path, required=True, help="committed result JSONs (one task)")
    parser.add_argument("--suite", default="cpu")
    parser.add_argument("--early", type=int, default=60, help="first steps of each episode shown on their own")
    parser.add_argument("--still", type=float, default=0.1, help="expert action below which an axis is not scored")
    args = parser.parse_args()
    suite, task, loaded = suite_and_saved_policies(args)
    demos = oracle_demos(suite, task)
    states, actions = demos.states.double().numpy(), demos.actions.numpy()
    episode_start, has_next, masks = frames_by_phase(demos, args.early)
    moving = np.abs(actions[:, :3]) > args.still
    print(f"{task}: {demos.num_episodes} demonstrations, {len(states)} frames; teacher-forced actions against the "
          f"expert's")
    print(f"{'policy':26s} {'frames':24s} {'n':>6s}  MSE x      y      z      grip    mean   share with the expert's "
          f"sign (|a| > {args.still})")
    for record, ref in loaded:
        policy = ref.load()
        policy.reset()
        name = f"{record['submission']['name']} seed {record['seed']}"
        error = predicted(policy, states, episode_start) - actions
        print("\n".join(phase_lines(name, error, actions, moving, masks)), flush=True)
        if isinstance(policy, WithInverseDynamics):
            error = labels(policy.inverse_dynamics, states, has_next) - actions
            print("\n".join(phase_lines("  its labels", error, actions, moving, masks)), flush=True)


if __name__ == "__main__":
    main()

"""How invertible the interaction of BCO-style policies is: how much their actions jump from step to step, and the saved
inverse model's error on smooth and on jumping transitions, on the suite's validation goals (never the evaluation goals).

Meta-World moves the hand through a mocap target that the observation does not contain: the hand follows the target
with a lag, so (s, s') shows a_t only as far as a_t is like the actions before it. For each committed ``bco`` or
``diffusion-policy-ifo`` result given (``--results``, one task), rolls its saved final policy out as the BCO loop
collects its data (the policy's action plus Gaussian noise of std ``--noise``, clipped to [-1, 1]) on the first
``--goals`` validation goals, in lockstep groups as the harness does, and the scripted expert beside it (no noise). Per
policy it prints the mean step-to-step change of the hand command ||a_t[:3] - a_t-1[:3]||, the share of *jumping*
transitions (a change above ``--jump``; the noise alone gives about 0.25), the share whose gripper opening (obs[3])
changes less than 1e-3, and the saved inverse model's action MSE (x, y, z, grip) on smooth and on jumping transitions.
First it prints the lag itself: the hand's x move per step under +1 for 10 steps, then -1.
The loop's own data came from its earlier policies and random actions and is not kept, so the final policy's rollouts
stand in for it.

    .venv/bin/python perf/idm_identifiability.py --results leaderboard/results/cpu/diffusion-policy-ifo/door-open-v3/seed-0.json \\
        leaderboard/results/cpu/bco/door-open-v3/seed-2.json
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from ifobench.envs import HORIZON, MetaWorldTask, scripted_expert
from ifobench.harness.evaluate import GROUP_SIZE
from ifobench.inverse_dynamics import WithInverseDynamics
from teacher_forced_actions import suite_and_saved_policies  # perf/ is on sys.path when this script runs

GRIPPER = 3


def transitions(act, reset, envs: list[MetaWorldTask], goals: list[int], noise: float,
                rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    """(s, a, s', first) of one lockstep group's episodes, ``a`` the executed (noisy, clipped) action, ``first`` true
    at each episode's first step; episode by episode."""
    obs = np.stack([env.reset(options={"goal": g})[0] for env, g in zip(envs, goals)])
    reset()
    s, a, s_next = [], [], []
    for _ in range(HORIZON):
        action = np.asarray(act(obs), dtype=np.float64)
        action = np.clip(action + noise * rng.standard_normal(action.shape), -1.0, 1.0).astype(np.float32)
        nxt = np.stack([env.step(action[i])[0] for i, env in enumerate(envs)])
        s.append(obs.copy())
        a.append(action)
        s_next.append(nxt)
        obs = nxt
    by_episode = lambda x: np.stack(x, 1).reshape(-1, x[0].shape[-1])  # noqa: E731
    first = np.tile(np.arange(HORIZON) == 0, len(goals))
    return by_episode(s), by_episode(a), by_episode(s_next), first


def lag(task: str, goal_seed: int) -> str:
    """The hand's x displacement (cm) per step under a command of +1 in x for 10 steps, then -1 for 6: how many steps
    a reversed command takes to show in (s, s')."""
    env = MetaWorldTask(task, goal_seed)
    obs = env.reset(options={"goal": 0})[0]
    moves = []
    for x in [1.0] * 10 + [-1.0] * 6:
        nxt = env.step(np.array([x, 0.0, 0.0, 0.0], dtype=np.float32))[0]
        moves.append(f"{x:+.0f}:{100 * (nxt[0] - obs[0]):+.2f}")
        obs = nxt
    return "hand x move per step (command:cm), goal 0: " + " ".join(moves)


def command_change(a: np.ndarray, first: np.ndarray) -> np.ndarray:
    """The hand command's step-to-step change ||a_t[:3] - a_t-1[:3]|| of episode-by-episode transitions, 0 at each
    episode's first step."""
    return np.where(first, 0.0, np.linalg.norm(a[:, :3] - np.roll(a[:, :3], 1, axis=0), axis=1))


def line(name: str, s: np.ndarray, a: np.ndarray, s_next: np.ndarray, first: np.ndarray, inverse_dynamics,
         jump: float) -> str:
    change = command_change(a, first)
    scored = ~first
    jumping = scored & (change > jump)
    grip_still = np.abs(s_next[:, GRIPPER] - s[:, GRIPPER]) < 1e-3
    text = (f"{name:30s} {len(s):6d} {change[scored].mean():8.3f} {100 * jumping.sum() / scored.sum():8.1f}% "
            f"{100 * grip_still.mean():10.1f}%")
    if inverse_dynamics is None:
        return text
    with torch.no_grad():
        label = inverse_dynamics.label(torch.as_tensor(s).float(), torch.as_tensor(s_next).float()).double().numpy()
    error = (label - a) ** 2
    show = lambda mask: " ".join(f"{m:.3f}" for m in error[mask].mean(0)) if mask.any() else "   -"  # noqa: E731
    return text + f"   {error.mean():.4f}   {show(scored & ~jumping)}   {show(jumping)}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", nargs="+", type=Path, required=True, help="bco / diffusion-policy-ifo results")
    parser.add_argument("--suite", default="cpu")
    parser.add_argument("--goals", type=int, default=10, help="validation goals to roll out on")
    parser.add_argument("--noise", type=float, default=0.1, help="the loop's exploration noise (explore_noise)")
    parser.add_argument("--jump", type=float, default=0.5, help="||a_t[:3] - a_t-1[:3]|| above which a transition "
                        "counts as jumping")
    args = parser.parse_args()
    suite, task, loaded = suite_and_saved_policies(args)
    goals = list(range(args.goals))
    groups = [goals[i : i + GROUP_SIZE] for i in range(0, len(goals), GROUP_SIZE)]
    envs = [MetaWorldTask(task, suite.validation_goal_seed) for _ in range(GROUP_SIZE)]
    print(lag(task, suite.validation_goal_seed))
    print(f"{task}, validation goals 0-{args.goals - 1} (goal seed {suite.validation_goal_seed}), {HORIZON} steps; "
          f"jumping = ||a_t[:3] - a_t-1[:3]|| > {args.jump}; first steps of episodes not scored")
    print(f"{'policy':30s} {'n':>6s} {'change':>8s} {'jumping':>9s} {'grip still':>11s}   IDM MSE  smooth: x y z grip"
          f"        jumping: x y z grip")
    expert = scripted_expert(task)
    runs = [("scripted expert (no noise)", lambda obs: [expert.get_action(o) for o in obs], lambda: None, None, 0.0)]
    for record, ref in loaded:
        policy = ref.load()
        if not isinstance(policy, WithInverseDynamics):
            raise SystemExit(f"{record['submission']['name']}: not saved with an inverse dynamics model")
        runs.append((f"{record['submission']['name']} seed {record['seed']}", policy.act, policy.reset,
                     policy.inverse_dynamics, args.noise))
    for name, act, reset, inverse_dynamics, noise in runs:
        rng = np.random.default_rng(0)
        parts = [transitions(act, reset, envs[: len(g)], g, noise, rng) for g in groups]
        s, a, s_next, first = (np.concatenate(p) for p in zip(*parts))
        print(line(name, s, a, s_next, first, inverse_dynamics, args.jump), flush=True)


if __name__ == "__main__":
    main()

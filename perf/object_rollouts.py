"""Where saved policies leave the object: reach, grasp and carry, per episode, on the suite's validation goals or
its demonstrations' goals (never the evaluation goals), beside the scripted expert.

For each committed result given (``--results``) and for the scripted expert, rolls out on the first ``--goals``
goals (``--on``) in lockstep groups as the harness does, and records per episode: success; the first step at which
the hand is within ``--near`` of the object (obs[4:7]: puck, handle or button); the first step at which the object
has moved ``--moved`` from where it started; the gripper's opening (obs[3]) then; the object's distance to the goal
(obs[36:39]) at the start, at the end and at its closest; and the hand's final distances to the object, to the goal
and from where it started. Prints one line per episode and a summary per policy: the phase each failure stopped in
(never reached, reached but never moved the object, moved it but not to the goal).

    .venv/bin/python perf/object_rollouts.py --results leaderboard/results/cpu/diffusion-policy/push-v3/seed-0.json \\
        leaderboard/results/cpu/bc/push-v3/seed-0.json
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ifobench.envs import HORIZON, MetaWorldTask, scripted_expert
from ifobench.harness.evaluate import GROUP_SIZE
from teacher_forced_actions import suite_and_saved_policies  # perf/ is on sys.path when this script runs

HAND, GRIPPER, OBJECT, GOAL = slice(0, 3), 3, slice(4, 7), slice(36, 39)


@dataclass
class Episode:
    goal: int
    success: bool
    reached: int | None
    """first step with the hand within ``near`` of the object"""
    moved: int | None
    """first step with the object ``moved`` from its start"""
    gripper_when_moved: float | None
    object_goal_start: float
    object_goal_end: float
    object_goal_min: float
    hand_object_end: float
    hand_goal_end: float
    hand_travel: float
    """the hand's final distance from where it started"""

    @property
    def phase(self) -> str:
        if self.success:
            return "success"
        if self.reached is None:
            return "never reached the object"
        if self.moved is None:
            return "reached, object never moved"
        return "moved the object, not to the goal"


def run(act, reset, envs: list[MetaWorldTask], goals: list[int], near: float, moved: float) -> list[Episode]:
    """Roll ``goals`` out in lockstep on ``envs`` (one per goal), ``act`` mapping a batch of observations to actions."""
    obs = np.stack([env.reset(options={"goal": g})[0] for env, g in zip(envs, goals)])
    reset()
    start = obs.copy()
    trace = np.empty((HORIZON, len(goals), obs.shape[1]))
    success = np.zeros(len(goals), dtype=bool)
    for t in range(HORIZON):
        actions = np.asarray(act(obs), dtype=np.float32)
        for i, env in enumerate(envs):
            obs[i], _, _, _, info = env.step(actions[i])
            success[i] |= bool(info["success"])
        trace[t] = obs
    episodes = []
    for i, goal in enumerate(goals):
        o = trace[:, i]
        hand_object = np.linalg.norm(o[:, HAND] - o[:, OBJECT], axis=1)
        displaced = np.linalg.norm(o[:, OBJECT] - start[i, OBJECT], axis=1)
        object_goal = np.linalg.norm(o[:, OBJECT] - o[:, GOAL], axis=1)
        first = lambda mask: int(np.argmax(mask)) + 1 if mask.any() else None  # noqa: E731
        moved_at = first(displaced > moved)
        episodes.append(Episode(goal, bool(success[i]), first(hand_object < near), moved_at,
                                None if moved_at is None else float(o[moved_at - 1, GRIPPER]),
                                float(np.linalg.norm(start[i, OBJECT] - start[i, GOAL])), float(object_goal[-1]),
                                float(object_goal.min()), float(hand_object[-1]),
                                float(np.linalg.norm(o[-1, HAND] - o[-1, GOAL])),
                                float(np.linalg.norm(o[-1, HAND] - start[i, HAND]))))
    return episodes


def report(name: str, episodes: list[Episode]) -> None:
    print(f"\n# {name}")
    print(f"{'goal':>4s} {'ok':>2s} {'reached':>7s} {'moved':>5s} {'grip':>5s} {'obj-goal start':>14s} {'end':>6s} "
          f"{'min':>6s} {'hand-obj end':>12s} {'hand-goal end':>13s} {'hand travel':>11s}")
    show = lambda x, f: "-" if x is None else format(x, f)  # noqa: E731
    for e in episodes:
        print(f"{e.goal:4d} {int(e.success):2d} {show(e.reached, '7d'):>7s} {show(e.moved, '5d'):>5s} "
              f"{show(e.gripper_when_moved, '5.2f'):>5s} {e.object_goal_start:14.3f} {e.object_goal_end:6.3f} "
              f"{e.object_goal_min:6.3f} {e.hand_object_end:12.3f} {e.hand_goal_end:13.3f} {e.hand_travel:11.3f}")
    phases = [e.phase for e in episodes]
    print("phases: " + ", ".join(f"{p} {phases.count(p)}" for p in dict.fromkeys(
        ["success", "never reached the object", "reached, object never moved", "moved the object, not to the goal"])))
    reached = [e.reached for e in episodes if e.reached is not None]
    if reached:
        print(f"median step the hand reached the object: {np.median(reached):.0f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", nargs="+", type=Path, required=True, help="committed result JSONs (one task)")
    parser.add_argument("--suite", default="cpu")
    parser.add_argument("--goals", type=int, default=20, help="goals to roll out on")
    parser.add_argument("--on", choices=["validation", "demos"], default="validation",
                        help="the suite's validation goals, or the goals its demonstrations were recorded on")
    parser.add_argument("--near", type=float, default=0.05, help="hand-object distance that counts as reached (m)")
    parser.add_argument("--moved", type=float, default=0.02, help="object displacement that counts as moved (m)")
    args = parser.parse_args()
    suite, task, loaded = suite_and_saved_policies(args)
    goals = list(range(args.goals))
    goal_seed = suite.validation_goal_seed if args.on == "validation" else suite.demos.seed
    print(f"{task}, {args.on} goals 0-{args.goals - 1} (goal seed {goal_seed}); "
          f"reached = hand within {args.near} m of the object, moved = object {args.moved} m from its start")
    expert = scripted_expert(task)
    groups = [goals[i : i + GROUP_SIZE] for i in range(0, len(goals), GROUP_SIZE)]
    runs = {"scripted expert": (lambda obs: [expert.get_action(o) for o in obs], lambda: None)}
    for record, ref in loaded:
        policy = ref.load()
        runs[f"{record['submission']['name']} seed {record['seed']}"] = (policy.act, policy.reset)
    envs = [MetaWorldTask(task, goal_seed) for _ in range(GROUP_SIZE)]
    for name, (act, reset) in runs.items():
        report(name, [e for g in groups for e in run(act, reset, envs[: len(g)], g, args.near, args.moved)])


if __name__ == "__main__":
    main()

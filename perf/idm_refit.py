"""Does the data a BCO loop collects decide how well its inverse model labels the expert? Refits the loop's inverse
model on transitions that saved final policies collect, and scores its labels of the demonstrations by phase.

The loop's own data is not kept, so for each committed ``bco`` or ``diffusion-policy-ifo`` result given
(``--results``, one task) the script replays its collection with the saved final policy standing in for the loop's
policies: the same ``pre_steps`` uniformly random transitions for every policy, then ``--policy-steps`` of the
policy's action plus the loop's Gaussian noise, clipped to [-1, 1], on the suite's validation goals in lockstep groups
(never the evaluation goals). A fresh inverse model, with the loop's settings and one initialisation for every row, is
fitted as the loop fits it: once after the random steps, then once after each further alpha * pre_steps. Each policy's
data is fitted three times: whole; without its jumping transitions (hand command changed by more than ``--jump`` since
the step before), which keeps the states the policy visits and drops the transitions in which Meta-World's lagging
mocap target hides the command (``perf/idm_identifiability.py``); and with as many transitions dropped at random
instead, the control for the smaller dataset. A first row fits the random steps alone (the loop's first labelling).
Every row's labels of the suite's demonstrations are scored against the expert's actions as
``perf/teacher_forced_actions.py`` scores them: MSE per action dimension, and the share of frames whose x, y and z
label has the expert's sign, before the object first moves and after.

    .venv/bin/python perf/idm_refit.py --results leaderboard/results/cpu/diffusion-policy-ifo/door-open-v3/seed-0.json \\
        leaderboard/results/cpu/bco/door-open-v3/seed-2.json
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
from pathlib import Path

import numpy as np
import torch

from idm_identifiability import command_change, transitions  # perf/ is on sys.path when this script runs
from ifobench.envs import MetaWorldTask
from ifobench.harness.evaluate import GROUP_SIZE
from ifobench.inverse_dynamics import BCOLoop, InverseDynamics, WithInverseDynamics
from teacher_forced_actions import frames_by_phase, labels, oracle_demos, phase_lines, suite_and_saved_policies


def collect(act, reset, task: str, goal_seed: int, steps: int, noise: float, seed: int) -> tuple[np.ndarray, ...]:
    """(s, a, s', change) of the first ``steps`` transitions of whole episodes on goals 0, 1, ... of ``goal_seed``
    (cycling through its 50), ``change`` the hand command's step-to-step change ||a_t[:3] - a_t-1[:3]|| (0 at each
    episode's first step)."""
    rng = np.random.default_rng(seed)
    envs = [MetaWorldTask(task, goal_seed) for _ in range(GROUP_SIZE)]
    parts, collected, goal = [], 0, 0
    while collected < steps:
        goals = list(range(goal, goal + GROUP_SIZE))
        s, a, s_next, first = transitions(act, reset, envs, goals, noise, rng)
        parts.append((s, a, s_next, command_change(a, first)))
        collected += len(s)
        goal += GROUP_SIZE
    s, a, s_next, change = (np.concatenate(p)[:steps] for p in zip(*parts))
    return s, a, s_next, change


Fit = tuple[InverseDynamics, torch.Generator]


def fit_on_prefixes(loop: BCOLoop, start: Fit, chunks: list[tuple[np.ndarray, ...]], first: int) -> Fit:
    """A copy of ``start`` (model and minibatch generator) fitted once on each growing prefix ``chunks[:k]`` for k
    from ``first`` to ``len(chunks)``, ``loop.idm_steps`` Adam steps each, as ``BCOLoop.run`` fits after each
    collection."""
    model, generator = copy.deepcopy(start[0]), torch.Generator().set_state(start[1].get_state())
    for k in range(first, len(chunks) + 1):
        s, a, s_next = (torch.as_tensor(np.concatenate(part), dtype=torch.float32) for part in zip(*chunks[:k]))
        model.fit(s, a, s_next, loop.idm_steps, loop.idm_batch_size, loop.idm_learning_rate, generator)
    return model, generator


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", nargs="+", type=Path, required=True, help="bco / diffusion-policy-ifo results")
    parser.add_argument("--suite", default="cpu")
    parser.add_argument("--policy-steps", type=int, default=80_000, help="policy transitions after the random ones "
                        "(the cpu suite's 100k budget less pre_steps)")
    parser.add_argument("--jump", type=float, default=0.5, help="||a_t[:3] - a_t-1[:3]|| above which a transition "
                        "counts as jumping")
    parser.add_argument("--still", type=float, default=0.1, help="expert action below which an axis is not scored")
    args = parser.parse_args()
    suite, task, loaded = suite_and_saved_policies(args)
    names = {f.name for f in dataclasses.fields(BCOLoop)}
    loops = [BCOLoop(**{k: v for k, v in r["submission"]["hyperparameters"].items() if k in names}) for r, _ in loaded]
    if any(other != loops[0] for other in loops):
        raise SystemExit("--results: the results' BCO loops have different settings")
    loop = loops[0]
    demos = oracle_demos(suite, task)
    states, actions = demos.states.double().numpy(), demos.actions.numpy()
    _, has_next, masks = frames_by_phase(demos, early=0)
    masks = {phase: mask for phase, mask in masks.items() if not phase.startswith("first") and mask.any()}
    moving = np.abs(actions[:, :3]) > args.still
    obs_dim, act_dim = states.shape[1], actions.shape[1]
    chunk = int(loop.alpha * loop.pre_steps)

    uniform = np.random.default_rng(1)
    random_part = collect(lambda obs: uniform.uniform(-1.0, 1.0, (len(obs), act_dim)), lambda: None, task,
                          suite.validation_goal_seed, loop.pre_steps, 0.0, seed=0)[:3]
    print(f"{task}: inverse models refitted as the BCO loop fits them ({loop.idm_steps} Adam steps after "
          f"{loop.pre_steps} random steps, then every {chunk} policy steps, {args.policy_steps} in all; validation "
          f"goal seed {suite.validation_goal_seed}); labels of {demos.num_episodes} demonstrations against the "
          f"expert's actions")
    print(f"{'data the model is fitted on':56s} {'phase':24s} {'n':>6s}  MSE x      y      z      grip    mean   share "
          f"with the expert's sign (|a| > {args.still})")

    torch.manual_seed(0)  # one initialisation and one minibatch stream for every row
    fresh = InverseDynamics(obs_dim, act_dim, tuple(loop.idm_hidden)), torch.Generator().manual_seed(0)
    random_only = fit_on_prefixes(loop, fresh, [random_part], first=1)  # the loop's first fit, shared by every row

    def report(name: str, model: InverseDynamics) -> None:
        error = labels(model, states, has_next) - actions
        print("\n".join(phase_lines(f"{name:56s}", error, actions, moving, masks)), flush=True)

    report(f"random only ({loop.pre_steps})", random_only[0])
    for record, ref in loaded:
        policy = ref.load()
        if not isinstance(policy, WithInverseDynamics):
            raise SystemExit(f"{record['submission']['name']}: not saved with an inverse dynamics model")
        *part, change = collect(policy.act, policy.reset, task, suite.validation_goal_seed, args.policy_steps,
                                loop.explore_noise, seed=record["seed"] + 100)
        smooth = change <= args.jump
        as_many = np.zeros_like(smooth)  # as many transitions kept, chosen at random: the control for the smaller data
        as_many[np.random.default_rng(2).permutation(len(smooth))[: smooth.sum()]] = True
        name = f"{record['submission']['name']} seed {record['seed']}"
        for rows, kept in (("whole", np.ones_like(smooth)), (f"{100 * (1 - smooth.mean()):.0f}% jumps dropped", smooth),
                           ("as many dropped at random", as_many)):
            chunks = [random_part] + [tuple(x[i : i + chunk][kept[i : i + chunk]] for x in part)
                                      for i in range(0, args.policy_steps, chunk)]
            report(f"+ {name}, {rows}", fit_on_prefixes(loop, random_only, chunks, first=2)[0])


if __name__ == "__main__":
    main()

"""How much of the agent's action each energy reward sees: NDI's E(s, a) against EBM-IfO's E(s, s').

Both rewards are pre-trained exactly as ``baselines/ndi`` and ``baselines/ebm-ifo`` do (their ``submission.toml``
energy tables) on the suite's demos of the task. Then the scripted expert is rolled out on the suite's validation
goals (never the evaluation goals); every ``--stride`` steps the simulator's state is saved, the expert's action is
replaced by a perturbed one (Gaussian noise of std 0.1 and 0.3, clipped to [-1, 1], and uniform random actions),
one step is taken, and the state is restored before the expert's own step. NDI scores (s, a'); EBM-IfO scores
(s, s'(a')), the next state the perturbed action really produces. Restoring and stepping the expert's action must
reproduce the recorded next state exactly (printed as ``replay error``).

Per reward, and for Meta-World's dense reward of the same steps (the true reward, computed from the next state and
the action, which ``sac-dense`` learns from), it prints, over the steps before the expert's first success and over
all steps: the mean reward of the expert's action (the energies' standardised), its drop under each perturbation,
P(expert's action scores higher), and the drop divided by the reward's spread over the trajectory's states (std of
the expert-action reward across steps): how much one action changes the reward against how much where the robot is
does. SAC improves a policy through Q(s, a), so a reward the action barely moves is a signal it must carry through
many steps of bootstrapping.

    .venv/bin/python perf/energy_action_signal.py --task drawer-open-v3 --goals 3
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import mujoco
import numpy as np
import torch

from ifobench.data import load_demos
from ifobench.envs import HORIZON, MetaWorldTask, scripted_expert
from ifobench.harness.runner import demo_recipe, ensure_demos
from ifobench.harness.submission import load_submission
from ifobench.harness.suite import load_suite
from ifobench.rl.energy import EnergyReward
from ifobench.rl.imitation import expert_trajectories

REPO = Path(__file__).resolve().parents[1]
PERTURBATIONS = ("noise 0.1", "noise 0.3", "uniform")
DRAWS = 4


def energy_reward(submission: str, suite, task: str, cache: Path) -> tuple[EnergyReward, str]:
    """The submission's energy reward, pre-trained on the demos it is given (with actions only for (s, a))."""
    config = load_submission(REPO / "baselines" / submission).make_method().energy_config
    with_actions = config.features == "sa"
    dataset, _ = ensure_demos(demo_recipe(suite, task, with_actions=with_actions), cache)
    reward = EnergyReward(config, expert_trajectories(load_demos(dataset, with_actions=with_actions), with_actions),
                          39, 4, seed=0)
    metrics = reward.pretrain()
    return reward, f"{submission}: E({', '.join(config.features)}'), DSM loss {metrics['dsm_loss']:.3f}"


class Snapshot:
    """The simulator's integration state (physics, controls and the solver's warm start: without the warm start a
    replayed step is up to 6 mm off) and the Meta-World fields a step reads, to step from the same state again."""

    def __init__(self, env: MetaWorldTask):
        e = env._env
        self.env, self.kind = e, mujoco.mjtState.mjSTATE_INTEGRATION
        self.physics = np.empty(mujoco.mj_stateSize(e.model, self.kind))
        mujoco.mj_getState(e.model, e.data, self.physics, self.kind)
        self.fields = {k: np.copy(getattr(e, k)) for k in ("_prev_obs", "_last_stable_obs", "curr_path_length")}

    def restore(self) -> None:
        mujoco.mj_setState(self.env.model, self.env.data, self.physics, self.kind)
        for k, v in self.fields.items():
            setattr(self.env, k, np.copy(v) if k != "curr_path_length" else int(v))


def perturbed(action: np.ndarray, kind: str, rng: np.random.Generator) -> np.ndarray:
    if kind == "uniform":
        return rng.uniform(-1.0, 1.0, action.shape)
    return np.clip(action + rng.normal(0.0, float(kind.split()[1]), action.shape), -1.0, 1.0)


def rollout(env: MetaWorldTask, goal: int, stride: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """The expert's (s, a, s') at every ``stride``-th step with DRAWS perturbed (a', s'(a')) per perturbation."""
    expert = scripted_expert(env.task)
    obs, _ = env.reset(options={"goal": goal})
    rows: dict[str, list] = {k: [] for k in ("s", "a", "s1", "a_p", "s1_p", "dense", "dense_p", "before_success")}
    succeeded, replay_error = False, 0.0
    for t in range(HORIZON):
        action = np.clip(expert.get_action(obs), -1.0, 1.0)
        if t % stride == 0:
            snap = Snapshot(env)
            a_p, s1_p, dense_p = [], [], []
            for kind in PERTURBATIONS:
                for _ in range(DRAWS):
                    a_p.append(perturbed(action, kind, rng))
                    s1, dense = env.step(a_p[-1])[:2]
                    s1_p.append(s1)
                    dense_p.append(dense)
                    snap.restore()
            check = env.step(action)[0]
            snap.restore()
        next_obs, dense, _, _, info = env.step(action)
        if t % stride == 0:
            replay_error = max(replay_error, float(np.abs(check - next_obs).max()))
            for k, v in (("s", obs), ("a", action), ("s1", next_obs), ("a_p", a_p), ("s1_p", s1_p), ("dense", dense),
                         ("dense_p", dense_p), ("before_success", not succeeded)):
                rows[k].append(v)
        succeeded |= bool(info["success"])
        obs = next_obs
    out = {k: np.asarray(v, dtype=np.float32) for k, v in rows.items()}
    out["replay_error"] = np.float32(replay_error)
    return out


def scores(reward: EnergyReward, s: np.ndarray, a: np.ndarray, s1: np.ndarray) -> np.ndarray:
    batch = {"obs": torch.as_tensor(s), "act": torch.as_tensor(a), "next_obs": torch.as_tensor(s1)}
    with torch.no_grad():
        return reward.reward(batch).numpy()


def report(name: str, reward: EnergyReward | None, data: dict[str, np.ndarray]) -> list[str]:
    """The lines of one reward; ``None`` is Meta-World's dense reward of the same steps."""
    n, k = data["a_p"].shape[:2]
    if reward is None:
        expert, moved = data["dense"], data["dense_p"].reshape(n, len(PERTURBATIONS), DRAWS)
    else:
        expert = scores(reward, data["s"], data["a"], data["s1"])
        moved = scores(reward, np.repeat(data["s"], k, 0), data["a_p"].reshape(n * k, -1),
                       data["s1_p"].reshape(n * k, -1)).reshape(n, len(PERTURBATIONS), DRAWS)
    lines = []
    for part, mask in (("before success", data["before_success"] > 0), ("all steps", np.ones(n, bool))):
        spread = expert[mask].std()
        line = (f"  {name:8s} {part:15s} ({mask.sum():4d} steps) expert {expert[mask].mean():6.2f},"
                f" spread {spread:5.2f}:")
        for i, kind in enumerate(PERTURBATIONS):
            drop = expert[mask, None] - moved[mask, i]
            line += (f"  {kind} drop {drop.mean():5.2f} = {drop.mean() / spread:4.2f} spreads,"
                     f" P(expert higher) {(drop > 0).mean():.2f}")
        lines.append(line)
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="drawer-open-v3")
    parser.add_argument("--suite", default="cpu")
    parser.add_argument("--goals", type=int, default=3, help="the first N validation goals")
    parser.add_argument("--stride", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(1)
    suite = load_suite(args.suite)
    with tempfile.TemporaryDirectory() as cache:
        rewards = [energy_reward(name, suite, args.task, Path(cache)) for name in ("ndi", "ebm-ifo")]
    env = MetaWorldTask(args.task, goal_seed=suite.validation_goal_seed)
    rng = np.random.default_rng(0)
    print(f"{args.task}: {'; '.join(line for _, line in rewards)}; validation goals 0-{args.goals - 1}, "
          f"every {args.stride} steps, {DRAWS} draws per perturbation")
    for goal in range(args.goals):
        data = rollout(env, goal, args.stride, rng)
        print(f"goal {goal}: replay error {float(data['replay_error']):.1e}")
        for (reward, _), name in zip(rewards, ("ndi", "ebm-ifo")):
            print("\n".join(report(name, reward, data)))
        print("\n".join(report("dense", None, data)))


if __name__ == "__main__":
    main()

"""Diffusion Policy on LeRobot's DiffusionPolicy: its training windows and per-frame actions, a cell on the oracle
track, an evaluation that is deterministic and survives saving and loading, and a result saved before the policy
moved into the library still loading through the class it names."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from _checks import tiny_suite
from ifobench.data.loader import Demos
from ifobench.diffusion_policy import (DiffusionHarnessPolicy, DiffusionSettings, DiffusionTrainer, frame_actions,
                                      training_windows, warmup_hold_cosine)
from ifobench.harness.check import policy_class
from ifobench.harness.evaluate import PolicyRef, run_group
from ifobench.harness.runner import run_cell
from ifobench.harness.submission import import_submission_module, load_submission
from ifobench.harness.suite import load_suite

REPO = Path(__file__).resolve().parents[1]
FOLDER = REPO / "baselines" / "diffusion-policy"
dp = import_submission_module(FOLDER, "diffusion_policy")


def _demos(lengths: list[int]) -> Demos:
    n = sum(lengths)
    episode = torch.cat([torch.full((k,), i) for i, k in enumerate(lengths)])
    return Demos(states=torch.arange(n, dtype=torch.float32)[:, None].repeat(1, 39), episode_index=episode,
                 tasks=["reach-v3"], episode_task=torch.zeros(len(lengths), dtype=torch.int64), fps=80,
                 actions=torch.zeros(n, 4))


def test_training_windows_follow_lerobots_delta_timestamps():
    """States t-1..t and actions t-1..t+2 (n_obs 2, horizon 4), clamped to the episode, padding flagged."""
    obs_rows, act_rows, pads = training_windows(_demos([3, 2]), n_obs=2, horizon=4)
    assert obs_rows.tolist() == [[0, 0], [0, 1], [1, 2], [3, 3], [3, 4]]
    assert act_rows.tolist() == [[0, 0, 1, 2], [0, 1, 2, 2], [1, 2, 2, 2], [3, 3, 4, 4], [3, 4, 4, 4]]
    assert pads.tolist() == [[False, False, False, False], [False, False, False, True], [False, False, True, True],
                             [False, False, False, True], [False, False, True, True]]


def test_no_window_starts_in_an_episodes_last_drop_n_last_frames():
    """As LeRobot's ``EpisodeAwareSampler`` with ``drop_n_last_frames``: episodes of 5 and 2 frames, 2 dropped."""
    obs_rows, _, _ = training_windows(_demos([5, 2]), n_obs=2, horizon=4, drop_last=2)
    assert obs_rows[:, -1].tolist() == [0, 1, 2, 5]


def test_the_schedule_is_lerobots_cosine_preset_unless_it_holds_its_peak():
    """``hold_until == warmup`` is diffusers' cosine schedule with warm-up (LeRobot's preset), step for step; a
    later ``hold_until`` keeps the peak until then and still ends at 0."""
    from diffusers.optimization import get_scheduler

    optimiser = torch.optim.Adam([torch.nn.Parameter(torch.zeros(1))], lr=1.0)
    preset = get_scheduler("cosine", optimizer=optimiser, num_warmup_steps=50, num_training_steps=1000).lr_lambdas[0]
    assert [warmup_hold_cosine(50, 50, 1000)(k) for k in range(1001)] == [preset(k) for k in range(1001)]
    held = warmup_hold_cosine(50, 600, 1000)
    assert held(25) == 0.5 and held(50) == held(599) == 1.0 and held(800) == pytest.approx(0.5) and held(1000) == 0.0


def test_training_is_not_moved_by_global_random_draws_between_fits():
    """LeRobot draws its diffusion noise from torch's global generator; the trainer keeps that state to itself,
    so a curve evaluation between two fits (here: any global draw) leaves the trained weights as they were."""
    settings = DiffusionSettings(down_dims=[8, 16], diffusion_step_embed_dim=8, horizon=8, n_action_steps=4)
    demos = _demos([20, 20])
    demos = dataclasses.replace(demos, states=torch.randn(40, 39, generator=torch.Generator().manual_seed(0)))

    def trained(draw_between: bool) -> dict[str, torch.Tensor]:
        box = torch.ones(4)
        trainer = DiffusionTrainer(settings, demos, -box, box, 4, 8, seed=0)
        trainer.fit(demos.actions, 2, lambda **_: None)
        if draw_between:
            torch.randn(100)
        trainer.fit(demos.actions, 2, lambda **_: None)
        return trainer.policy.state_dict()

    alone, disturbed = trained(False), trained(True)
    assert all(torch.equal(alone[k], disturbed[k]) for k in alone)


def test_frame_actions_repeat_the_last_transitions_action_at_each_episode_end():
    """Episodes of 3, 1 and 2 frames have transitions 0->1, 1->2 and 4->5: frames 2 and 5 repeat the action before
    them, the one-frame episode gets zeros."""
    demos = _demos([3, 1, 2])
    s, _ = demos.transitions()
    labels = torch.tensor([[1.0], [2.0], [3.0]])
    assert s[:, 0].tolist() == [0.0, 1.0, 4.0]
    assert frame_actions(demos, labels)[:, 0].tolist() == [1.0, 2.0, 2.0, 0.0, 3.0, 3.0]


def test_a_result_saved_before_the_move_loads_through_the_class_it_names():
    """The committed validation cell names ``ifobench_submission.diffusion-policy.diffusion_policy:
    DiffusionHarnessPolicy``; the submission module re-exports the library's class, whose files are unchanged."""
    path = REPO / "validation/results/cpu/diffusion-policy/reach-v3/seed-0.json"
    module, qualname = policy_class(json.loads(path.read_text()), path)
    policy = PolicyRef(module, qualname, str(path.with_suffix(".policy")), str(FOLDER)).load()
    assert type(policy) is DiffusionHarnessPolicy
    assert policy.act(np.zeros((2, 39), np.float32)).shape == (2, 4)


def test_diffusion_policy_runs_a_cell_and_evaluates_the_same_after_loading(tmp_path):
    submission = load_submission(FOLDER)
    assert submission.track == "oracle"
    small = dataclasses.replace(submission, hyperparameters={"gradient_steps": 20, "batch_size": 8})
    (tmp_path / "tiny.toml").write_text(tiny_suite("tiny-dp"))
    record = run_cell(small, load_suite(tmp_path / "tiny.toml"), "reach-v3", 0, results_dir=tmp_path / "res",
                      cache=tmp_path / "cache")
    assert record["env_steps"] == 0 and record["train_metrics"][-1]["step"] == 19
    assert set(record["checkpoint"]["files"]) == {"policy.json", "policy.safetensors"}
    assert record["checkpoint"]["policy_class"] == "ifobench.diffusion_policy:DiffusionHarnessPolicy"
    policy = DiffusionHarnessPolicy.load(tmp_path / "res/tiny-dp/diffusion-policy/reach-v3/seed-0.policy")
    again = DiffusionHarnessPolicy.load(tmp_path / "res/tiny-dp/diffusion-policy/reach-v3/seed-0.policy")
    obs = np.random.default_rng(0).normal(size=(3, 39)).astype(np.float32)
    runs = []
    for p in (policy, again, policy):  # a reset starts the same sampling noise and empty queues again
        p.reset()
        runs.append(np.stack([p.act(obs + 0.01 * t) for t in range(10)]))
    assert runs[0].shape == (10, 3, 4) and runs[0].dtype == np.float32
    assert np.array_equal(runs[0], runs[1]) and np.array_equal(runs[0], runs[2])
    assert not np.array_equal(runs[0][0], runs[0][8])  # a new chunk is planned after n_action_steps = 8
    # planning from given states is the first chunk that acting planned (its queue starts with copies of the state)
    assert np.array_equal(policy.plan(np.repeat(obs[:, None], 2, axis=1)), runs[0][:8].transpose(1, 0, 2))
    assert torch.get_default_dtype() == torch.float32  # acting in float64 leaves the caller's default alone
    (episode,) = run_group(policy, "reach-v3", 2027, [0])
    assert episode.goal == 0


def test_diffusion_policy_refuses_demonstrations_without_actions():
    method = dp.DiffusionPolicyBaseline(gradient_steps=1)
    demos = dataclasses.replace(_demos([3]), actions=None)
    with pytest.raises(ValueError, match="needs the demonstrations' actions"):
        method.train(demos, None, 0, 0, lambda **_: None)

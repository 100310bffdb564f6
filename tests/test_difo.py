"""DIFO's diffusion discriminator on synthetic data, and the submission on its track through the runner."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import torch
from diffusers import DDPMScheduler

from _checks import tiny_suite
from ifobench.harness.runner import run_cell
from ifobench.harness.submission import load_submission
from ifobench.harness.suite import load_suite
from ifobench.rl.diffusion_discriminator import DIFOConfig, DiffusionDiscriminator, cosine_alpha_bar
from test_discriminator import all_rows, filled_replay, gaussian_trajectories

torch.set_num_threads(1)

REPO = Path(__file__).resolve().parents[1]
SMALL = DIFOConfig(hidden=(32, 32, 32), embedding=32, lr=1e-3, batch_size=64, bce_weight=1.0)


def test_the_noise_schedule_is_diffusers_squared_cosine_as_difo_uses_it():
    scheduler = DDPMScheduler(num_train_timesteps=1000, beta_schedule="squaredcos_cap_v2")
    torch.testing.assert_close(cosine_alpha_bar(1000), scheduler.alphas_cumprod, atol=1e-6, rtol=0)


def test_the_diffusion_discriminator_separates_two_gaussians():
    """Expert transitions around +1, agent ones around -1 (3-d states): after training, the expert-conditioned
    model denoises the expert's s' better than the agent one does, and the reward ranks them."""
    expert = gaussian_trajectories(1.0, 4, 50, seed=0)
    replay = filled_replay(gaussian_trajectories(-1.0, 4, 50, seed=1))
    model = DiffusionDiscriminator(SMALL, expert, 3, 2, seed=0)
    g = torch.Generator().manual_seed(0)
    for step in range(300):
        metrics = model.update(replay.sample(64, g), step)
    assert {"disc_loss", "diffusion_loss", "expert_accuracy"} <= set(metrics)
    expert_batch = all_rows(filled_replay(gaussian_trajectories(1.0, 2, 50, seed=2)))
    agent_batch = all_rows(replay)
    with torch.no_grad():
        expert_logit = model.logit(expert_batch["obs"], expert_batch["next_obs"], SMALL.reward_t)
        agent_logit = model.logit(agent_batch["obs"], agent_batch["next_obs"], SMALL.reward_t)
        expert_r, agent_r = model.reward(expert_batch), model.reward(agent_batch)
    assert (expert_logit > 0).float().mean() > 0.9 and (agent_logit < 0).float().mean() > 0.9
    assert expert_r.mean() > agent_r.mean() + 0.5
    assert (model.low <= -1.0).all() and (model.high >= 1.5).all()  # widened from [0, 1] by the batches


def test_difo_runs_a_cell_on_state_only_demos(tmp_path: Path):
    submission = load_submission(REPO / "baselines" / "difo")
    assert submission.track == "ifo"
    small = {"sac": {**submission.hyperparameters["sac"], "hidden": [32, 32], "batch_size": 16,
                     "learning_starts": 500, "buffer_size": 1000, "log_every": 200},
             "discriminator": {**submission.hyperparameters["discriminator"], "hidden": [32, 32, 32], "embedding": 32,
                               "batch_size": 16}}
    (tmp_path / "tiny.toml").write_text(tiny_suite("tiny-difo"))
    record = run_cell(dataclasses.replace(submission, hyperparameters=small), load_suite(tmp_path / "tiny.toml"),
                      "reach-v3", 0, results_dir=tmp_path / "res", cache=tmp_path / "cache")
    assert record["env_steps"] == record["budget"] == 600 and not record["dataset"]["recipe"]["keep_actions"]
    assert {"disc_loss", "diffusion_loss", "critic_loss", "reward"} <= set(record["train_metrics"][-1])


def test_both_labels_in_one_pass_give_each_row_its_own_loss():
    """``label_losses`` draws t and eps for every (row, label) and sends both labels through the network at once;
    each loss equals the network's loss on that row and label alone, with the same draws."""
    model = DiffusionDiscriminator(SMALL, gaussian_trajectories(1.0, 2, 20, seed=0), 3, 2, seed=0)
    s, s_next = torch.randn(10, 3), torch.randn(10, 3)
    draws = torch.Generator().set_state(model.generator.get_state())
    with torch.no_grad():
        loss_0, loss_1 = model.label_losses(s, s_next, (250, 750))
        t = torch.randint(250, 750, (20,), generator=draws)
        eps = torch.randn((20, 3), generator=draws)
        for label, fused in ((0, loss_0), (1, loss_1)):
            for row in range(10):
                k = label * 10 + row
                abar = model.alpha_bar[t[k]]
                x_t = abar.sqrt() * model._normalise(s_next[row]) + (1 - abar).sqrt() * eps[k]
                alone = model.net(x_t[None], t[k][None], torch.tensor([label]), model._normalise(s[row])[None])
                torch.testing.assert_close(fused[row], (alone[0] - eps[k]).square().mean(), rtol=1e-5, atol=1e-6)

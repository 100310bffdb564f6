"""Diffusion Policy from observation: BCO's loop with LeRobot's Diffusion Policy as the learner runs a cell on
state-only demonstrations, spends exactly its budget, trains one policy across the labellings and saves it with the
inverse dynamics model, loadable from the library."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from _checks import tiny_suite
from ifobench.diffusion_policy import DiffusionIfOPolicy
from ifobench.harness.evaluate import PolicyRef
from ifobench.harness.runner import run_cell
from ifobench.harness.submission import load_submission
from ifobench.harness.suite import load_suite
from ifobench.inverse_dynamics import FILES

REPO = Path(__file__).resolve().parents[1]


def test_diffusion_policy_ifo_runs_on_state_only_demonstrations_and_spends_exactly_its_budget(tmp_path):
    submission = load_submission(REPO / "baselines" / "diffusion-policy-ifo")
    assert submission.track == "ifo"
    small = {**submission.hyperparameters, "pre_steps": 300, "idm_steps": 50, "gradient_steps": 7, "batch_size": 8,
             "diffusion": {**submission.hyperparameters["diffusion"], "num_inference_steps": 2}}
    (tmp_path / "tiny.toml").write_text(tiny_suite("tiny-dp-ifo"))
    record = run_cell(dataclasses.replace(submission, hyperparameters=small), load_suite(tmp_path / "tiny.toml"),
                      "reach-v3", 0, results_dir=tmp_path / "res", cache=tmp_path / "cache")
    assert record["dataset"]["recipe"]["keep_actions"] is False
    assert record["env_steps"] == 600  # 300 random, then alpha * 300 = 150 steps of the diffusion policy twice
    iterations = [m for m in record["train_metrics"] if "idm_loss" in m]
    assert [m["transitions"] for m in iterations] == [300, 450, 600]
    losses = [m for m in record["train_metrics"] if "diffusion_loss" in m]
    assert [m["step"] for m in losses] == [0, 6]  # one policy: 7 steps in all (2, 2, 3), logged at the first and last
    assert [m["env_steps"] for m in losses] == [300, 600]
    assert record["checkpoint"]["policy_class"] == "ifobench.diffusion_policy:DiffusionIfOPolicy"
    assert set(record["checkpoint"]["files"]) == {"policy.json", "policy.safetensors", *FILES}
    policy = PolicyRef(*record["checkpoint"]["policy_class"].split(":"), record["checkpoint"]["path"]).load()
    assert isinstance(policy, DiffusionIfOPolicy)
    obs = np.random.default_rng(0).normal(size=(2, 39)).astype(np.float32)
    action = policy.act(obs)
    assert action.shape == (2, 4) and np.all(np.abs(action) <= 1.0)  # inside the action box it was normalised by

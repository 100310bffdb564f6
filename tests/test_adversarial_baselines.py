"""GAIL, GAIfO, AIRL and AMP load as submissions and run one cell through the runner within its budget.

The discriminator losses and reward forms are tested on synthetic data in ``test_discriminator.py``; here only
the wiring: demos to expert trajectories, hyperparameters to configs, the harness log, the budget, the tracks.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import pytest
import torch

from _checks import kill_cli_when, tiny_suite, wrong_permissions
from ifobench.cli import main
from ifobench.data.loader import Demos
from ifobench.harness.errors import ProtocolError
from ifobench.harness.evaluate import run_group
from ifobench.harness.runner import curve_goals, run_cell, run_grid
from ifobench.harness.submission import load_submission
from ifobench.harness.suite import load_suite
from ifobench.rl.imitation import expert_trajectories
from ifobench.rl.sac import SACPolicy

REPO = Path(__file__).resolve().parents[1]
METHODS = {"gail": "oracle", "gaifo": "ifo", "airl": "oracle", "amp": "ifo"}

SUITE = tiny_suite("tiny-adversarial")

SMALL = {
    "sac": {"hidden": [32, 32], "batch_size": 16, "learning_starts": 500, "buffer_size": 1000, "log_every": 200},
    "discriminator": {"hidden": [32, 32]},
}


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("demo-cache")


@pytest.mark.parametrize("name", METHODS)
def test_submission_runs_one_cell_within_budget(tmp_path, cache, name):
    submission = load_submission(REPO / "baselines" / name)
    assert submission.track == METHODS[name]
    small = {table: {**submission.hyperparameters[table], **SMALL[table]} for table in SMALL}
    submission = dataclasses.replace(submission, hyperparameters=small)
    (tmp_path / "tiny.toml").write_text(SUITE)
    suite = load_suite(tmp_path / "tiny.toml")
    record = run_cell(submission, suite, "reach-v3", 0, results_dir=tmp_path / "res", cache=cache)
    assert record["env_steps"] == record["budget"] == 600
    assert [p["env_steps"] for p in record["curve"]] == [600]
    assert len(record["evaluation"]["episodes"]) == 3
    assert {"step", "disc_loss", "critic_loss", "reward"} <= set(record["train_metrics"][-1])
    assert record["checkpoint"]["policy_class"] == "ifobench.rl.sac:SACPolicy"


def test_expert_trajectories_pair_each_state_with_its_successor():
    states = torch.arange(10, dtype=torch.float32)[:, None].repeat(1, 39)
    demos = Demos(states, torch.tensor([0] * 6 + [1] * 4), ["reach-v3"], torch.tensor([0, 0]), 80, torch.ones(10, 4))
    trajectories = expert_trajectories(demos, with_actions=True)
    assert [len(t["obs"]) for t in trajectories] == [6, 4] and [len(t["act"]) for t in trajectories] == [5, 3]
    assert trajectories[1]["obs"][0, 0] == 6
    assert "act" not in expert_trajectories(dataclasses.replace(demos, actions=None), with_actions=False)[0]


def test_paper_fixed_and_unknown_hyperparameters_are_refused():
    submission = load_submission(REPO / "baselines" / "gaifo")
    for bad, message in (({"loss": "lsq"}, "fixed by the method's paper"), ({"nonesuch": 1}, "unknown key")):
        wrong = dataclasses.replace(submission, hyperparameters={"discriminator": bad})
        with pytest.raises(ProtocolError, match=f"field 'hyperparameters'.*{message}"):
            wrong.make_method()


RESUMABLE = """
[hyperparameters.sac]
hidden = [32, 32]
batch_size = 16
learning_starts = 500
buffer_size = 2000
log_every = 250
checkpoint_every = 500

[hyperparameters.discriminator]
hidden = [32, 32]
penalty_on = "interpolate"
"""


def test_a_killed_cell_resumes_mid_training_and_matches_an_uninterrupted_run(tmp_path, cache, capsys):
    folder = tmp_path / "gaifo"
    shutil.copytree(REPO / "baselines" / "gaifo", folder)
    header = (folder / "submission.toml").read_text().split("[hyperparameters")[0]
    (folder / "submission.toml").write_text(header + RESUMABLE)
    suite_file = tmp_path / "tiny.toml"
    suite_file.write_text(SUITE.replace("budget = 600", "budget = 1500").replace("checkpoints = 1", "checkpoints = 3"))
    results = tmp_path / "res"
    state = results / "tiny-adversarial/gaifo/reach-v3/.seed-0.policy.partial/state/harness.json"

    def saved_1000_steps() -> bool:
        try:
            return json.loads(state.read_text())["envs"]["used"] >= 1000
        except (OSError, ValueError):
            return False

    kill_cli_when(["bench", "run", str(folder), "--suite", str(suite_file), "--results", str(results),
                   "--cache", str(cache)], saved_1000_steps)
    assert not (results / "tiny-adversarial/gaifo/reach-v3/seed-0.json").exists()
    assert main(["bench", "status", str(folder), "--suite", str(suite_file), "--results", str(results)]) == 0
    assert "seed 0: stale lock of a killed run removed, trained 1000/1500" in capsys.readouterr().out
    assert main(["bench", "status", str(folder), "--suite", str(suite_file), "--results", str(results)]) == 0
    assert "seed 0: trained 1000/1500" in capsys.readouterr().out  # the stale lock is gone

    (resumed,) = run_grid(folder, str(suite_file), results_dir=results, cache=cache, progress=False)
    straight = run_cell(load_submission(folder), load_suite(suite_file), "reach-v3", 0,
                        results_dir=tmp_path / "straight", cache=cache)
    assert [s["from_env_steps"] for s in resumed["resumed"]] == [1000] and straight["resumed"] == []
    assert resumed["env_steps"] == straight["env_steps"] == 1500
    assert resumed["curve"] == straight["curve"] and [p["env_steps"] for p in resumed["curve"]] == [500, 1000, 1500]
    assert resumed["evaluation"]["episodes"] == straight["evaluation"]["episodes"]
    final = SACPolicy.load(results / "tiny-adversarial/gaifo/reach-v3/seed-0.policy")
    (episode,) = run_group(final, "reach-v3", load_suite(suite_file).evaluation.goal_seed, curve_goals(1))
    assert resumed["curve"][-1]["mean_return"] == episode.episode_return  # the last curve point is the final policy
    assert resumed["checkpoint"]["files"] == straight["checkpoint"]["files"]
    assert not list(results.rglob("*.partial*"))
    assert wrong_permissions(results) == {} and wrong_permissions(tmp_path / "straight") == {}

"""``datasets export-lerobot``: an oracle dataset in LeRobot's own Meta-World layout, with its own provenance, read
back into ours bit for bit; and (slow) LeRobot's own training CLI refusing our layout and training on the export."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from ifobench.converters.hub import HubRecipe, convert_hub
from ifobench.converters.lerobot_layout import export_lerobot
from ifobench.data import provenance
from ifobench.data.errors import DatasetError
from ifobench.data.loader import load_demos
from ifobench.data.verify import summary, verify


def test_export_splits_the_state_as_lerobots_metaworld_datasets_do_and_reads_back_bit_for_bit(scripted_dataset, tmp_path):
    out = export_lerobot(scripted_dataset, tmp_path / "lerobot")
    assert verify(out) == []
    features = summary(out)["features"]
    assert features["observation.state"]["shape"] == [4] and features["observation.environment_state"]["shape"] == [39]
    assert {"action", "next.reward", "next.success"} <= set(features)
    source = provenance.read(out)["source"]
    assert source["kind"] == "lerobot-layout"
    assert source["from_sha256"] == provenance.sha256_file(scripted_dataset / provenance.PROVENANCE_PATH)
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    frame = LeRobotDataset("local/lerobot", root=out)[0]
    assert torch.equal(frame["observation.state"], frame["observation.environment_state"][:4])
    back = convert_hub(HubRecipe(str(out), keep_actions=True), tmp_path / "back", progress=False)
    ours, again = load_demos(scripted_dataset, with_actions=True), load_demos(back, with_actions=True)
    assert torch.equal(ours.states, again.states) and torch.equal(ours.actions, again.actions)
    assert torch.equal(ours.episode_index, again.episode_index) and ours.tasks == again.tasks


def test_export_refuses_a_dataset_without_actions(state_only_dataset, tmp_path):
    with pytest.raises(DatasetError, match="no 'action' column"):
        export_lerobot(state_only_dataset, tmp_path / "lerobot")
    assert not (tmp_path / "lerobot").exists()


def _lerobot_train(dataset: Path, out: Path) -> subprocess.CompletedProcess:
    """Three steps of ``lerobot-train --policy.type=diffusion`` on CPU, offline, without wandb, checkpoints or eval
    (a small U-Net: the dataset, not the model size, is under test)."""
    command = [str(Path(sys.executable).parent / "lerobot-train"), "--dataset.repo_id=local/demos",
               f"--dataset.root={dataset}", "--policy.type=diffusion", "--policy.device=cpu", "--policy.push_to_hub=false",
               "--policy.down_dims=[32,64,128]", "--steps=3", "--batch_size=4", "--num_workers=0", "--log_freq=1",
               "--save_checkpoint=false", "--eval_freq=0", "--wandb.enable=false", f"--output_dir={out}"]
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "WANDB_MODE": "disabled", "OMP_NUM_THREADS": "1"}
    return subprocess.run(command, capture_output=True, text=True, env=env, timeout=600)


@pytest.mark.slow
def test_lerobot_train_refuses_our_layout_and_trains_on_the_export(scripted_dataset, tmp_path):
    refused = _lerobot_train(scripted_dataset, tmp_path / "refused")
    assert refused.returncode != 0
    assert "You must provide at least one image or the environment state" in refused.stderr + refused.stdout
    trained = _lerobot_train(export_lerobot(scripted_dataset, tmp_path / "lerobot"), tmp_path / "trained")
    assert trained.returncode == 0, trained.stderr[-2000:]
    log = trained.stderr + trained.stdout
    assert "step:3 " in log and "End of training" in log

"""The scripted converter writes LeRobot v3.0 datasets that LeRobot itself reads back frame for frame."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from _checks import wrong_permissions
from ifobench.cli import main
from ifobench.converters.scripted import ScriptedRecipe, convert_scripted, rollout
from ifobench.data.verify import verify


def _lerobot(root: Path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset(f"local/{root.name}", root=root)


def test_lerobot_reads_what_the_converter_recorded(scripted_dataset):
    ds = _lerobot(scripted_dataset)
    assert ds.num_episodes == 4 and len(ds) == 4 * 500
    assert {"observation.state", "action", "next.reward", "next.success"} <= set(ds.features)
    episode = 0
    for task in ("reach-v3", "push-v3"):
        for e in range(2):
            recorded = rollout(task, e, seed=0, action_noise=0.0)
            start = episode * 500
            for t in (0, 1, 137, 499):
                item = ds[start + t]
                assert item["task"] == task
                assert int(item["frame_index"]) == t and int(item["episode_index"]) == episode
                np.testing.assert_array_equal(item["observation.state"].numpy(), recorded.states[t])
                np.testing.assert_array_equal(item["action"].numpy(), recorded.actions[t])
                assert float(item["next.reward"]) == pytest.approx(float(recorded.rewards[t]))
                assert bool(item["next.success"]) == bool(recorded.success[t])
            episode += 1


def test_state_only_dataset_has_no_action_column(state_only_dataset):
    ds = _lerobot(state_only_dataset)
    assert "action" not in ds.features and "next.reward" not in ds.features
    data_file = next((state_only_dataset / "data").rglob("*.parquet"))
    assert "action" not in pq.read_schema(data_file).names
    assert verify(state_only_dataset) == []
    assert wrong_permissions(state_only_dataset) == {}


def test_provenance_records_goals_and_expert_success(scripted_dataset):
    import json

    record = json.loads((scripted_dataset / "meta" / "ifobench.json").read_text())
    source = record["source"]
    assert source["episode_goals"] == {"reach-v3": [0, 1], "push-v3": [0, 1]}
    assert source["expert_success_rate"] == {"reach-v3": 1.0, "push-v3": 1.0}
    assert set(record["files"]) >= {"meta/info.json", "data/chunk-000/file-000.parquet"}


def test_mt10_expert_success_is_recorded_and_high(tmp_path):
    """5 episodes per MT10 task. Meta-World's door-open expert fails goal 2 of demo seed 0 (measured with mujoco
    3.3.0; seeds 1 and 2 also have one miss each among their first 5 goals, seed 3 none), so per task the bound
    is 4/5 and overall 49/50."""
    import json

    out = convert_scripted(ScriptedRecipe(tasks=("mt10",), episodes=5), tmp_path / "mt10", workers=2, progress=False)
    source = json.loads((out / "meta" / "ifobench.json").read_text())["source"]
    rates = source["expert_success_rate"]
    assert len(rates) == 10
    assert all(rate >= 0.8 for rate in rates.values()), rates
    assert sum(rates.values()) / 10 >= 0.98, rates
    assert sum(source["dropped_failures"].values()) == round(50 * (1 - sum(rates.values()) / 10))


def _data_bytes(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_workers_and_reruns_give_byte_identical_files(tmp_path):
    recipe = ScriptedRecipe(tasks=("reach-v3", "drawer-close-v3"), episodes=3, action_noise=0.1)
    one = _data_bytes(convert_scripted(recipe, tmp_path / "w1", workers=1, progress=False))
    two = _data_bytes(convert_scripted(recipe, tmp_path / "w2", workers=2, progress=False))
    again = _data_bytes(convert_scripted(recipe, tmp_path / "w1b", workers=1, progress=False))
    assert one.keys() == two.keys() == again.keys()
    for name in one:
        assert one[name] == two[name] == again[name], name


@pytest.mark.parametrize(
    "args, message",
    [
        (["--tasks", "reach-v9", "--episodes", "2"], "unknown task 'reach-v9'"),
        (["--tasks", "reach-v3", "--episodes", "2", "--seed", "2027"], "evaluation goal seed"),
    ],
)
def test_bad_arguments_give_one_line_and_write_nothing(tmp_path, capsys, args, message):
    out = tmp_path / "out"
    code = main(["datasets", "convert", "scripted", *args, "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code != 0 and len(err) == 1 and message in err[0]
    assert list(tmp_path.iterdir()) == []


def test_existing_non_empty_out_is_refused(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    code = main(["datasets", "convert", "scripted", "--tasks", "reach-v3", "--episodes", "1", "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code != 0 and len(err) == 1 and str(out) in err[0] and "not empty" in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"] and (out / "keep.txt").read_text() == "mine"


def test_interrupted_conversion_leaves_nothing(tmp_path):
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "ifobench.cli", "datasets", "convert", "scripted", "--tasks", "mt10",
           "--episodes", "5", "--out", str(out)]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.time() + 120
    while time.time() < deadline and not any(tmp_path.glob(".out.partial-*/data")):
        time.sleep(0.2)
    assert proc.poll() is None, proc.stderr.read()
    proc.send_signal(signal.SIGTERM)  # SIGINT is ignored by processes started in the background by a shell
    proc.wait(timeout=60)
    assert proc.returncode != 0
    assert list(tmp_path.iterdir()) == []

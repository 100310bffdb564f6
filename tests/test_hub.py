"""Hub converter: a small local dataset with lerobot/metaworld_mt50's schema (plus a camera stored as video, as
other LeRobot datasets do), served by a hub on 127.0.0.1."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import datasets
import numpy as np
import pytest

from _checks import assert_refused, assert_sound
from _servers import hub_handler, serve
from ifobench.cli import main
from ifobench.data.loader import load_demos

REPO_ID = "lerobot/metaworld_mt50"
EPISODES, FRAMES = 3, 12
TASKS = ("Reach the goal", "Push the puck to the goal")
IMAGE, VIDEO = "observation.image", "observation.images.corner"
IMAGE_SHAPE, VIDEO_SHAPE = (16, 16, 3), (32, 48, 3)


def environment_state(episode: int, frame: int) -> np.ndarray:
    return (np.arange(39) * 0.01 + episode + frame * 0.001).astype(np.float32)


def picture(episode: int, frame: int, shape: tuple[int, int, int]) -> np.ndarray:
    """A flat colour that tells frames apart (20 levels of red per frame) and survives lossy video coding."""
    return np.broadcast_to(np.array([10 + 20 * frame, 30 + 60 * episode, 128], np.uint8), shape).copy()


@pytest.fixture(scope="module")
def mt50_like(tmp_path_factory) -> Path:
    """Built with LeRobot's own writer: the schema of lerobot/metaworld_mt50 (images embedded in the parquet
    files), plus a video feature that LeRobot encodes with PyAV into ``videos/``; tiny."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = tmp_path_factory.mktemp("hub") / "metaworld_mt50"
    vector = lambda n: {"dtype": "float32", "shape": (n,), "names": None}  # noqa: E731
    features = {
        "observation.state": vector(4),
        "observation.environment_state": vector(39),
        "action": vector(4),
        "next.reward": {"dtype": "float32", "shape": (1,), "names": None},
        "next.success": {"dtype": "bool", "shape": (1,), "names": None},
        IMAGE: {"dtype": "image", "shape": IMAGE_SHAPE, "names": ["height", "width", "channels"]},
        VIDEO: {"dtype": "video", "shape": VIDEO_SHAPE, "names": ["height", "width", "channels"]},
    }
    dataset = LeRobotDataset.create(REPO_ID, fps=80, features=features, root=root, use_videos=True)
    rng = np.random.default_rng(0)
    # LeRobot 0.4.4 hands (1,)-shaped floats to datasets' Value.encode_example, whose float() of a 1-element
    # array NumPy 2.4 refuses; unwrap them for this fixture only
    patch = pytest.MonkeyPatch()
    encode = datasets.features.Value.encode_example
    patch.setattr(datasets.features.Value, "encode_example",
                  lambda self, v: encode(self, v.item() if isinstance(v, np.ndarray) and v.size == 1 else v))
    for episode in range(EPISODES):
        for frame in range(FRAMES):
            dataset.add_frame({
                "observation.state": environment_state(episode, frame)[:4],
                "observation.environment_state": environment_state(episode, frame),
                "action": rng.uniform(-25, 25, 4).astype(np.float32),
                "next.reward": np.array([frame / 10], np.float32),
                "next.success": np.array([frame == FRAMES - 1]),
                IMAGE: picture(episode, frame, IMAGE_SHAPE),
                VIDEO: picture(episode, frame, VIDEO_SHAPE),
                "task": TASKS[episode % 2],
            })
        dataset.save_episode()
    dataset.finalize()
    patch.undo()
    return root


@pytest.fixture
def hub(mt50_like, monkeypatch, tmp_path):
    """A hub on 127.0.0.1 serving the fixture; yields (endpoint, list of file paths downloaded)."""
    import huggingface_hub.constants
    import huggingface_hub.utils

    monkeypatch.setattr(huggingface_hub.constants, "HF_HUB_OFFLINE", False)
    huggingface_hub.utils.reset_sessions()  # a session made while offline (an earlier test) refuses every request
    requested: list[str] = []
    with serve(hub_handler(REPO_ID, mt50_like, requested)) as endpoint:
        yield endpoint, requested


def test_hub_download_keeps_environment_state(hub, mt50_like, tmp_path):
    endpoint, requested = hub
    out = tmp_path / "ds"
    assert main(["datasets", "convert", "hub", REPO_ID, "--out", str(out), "--endpoint", endpoint,
                 "--cache-dir", str(tmp_path / "cache")]) == 0
    assert requested and all(p.startswith(("meta/", "data/")) for p in requested)
    dataset = assert_sound(out)
    assert dataset.meta.fps == 80 and dataset.meta.total_episodes == EPISODES
    assert set(dataset.meta.features) >= {"observation.state", "next.success"}
    assert not {"action", IMAGE, VIDEO, "observation.environment_state"} & set(dataset.meta.features)
    demos = load_demos(out)
    assert demos.states.shape == (EPISODES * FRAMES, 39)
    assert np.allclose(demos.states[FRAMES + 2].numpy(), environment_state(1, 2))
    assert demos.tasks == [TASKS[0], TASKS[1]]
    assert json.loads((out / "meta/ifobench.json").read_text())["source"]["state_from"] == "observation.environment_state"


def test_local_copy_with_actions_and_rewards(mt50_like, tmp_path):
    out = tmp_path / "ds"
    assert main(["datasets", "convert", "hub", str(mt50_like), "--out", str(out), "--keep-actions", "--keep-rewards"]) == 0
    dataset = assert_sound(out)
    assert dataset.meta.features["action"]["shape"] in ((4,), [4])
    item = dataset[FRAMES - 1]
    assert bool(item["next.success"]) and abs(float(item["next.reward"]) - (FRAMES - 1) / 10) < 1e-6


def test_keep_images_fetches_videos_and_keeps_both_as_video(hub, mt50_like, tmp_path):
    endpoint, requested = hub
    out = tmp_path / "ds"
    assert main(["datasets", "convert", "hub", REPO_ID, "--out", str(out), "--keep-images", "--endpoint", endpoint,
                 "--cache-dir", str(tmp_path / "cache")]) == 0
    assert any(p.startswith(f"videos/{VIDEO}/") for p in requested)
    dataset = assert_sound(out, video_backend="pyav")
    assert {k: dataset.meta.features[k]["dtype"] for k in (IMAGE, VIDEO)} == {IMAGE: "video", VIDEO: "video"}
    assert json.loads((out / "meta/ifobench.json").read_text())["source"]["images_from"] == {IMAGE: "image", VIDEO: "video"}
    errors = {IMAGE: [], VIDEO: []}
    for index in (0, FRAMES - 1, FRAMES + 5, 3 * FRAMES - 1):
        episode, frame = divmod(index, FRAMES)
        item = dataset[index]
        for key, shape in ((IMAGE, IMAGE_SHAPE), (VIDEO, VIDEO_SHAPE)):
            got = item[key].permute(1, 2, 0).numpy() * 255
            assert got.shape == shape
            errors[key].append(np.abs(got - picture(episode, frame, shape)).mean())
    print({k: f"{max(v):.2f} levels" for k, v in errors.items()})
    # the next frame is 20 levels of red away; two round trips through 8-bit YUV 4:2:0 cost about 3 levels
    assert max(max(v) for v in errors.values()) < 8


def test_missing_feature_is_refused(mt50_like, tmp_path, capsys):
    out = tmp_path / "ds"
    assert_refused(["datasets", "convert", "hub", str(mt50_like), "--out", str(out), "--state-key", "observation.joints"],
                   out, capsys, str(mt50_like / "meta" / "info.json"), "no feature 'observation.joints'")


def test_keep_images_without_the_videos_is_refused(mt50_like, tmp_path, capsys):
    copy = shutil.copytree(mt50_like, tmp_path / "no_videos", ignore=shutil.ignore_patterns("videos"))
    out = tmp_path / "ds"
    assert_refused(["datasets", "convert", "hub", str(copy), "--out", str(out), "--keep-images"], out, capsys,
                   str(copy / "videos" / VIDEO / "chunk-000" / "file-000.mp4"), "video file missing")


def _flip_bytes(path: Path, at: int) -> None:
    data = bytearray(path.read_bytes())
    data[at : at + 16] = bytes(b ^ 0xFF for b in data[at : at + 16])
    path.write_bytes(bytes(data))


def test_a_source_with_flipped_bytes_is_refused(mt50_like, tmp_path, capsys):
    """Without checksums of its own, a source is read in full: flipped bytes in its parquet metadata are found (in
    an image column that is not converted they cannot be, which is why an ifobench source's sha256 are checked)."""
    copy = shutil.copytree(mt50_like, tmp_path / "flipped")
    data = next((copy / "data").rglob("*.parquet"))
    _flip_bytes(data, data.stat().st_size - 40)
    out = tmp_path / "ds"
    assert_refused(["datasets", "convert", "hub", str(copy), "--out", str(out)], out, capsys, str(data),
                   "source dataset refused: unreadable parquet file")


def test_a_source_whose_info_miscounts_its_frames_is_refused(mt50_like, tmp_path, capsys):
    copy = shutil.copytree(mt50_like, tmp_path / "miscounted")
    info_path = copy / "meta" / "info.json"
    info = json.loads(info_path.read_text())
    info["total_frames"] = 5
    info_path.write_text(json.dumps(info))
    out = tmp_path / "ds"
    assert_refused(["datasets", "convert", "hub", str(copy), "--out", str(out)], out, capsys, str(info_path),
                   f"source dataset refused: total_frames 5 but {EPISODES * FRAMES} frames in data files")


def test_an_ifobench_source_is_checked_against_its_own_checksums(mt50_like, tmp_path, capsys):
    ours = tmp_path / "ours"
    assert main(["datasets", "convert", "hub", str(mt50_like), "--out", str(ours), "--keep-actions"]) == 0
    data = next((ours / "data").rglob("*.parquet"))
    assert main(["datasets", "convert", "hub", str(ours), "--out", str(tmp_path / "again"),
                 "--state-key", "observation.state"]) == 0
    _flip_bytes(data, data.stat().st_size // 2)
    out = tmp_path / "ds"
    assert_refused(["datasets", "convert", "hub", str(ours), "--out", str(out), "--state-key", "observation.state"],
                   out, capsys, str(data), "source dataset refused")


@pytest.mark.parametrize("info, message", [
    ([1, 2, 3], "must be a JSON object, got list"),
    ({"codebase_version": "v3.0", "features": None}, "field 'features' must be an object, got NoneType"),
    ({"codebase_version": "v3.0", "features": {"x": 3}}, "field 'features.x' must be an object"),
])
def test_an_info_json_of_the_wrong_shape_gets_one_line(mt50_like, tmp_path, capsys, info, message):
    copy = shutil.copytree(mt50_like, tmp_path / "odd")
    (copy / "meta" / "info.json").write_text(json.dumps(info))
    out = tmp_path / "ds"
    assert_refused(["datasets", "convert", "hub", str(copy), "--out", str(out)], out, capsys,
                   str(copy / "meta" / "info.json"), message)
    for command in ("verify", "info"):
        assert main(["datasets", command, str(copy)]) != 0
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err


def test_revision_with_a_local_copy_is_refused(mt50_like, tmp_path, capsys):
    out = tmp_path / "ds"
    assert_refused(["datasets", "convert", "hub", str(mt50_like), "--out", str(out), "--revision", "v1"], out, capsys,
                   str(mt50_like), "--revision selects a hub revision; this is a local copy")

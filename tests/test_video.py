"""Video converter: markers rendered at known poses through a known camera are recovered as states."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from _checks import assert_refused, assert_sound
from _markers import CAMERA_MATRIX, DISTORTION, render, write_video
from ifobench.cli import main

VIDEO_FPS, DATASET_FPS, SECONDS = 30, 20, 2.0
LENGTH = 0.06
# markers are about 28 px wide in a 160x120 H.264 video, 0.35 m away: per-frame corner noise of a few tenths of a
# pixel gives up to about 1 cm of depth error and a few degrees of rotation error; the mean error is much smaller
POSITION_TOL_M, MEAN_POSITION_TOL_M = 0.015, 0.004
ANGLE_TOL_RAD, MEAN_ANGLE_TOL_RAD = np.radians(8.0), np.radians(4.0)
# the world marker lies flat at the origin; the camera looks down at it, tilted 0.4 rad, 0.35 m away
CAMERA_R = Rotation.from_euler("x", np.pi) * Rotation.from_euler("x", 0.4)
CAMERA_T = np.array([0.0, 0.0, 0.35])


def truth(t: np.ndarray) -> np.ndarray:
    """World-frame state at times ``t``: hand (marker 3) xyz, object (marker 7) xyz and quaternion xyzw."""
    hand = np.stack([-0.07 + 0.03 * np.sin(2 * t), 0.075 + 0 * t, 0.02 + 0.01 * np.cos(3 * t)], axis=1)
    obj = np.stack([0.09 + 0 * t, -0.03 + 0.02 * np.sin(2.5 * t), 0.01 + 0 * t], axis=1)
    quat = Rotation.from_euler("zx", np.stack([0.5 * np.sin(1.5 * t), 0.2 + 0 * t], axis=1)).as_quat()
    return np.concatenate([hand, obj, quat], axis=1)


def camera_pose(position: np.ndarray, rotation: Rotation) -> tuple[np.ndarray, np.ndarray, float]:
    return (CAMERA_R * rotation).as_rotvec(), CAMERA_R.apply(position) + CAMERA_T, LENGTH


def make_video(path: Path, hide: dict[int, range] | None = None, codec: str = "libx264") -> Path:
    """Render the trajectory; ``hide`` maps a marker to the frame numbers where it is not drawn."""
    frames = []
    for i, state in enumerate(truth(np.arange(int(SECONDS * VIDEO_FPS)) / VIDEO_FPS)):
        poses = {
            0: camera_pose(np.zeros(3), Rotation.identity()),
            3: camera_pose(state[0:3], Rotation.identity()),
            7: camera_pose(state[3:6], Rotation.from_quat(state[6:10])),
        }
        for marker, frames_hidden in (hide or {}).items():
            if i in frames_hidden:
                poses.pop(marker)
        frames.append(render(poses, seed=i))
    return write_video(path, frames, VIDEO_FPS, codec)


def write_config(path: Path, markers: tuple[int, int] = (3, 7), **extra) -> Path:
    lines = [
        f"fps = {DATASET_FPS}",
        'task = "push the block"',
        'dictionary = "DICT_4X4_50"',
        *[f"{k} = {v!r}".replace("'", '"').replace("True", "true").replace("False", "false") for k, v in extra.items()],
        "[camera]",
        f"matrix = {CAMERA_MATRIX.tolist()}",
        f"distortion = {DISTORTION.tolist()}",
        "[world]",
        f"marker = 0\nlength = {LENGTH}",
        *[f'[[state]]\nmarker = {m}\nfield = "{f}"\nlength = {LENGTH}' for m, f in
          ((markers[0], "position"), (markers[1], "position"), (markers[1], "quaternion"))],
    ]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture(scope="module")
def clean_video(tmp_path_factory) -> Path:
    return make_video(tmp_path_factory.mktemp("video") / "demo.mp4")


def assert_recovered(dataset_root: Path, frames: int | None = None) -> None:
    """The first ``frames`` states (all by default) match the known trajectory within the stated tolerances."""
    from ifobench.data.loader import load_demos

    states = load_demos(dataset_root).states.numpy()[:frames]
    expected = truth(np.arange(len(states)) / DATASET_FPS)
    position = np.abs(states[:, :6] - expected[:, :6])
    angle = (Rotation.from_quat(states[:, 6:]).inv() * Rotation.from_quat(expected[:, 6:])).magnitude()
    print(f"position error max {position.max() * 1000:.1f} mm, mean {position.mean() * 1000:.1f} mm; "
          f"angle error max {np.degrees(angle.max()):.2f} deg, mean {np.degrees(angle.mean()):.2f} deg")
    assert position.max() < POSITION_TOL_M and position.mean() < MEAN_POSITION_TOL_M
    assert angle.max() < ANGLE_TOL_RAD and angle.mean() < MEAN_ANGLE_TOL_RAD


def test_round_trip_recovers_known_trajectory(clean_video, tmp_path, capsys):
    out = tmp_path / "ds"
    assert main(["datasets", "convert", "video", str(clean_video), "--config", str(write_config(tmp_path / "c.toml")),
                 "--out", str(out)]) == 0
    assert "1 episode(s), long gaps none" in capsys.readouterr().out
    dataset = assert_sound(out)
    assert dataset.meta.fps == DATASET_FPS
    assert dataset.meta.total_frames == int((SECONDS - 1 / VIDEO_FPS) * DATASET_FPS) + 1
    assert_recovered(out)
    assert dataset[len(dataset) - 1]["next.success"]


def test_short_gap_is_interpolated_long_gap_splits(tmp_path, capsys):
    video = make_video(tmp_path / "gaps.mp4", hide={7: range(10, 14), 3: range(30, 45)})
    out = tmp_path / "ds"
    assert main(["datasets", "convert", "video", str(video), "--config", str(write_config(tmp_path / "c.toml")),
                 "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "2 episode(s), long gaps 0.95-1.50s" in printed
    assert assert_sound(out).meta.total_episodes == 2
    assert_recovered(out, frames=19)  # the first episode starts at 0 and bridges the short gap of marker 7


def test_long_gap_can_drop_the_video(clean_video, tmp_path, capsys):
    video = make_video(tmp_path / "gaps.mp4", hide={3: range(30, 45)})
    config = write_config(tmp_path / "c.toml", on_long_gap="drop")
    out = tmp_path / "ds"
    assert main(["datasets", "convert", "video", str(video), str(clean_video), "--config", str(config),
                 "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "gaps.mp4: 0 episode(s)" in printed and "dropped 2 segment(s)" in printed
    assert assert_sound(out).meta.total_episodes == 1


def test_keeps_frames_as_lerobot_video(clean_video, tmp_path):
    out = tmp_path / "ds"
    config = write_config(tmp_path / "c.toml", keep_video=True)
    assert main(["datasets", "convert", "video", str(clean_video), "--config", str(config), "--out", str(out)]) == 0
    dataset = assert_sound(out, video_backend="pyav")
    frame = dataset[5]["observation.image"]
    assert tuple(frame.shape) == (3, 120, 160) and 0.2 < float(frame.mean()) < 0.8


def test_bad_videos_are_refused(clean_video, tmp_path, capsys):
    config = str(write_config(tmp_path / "c.toml"))
    out = tmp_path / "ds"
    text = tmp_path / "notes.mp4"
    text.write_text("this is not a video\n")
    assert_refused(["datasets", "convert", "video", str(text), "--config", config, "--out", str(out)],
                   out, capsys, str(text), "not a readable video")
    truncated = tmp_path / "truncated.mp4"
    truncated.write_bytes(clean_video.read_bytes()[: clean_video.stat().st_size // 2])
    assert_refused(["datasets", "convert", "video", str(clean_video), str(truncated), "--config", config, "--out", str(out)],
                   out, capsys, str(truncated))
    never = str(write_config(tmp_path / "never.toml", markers=(3, 9)))
    assert_refused(["datasets", "convert", "video", str(clean_video), "--config", never, "--out", str(out)],
                   out, capsys, str(clean_video), "marker 9", "never detected")


def test_bad_config_names_file_and_field(clean_video, tmp_path, capsys):
    config = write_config(tmp_path / "c.toml")
    config.write_text(config.read_text().replace("fps = 20", 'fps = "fast"'))
    out = tmp_path / "ds"
    assert_refused(["datasets", "convert", "video", str(clean_video), "--config", str(config), "--out", str(out)],
                   out, capsys, str(config), "field 'fps'")


def _camera_files(folder: Path) -> dict[str, Path]:
    """The test camera as plain JSON (K, D), OpenCV's FileStorage YAML, and ROS's camera_info YAML."""
    import cv2

    files = {"json": folder / "cam.json", "opencv": folder / "cam_cv.yaml", "ros": folder / "cam_ros.yaml"}
    files["json"].write_text(json.dumps({"K": CAMERA_MATRIX.tolist(), "D": DISTORTION.tolist()}))
    storage = cv2.FileStorage(str(files["opencv"]), cv2.FILE_STORAGE_WRITE)
    storage.write("camera_matrix", CAMERA_MATRIX)
    storage.write("distortion_coefficients", DISTORTION.reshape(1, -1))
    storage.release()
    files["ros"].write_text(
        "image_width: 320\nimage_height: 240\ncamera_name: test\n"
        f"camera_matrix:\n  rows: 3\n  cols: 3\n  data: {CAMERA_MATRIX.flatten().tolist()}\n"
        f"distortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: {len(DISTORTION)}\n"
        f"  data: {DISTORTION.tolist()}\n")
    return files


@pytest.mark.parametrize("kind", ["json", "opencv", "ros"])
def test_a_camera_file_in_json_or_yaml_gives_the_same_camera(tmp_path, kind):
    from ifobench.converters.video import VideoConfig

    reference = VideoConfig.load(write_config(tmp_path / "inline.toml"))
    inline = (tmp_path / "inline.toml").read_text()
    table = inline[inline.index("[camera]"):inline.index("[world]")]
    config = tmp_path / "named.toml"
    config.write_text(f'camera = "{_camera_files(tmp_path)[kind].name}"\n' + inline.replace(table, ""))
    loaded = VideoConfig.load(config)
    assert np.allclose(loaded.camera_matrix, reference.camera_matrix)
    assert np.allclose(loaded.distortion, reference.distortion)

"""The example configs in ``examples/`` load, and say what they claim to say."""

from __future__ import annotations

from pathlib import Path

from ifobench.converters.mcap import McapConfig
from ifobench.converters.video import VideoConfig

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_the_video_example_loads_with_a_world_marker_and_ten_state_numbers():
    config = VideoConfig.load(EXAMPLES / "video.toml")
    assert config.fps == 80 and config.dictionary == "DICT_4X4_50"
    assert config.camera_matrix[0] == (600.0, 0.0, 320.0) and len(config.distortion) == 5
    assert [(s.marker, s.field) for s in config.slots] == [(3, "position"), (7, "position"), (7, "quaternion")]
    assert config.marker_lengths == {0: 0.05, 3: 0.04, 7: 0.04}


def test_the_mcap_example_loads_with_header_stamps_and_ten_state_numbers():
    config = McapConfig.load(EXAMPLES / "mcap.toml")
    assert config.fps == 80 and config.state_dim == 10 and config.episode_topic is None
    assert [(s.topic, s.field, s.stamp) for s in config.slots] == [
        ("/joint_states", "position", "header.stamp"), ("/object_pose", "pose.position", "header.stamp"),
        ("/object_pose", "pose.orientation", "header.stamp")]


def test_the_mcap_example_converts_a_ros2_log(tmp_path):
    from test_mcap import FPS, assert_states, write_ros2

    from ifobench.cli import main

    log = write_ros2(tmp_path / "log.mcap", delayed=True)  # topics arrive with different latencies
    config = tmp_path / "mcap.toml"  # the example at the test log's frame rate
    config.write_text((EXAMPLES / "mcap.toml").read_text().replace("fps = 80 ", f"fps = {FPS} ", 1))
    assert main(["datasets", "convert", "mcap", str(log), "--config", str(config), "--out", str(tmp_path / "ds")]) == 0
    assert_states(tmp_path / "ds")

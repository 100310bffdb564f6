"""MCAP converter: logs written by the test in JSON, ROS 2 (CDR) and protobuf give back the known states."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from _checks import assert_refused, assert_sound
from ifobench.cli import main
from ifobench.data.loader import load_demos

FPS, SECONDS = 20, 2.0
JOINT_HZ, POSE_HZ = 50, 10
START_NS = 1_700_000_000_000_000_000
TOLERANCE = 2e-3  # linear interpolation of smooth trajectories sampled at 10 Hz

HEADER = """================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""
JOINT_STATE = "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n" + HEADER
POSE_STAMPED = "std_msgs/Header header\ngeometry_msgs/Pose pose\n" + HEADER + """================================================================================
MSG: geometry_msgs/Pose
Point position
Quaternion orientation
================================================================================
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z
================================================================================
MSG: geometry_msgs/Quaternion
float64 x
float64 y
float64 z
float64 w
"""


def joints(t: float) -> list[float]:
    return [0.3 * np.sin(t), -0.2 + 0.1 * np.cos(2 * t), 0.05 * t]


def pose(t: float) -> tuple[list[float], list[float]]:
    angle = 0.4 * np.sin(t)
    return [0.1 + 0.02 * t, -0.05, 0.02 * np.cos(t)], [0.0, 0.0, np.sin(angle / 2), np.cos(angle / 2)]


def truth(t: np.ndarray) -> np.ndarray:
    return np.array([joints(x) + sum(pose(x), []) for x in t])


def samples(hz: int):
    for i in range(int(SECONDS * hz) + 1):
        yield START_NS + int(i * 1e9 / hz), i / hz


def write_json(path: Path, episode_marks: tuple[float, ...] = ()) -> Path:
    from mcap.writer import Writer

    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start()
        schema = writer.register_schema("Json", "jsonschema", b'{"type": "object"}')
        joint_channel = writer.register_channel("/joint_states", "json", schema)
        pose_channel = writer.register_channel("/object_pose", "json", schema)
        mark_channel = writer.register_channel("/episode", "json", schema)
        messages = [(ns, joint_channel, {"position": joints(t)}) for ns, t in samples(JOINT_HZ)]
        for ns, t in samples(POSE_HZ):
            position, orientation = pose(t)
            messages.append((ns, pose_channel, {"pose": {"position": dict(zip("xyz", position)),
                                                         "orientation": dict(zip("xyzw", orientation))}}))
        messages += [(START_NS + int(t * 1e9), mark_channel, {"start": True}) for t in episode_marks]
        for ns, channel, message in sorted(messages, key=lambda m: m[0]):
            writer.add_message(channel, log_time=ns, publish_time=ns, data=json.dumps(message).encode())
        writer.finish()
    return path


def write_ros2(path: Path) -> Path:
    from mcap_ros2.writer import Writer

    with open(path, "wb") as f:
        writer = Writer(f)
        joint_schema = writer.register_msgdef("sensor_msgs/msg/JointState", JOINT_STATE)
        pose_schema = writer.register_msgdef("geometry_msgs/msg/PoseStamped", POSE_STAMPED)
        header = {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": "world"}
        for ns, t in samples(JOINT_HZ):
            writer.write_message("/joint_states", joint_schema, {"header": header, "name": ["a", "b", "c"],
                                 "position": joints(t), "velocity": [], "effort": []}, log_time=ns, publish_time=ns)
        for ns, t in samples(POSE_HZ):
            position, orientation = pose(t)
            message = {"header": header, "pose": {"position": dict(zip("xyz", position)),
                                                  "orientation": dict(zip("xyzw", orientation))}}
            writer.write_message("/object_pose", pose_schema, message, log_time=ns, publish_time=ns)
        writer.finish()
    return path


def protobuf_classes():
    """JointState and Pose message classes built at run time from a FileDescriptorProto."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    proto = descriptor_pb2.FileDescriptorProto(name="robot.proto", package="robot", syntax="proto3")
    double, repeated = descriptor_pb2.FieldDescriptorProto.TYPE_DOUBLE, descriptor_pb2.FieldDescriptorProto.LABEL_REPEATED
    message_type = descriptor_pb2.FieldDescriptorProto.TYPE_MESSAGE
    for name, fields in (("Vector3", "xyz"), ("Quaternion", "xyzw")):
        message = proto.message_type.add(name=name)
        for number, field in enumerate(fields, 1):
            message.field.add(name=field, number=number, type=double)
    proto.message_type.add(name="JointState").field.add(name="position", number=1, type=double, label=repeated)
    pose_message = proto.message_type.add(name="Pose")
    pose_message.field.add(name="position", number=1, type=message_type, type_name=".robot.Vector3")
    pose_message.field.add(name="orientation", number=2, type=message_type, type_name=".robot.Quaternion")
    pool = descriptor_pool.DescriptorPool()
    pool.Add(proto)
    return (message_factory.GetMessageClass(pool.FindMessageTypeByName("robot.JointState")),
            message_factory.GetMessageClass(pool.FindMessageTypeByName("robot.Pose")))


def write_protobuf(path: Path) -> Path:
    from mcap_protobuf.writer import Writer

    joint_class, pose_class = protobuf_classes()
    with open(path, "wb") as f, Writer(f) as writer:
        for ns, t in samples(JOINT_HZ):
            writer.write_message("/joint_states", joint_class(position=joints(t)), log_time=ns, publish_time=ns)
        for ns, t in samples(POSE_HZ):
            position, orientation = pose(t)
            message = pose_class()
            message.position.x, message.position.y, message.position.z = position
            message.orientation.x, message.orientation.y, message.orientation.z, message.orientation.w = orientation
            writer.write_message("/object_pose", message, log_time=ns, publish_time=ns)
    return path


def write_config(path: Path, pose_field: str = "pose.", joint_topic: str = "/joint_states", **extra) -> Path:
    lines = [f"fps = {FPS}", 'task = "pick the block"', *[f'{k} = "{v}"' for k, v in extra.items()],
             f'[[state]]\ntopic = "{joint_topic}"\nfield = "position"\nsize = 3',
             f'[[state]]\ntopic = "/object_pose"\nfield = "{pose_field}position"\nsize = 3',
             f'[[state]]\ntopic = "/object_pose"\nfield = "{pose_field}orientation"\nsize = 4']
    path.write_text("\n".join(lines) + "\n")
    return path


def assert_states(root: Path, starts: tuple[float, ...] = (0.0,)) -> None:
    demos = load_demos(root)
    states, episodes = demos.states.numpy(), demos.episode_index.numpy()
    for episode, start in enumerate(starts):
        ep = states[episodes == episode]
        error = np.abs(ep - truth(start + np.arange(len(ep)) / FPS)).max()
        assert error < TOLERANCE, (episode, error)


@pytest.mark.parametrize("encoding", ["json", "ros2", "protobuf"])
def test_each_encoding_round_trips(encoding, tmp_path, capsys):
    write = {"json": write_json, "ros2": write_ros2, "protobuf": write_protobuf}[encoding]
    log = write(tmp_path / f"log-{encoding}.mcap")
    config = write_config(tmp_path / "c.toml", pose_field="" if encoding == "protobuf" else "pose.")
    out = tmp_path / "ds"
    assert main(["datasets", "convert", "mcap", str(log), "--config", str(config), "--out", str(out)]) == 0
    assert "1 episode(s), long gaps none" in capsys.readouterr().out
    dataset = assert_sound(out)
    assert dataset.meta.total_frames == int(SECONDS * FPS) + 1 and dataset.meta.fps == FPS
    assert_states(out)


def test_files_and_marker_topic_split_episodes(tmp_path):
    logs = [str(write_json(tmp_path / "a.mcap")), str(write_ros2(tmp_path / "b.mcap"))]
    out = tmp_path / "by_file"
    assert main(["datasets", "convert", "mcap", *logs, "--config", str(write_config(tmp_path / "c.toml")), "--out", str(out)]) == 0
    assert assert_sound(out).meta.total_episodes == 2
    assert_states(out, starts=(0.0, 0.0))
    marked = write_json(tmp_path / "marked.mcap", episode_marks=(0.0, 1.0))
    out = tmp_path / "by_marker"
    config = write_config(tmp_path / "m.toml", episode_topic="/episode")
    assert main(["datasets", "convert", "mcap", str(marked), "--config", str(config), "--out", str(out)]) == 0
    assert assert_sound(out).meta.total_episodes == 2
    assert_states(out, starts=(0.0, 1.0))


def test_bad_logs_are_refused(tmp_path, capsys):
    log = write_json(tmp_path / "log.mcap")
    config = str(write_config(tmp_path / "c.toml"))
    out = tmp_path / "ds"
    truncated = tmp_path / "truncated.mcap"
    truncated.write_bytes(log.read_bytes()[: log.stat().st_size * 2 // 3])
    assert_refused(["datasets", "convert", "mcap", str(log), str(truncated), "--config", config, "--out", str(out)],
                   out, capsys, str(truncated))
    corrupt = tmp_path / "corrupt.mcap"
    corrupt.write_bytes(b"\x89MCAP0\r\n" + bytes(range(256)) * 8)
    assert_refused(["datasets", "convert", "mcap", str(corrupt), "--config", config, "--out", str(out)],
                   out, capsys, str(corrupt), "MCAP")
    unknown_topic = str(write_config(tmp_path / "t.toml", joint_topic="/arm/joints"))
    assert_refused(["datasets", "convert", "mcap", str(log), "--config", unknown_topic, "--out", str(out)],
                   out, capsys, str(log), "unknown topic '/arm/joints'")
    unknown_field = str(write_config(tmp_path / "f.toml", pose_field="pose.target."))
    assert_refused(["datasets", "convert", "mcap", str(log), "--config", unknown_field, "--out", str(out)],
                   out, capsys, str(log), "no field 'pose.target.position'")
